"""Open a rerun recording in rerun's web viewer in headless Chromium and save a screenshot: the
first screen a user sees, to check that the recording opens with its own blueprint.

    .venv/bin/python tools/rerun_screenshot.py out/demo/demo.rrd out/demo/viewer.png

It starts ``rerun --serve-web`` on the recording (the rerun of this environment, bound to
127.0.0.1 on free ports), then Debian's ``chromium`` headless with a fresh profile, nothing but
127.0.0.1 reachable (no sync, no component updates, no background networking), drives it over the
DevTools protocol (tornado's websocket client, a dependency of the ``cluster`` extra), waits for
the viewer to load the recording and saves a PNG. Both processes are stopped at the end. Needs
``apt-get install chromium``; not run by the tests (a browser, seconds of waiting).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

HOST = "127.0.0.1"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--remote-debugging-address=" + HOST,
    "--remote-debugging-port=0",
)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def wait_for(what: str, probe: Any, timeout_s: float) -> Any:
    """``probe()`` until it returns something other than None, or fail after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        found = probe()
        if found is not None:
            return found
        time.sleep(0.2)
    raise SystemExit(f"rerun_screenshot: {what} did not come up within {timeout_s:g} s")


def _http(url: str) -> bytes | None:
    try:
        with urllib.request.urlopen(url, timeout=2) as answer:
            return bytes(answer.read())
    except OSError:
        return None


@contextlib.contextmanager
def process(args: list[str], log: Path) -> Iterator[subprocess.Popen[bytes]]:
    """A child process in a process group of its own, its output in ``log``; on leaving the group
    is stopped (SIGTERM, then SIGKILL): ``rerun`` and ``chromium`` are wrappers that start the
    real programs as their children."""
    with log.open("wb") as out:
        child = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            yield child
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.pid, signal.SIGTERM)
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.pid, signal.SIGKILL)
                child.wait()


async def _screenshot(
    ws_url: str, page_url: str, wait_s: float, width: int, height: int, console: list[str]
) -> bytes:
    """Navigate the page at ``ws_url`` (DevTools) to ``page_url``, wait, and capture a PNG."""
    from tornado.websocket import websocket_connect

    ws = await websocket_connect(ws_url, max_message_size=256 * 1024 * 1024)
    ids = iter(range(1, 1_000_000))

    def keep(data: dict[str, Any]) -> None:
        """The page's console and log messages, into ``console``."""
        params = data.get("params", {})
        if data.get("method") == "Runtime.consoleAPICalled":
            console.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params["args"]))
        elif data.get("method") == "Log.entryAdded":
            entry = params["entry"]
            console.append(f"{entry['level']}: {entry['text']} {entry.get('url', '')}".rstrip())

    async def call(method: str, **params: Any) -> dict[str, Any]:
        key = next(ids)
        ws.write_message(json.dumps({"id": key, "method": method, "params": params}))
        while True:
            message = await ws.read_message()
            if message is None:
                raise SystemExit("rerun_screenshot: chromium closed the DevTools connection")
            data = json.loads(message)
            keep(data)
            if data.get("id") == key:
                if "error" in data:
                    raise SystemExit(f"rerun_screenshot: {method}: {data['error']}")
                return dict(data.get("result", {}))

    async def listen(seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                message = await asyncio.wait_for(ws.read_message(), left)
            except TimeoutError:
                return
            if message is None:
                return
            keep(json.loads(message))

    await call("Runtime.enable")
    await call("Log.enable")
    await call(
        "Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False
    )
    await call("Page.navigate", url=page_url)
    await listen(wait_s)
    shot = await call("Page.captureScreenshot", format="png")
    ws.close()
    return base64.b64decode(shot["data"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", type=Path, help="the .rrd file")
    parser.add_argument("png", type=Path, help="where to write the screenshot")
    parser.add_argument("--wait", type=float, default=30.0, help="seconds to let the viewer load (30)")
    parser.add_argument("--size", default="1600x1000", help="window size WIDTHxHEIGHT (1600x1000)")
    parser.add_argument("--chromium", default=shutil.which("chromium") or "chromium")
    parser.add_argument("--logs", type=Path, help="keep rerun's and chromium's output in this folder")
    args = parser.parse_args(argv)
    width, height = (int(x) for x in args.size.split("x"))
    rerun = Path(sys.executable).parent / "rerun"
    grpc, web = free_port(), free_port()
    with tempfile.TemporaryDirectory(prefix="mirrorkit-screenshot-") as tmp:
        profile = Path(tmp) / "profile"
        serve = [str(rerun), "--serve-web", "--bind", HOST, "--port", str(grpc)]
        serve += ["--web-viewer-port", str(web), str(args.recording.resolve())]
        with process(serve, Path(tmp) / "rerun.log"):
            wait_for("rerun's web viewer", lambda: _http(f"http://{HOST}:{web}/"), 30)
            browser = [args.chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"]
            with process(browser, Path(tmp) / "chromium.log"):
                port_file = profile / "DevToolsActivePort"
                port = wait_for(
                    "chromium", lambda: (port_file.is_file() and port_file.read_text().split()[0]) or None, 30
                )
                pages = json.loads(wait_for("DevTools", lambda: _http(f"http://{HOST}:{port}/json/list"), 30))
                ws_url = next(p["webSocketDebuggerUrl"] for p in pages if p.get("type") == "page")
                proxy = urllib.parse.quote(f"rerun+http://{HOST}:{grpc}/proxy", safe="")
                page_url = f"http://{HOST}:{web}/?url={proxy}"
                console: list[str] = []
                png = asyncio.run(_screenshot(ws_url, page_url, args.wait, width, height, console))
        if args.logs is not None:
            args.logs.mkdir(parents=True, exist_ok=True)
            for name in ("rerun.log", "chromium.log"):
                shutil.copy(Path(tmp) / name, args.logs / name)
            (args.logs / "console.log").write_text("\n".join(console) + "\n")
    args.png.write_bytes(png)
    print(
        f"wrote {args.png} ({len(png) / 1e3:.0f} kB): {args.recording} in rerun's web viewer "
        f"after {args.wait:g} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
