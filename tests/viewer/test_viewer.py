"""The browser viewer for real: the server, a headless Chromium page, a screenshot of the
character, the page's own count of mesh updates, keyboard control and the GUI buttons.

Needs Chromium (Debian's ``chromium``; ``.ci/run`` installs it and sets SURFANIM_REQUIRE_BROWSER
so that CI fails instead of skipping)."""

import asyncio
import os
import time

import numpy as np
import pytest

browser = pytest.importorskip("browser")
pytest.importorskip("viser")


@pytest.fixture(scope="module")
def viewer(parametric_graph, parametric_studio):
    if browser.chromium() is None:
        if os.environ.get("SURFANIM_REQUIRE_BROWSER"):
            pytest.fail("chromium is required (SURFANIM_REQUIRE_BROWSER) but not installed")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    from surfanim.viewer.server import Viewer

    graph, roles = parametric_graph
    seqs = {"walk": parametric_studio["walk"]}
    v = Viewer(graph, roles, parametric_studio["stand"].faces, sequences=seqs, port=0).start()
    yield v
    v.stop()


def character_pixels(path) -> int:
    from PIL import Image

    a = np.asarray(Image.open(path).convert("RGB")).astype(int)
    h, w = a.shape[:2]
    c = a[h // 5 : 4 * h // 5, w // 5 : 4 * w // 5]
    # The character's skin-like colour (214, 160, 120), shaded: red clearly above blue.
    return int(((c[..., 0] - c[..., 2] > 40) & (c[..., 0] > 90)).sum())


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


def test_page_shows_the_character_and_streams_at_25_hz(viewer, tmp_path):
    shot = tmp_path / "viewer.png"

    async def scenario(page):
        await asyncio.sleep(3.0)  # the scene arrives, shaders compile
        await page.js("window.__batches=0; window.__vertexUpdates=0")
        n0, t0 = viewer.updates, time.perf_counter()
        await asyncio.sleep(4.0)
        counted = await page.js("window.__vertexUpdates")
        dt = time.perf_counter() - t0
        await browser.screenshot(page, shot)
        return counted / dt, (viewer.updates - n0) / dt

    page_rate, server_rate = asyncio.run(browser.drive(f"http://127.0.0.1:{viewer.port}", scenario))
    assert server_rate >= 25
    assert page_rate >= 25  # mesh updates that reached the page, counted there
    assert character_pixels(shot) > 2000


def test_keyboard_and_buttons_steer_the_character(viewer):
    async def scenario(page):
        await asyncio.sleep(2.0)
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
        return held_speed, node_walking, moved, turning, viewer.controller.stopped

    held_speed, node, moved, turning, stopped = asyncio.run(browser.drive(f"http://127.0.0.1:{viewer.port}", scenario))
    assert held_speed >= 1.0  # holding W raised the speed slider
    assert node in ("locomotion", "turn") and moved > 0.3
    assert turning > 0  # A turns left
    assert stopped  # the page's stop button reached the controller


def test_play_command_serves_on_loopback_and_stops_on_ctrl_c(parametric_studio, tmp_path):
    import signal
    import subprocess
    import sys
    import urllib.request

    from surfanim.data.store import Store

    store = Store.create(tmp_path / "db")
    store.write_sequences([parametric_studio[n] for n in ["stand", "walk_slow", "walk"]])
    proc = subprocess.Popen(
        [sys.executable, "-m", "surfanim", "play", str(store.path), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        url = None
        t = time.perf_counter()
        while url is None and time.perf_counter() - t < 120:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            if "viewer on http://" in line:
                url = line.split("viewer on ")[1].split()[0]
        assert url is not None and url.startswith("http://127.0.0.1:")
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
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


def test_a_viewer_open_to_the_network_warns_it_has_no_authentication(capsys):
    from surfanim.errors import StoreError
    from surfanim.viewer.server import is_loopback, serve

    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4") and not is_loopback("example.org")
    with pytest.raises(StoreError):
        serve("/nonexistent/store", None, host="0.0.0.0", port=8080, log=lambda _: None)
    assert "no authentication" in capsys.readouterr().err
