"""The viewer against hostile clients (issue 25.6): connections are bounded per address and in
all, and malformed messages are one terminal line per kind, the viewer serving on.

Before: 200 open connections took a new page from 25 to 15 mesh updates a second (every one
was served), and each malformed message printed viser's traceback (1,548 lines for a few dozen).

The hostile connections come from 127.0.0.2 (Linux answers the whole of 127.0.0.0/8 on the
loopback), the page measured from 127.0.0.1, both to ``surfanim view`` in its own process, so
its terminal is the one a user would see.
"""

from __future__ import annotations

import asyncio
import signal
import socket
import threading
import time

import pytest

browser = pytest.importorskip("browser")
pytest.importorskip("viser")
websockets = pytest.importorskip("websockets")

HOSTILE = "127.0.0.2"
#: ``viewer.guard.CONNECTIONS_PER_ADDRESS``, as docs/formats.md promises it (a literal: the test
#: runs on code without the guard too).
BOUND = 8


def loopback_alias() -> None:
    """Skip where this machine does not answer 127.0.0.2 (macOS without an alias)."""
    with socket.socket() as s:
        try:
            s.bind((HOSTILE, 0))
        except OSError:
            pytest.skip(f"{HOSTILE} is not an address of this machine")


class Served:
    """``surfanim view DB`` in its own process; ``output`` collects its terminal (stdout and
    stderr), read all along so a flood cannot fill the pipe and stall it."""

    def __init__(self, proc, url: str, startup: str):
        self.proc, self.port, self.lines = proc, int(url.rsplit(":", 1)[1].strip("/")), [startup]
        self._reader = threading.Thread(target=lambda: self.lines.extend(iter(proc.stdout.readline, "")), daemon=True)
        self._reader.start()

    def status(self) -> dict[str, int]:
        """Threads and resident kB of the server process (``/proc/PID/status``)."""
        with open(f"/proc/{self.proc.pid}/status") as fh:
            fields = dict(line.split(":", 1) for line in fh if ":" in line)
        return {"threads": int(fields["Threads"]), "rss_kb": int(fields["VmRSS"].split()[0])}

    def stop(self) -> str:
        """Ctrl-C; returns everything the process printed after its startup lines."""
        self.proc.send_signal(signal.SIGINT)
        assert self.proc.wait(30) == 0
        self._reader.join(10)
        return "".join(self.lines[1:])


@pytest.fixture
def served_view(studio_db, tmp_path):
    from surfanim.data.database import Database
    from surfanim.data.store import save_database

    db = save_database(Database([studio_db["walk"]]), tmp_path / "db").path
    with browser.served(["view", str(db), "--port", "0"], "view on", timeout=60) as (proc, url, startup):
        assert url is not None, startup
        yield Served(proc, url, startup)


def viser_protocol() -> str:
    import viser

    return f"viser-v{viser.__version__}"


async def connect(port: int, local: str = "127.0.0.1", protocol: str | None = None):
    """A websocket to the viewer from ``local``, offering viser's page subprotocol."""
    return await websockets.connect(
        f"ws://127.0.0.1:{port}",
        subprotocols=[protocol or viser_protocol()],
        max_size=None,
        local_addr=(local, 0),
        open_timeout=10,
        close_timeout=2,
    )


def messages_of(frame: bytes) -> list[dict]:
    """The messages of one of viser's frames: sizes, zstd-compressed msgpack, binary buffers."""
    import msgspec
    import zstandard

    size, packed = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + packed], max_output_size=size)
    return msgspec.msgpack.decode(inner)["messages"]


async def vertex_updates_per_s(port: int, seconds: float = 3.0) -> float:
    """Mesh updates a new page from 127.0.0.1 receives per second, after its first second."""
    ws = await connect(port)
    try:
        t0 = time.perf_counter()
        start, n = None, 0
        while start is None or time.perf_counter() - start < seconds:
            frame = await asyncio.wait_for(ws.recv(), 10)
            for m in messages_of(frame):
                if m["type"] == "SceneNodeUpdateMessage" and "vertices" in (m.get("updates") or {}):
                    if start is not None:
                        n += 1
                    elif time.perf_counter() - t0 > 1.0:  # the scene replayed, the stream steady
                        start = time.perf_counter()
        return n / (time.perf_counter() - start)
    finally:
        await ws.close()


async def drained(ws) -> None:
    """Until ``ws`` is closed, reading (and dropping) all it is sent: a client that stops
    reading would not see the viewer's close either."""
    try:
        async for _ in ws:
            pass
    except websockets.ConnectionClosed:
        pass


async def hold(port: int, n: int) -> tuple[int, list]:
    """Open ``n`` connections from 127.0.0.2 at once, each reading all it is sent; returns
    how many are still open two seconds later, and the open ones (for the caller to close)."""

    async def one():
        try:
            ws = await connect(port, HOSTILE)
        except (TimeoutError, OSError, websockets.InvalidHandshake):
            return None  # refused at the upgrade (429)
        return ws, asyncio.create_task(drained(ws))

    held = [h for h in await asyncio.gather(*(one() for _ in range(n))) if h is not None]
    await asyncio.sleep(2.0)
    return sum(1 for ws, reading in held if not reading.done()), held


async def release(held) -> None:
    for ws, reading in held:
        await ws.close()
        reading.cancel()


def test_connections_are_bounded_per_address_and_a_new_page_keeps_its_rate(served_view):
    loopback_alias()
    port = served_view.port
    alone = asyncio.run(vertex_updates_per_s(port))
    after_first, rounds = None, []
    for _ in range(3):

        async def round_():
            still_open, held = await hold(port, 40)
            try:
                rate = await vertex_updates_per_s(port)
            finally:
                await release(held)
            return still_open, rate

        still_open, rate = asyncio.run(round_())
        time.sleep(1.0)  # the closed connections' teardown
        rounds.append((still_open, rate, served_view.status()))
        after_first = after_first or served_view.status()
    out = served_view.stop()
    print(f"a new page alone {alone:.1f} updates/s; with 40 more connections from {HOSTILE}: {rounds}")
    for still_open, rate, _ in rounds:
        assert still_open <= BOUND  # before: all 40 were served
        assert rate >= 0.6 * alone  # the page from another address keeps its rate
    last = rounds[-1][2]
    assert last["threads"] <= after_first["threads"] + 2  # no thread per connection
    assert last["rss_kb"] - after_first["rss_kb"] < 15_000  # nor memory kept per connection (before: +27 MB)
    assert "Traceback" not in out
    assert out.count("refused a connection from 127.0.0.2") == 1, out  # one line, the rest counted


def malformed(kind: str, i: int, slider: str) -> bytes | str:
    """The ``i``-th message of ``kind`` (each a little different, so that nothing printed can be
    deduplicated by its text)."""
    import msgspec

    pack = msgspec.msgpack.encode
    camera = {
        "type": "ViewerCameraMessage",
        "wxyz": [1, 0, 0, 0],
        "position": [0, 0, i],
        "fov": 1.0,
        "near": 0.1,
        "far": 10.0,
        "image_height": 10,
        "image_width": 10,
        "look_at": [0, 0, 0],
        "up_direction": [0, 1, 0],
    }
    return {
        "garbage": b"\xc1" + i.to_bytes(4, "little") + b"garbage",
        "truncated": pack(camera)[: -1 - i % 20],
        "wrong shape": pack([i, 2, 3]),
        "unknown type": pack({"type": f"NoSuchMessage{i}", "x": i}),
        "wrong fields": pack({"type": "ViewerCameraMessage", f"bogus{i}": i}),
        "text": f"hello {i}",
        "wrong length": pack({**camera, "wxyz": [i, 2]}),
        "wrong value": pack({"type": "GuiUpdateMessage", "uuid": slider, "updates": {"value": f"frame {i}"}}),
    }[kind]


async def slider_uuid(port: int) -> str:
    """The uuid of the page's frame slider, from the scene a page is sent."""
    ws = await connect(port)
    try:
        while True:
            for m in messages_of(await asyncio.wait_for(ws.recv(), 10)):
                if m["type"] == "GuiSliderMessage":
                    return m["uuid"]
    finally:
        await ws.close()


async def flood(port: int, per_kind: int) -> int:
    """``per_kind`` messages of each kind; a message the viewer cannot read ends its connection,
    so those go one per connection, six connections at a time (under the bound). Also pages of
    another viser version and requests that are not HTTP. Returns the messages sent."""
    slider = await slider_uuid(port)
    sent = 0

    async def one(payload) -> None:
        nonlocal sent
        try:
            ws = await connect(port)
        except (TimeoutError, OSError, websockets.InvalidHandshake):
            return
        try:
            await ws.send(payload)
            sent += 1
            await asyncio.wait_for(drained(ws), 5)
        except (TimeoutError, websockets.ConnectionClosed):
            pass
        finally:
            await ws.close()

    for kind in ("garbage", "truncated", "wrong shape", "unknown type", "wrong fields", "text"):
        payloads = [malformed(kind, i, slider) for i in range(per_kind)]
        for k in range(0, per_kind, 6):
            await asyncio.gather(*(one(p) for p in payloads[k : k + 6]))
    # These are read, and the connection goes on: all on one.
    ws = await connect(port)
    for kind in ("wrong length", "wrong value"):
        for i in range(per_kind):
            await ws.send(malformed(kind, i, slider))
            sent += 1
    await asyncio.sleep(0.5)
    await ws.close()
    for i in range(per_kind // 2):
        try:
            other = await connect(port, protocol=f"viser-v0.0.{i}")
            await asyncio.wait_for(drained(other), 5)
        except (TimeoutError, OSError, websockets.InvalidHandshake):
            pass
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(b"\x00\xff not http %d\r\n\r\n" % i)
        await writer.drain()
        await reader.read()
        writer.close()
    return sent


def test_malformed_messages_are_one_line_per_kind_and_the_viewer_serves_on(served_view):
    port = served_view.port
    t = time.perf_counter()
    sent = asyncio.run(flood(port, per_kind=40))
    took = time.perf_counter() - t
    rate = asyncio.run(vertex_updates_per_s(port))
    out = served_view.stop()
    print(f"{sent} malformed messages in {took:.1f} s; a new page then got {rate:.1f} updates/s; terminal:\n{out}")
    assert sent >= 300
    # viser's own line as the server stops, once, is not the flood's.
    lines = [line for line in out.splitlines() if line.strip() and line != "(viser) Server stopped"]
    assert not [line for line in lines if "Traceback" in line or "Warning" in line or "(viser)" in line], out[:3000]
    assert len(lines) == len(set(lines)), out  # never a line twice
    viewer_lines = [line for line in lines if line.startswith("viewer: ")]
    # Unreadable: DecodeError (garbage, truncated), TypeError (shape), KeyError (type, fields),
    # AssertionError (text); not applied: ValueError; refused: a version, two bad requests.
    assert len(viewer_lines) <= 9, out
    assert all("further ones of this kind are not shown" in line for line in viewer_lines), out
    assert any("malformed message from 127.0.0.1 (KeyError)" in line for line in viewer_lines), out
    assert any("GuiUpdateMessage from 127.0.0.1 that could not be applied" in line for line in viewer_lines), out
    assert lines == viewer_lines, out  # nothing else
    assert rate >= 10  # the viewer serves on (the sequence plays at 25 fps)


def test_a_page_in_chromium_is_served_without_a_line(served_view):
    """The bound and the lines are for hostile clients only: a browser's page (and the spare
    connection Chromium opens with it, closed before any request) prints nothing."""
    browser.need_chromium()

    async def scenario(page):
        t = time.perf_counter()
        while not await page.js("window.__vertexUpdates > 10"):
            assert time.perf_counter() - t < 30, "no mesh update reached the page"
            await asyncio.sleep(0.1)
        await page.call("Page.reload")
        await asyncio.sleep(3.0)
        return await page.js("window.__vertexUpdates")

    after_reload = asyncio.run(browser.drive(f"http://127.0.0.1:{served_view.port}", scenario))
    out = served_view.stop()
    assert after_reload > 0
    assert "viewer:" not in out and "Traceback" not in out, out


def test_the_bound_and_the_address_it_counts():
    from surfanim.viewer.guard import CONNECTIONS_PER_ADDRESS, address_key, is_viser_page, raised_in, refusal

    assert CONNECTIONS_PER_ADDRESS == BOUND
    assert address_key(("127.0.0.1", 5000)) == "127.0.0.1"
    assert address_key(("2001:db8::1:2:3:4", 5000, 0, 0)) == "2001:db8::/64"  # one machine's block
    assert address_key(("::ffff:10.0.0.7", 1, 0, 0)) == "10.0.0.7"
    assert address_key(("::1", 1, 0, 0)) == "::1" and address_key(None) == "unknown"
    assert refusal({"a": 7}, "a", per_address=8, total=64) is None
    assert refusal({"a": 8}, "a", per_address=8, total=64) == "address"
    assert refusal({"a": 8}, "b", per_address=8, total=64) is None
    assert refusal({"a": 8, "b": 8}, "c", per_address=8, total=16) == "total"
    assert is_viser_page("viser-v1.1.1", "1.1.1") and not is_viser_page("viser-v1.0", "1.1.1")
    assert not is_viser_page(None, "1.1.1")

    def consumer():
        raise KeyError("x")

    with pytest.raises(KeyError) as caught:
        consumer()
    assert raised_in(caught.value, "consumer") and not raised_in(caught.value, "producer")


def test_a_page_sending_values_the_controls_do_not_offer_is_ignored(parametric_graph, parametric_studio, capfd):
    """Before: a jump kind the dropdown does not offer was a traceback per message (viser's
    thread pool prints the callback's KeyError), an unknown playback name an error each tick."""
    import msgspec

    from surfanim.viewer.server import Viewer

    graph, roles = parametric_graph
    v = Viewer(graph, roles, parametric_studio["stand"].faces, sequences={"walk": parametric_studio["walk"]}, port=0)

    async def page():
        ws = await connect(v.port)
        await ws.send(
            msgspec.msgpack.encode(
                {
                    "type": "ViewerCameraMessage",
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": [0.0, 1.0, 5.0],
                    "fov": 1.0,
                    "near": 0.1,
                    "far": 100.0,
                    "image_height": 600,
                    "image_width": 800,
                    "look_at": [0.0, 1.0, 0.0],
                    "up_direction": [0.0, 1.0, 0.0],
                }
            )
        )  # the page counts as connected from its first camera on
        await asyncio.sleep(0.5)
        for i in range(20):
            for control, value in ((v.jump_kind, f"sideways {i}"), (v.play_list, f"nope {i}")):
                update = {"type": "GuiUpdateMessage", "uuid": control._impl.uuid, "updates": {"value": value}}
                await ws.send(msgspec.msgpack.encode(update))
        await asyncio.sleep(1.0)
        await ws.close()

    try:
        asyncio.run(page())
        time.sleep(0.5)
        jump_kind, play_list, playback = v.jump_kind.value, v.play_list.value, v.playback
    finally:
        v.stop()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Task failed" not in err, err[:3000]
    assert jump_kind == "length" and play_list == "(interactive)" and playback is None
