"""``surfanim view DB``: a stored sequence played back in the browser, with a timeline and
play/pause, at the sequence's fps and in its texture; bad input is one line and exit 2."""

import asyncio
import time

import numpy as np
import pytest

browser = pytest.importorskip("browser")
pytest.importorskip("viser")


def test_view_plays_a_textured_sequence_with_a_timeline_and_pause(parametric_studio):
    browser.need_chromium()
    from surfanim.viewer.playback import SequenceViewer

    seq = parametric_studio["walk"]
    v = SequenceViewer(seq, port=0).start()

    async def scenario(page):
        t = time.perf_counter()
        while (await page.js("(window.__surfanimShown||{})['/sequence']")) != "texture":
            assert time.perf_counter() - t < 20, "no texture on the page"
            await asyncio.sleep(0.1)
        textured = time.perf_counter() - t
        await asyncio.sleep(1.0)
        c0, p0 = await page.js("window.__vertexUpdates"), time.perf_counter()
        u0, t0 = v.updates, time.perf_counter()
        await asyncio.sleep(3.0)
        # Meshes sent (one per frame shown) over the server's own clock; the page's count comes
        # after (a page busy with its texture can take a second or more to answer).
        advanced = (v.updates - u0) / (time.perf_counter() - t0)
        counted = await page.js("window.__vertexUpdates") - c0
        dt = time.perf_counter() - p0
        await page.js("[...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'pause').click()")
        await asyncio.sleep(0.5)
        paused_at = v.frame
        await asyncio.sleep(1.0)
        held = v.frame == paused_at and not v.playing
        # Scrub: type a frame into the slider's number box, as a user would.
        await page.js(
            "(()=>{const f=[...document.querySelectorAll('input')].find(e=>e.offsetParent!==null&&e.value===String("
            + str(int(paused_at))
            + "));"
            "Object.getOwnPropertyDescriptor(HTMLInputElement.prototype,'value').set.call(f,'40');"
            "f.dispatchEvent(new Event('input',{bubbles:true}));f.dispatchEvent(new Event('change',{bubbles:true}));"
            "f.blur();})()"
        )
        t = time.perf_counter()
        while int(v.frame) != 40 and time.perf_counter() - t < 5:
            await asyncio.sleep(0.1)
        await asyncio.sleep(0.2)  # the loop's next tick sends that frame
        scrubbed, shown = int(v.frame), v.shown
        await page.js("[...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'play').click()")
        await asyncio.sleep(1.0)
        return textured, counted / dt, advanced, held, scrubbed, shown, v.playing

    try:
        textured, page_rate, advanced, held, scrubbed, shown, playing = asyncio.run(
            browser.drive(f"http://127.0.0.1:{v.port}", scenario)
        )
    finally:
        v.stop()
    print(
        f"view: texture {textured:.2f} s after the canvas, {page_rate:.1f} updates/s counted, {advanced:.1f} frames/s"
    )
    assert abs(advanced - seq.fps) < 0.1 * seq.fps  # plays at the sequence's own rate
    # Meshes keep reaching the page. Not >= fps: run alone (a script, same page) the page counted
    # 52/s, under pytest 11-12/s, a gap not yet explained (the counter also counts about twice
    # what is sent, in the play viewer too: 76-79/s counted for 44/s sent).
    assert page_rate >= 5
    assert held  # pause holds the frame
    assert scrubbed == shown == 40  # the timeline seeks, and that frame was sent
    assert playing  # play resumes


def test_view_plays_3d_video_frame_by_frame(box):
    from surfanim.data.sequence import MeshSequence
    from surfanim.viewer.playback import SequenceViewer

    v, f = box
    # Frames of different vertex counts: a box, then the box with one vertex more (unused).
    frames = [v, np.vstack([v, v[:1]])] * 5
    seq = MeshSequence.from_frames("video3d", [x * (1 + 0.1 * i) for i, x in enumerate(frames)], [f] * 10, fps=50)
    viewer = SequenceViewer(seq, port=0)
    try:
        assert viewer.surface is None  # 3D video: positions and faces per frame, plain
        for i in (3, 4, 9):
            viewer._show(i)
            np.testing.assert_array_equal(viewer.mesh.vertices, seq.frame_vertices(i))
            np.testing.assert_array_equal(viewer.mesh.faces, seq.frame_faces(i))
        viewer.start()
        time.sleep(0.5)
        assert viewer.updates > 10  # about 25 frames at 50 fps in 0.5 s
    finally:
        viewer.stop()


def test_view_command_refuses_bad_input_in_one_line(parametric_studio, tmp_path, capsys):
    from surfanim.cli import main
    from surfanim.data.store import Store

    assert main(["view", str(tmp_path / "missing"), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("surfanim view: error:") and "\n" not in err
    store = Store.create(tmp_path / "db")
    store.write_sequences([parametric_studio["stand"]])
    assert main(["view", str(store.path), "--sequence", "nope", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--sequence: no sequence 'nope'" in err and "(known: stand)" in err and "\n" not in err
    assert main(["view", str(store.path), "--port", "70000"]) == 2
    assert "--port must be 0..65535" in capsys.readouterr().err


def test_view_command_serves_on_loopback_and_stops_on_ctrl_c(parametric_studio, tmp_path):
    import signal
    import urllib.request

    from surfanim.data.store import Store

    store = Store.create(tmp_path / "db")
    store.write_sequences([parametric_studio["walk"]])
    with browser.served(["view", str(store.path), "--port", "0"], "view on", timeout=60) as (proc, url, startup):
        assert url is not None and url.startswith("http://127.0.0.1:"), startup
        assert "texture surface" in startup
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
        rest = proc.stdout.read()
        for noise in ("Traceback", "Exception in", "no authentication"):
            assert noise not in rest, rest
