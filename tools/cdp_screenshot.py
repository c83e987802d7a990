"""Screenshot of a page that draws itself after loading (bokeh), through Chromium's DevTools protocol.

``python tools/cdp_screenshot.py URL OUT.png [--wait 8]``: starts headless Chromium with a
remote-debugging port, opens URL, waits ``--wait`` seconds of real time (Chromium's own
``--screenshot`` shoots at the load event, before the dashboard's websocket has drawn
anything), and saves a PNG. Uses tornado's websocket client (a dependency of distributed).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from tornado.websocket import websocket_connect


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


async def _shoot(debugger: str, url: str, out: Path, wait: float, size: tuple[int, int]) -> None:
    connection = await websocket_connect(debugger, max_message_size=256 << 20)
    counter = 0

    async def call(method: str, **params: object) -> dict:
        nonlocal counter
        counter += 1
        connection.write_message(json.dumps({"id": counter, "method": method, "params": params}))
        while True:
            message = json.loads(await connection.read_message())
            if message.get("id") == counter:
                return message.get("result", {})

    await call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1, mobile=False)
    await call("Page.enable")
    await call("Page.navigate", url=url)
    await asyncio.sleep(wait)
    shot = await call("Page.captureScreenshot", format="png")
    out.write_bytes(base64.b64decode(shot["data"]))
    connection.close()


def screenshot(url: str, out: Path, wait: float = 8.0, size: tuple[int, int] = (1400, 900)) -> Path:
    """Save a PNG of ``url`` after ``wait`` seconds; returns ``out``."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        raise FileNotFoundError("chromium not found: apt-get install chromium")
    port = _free_port()
    with tempfile.TemporaryDirectory() as profile:
        process = subprocess.Popen(
            [browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--hide-scrollbars",
             f"--remote-debugging-port={port}", f"--user-data-dir={profile}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        try:
            for _ in range(100):
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as reply:
                        pages = [page for page in json.load(reply) if page.get("type") == "page"]
                    if pages:
                        break
                except OSError:
                    pass
                time.sleep(0.2)
            else:
                raise RuntimeError("chromium's debugging port did not answer")
            out.parent.mkdir(parents=True, exist_ok=True)
            asyncio.run(_shoot(pages[0]["webSocketDebuggerUrl"], url, out, wait, size))
        finally:
            process.terminate()
            process.wait(timeout=30)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url")
    parser.add_argument("out")
    parser.add_argument("--wait", type=float, default=8.0)
    arguments = parser.parse_args()
    print(f"wrote {screenshot(arguments.url, Path(arguments.out), arguments.wait)}")


if __name__ == "__main__":
    main()
