"""Headless Chromium driven over the DevTools protocol, for the viewer tests.

viser's websocket lives in a Web Worker, out of sight of the protocol's network events, so a
script injected before the page loads wraps ``Worker`` and counts, on the page, the message
batches the worker hands over and the vertex updates and background images inside them.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import os
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.request

WORKER_COUNTER_JS = r"""
window.__batches=0; window.__vertexUpdates=0; window.__backgroundImages=0;
const _W=window.Worker;
window.Worker=function(...a){const w=new _W(...a);
  w.addEventListener('message',e=>{const d=e.data;
    if(d&&d.type==='message_batch'){window.__batches++;
      for(const m of d.messages){if(m.type==='SceneNodeUpdateMessage'&&m.updates&&m.updates.vertices)window.__vertexUpdates++;
        if(m.type==='BackgroundImageMessage'&&m.rgb_data)window.__backgroundImages++;}}});
  return w;};
window.Worker.prototype=_W.prototype;
"""

FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--mute-audio",
    "--no-first-run",
    "--no-default-browser-check",
]


def chromium() -> str | None:
    for p in (
        "/usr/lib/chromium/chromium",
        shutil.which("chromium") or "",
        shutil.which("chromium-browser") or "",
        shutil.which("google-chrome") or "",
    ):
        if p and os.path.exists(p):
            return p
    return None


def need_chromium() -> None:
    """Skip the calling test without Chromium; fail instead where SURFANIM_REQUIRE_BROWSER is
    set (``.ci/run``), so that CI cannot pass by skipping the browser tests."""
    import pytest

    if chromium() is None:
        if os.environ.get("SURFANIM_REQUIRE_BROWSER"):
            pytest.fail("chromium is required (SURFANIM_REQUIRE_BROWSER) but not installed")
        pytest.skip("chromium is not installed (apt-get install chromium)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Page:
    def __init__(self, ws):
        self.ws, self.i = ws, 0

    async def call(self, method, **params):
        self.i += 1
        me = self.i
        await self.ws.send(json.dumps({"id": me, "method": method, "params": params}))
        while True:
            msg = json.loads(await self.ws.recv())
            if msg.get("id") == me:
                if "error" in msg:
                    raise RuntimeError(msg["error"])
                return msg.get("result", {})

    async def js(self, expression):
        r = await self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return r["result"].get("value")

    async def key(self, kind, code, key, keycode):
        await self.call("Input.dispatchKeyEvent", type=kind, code=code, key=key, windowsVirtualKeyCode=keycode)


async def drive(url: str, scenario, *, size=(800, 600)):
    """Open ``url`` in headless Chromium and run ``await scenario(page)``; returns its result."""
    import websockets

    port = _free_port()
    profile = tempfile.mkdtemp(prefix="surfanim-chromium-")
    proc = subprocess.Popen(
        [chromium(), *FLAGS, f"--remote-debugging-port={port}", f"--user-data-dir={profile}", "about:blank"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        target = None
        for _ in range(200):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json") as fh:
                    targets = json.load(fh)
                target = next(t for t in targets if t["type"] == "page")
                break
            except Exception:
                await asyncio.sleep(0.1)
        if target is None:
            raise RuntimeError("chromium did not open its debugging port")
        async with websockets.connect(target["webSocketDebuggerUrl"], max_size=2**28) as ws:
            page = Page(ws)
            await page.call("Page.enable")
            await page.call(
                "Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1, mobile=False
            )
            await page.call("Page.addScriptToEvaluateOnNewDocument", source=WORKER_COUNTER_JS)
            await page.call("Page.navigate", url=url)
            t = time.perf_counter()
            while not await page.js("!!document.querySelector('canvas')"):
                if time.perf_counter() - t > 30:
                    raise RuntimeError("the viewer page shows no canvas after 30 s")
                await asyncio.sleep(0.1)
            return await scenario(page)
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


async def screenshot(page, path) -> None:
    data = (await page.call("Page.captureScreenshot", format="png"))["data"]
    with open(path, "wb") as fh:
        fh.write(base64.b64decode(data))


@contextlib.contextmanager
def served(args: list[str], marker: str, *, timeout: float = 120.0):
    """``python -m surfanim ARGS`` (a server command), until it prints ``MARKER http://...``.

    Yields ``(proc, url, startup)``: the process (stdout and stderr merged, text), the address
    printed (None when the process ended or ``timeout`` seconds passed first) and the lines
    printed until then. Afterwards a process still running is killed and its pipe closed.
    """
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "surfanim", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        url, lines = None, []
        t = time.perf_counter()
        while url is None and time.perf_counter() - t < timeout:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            lines.append(line)
            if f"{marker} http://" in line:
                url = line.split(f"{marker} ")[1].split()[0]
        yield proc, url, "".join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
