"""Names from files are text on the page, never markup (issue 25.2). Before: a space named
``<img src=x onerror="document.title='PWNED'">`` with a key binding ran in every page that
opened the viewer (the page title became PWNED)."""

import asyncio

import pytest

browser = pytest.importorskip("browser")
pytest.importorskip("viser")

EVIL = "<img src=x onerror=\"document.title='PWNED'\">"


def test_markup_in_names_is_escaped():
    from surfanim.viewer.escape import html_text, markdown_text

    assert "<" not in html_text(EVIL) and "&lt;img" in html_text(EVIL)
    assert markdown_text("[x](javascript:alert(1))") == r"\[x\]\(javascript:alert\(1\)\)"
    assert markdown_text("**bold**") == r"\*\*bold\*\*"


def test_a_space_and_a_sequence_named_like_markup_stay_text(parametric_studio):
    browser.need_chromium()
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.viewer.server import Viewer, key_bindings

    hop = parametric_studio["jump_short"]
    evil_clip = type(hop)(EVIL, hop.vertices, hop.faces, fps=hop.fps)
    sequences = {**parametric_studio, EVIL: evil_clip}
    layout = {
        "spaces": {
            "stand": {"sources": ["stand"]},
            EVIL: {"sources": [EVIL], "cyclic": False, "keys": {"KeyH": 1}},
        },
        "links": [["stand", EVIL]],
    }
    graph, roles = build_parametric_graph(sequences, layout, log=None)
    v = Viewer(graph, roles, hop.faces, sequences={EVIL: evil_clip}, port=0, keys=key_bindings(layout)).start()
    try:

        async def scenario(page):
            await asyncio.sleep(3.0)
            await page.key("keyDown", "KeyH", "h", 72)  # plays the space: its name in the status
            await asyncio.sleep(0.3)
            await page.key("keyUp", "KeyH", "h", 72)
            await asyncio.sleep(2.0)
            title = await page.js("document.title")
            text = await page.js("document.body.innerText")
            injected = await page.js("document.querySelectorAll('img[src=\"x\"]').length")
            return title, text, injected

        title, text, injected = asyncio.run(browser.drive(f"http://127.0.0.1:{v.port}", scenario))
    finally:
        v.stop()
    assert title != "PWNED" and injected == 0
    assert "onerror" in text  # the name is shown, as text


@pytest.mark.parametrize("host", ["10.255.255.1", "no.such.host.invalid"])
def test_a_host_this_machine_cannot_listen_on_is_one_line(tmp_path, capsys, studio_db, host):
    """Before: "(viser) Server stopped", and the viewer stayed alive serving nothing."""
    import time

    from surfanim.cli import main
    from surfanim.data.database import Database
    from surfanim.data.store import save_database

    db = save_database(Database([studio_db["walk"]]), tmp_path / "db").path
    t = time.perf_counter()
    code = main(["view", str(db), "--host", host, "--port", "0"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"--host {host}" in err, err
    assert time.perf_counter() - t < 30
