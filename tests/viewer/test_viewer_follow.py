"""The viewer shows its failures and keeps the character in view, in headless Chromium: a
forced exception in the control loop reaches the page and the terminal and the loop goes on;
walking 30 s the character keeps its size on the page (its height projected with the camera
the page itself reports) and the ground stays under it; RobotExpressive's page offers only the
commands its graph obeys and says why A/D do nothing; ``view`` starts close to the body."""

import asyncio
import re
import time

import numpy as np
import pytest

from conftest import shared

browser = pytest.importorskip("browser")
pytest.importorskip("viser")


def projected_box(client, vertices) -> tuple[float, float, float, float]:
    """The vertices' box on the page's canvas, (left, right, top, bottom) as shares of its
    width and height, with the camera the page reported (OpenCV convention: +z forward, +y
    down); independent of the server's follow code."""
    from scipy.spatial.transform import Rotation

    cam = client.camera
    w, x, y, z = cam.wxyz
    r = Rotation.from_quat([x, y, z, w]).as_matrix()  # world <- camera
    p = (np.asarray(vertices, np.float64) - cam.position) @ r  # camera coordinates
    assert (p[:, 2] > 0).all(), "part of the character is behind the camera"
    f = 0.5 / np.tan(cam.fov / 2)  # canvas heights per unit of y/z
    v = p[:, 1] / p[:, 2] * f + 0.5
    u = p[:, 0] / p[:, 2] * f / cam.aspect + 0.5
    return float(u.min()), float(u.max()), float(v.min()), float(v.max())


def projected_height(client, vertices) -> tuple[float, float, float]:
    """The vertices' height on the page, as a share of the canvas height, and their middle on
    the canvas (x, y in 0..1): :func:`projected_box`."""
    left, right, top, bottom = projected_box(client, vertices)
    return bottom - top, (left + right) / 2, (top + bottom) / 2


# The canvas's and the GUI panel's rectangles on the page, [left, top, right, bottom] in pixels:
# the panel is the outermost box around viser's "Connected" line short of the whole page.
RECTS_JS = """(()=>{const r=e=>{const b=e.getBoundingClientRect();return [b.left,b.top,b.right,b.bottom];};
const c=document.querySelector('canvas');
let p=[...document.querySelectorAll('div,span,p')].find(e=>e.children.length===0&&e.textContent.trim()==='Connected');
while(p&&p.parentElement&&p.parentElement.getBoundingClientRect().left>10)p=p.parentElement;
return {canvas:r(c),panel:p?r(p):null};})()"""


def drawn_box(path, columns=None) -> tuple[float, float, float, float]:
    """The character's box in a screenshot, (top, bottom, left, right) as shares of the page's
    height and width: the pixels that are coloured (the grid and sky are grey) in ``columns``
    (first, last + 1; default right of the axes gizmo and the orange bar of the page's
    software-rendering notice, left of the docked panel). NaN where there are none."""
    from PIL import Image

    a = np.asarray(Image.open(path).convert("RGB")).astype(int)
    h, w = a.shape[:2]
    c0, c1 = columns or (60, int(0.58 * w))
    c = a[:, c0:c1]
    mask = (c.max(-1) - c.min(-1)) > 40
    rows, cols = np.flatnonzero(mask.sum(1) >= 3), np.flatnonzero(mask.sum(0) >= 3)
    if not rows.size or not cols.size:
        return (np.nan,) * 4
    return rows.min() / h, (rows.max() + 1) / h, (cols.min() + c0) / w, (cols.max() + c0 + 1) / w


def drawn_height(path) -> float:
    """The character's height in a screenshot, as a share of its height (0 where it shows
    nowhere): :func:`drawn_box`."""
    top, bottom, _, _ = drawn_box(path)
    return 0.0 if np.isnan(top) else float(bottom - top)


def ground_lines(path) -> int:
    """Grid-line pixels in the bottom fifth of the canvas, right of the axes gizmo and left of
    the docked panel: the ground in front of the camera, under the character."""
    from PIL import Image

    a = np.asarray(Image.open(path).convert("L")).astype(int)
    h, w = a.shape
    band = a[4 * h // 5 :, w // 6 : w // 2]
    return int((band < 240).sum())  # lines are grey on the white background


@pytest.fixture(scope="module")
def viewer(parametric_graph, parametric_studio):
    browser.need_chromium()
    from surfanim.viewer.server import Viewer
    from surfanim.viewer.surface import appearance_of

    graph, roles = parametric_graph
    stand = parametric_studio["stand"]
    v = Viewer(graph, roles, stand.faces, port=0, appearance=appearance_of(stand)).start()
    yield v
    v.stop()


def test_an_exception_in_the_loop_reaches_the_page_and_the_terminal_and_the_loop_goes_on(viewer, capfd):
    real = viewer.controller.tick
    calls = {"n": 0}

    def failing(dt):
        calls["n"] += 1
        if calls["n"] <= 3:  # three ticks in a row: one line on the terminal, not three
            raise RuntimeError("forced failure\nfor the test")
        return real(dt)

    async def scenario(page):
        await asyncio.sleep(2.0)
        viewer.controller.tick = failing
        shown = await browser_wait(
            page, "document.body.innerText.includes('RuntimeError: forced failure for the test')"
        )
        u0 = viewer.updates
        await asyncio.sleep(2.0)
        return shown, viewer.updates - u0, await page.js("document.body.innerText")

    try:
        shown, updates, text = asyncio.run(browser.drive(f"http://127.0.0.1:{viewer.port}", scenario))
    finally:
        viewer.controller.tick = real
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if "forced failure" in ln]
    print(f"error on the page {shown:.2f} s after it was raised; {updates} updates in the 2 s after")
    assert len(lines) == 1, err  # three failing ticks, one line
    # Type, message on one line, and the innermost frame of surfanim's own code.
    assert re.fullmatch(
        r"viewer: error in the control loop: RuntimeError: forced failure for the test "
        r"\(server\.py:\d+ in _tick\); the viewer goes on",
        lines[0],
    ), err
    assert "Traceback" not in err
    assert "error in the control loop" in text
    assert viewer._thread.is_alive() and updates >= 20  # the loop went on, at its rate (40 Hz)
    assert viewer.errors[-1].startswith("RuntimeError: forced failure for the test")


async def browser_wait(page, expression, seconds=20.0):
    t = time.perf_counter()
    while not await page.js(expression):
        assert time.perf_counter() - t < seconds, f"not true after {seconds} s: {expression}"
        await asyncio.sleep(0.1)
    return time.perf_counter() - t


async def dismiss_notices(page) -> int:
    """Close the page's notifications (the software-rendering notice, on this machine without a
    GPU, covers the top left of the canvas: a head under it would not be drawn); returns how
    many there were."""
    n = await page.js(
        "(()=>{const b=[...document.querySelectorAll('.mantine-Notification-closeButton')];"
        "b.forEach(e=>e.click());return b.length;})()"
    )
    await asyncio.sleep(1.0)
    return int(n or 0)


async def settled(viewer, client, seconds=15.0) -> float:
    """Seconds until the character stands still and the camera its page reports with it (the
    ground and the camera each moved less than 2 cm in the last second), at most ``seconds``."""
    t, last = time.perf_counter(), None
    while time.perf_counter() - t < seconds:
        now = np.concatenate([np.asarray(viewer.mesh.vertices).mean(0)[[0, 2]], client.camera.position])
        if last is not None and np.abs(now - last).max() < 0.02:
            break
        last = now
        await asyncio.sleep(1.0)
    return time.perf_counter() - t


def walk(viewer, tmp_path, seconds=30.0, speed=1.3, every=2.0) -> dict:
    """Open the page, walk the character ``seconds`` at ``speed`` and measure its height on the
    page: on a screenshot every ``every`` seconds (the rows it covers, what the user sees), and
    at rest before and after (it is stopped and left to stand) by projecting the mesh with the
    camera the page reports. Both are independent of the follow code. While walking, the
    page's report can be a second or more behind the mesh (SwiftShader on a busy machine), so
    the projection is only made at rest. Uses what ``play``'s viewer had before the follow was
    reworked too (port, server, mesh, speed, controller), for the before figures."""

    async def scenario(page):
        await browser_wait(page, "(window.__surfanimShown||{})['/character']!==undefined", 60)
        t = time.perf_counter()
        while True:  # the page fades its scene in (white) while shaders compile
            await browser.screenshot(page, tmp_path / "start.png")
            if drawn_height(tmp_path / "start.png") > 0.2 or time.perf_counter() - t > 60:
                break
            await asyncio.sleep(0.5)
        await dismiss_notices(page)
        client = next(iter(viewer.server.get_clients().values()))
        await settled(viewer, client)
        await browser.screenshot(page, tmp_path / "start.png")
        start = projected_height(client, viewer.mesh.vertices)
        x0 = np.array([viewer.controller.state.x, viewer.controller.state.z])
        viewer.speed.value = speed  # the slider's update commands the controller, as the page's would
        shots, t0 = [], time.perf_counter()
        while (now := time.perf_counter() - t0) < seconds:
            await asyncio.sleep(min(every, seconds - now))
            shots.append(tmp_path / f"walk{len(shots):02d}.png")
            await browser.screenshot(page, shots[-1])
        walked = float(np.hypot(viewer.controller.state.x - x0[0], viewer.controller.state.z - x0[1]))
        viewer.speed.value = 0.0
        rest = await settled(viewer, client)
        end = projected_height(client, viewer.mesh.vertices)
        t = time.perf_counter()
        while True:  # until the page's picture stands still too (a busy page draws late)
            await browser.screenshot(page, tmp_path / "end.png")
            a = drawn_height(tmp_path / "end.png")
            await asyncio.sleep(1.0)
            await browser.screenshot(page, tmp_path / "end.png")
            if abs(drawn_height(tmp_path / "end.png") - a) < 0.02 * a or time.perf_counter() - t > 20:
                break
        return start, end, walked, shots, rest

    start, end, walked, shots, rest = asyncio.run(browser.drive(f"http://127.0.0.1:{viewer.port}", scenario))
    drawn0 = drawn_height(tmp_path / "start.png")
    drawn = np.array([drawn_height(p) for p in shots]) / drawn0
    return {
        "walked": walked,
        "drawn0": drawn0,
        "drawn": drawn,
        "drawn_end": drawn_height(tmp_path / "end.png") / drawn0,
        "start": start,
        "end": end,
        "rest": rest,
        "shots": shots,
    }


def summary(m: dict) -> str:
    d = m["drawn"]
    return (
        f"walked {m['walked']:.1f} m; on the screenshots {m['drawn0']:.2f} of the page's height at the start, "
        f"{np.nanmin(d):.2f}-{np.nanmax(d):.2f}x of that while walking, {d[-1]:.2f}x after "
        f"{len(d)} shots, {m['drawn_end']:.2f}x standing after; projected at rest {m['start'][0]:.2f} of the "
        f"canvas height, then {m['end'][0] / m['start'][0]:.2f}x (settled in {m['rest']:.1f} s); "
        f"ratios {np.round(d, 2).tolist()}"
    )


def test_walking_30_s_the_character_keeps_its_size_on_the_page_and_the_ground_under_it(viewer, tmp_path):
    """Before: the follow set look_at, then the position (which shifts look_at again), so the
    camera drifted from the character by its every step, and the ground stayed behind:
    measured with :func:`walk` on c43f51b (docs/parametric.md, "Camera and ground")."""
    m = walk(viewer, tmp_path)
    print(summary(m))
    start, end = m["start"], m["end"]
    assert m["walked"] > 25.0  # far beyond the 40 m grid's half width from where it started
    assert 0.25 < start[0] < 0.7 and m["drawn0"] > 0.2  # framed: neither a dot nor cut off
    assert ((0.5 <= m["drawn"]) & (m["drawn"] <= 2.0)).all()  # what the page showed, every 2 s
    # Standing again, it is as big as at the start: the camera kept the distance it was framed
    # at (taking each of the page's reports as the user's own distance, it crept closer: 1.43x).
    # As drawn: the camera the page reports at rest can be one of its late reports of the walk.
    assert 0.8 <= m["drawn_end"] <= 1.25
    assert all(0.1 < u < 0.9 and 0.1 < v < 0.9 for _, u, v in (start, end))  # on the canvas
    # The ground moved with it (in whole sections) and shows under it.
    gx, _, gz = viewer.follower.grid.position
    ground = viewer.follower.ground
    assert max(abs(gx - ground[0]), abs(gz - ground[2])) <= 1.0 + 1e-9
    from test_viewer import character_pixels

    coloured, _ = character_pixels(m["shots"][-1])
    assert coloured > 1000  # the character, in the middle of the screenshot
    assert ground_lines(m["shots"][-1]) > 500


def test_view_starts_close_to_the_body_and_follows_it(parametric_studio):
    """``view`` framed the whole ground a walk covers (the camera 2.2 of it away: 22 m for a
    10 m walk); now the first frame's body, and the camera follows."""
    from surfanim.viewer.playback import SequenceViewer

    seq = parametric_studio["walk"]
    v = SequenceViewer(seq, port=0)
    try:
        first = seq.vertices[0]
        height = float(first[:, 1].max() - first[:, 1].min())
        cam = v.server.initial_camera
        distance = float(np.linalg.norm(np.asarray(cam.position) - np.asarray(cam.look_at)))
        travel = float(np.ptp(seq.vertices.mean(1)[:, [0, 2]], axis=0).max())
        print(f"walk: body {height:.2f} m, travels {travel:.1f} m; camera {distance:.2f} m from it")
        assert travel > 2 * height  # the walk covers more ground than the body is tall
        assert height < distance < 4 * height
        assert np.allclose(cam.look_at[[0, 2]], first.mean(0)[[0, 2]], atol=0.5)
    finally:
        v.stop()


def test_the_page_lists_only_the_commands_the_graph_obeys(parametric_graph):
    import copy

    from surfanim.viewer.server import page_commands

    graph, roles = parametric_graph
    assert page_commands(graph, roles) == ("speed", "direction", "jump", "stop", "space", "length")
    bare = copy.copy(roles)
    bare.turn = bare.jump_length = bare.jump_height = None
    assert page_commands(graph, bare) == ("speed", "stop", "space", "direction", "length")


async def framing_on_page(viewer, page, tmp_path) -> dict:
    """Where the character is on ``page`` once it shows and its camera settled: the canvas's
    and the panel's rectangles (:data:`RECTS_JS`), the character's box projected with the
    page's camera and as a screenshot shows it (coloured pixels right of the axes gizmo, up to
    the canvas's right edge), all [left, top, right, bottom] in pixels; ``cut``: the sides where
    the projected box leaves the canvas or runs under the panel."""
    t = time.perf_counter()
    while True:  # the page fades its scene in (white) while shaders compile
        await browser.screenshot(page, tmp_path / "framed.png")
        if drawn_height(tmp_path / "framed.png") > 0.1 or time.perf_counter() - t > 60:
            break
        await asyncio.sleep(0.5)
    await dismiss_notices(page)
    client = next(iter(viewer.server.get_clients().values()))
    await settled(viewer, client)
    await browser.screenshot(page, tmp_path / "framed.png")
    rects = await page.js(RECTS_JS)
    (cl, ct, cr, cb), panel = rects["canvas"], rects["panel"]
    left, right, top, bottom = projected_box(client, viewer.mesh.vertices)
    box = [cl + left * (cr - cl), ct + top * (cb - ct), cl + right * (cr - cl), ct + bottom * (cb - ct)]
    w, h = await page.js("[innerWidth, innerHeight]")
    dt, db, dl, dr = drawn_box(tmp_path / "framed.png", (60, int(cr)))
    cut = [
        side
        for side, out in (
            ("left", box[0] < cl),
            ("top", box[1] < ct),
            ("right", box[2] > cr),
            ("bottom", box[3] > cb),
            ("under the panel", panel is not None and box[2] > panel[0] and box[3] > panel[1] and box[1] < panel[3]),
        )
        if out
    ]
    return {
        "canvas": rects["canvas"],
        "panel": panel,
        "projected": box,
        "drawn": [dl * w, dt * h, dr * w, db * h],
        "height": (bottom - top),
        "cut": cut,
    }


def test_robot_expressive_page_offers_its_own_commands_and_says_it_cannot_turn(tmp_path):
    """RobotExpressive as a user sets it up (ingest, ``surfanim spaces``, unedited: one
    locomotion clip, no turn, no jump space): the page lists no direction or jump command, no
    A/D keys; W walks, with no error (before: the control loop died on the first W, numpy's
    argmin of an empty sequence), and A says on the page that this graph has no turn space."""
    browser.need_chromium()
    from surfanim.cli import main
    from surfanim.data.store import Store
    from surfanim.parametric.build import build_parametric_graph, read_layout
    from surfanim.viewer.server import Viewer, key_bindings

    glb = shared("robot_expressive", "RobotExpressive.glb")
    db, spaces = tmp_path / "robot", tmp_path / "s.json"
    assert main(["-q", "ingest", str(glb), "--scale", "0.38", "-o", str(db)]) == 0
    assert main(["-q", "spaces", str(db), "-o", str(spaces)]) == 0
    layout = read_layout(str(spaces))
    store = Store.open(db)
    seqs = {n: store.load_sequence(n) for n in store.sequence_names}
    graph, roles = build_parametric_graph(seqs, layout, log=None, store=store)
    assert roles.locomotion and roles.turn is None and roles.jump_length is None and roles.jump_height is None
    v = Viewer(graph, roles, seqs["Idle"].faces, port=0, keys=key_bindings(layout)).start()
    try:

        async def scenario(page):
            framed = await framing_on_page(v, page, tmp_path)
            text = await page.js("document.body.innerText")
            x0 = (v.controller.state.x, v.controller.state.z)
            await page.key("keyDown", "KeyW", "w", 87)
            await asyncio.sleep(1.5)
            await page.key("keyUp", "KeyW", "w", 87)
            await asyncio.sleep(1.0)
            moved = float(np.hypot(v.controller.state.x - x0[0], v.controller.state.z - x0[1]))
            await page.key("keyDown", "KeyA", "a", 65)
            await asyncio.sleep(1.0)  # held: a short tap can merge into one field update on a busy page
            await page.key("keyUp", "KeyA", "a", 65)
            said = await browser_wait(page, "document.body.innerText.includes('no turn space')", 10)
            u0 = v.updates
            await asyncio.sleep(1.0)
            alive = v._thread.is_alive()
            return text, framed, said, v.updates - u0, alive, moved

        text, framed, said, updates, alive, moved = asyncio.run(browser.drive(f"http://127.0.0.1:{v.port}", scenario))
    finally:
        v.stop()
    commands = next(line for line in text.splitlines() if line.startswith("commands"))
    box, drawn, panel = (np.round(framed[k]).astype(int).tolist() for k in ("projected", "drawn", "panel"))
    print(
        f"robot: {commands!r}; {framed['height']:.2f} of the canvas height, at {box} projected, {drawn} "
        f"drawn; canvas {np.round(framed['canvas']).astype(int).tolist()}, panel {panel}; "
        f"cut {framed['cut']}; errors {list(v.errors)[:1]}"
    )
    assert "direction" not in commands and "jump" not in commands
    assert "speed" in commands and "stop" in commands and "space" in commands
    assert "A/D" not in text and "space jump" not in text and "W/S" in text
    assert 0.25 < framed["height"] < 0.7 and not framed["cut"]  # fully in view, clear of the panel
    (cl, ct, cr, cb), (dl, dt, dr, db) = framed["canvas"], framed["drawn"]
    # As drawn: the whole robot (about its projected box, clear of the canvas's edges).
    assert np.allclose(framed["drawn"], framed["projected"], atol=0.05 * (cb - ct))
    assert dl > cl + 2 and dr < cr - 2 and dt > ct + 2 and db < cb - 2
    assert alive and updates >= 20  # the loop went on after W and A
    assert not v.errors and moved > 0.3  # W walked the robot


def test_turn_keys_say_when_the_graph_cannot_turn_at_the_speed(parametric_graph, parametric_studio):
    """A/D at a speed the turn space's sources do not walk at said nothing (2.1-2.8 m/s on the
    studio); now the page says at which speeds this graph turns. The range is checked against
    the turn sources' own pace, measured here on their vertices' mean over the cycle."""
    import copy

    from surfanim.viewer.server import Viewer

    graph, roles = parametric_graph
    v = Viewer(graph, roles, parametric_studio["stand"].faces, port=0)
    try:
        assert v.turn_note() == ""  # stopped: the controller says that itself
        pace = []
        for name in graph.spaces[roles.turn].spec.sources:
            c = parametric_studio[name].vertices.mean(1)[:, [0, 2]]
            pace.append(np.linalg.norm(np.diff(c, axis=0), axis=1).sum() / (len(c) - 1) * parametric_studio[name].fps)
        v.controller.command({"speed": float(np.mean(pace))})
        assert v.turn_note() == ""
        v.controller.command({"speed": 2.5})
        note = v.turn_note()
        lo, hi, at = map(
            float,
            re.fullmatch(
                r"A/D: this graph turns only at ([\d.]+)-([\d.]+) m/s \(turn\), not at ([\d.]+) m/s", note
            ).groups(),
        )
        print(f"{note!r}; the turn sources walk at {np.round(pace, 2).tolist()} m/s (path of their mean)")
        assert at == 2.5 and abs(lo - min(pace)) < 0.15 * min(pace) and abs(hi - max(pace)) < 0.15 * max(pace)
        bare = copy.copy(roles)
        bare.turn = None
        v.roles = bare
        assert v.turn_note() == "A/D: this graph cannot turn (no space with a direction parameter); ignored"
    finally:
        v.server.stop()


class _Camera:
    """A page's camera as viser's server holds it: its position setter shifts look_at with it."""

    def __init__(self, position, look_at):
        self._p, self.look_at, self.fov = np.asarray(position, float), np.asarray(look_at, float), np.radians(75)

    @property
    def position(self):
        return self._p

    @position.setter
    def position(self, value):
        value = np.asarray(value, float)
        self.look_at = np.asarray(self.look_at, float) + value - self._p
        self._p = value


def test_the_follow_keeps_the_users_distance_when_the_page_reports_in_between():
    """A page reports its camera's position as drawn and look_at as sent, so a report made
    between two moves reads the offset short by one step. Taking each report as the user's
    own angle and distance made the camera creep closer (1.43x the character's height after
    30 s in Chromium); here the page reports the previous position with the new look_at after
    every move, the character walks 30 m towards the camera, and the camera keeps its distance
    to 1e-9 m; a real move of the user's (an orbit by 90 degrees) is taken and kept."""
    import contextlib
    import types

    from surfanim.viewer.camera import Follower, framing

    cam = _Camera((3.0, 3.0, 3.0), (0.0, 0.0, 0.0))  # viser's default pose, before the first view
    client = types.SimpleNamespace(client_id=1, camera=cam, atomic=contextlib.nullcontext)
    server = types.SimpleNamespace(
        initial_camera=types.SimpleNamespace(position=None, look_at=None, fov=np.radians(75)),
        get_clients=lambda: {1: client},
    )
    grid = types.SimpleNamespace(position=(0.0, 0.0, 0.0))
    lo, hi = np.array([-0.3, 0.0, -0.2]), np.array([0.3, 1.8, 0.2])
    f = Follower(server, grid, lo, hi)
    f.update(np.zeros(3))
    position, look_at = framing(lo, hi)
    assert np.allclose(cam.position, position) and np.allclose(cam.look_at, look_at)
    f._framed[1] = -np.inf  # its first view is over: from now on it follows

    def walk(offset, steps=500, step=0.06):
        distances, previous = [], np.array(cam.position)
        for _ in range(steps):
            ground = np.array([f.ground[0], 0.0, f.ground[2] + step])  # towards the camera (+z)
            f.update(ground)
            assert np.allclose(cam.look_at, ground + [0.0, 0.9, 0.0])
            distances.append(np.linalg.norm(cam.position - cam.look_at))
            assert np.allclose(cam.position - cam.look_at, offset, atol=1e-9)
            # The page's report: the position it drew before this move, with the new look_at.
            previous, cam._p = np.array(cam.position), previous
        return np.array(distances)

    d = walk(position - look_at)
    assert np.ptp(d) < 1e-9 and abs(d[0] - np.linalg.norm(position - look_at)) < 1e-9
    assert np.allclose(grid.position, [0.0, 0.0, round(30.0 / 2) * 2])  # the ground under it
    # The user orbits 90 degrees around the character: that pose is taken, and kept.
    o = position - look_at
    orbit = np.array([o[2], o[1], -o[0]])
    cam._p = np.asarray(cam.look_at) + orbit
    walk(orbit, steps=100)
    assert np.allclose(grid.position, [0.0, 0.0, 36.0])
