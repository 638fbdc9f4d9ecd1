"""``rg view FILE.rrd``: open a recording in the Rerun viewer.

* a display (``$DISPLAY``): the native viewer (``rerun FILE``);
* no display, or ``--web``: the web viewer served on loopback (``rerun --serve-web --bind
  127.0.0.1``) and the file over HTTP beside it (with the CORS header the viewer needs); the
  URL that opens the file is printed; Ctrl-C stops both;
* ``--screenshot PNG``: the same, loaded in headless Chromium (Debian's ``chromium``, software
  rendering) over the DevTools protocol; after ``--wait-s`` (the file loads in ~1 minute with
  the software rasterizer; the blueprint then shows its end) a PNG of the page is saved.
  This is how ``docs/telemetry.png`` was made, and what the telemetry test runs when Chromium
  is installed.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import functools
import http.server
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request
from pathlib import Path

CHROMIUM = "chromium"
WEB_PORT = 9090
GRPC_PORT = 9877
DEVTOOLS_PORT = 9333
WINDOW = (1600, 900)


def viewer_url(file_url: str, web_port: int = WEB_PORT) -> str:
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(file_url, safe='')}"


class _CorsFiles(http.server.SimpleHTTPRequestHandler):
    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", "*")  # the viewer runs on another port
        super().end_headers()

    def log_message(self, *args) -> None:
        pass


def serve_file(rrd: Path) -> tuple[http.server.ThreadingHTTPServer, str]:
    """The recording's folder over HTTP on a free loopback port; (server, URL of the file)."""
    handler = functools.partial(_CorsFiles, directory=str(rrd.resolve().parent))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/{urllib.parse.quote(rrd.name)}"


def serve(web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT) -> subprocess.Popen:
    """The web viewer (``rerun --serve-web``) on loopback, in its own process group (the pip
    ``rerun`` is a wrapper)."""
    proc = subprocess.Popen([sys.executable, "-m", "rerun", "--serve-web", "--bind", "127.0.0.1",
                             "--web-viewer-port", str(web_port), "--port", str(grpc_port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, env={**os.environ, "RERUN_ANALYTICS": "false"})
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=1.0)
            return proc
        except OSError:
            if proc.poll() is not None:
                raise RuntimeError("the Rerun web viewer exited at start") from None
            time.sleep(0.2)
    stop(proc)
    raise RuntimeError(f"the Rerun web viewer did not answer on port {web_port}")


def stop(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=5)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


async def _devtools_screenshot(url: str, out: Path, wait_s: float, port: int) -> None:
    import websockets

    browser = subprocess.Popen([CHROMIUM, "--headless=new", "--no-sandbox", f"--remote-debugging-port={port}",
                                "--remote-debugging-address=127.0.0.1", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                                "--ignore-gpu-blocklist", f"--window-size={WINDOW[0]},{WINDOW[1]}", "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        tabs = None
        for _ in range(100):
            try:
                tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=1.0))
                break
            except OSError:
                await asyncio.sleep(0.2)
        if not tabs:
            raise RuntimeError("headless Chromium did not start its DevTools endpoint")
        ws_url = next(t["webSocketDebuggerUrl"] for t in tabs if t.get("type") == "page")
        async with websockets.connect(ws_url, max_size=64 * 1024 * 1024) as ws:
            ids = iter(range(1, 1 << 30))

            async def call(method: str, **params):
                i = next(ids)
                await ws.send(json.dumps({"id": i, "method": method, "params": params}))
                while True:
                    msg = json.loads(await ws.recv())
                    if msg.get("id") == i:
                        return msg

            await call("Page.enable")
            await call("Page.navigate", url=url)
            end = time.monotonic() + wait_s
            while time.monotonic() < end:  # drain events while the viewer loads and plays
                try:
                    await asyncio.wait_for(ws.recv(), timeout=max(0.05, end - time.monotonic()))
                except asyncio.TimeoutError:
                    break
            shot = await call("Page.captureScreenshot", format="png")
            out.write_bytes(base64.b64decode(shot["result"]["data"]))
    finally:
        stop(browser)


def screenshot(rrd: Path, out: Path, wait_s: float = 90.0) -> Path:
    """Serve ``rrd``, load it in headless Chromium, save a PNG of the page to ``out``."""
    if shutil.which(CHROMIUM) is None:
        raise RuntimeError("no chromium on PATH (Debian: apt-get install chromium)")
    files, file_url = serve_file(rrd)
    viewer = serve()
    try:
        asyncio.run(_devtools_screenshot(viewer_url(file_url), out, wait_s, DEVTOOLS_PORT))
    finally:
        stop(viewer)
        files.shutdown()
    return out


def cmd_view(args: argparse.Namespace) -> int:
    rrd = Path(args.file)
    if not rrd.is_file():
        print(f"rg view: no such recording: {rrd}", file=sys.stderr)
        return 2
    if args.screenshot:
        print(f"rg view: screenshot {screenshot(rrd, Path(args.screenshot), args.wait_s)}")
        return 0
    if os.environ.get("DISPLAY") and not args.web:
        return subprocess.call([sys.executable, "-m", "rerun", str(rrd)])
    files, file_url = serve_file(rrd)
    viewer = serve(args.web_port, args.grpc_port)
    print(f"rg view: open {viewer_url(file_url, args.web_port)}  (Ctrl-C stops)", flush=True)
    try:
        viewer.wait()
    except KeyboardInterrupt:
        pass
    finally:
        stop(viewer)
        files.shutdown()
    return 0


def register(sub) -> None:
    v = sub.add_parser("view", help="open a recording in the Rerun viewer (native, web, or a headless screenshot)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    v.add_argument("file", metavar="FILE.rrd")
    v.add_argument("--web", action="store_true", help="serve the web viewer even when a display exists")
    v.add_argument("--web-port", type=int, default=WEB_PORT)
    v.add_argument("--grpc-port", type=int, default=GRPC_PORT)
    v.add_argument("--screenshot", metavar="PNG", default=None, help="save a headless-Chromium screenshot of the web viewer")
    v.add_argument("--wait-s", type=float, default=90.0, help="with --screenshot: seconds to let the viewer load and play")
    v.set_defaults(func=cmd_view)
