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


def projected_height(client, vertices) -> tuple[float, float, float]:
    """The vertices' height on the page, as a share of the canvas height, with the camera the
    page reported (OpenCV convention: +z forward, +y down), and their middle on the canvas
    (x, y in 0..1); independent of the server's follow code."""
    from scipy.spatial.transform import Rotation

    cam = client.camera
    w, x, y, z = cam.wxyz
    r = Rotation.from_quat([x, y, z, w]).as_matrix()  # world <- camera
    p = (np.asarray(vertices, np.float64) - cam.position) @ r  # camera coordinates
    assert (p[:, 2] > 0).all(), "part of the character is behind the camera"
    f = 0.5 / np.tan(cam.fov / 2)  # canvas heights per unit of y/z
    v = p[:, 1] / p[:, 2] * f + 0.5
    u = p[:, 0] / p[:, 2] * f / cam.aspect + 0.5
    return float(v.max() - v.min()), float((u.max() + u.min()) / 2), float((v.max() + v.min()) / 2)


def drawn_height(path) -> float:
    """The character's height in a screenshot, as a share of its height: the rows holding
    coloured pixels (the grid and sky are grey), right of the axes gizmo and the orange bar of
    the page's software-rendering notice, left of the docked panel."""
    from PIL import Image

    a = np.asarray(Image.open(path).convert("RGB")).astype(int)
    h, w = a.shape[:2]
    c = a[:, 60 : int(0.58 * w)]
    rows = np.flatnonzero(((c.max(-1) - c.min(-1)) > 40).sum(1) >= 3)
    return float(rows.max() - rows.min() + 1) / h if rows.size else 0.0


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


def test_walking_30_s_the_character_keeps_its_size_on_the_page_and_the_ground_under_it(viewer, tmp_path):
    """Before: the follow set look_at, then the position (which shifts look_at again), so the
    camera fell behind by every step: the character shrank (measured: 0.30 of its start after
    30 s); and it walked off the 40 m grid."""

    async def scenario(page):
        await browser_wait(page, "(window.__surfanimShown||{})['/character']!==undefined")
        t = time.perf_counter()
        while True:  # the page fades its scene in (white) while shaders compile
            await browser.screenshot(page, tmp_path / "start.png")
            if drawn_height(tmp_path / "start.png") > 0.2 or time.perf_counter() - t > 20:
                break
            await asyncio.sleep(0.5)
        client = next(iter(viewer.server.get_clients().values()))
        start, cu, cv = projected_height(client, viewer.mesh.vertices)
        x0 = np.array([viewer.controller.state.x, viewer.controller.state.z])
        viewer.speed.value = 1.3  # the slider's update commands the controller, as the page's would
        heights, centres = [], []
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 30.0:
            await asyncio.sleep(1.0)
            h, u, v = projected_height(client, viewer.mesh.vertices)
            heights.append(h)
            centres.append((u, v))
        shot = tmp_path / "walked.png"
        await browser.screenshot(page, shot)
        walked = float(np.hypot(viewer.controller.state.x - x0[0], viewer.controller.state.z - x0[1]))
        return start, (cu, cv), heights, centres, walked, shot

    start, centre0, heights, centres, walked, shot = asyncio.run(
        browser.drive(f"http://127.0.0.1:{viewer.port}", scenario)
    )
    ratios = np.array(heights) / start
    lines = ground_lines(shot)
    drawn = drawn_height(tmp_path / "start.png"), drawn_height(shot)
    print(
        f"walked {walked:.1f} m; character {start:.2f} of the canvas height at the start, "
        f"{ratios.min():.2f}-{ratios.max():.2f}x of that over 30 s, {ratios[-1]:.2f}x at the end; "
        f"middle at {centre0[0]:.2f}, {centre0[1]:.2f} at the start; {lines} ground-line pixels at the end; drawn {drawn[0]:.2f} of the screenshot's height at the start, "
        f"{drawn[1]:.2f} at the end; ratios {np.round(ratios, 2).tolist()}"
    )
    assert walked > 25.0  # far beyond the 40 m grid's half width from where it started
    assert 0.25 < start < 0.7  # framed: neither a dot nor cut off
    assert ((0.5 <= ratios) & (ratios <= 2.0)).all()
    assert 0.2 < drawn[0] and 0.5 <= drawn[1] / drawn[0] <= 2.0  # as the screenshots show it
    assert all(0.1 < u < 0.9 and 0.1 < v < 0.9 for u, v in centres)  # on the canvas
    # The ground moved with it (in whole sections) and shows under it.
    gx, _, gz = viewer.follower.grid.position
    ground = viewer.follower.ground
    assert max(abs(gx - ground[0]), abs(gz - ground[2])) <= 1.0 + 1e-9
    from test_viewer import character_pixels

    coloured, _ = character_pixels(shot)
    assert coloured > 1000  # the character, in the middle of the screenshot
    assert lines > 500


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


def test_robot_expressive_page_offers_its_own_commands_and_says_it_cannot_turn(tmp_path):
    """RobotExpressive as a user sets it up (ingest, ``surfanim spaces``, unedited: one
    locomotion clip, no turn, no jump space): the page lists no direction or jump command, no
    A/D keys; W walks (or, should the controller fail, the page shows the error and the viewer
    goes on), and A says on the page that this graph cannot turn."""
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
            await asyncio.sleep(3.0)
            text = await page.js("document.body.innerText")
            client = next(iter(v.server.get_clients().values()))
            framed, _, _ = projected_height(client, v.mesh.vertices)
            await page.key("keyDown", "KeyW", "w", 87)
            await asyncio.sleep(1.5)
            await page.key("keyUp", "KeyW", "w", 87)
            await asyncio.sleep(1.0)
            await page.key("keyDown", "KeyA", "a", 65)
            await asyncio.sleep(0.3)
            await page.key("keyUp", "KeyA", "a", 65)
            said = await browser_wait(page, "document.body.innerText.includes('this graph cannot turn')", 10)
            u0 = v.updates
            await asyncio.sleep(1.0)
            return text, framed, said, v.updates - u0, await page.js("document.body.innerText")

        text, framed, said, updates, after = asyncio.run(browser.drive(f"http://127.0.0.1:{v.port}", scenario))
    finally:
        v.stop()
    commands = next(line for line in text.splitlines() if line.startswith("commands"))
    print(f"robot: {commands!r}; {framed:.2f} of the canvas height; errors {v.errors[:1]}")
    assert "direction" not in commands and "jump" not in commands
    assert "speed" in commands and "stop" in commands and "space" in commands
    assert "A/D" not in text and "space jump" not in text and "W/S" in text
    assert 0.25 < framed < 0.7
    assert v._thread.is_alive() and updates >= 20
    assert not v.errors or "error in the control loop" in after
