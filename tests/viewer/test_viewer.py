"""The browser viewer for real: the server, a headless Chromium page, a screenshot of the
textured character, the page's own count of mesh updates, keyboard control and the GUI buttons,
messages, the database's frame rate and the startup progress.

Needs Chromium (Debian's ``chromium``; ``.ci/run`` installs it and sets SURFANIM_REQUIRE_BROWSER
so that CI fails instead of skipping)."""

import asyncio
import time

import numpy as np
import pytest

browser = pytest.importorskip("browser")
pytest.importorskip("viser")


@pytest.fixture(scope="module")
def viewer(parametric_graph, parametric_studio):
    browser.need_chromium()
    from surfanim.viewer.server import Viewer
    from surfanim.viewer.surface import appearance_of

    graph, roles = parametric_graph
    seqs = {"walk": parametric_studio["walk"]}
    stand = parametric_studio["stand"]
    v = Viewer(graph, roles, stand.faces, sequences=seqs, port=0, appearance=appearance_of(stand)).start()
    yield v
    v.stop()


def character_pixels(path) -> tuple[int, int]:
    """(coloured, blue) pixels in the middle of a screenshot, where the character stands (the
    GUI panel is on the right, outside the middle third)."""
    from PIL import Image

    a = np.asarray(Image.open(path).convert("RGB")).astype(int)
    h, w = a.shape[:2]
    c = a[h // 5 : 4 * h // 5, w // 3 : 2 * w // 3]
    # The grid and sky are grey (channels within a few levels); the character is not.
    coloured = int((c.max(-1) - c.min(-1) > 40).sum())
    # The studio texture's blue shirt stripes: blue clearly above red, which a plain skin-coloured
    # (214, 160, 120) surface never is, however it is shaded.
    blue = int((c[..., 2] - c[..., 0] > 40).sum())
    return coloured, blue


async def wait_for(page, expression, seconds=20.0):
    """Seconds until ``expression`` is true on the page (fails after ``seconds``)."""
    t = time.perf_counter()
    while not await page.js(expression):
        assert time.perf_counter() - t < seconds, f"not true after {seconds} s: {expression}"
        await asyncio.sleep(0.1)
    return time.perf_counter() - t


def test_viewer_binds_to_loopback_by_default(viewer):
    import socket

    assert viewer.host == "127.0.0.1" and viewer.port > 0
    with socket.create_connection(("127.0.0.1", viewer.port), timeout=5):
        pass  # served on loopback
    # ... and not on this machine's other address, when it has one.
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(("10.255.255.255", 1))
        own = probe.getsockname()[0]
    except OSError:
        own = "127.0.0.1"
    finally:
        probe.close()
    if not own.startswith("127."):
        with pytest.raises(OSError):
            socket.create_connection((own, viewer.port), timeout=2).close()


def test_page_shows_the_textured_character_and_streams_at_25_hz(viewer, tmp_path):
    shot = tmp_path / "viewer.png"

    async def scenario(page):
        textured_after = await wait_for(page, "(window.__surfanimShown||{})['/character']==='texture'")
        print(f"texture on the page {textured_after:.2f} s after its canvas")
        await asyncio.sleep(2.0)  # shaders compile
        await page.js("window.__batches=0; window.__vertexUpdates=0")
        n0, t0 = viewer.updates, time.perf_counter()
        await asyncio.sleep(4.0)
        counted = await page.js("window.__vertexUpdates")
        dt = time.perf_counter() - t0
        await browser.screenshot(page, shot)
        return counted / dt, (viewer.updates - n0) / dt

    page_rate, server_rate = asyncio.run(browser.drive(f"http://127.0.0.1:{viewer.port}", scenario))
    assert server_rate >= 25
    print(f"mesh updates: {page_rate:.1f}/s counted on the page, {server_rate:.1f}/s sent")
    assert page_rate >= 25  # mesh updates that reached the page, counted there, textured
    coloured, blue = character_pixels(shot)
    assert coloured > 2000 and blue > 100  # the character, in its texture's colours


def test_viewer_runs_at_the_databases_frame_rate(viewer, parametric_graph, parametric_studio):
    import copy
    import dataclasses

    from surfanim.viewer.server import Viewer

    graph, roles = parametric_graph
    assert viewer.controller.fps == parametric_studio["stand"].fps == 25.0  # the studio's own rate
    # A database captured at 30 fps: the controller steps 30 frames a second, not the default 25.
    g30 = copy.copy(graph)
    g30.spaces = {n: dataclasses.replace(s, fps=30.0) for n, s in graph.spaces.items()}
    v = Viewer(g30, roles, parametric_studio["stand"].faces, port=0)
    try:
        assert v.controller.fps == 30.0
    finally:
        v.stop()


def test_page_messages_are_rounded_and_expire(viewer):
    from surfanim.viewer.server import MESSAGE_S, page_message

    assert page_message("speed 0.30000000000000004 clamped to 2.499999") == "speed 0.30 clamped to 2.50"
    assert page_message("jump 1.25 at frame 12") == "jump 1.25 at frame 12"

    async def scenario(page):
        await asyncio.sleep(1.0)
        viewer._command([0.30000000000000004])  # not an object: the controller says so
        shown = await wait_for(page, "document.body.innerText.includes('ignored command [0.30]')", 5)
        text = await page.js("document.body.innerText")
        gone = await wait_for(page, "!document.body.innerText.includes('ignored command')", MESSAGE_S + 3)
        return shown, text, gone

    shown, text, gone = asyncio.run(browser.drive(f"http://127.0.0.1:{viewer.port}", scenario))
    assert "0.30000000000000004" not in text
    # Gone about MESSAGE_S after it showed: the status refreshes every 0.5 s, and on a loaded
    # two-core machine the page took up to 2.5 s more to show it (7.5 s measured).
    assert MESSAGE_S - 1.5 < shown + gone < MESSAGE_S + 4


def test_keyboard_and_buttons_steer_the_character(viewer):
    async def scenario(page):
        await asyncio.sleep(2.0)
        hidden = await page.js(
            "(()=>{const f=[...document.querySelectorAll('input')].find(e=>e.value.startsWith('keys:'));"
            "return !!f && f.offsetParent===null && !document.body.innerText.includes('keyboard');})()"
        )
        await page.key("keyDown", "KeyW", "w", 87)
        t = time.perf_counter()
        while viewer.speed.value < 1.0 and time.perf_counter() - t < 8:
            await asyncio.sleep(0.05)
        await page.key("keyUp", "KeyW", "w", 87)
        held_speed = viewer.speed.value
        await asyncio.sleep(3.0)  # walking now
        node_walking = viewer.controller.state.node
        x0, z0 = viewer.controller.state.x, viewer.controller.state.z
        await asyncio.sleep(1.0)
        moved = float(np.hypot(viewer.controller.state.x - x0, viewer.controller.state.z - z0))
        await page.key("keyDown", "KeyA", "a", 65)
        await asyncio.sleep(0.5)
        turning = viewer.direction.value
        await page.key("keyUp", "KeyA", "a", 65)
        await page.js("[...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'stop').click()")
        await asyncio.sleep(0.5)
        return hidden, held_speed, node_walking, moved, turning, viewer.controller.stopped

    hidden, held_speed, node, moved, turning, stopped = asyncio.run(
        browser.drive(f"http://127.0.0.1:{viewer.port}", scenario)
    )
    assert hidden  # the key bridge's text field is in the page but not shown
    assert held_speed >= 1.0  # holding W raised the speed slider
    assert node in ("locomotion", "turn") and moved > 0.3
    assert turning > 0  # A turns left
    assert stopped  # the page's stop button reached the controller


def test_play_command_serves_on_loopback_and_stops_on_ctrl_c(parametric_studio, tmp_path):
    import signal
    import urllib.request

    from surfanim.data.store import Store

    store = Store.create(tmp_path / "db")
    store.write_sequences([parametric_studio[n] for n in ["stand", "walk_slow", "walk"]])
    with browser.served(["play", str(store.path), "--port", "0"], "viewer on") as (proc, url, startup):
        assert url is not None and url.startswith("http://127.0.0.1:"), startup
        # One line per startup stage: reading, each space, serving.
        assert "reading 3 sequences from" in startup and "space stand: stand" in startup, startup
        assert "starting the viewer (texture surface, 25 fps)" in startup, startup
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        # A client that connects and vanishes without a closing handshake (a closed tab).
        from websockets.sync.client import connect

        ws = connect(url.replace("http://", "ws://"), open_timeout=10)
        ws.socket.close()
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
        rest = proc.stdout.read()
        for noise in ("Traceback", "Task was destroyed", "Exception in", "no authentication"):
            assert noise not in rest, rest


def test_a_viewer_open_to_the_network_warns_it_has_no_authentication(capsys):
    from surfanim.errors import StoreError
    from surfanim.viewer.server import is_loopback, serve

    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4") and not is_loopback("example.org")
    with pytest.raises(StoreError):
        serve("/nonexistent/store", None, host="0.0.0.0", port=8080, log=lambda _: None)
    assert "no authentication" in capsys.readouterr().err


def test_the_page_offers_the_graphs_own_commands_and_keys(parametric_studio):
    """A graph without locomotion: a user-named parameter and a clip, each with a key from the
    spaces file. The page lists this graph's commands only, has no speed slider, and the bound
    keys steer the space's parameter and play the clip."""
    if browser.chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.viewer.server import Viewer, key_bindings

    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            "gait": {"sources": ["walk", "jog"], "parameters": {"style": [0.0, 1.0]}, "keys": {"KeyE": 0.5}},
            "hop": {"sources": ["jump_short"], "cyclic": False, "keys": {"KeyH": 1}},
        },
        "links": [["stand", "gait"], ["stand", "hop"]],
    }
    graph, roles = build_parametric_graph(parametric_studio, layout, log=None)
    v = Viewer(graph, roles, parametric_studio["stand"].faces, port=0, keys=key_bindings(layout)).start()
    try:

        async def scenario(page):
            await asyncio.sleep(2.0)
            text = await page.js("document.body.innerText")
            await page.key("keyDown", "KeyE", "e", 69)
            await asyncio.sleep(1.2)
            await page.key("keyUp", "KeyE", "e", 69)
            style = v.space_sliders["gait"].value
            await asyncio.sleep(2.0)
            node_after_e = v.controller.state.node
            await page.key("keyDown", "KeyH", "h", 72)
            await asyncio.sleep(0.3)  # a tap a person makes; a zero-length one may merge into one field update
            await page.key("keyUp", "KeyH", "h", 72)
            seen = set()
            t = time.perf_counter()
            while time.perf_counter() - t < 6 and "hop" not in seen:
                seen.add(v.controller.state.node)
                await asyncio.sleep(0.05)
            return text, style, node_after_e, seen

        text, style, node, seen = asyncio.run(browser.drive(f"http://127.0.0.1:{v.port}", scenario))
    finally:
        v.stop()
    assert v.speed is None and v.direction is None and "speed (m/s)" not in text
    assert "commands" in text and "style" in text and "hop" in text
    assert "E gait" in text and "H hop" in text  # the legend lists the file's keys
    assert style >= 0.4  # holding E raised the style 0.5 per second
    assert node == "gait"  # ... which entered the space
    assert "hop" in seen  # H played the clip


def test_bad_key_bindings_are_refused():
    from surfanim.errors import InputError
    from surfanim.viewer.server import key_bindings

    with pytest.raises(InputError, match="spaces.a.keys: 'KeyW' is already bound"):
        key_bindings({"spaces": {"a": {"sources": ["x"], "keys": {"KeyW": 1}}}})
    with pytest.raises(InputError, match="is not a key code"):
        key_bindings({"spaces": {"a": {"sources": ["x"], "keys": {"q w": 1}}}})
