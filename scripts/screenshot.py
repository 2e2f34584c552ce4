"""Screenshots of Rerun recordings as the web viewer shows them (see ``scripts/screenshot``).

For each .rrd: ``spinrig view --web``'s own machinery (:mod:`rig_analysis.viewer`) serves it on
free ports, headless Chromium opens the printed link, and the page is captured over the DevTools
protocol (``--remote-debugging-pipe``: JSON messages ending in NUL on file descriptors 3 and 4,
no extra package). The viewer needs 25-60 s on a 2-core machine to load, lay out and draw: a
screenshot is kept once STABLE_FRAMES captures in a row are identical and it is not the blank
page that precedes the viewer.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import fcntl
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from PIL import Image

from rig_analysis import viewer

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",  # WebGL in software: the viewer draws nothing without it
    "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--disable-breakpad", "--remote-debugging-pipe",
]
CAPTURE_PERIOD_S = 5.0
"""Time between two captures while waiting for the page to settle."""
STABLE_FRAMES = 3
"""Identical captures in a row that mean the viewer has finished loading and drawing."""
MIN_COLOURS = 64
"""A capture with fewer distinct colours is the blank page or a loading screen, not the viewer."""
TIMEOUT_S = 300.0
PIPE_FD_BASE = 10
"""The pipes are moved above this descriptor before they are placed on 3 and 4 in the child."""


class DevTools:
    """A headless Chromium driven over ``--remote-debugging-pipe``."""

    def __init__(self, chromium: str, width: int, height: int, profile: Path) -> None:
        to_child, self._write = os.pipe()
        self._read, from_child = os.pipe()
        fds = [fcntl.fcntl(fd, fcntl.F_DUPFD, PIPE_FD_BASE) for fd in (to_child, from_child)]
        for fd in (to_child, from_child):
            os.close(fd)

        def place_pipes() -> None:  # in the child: fd 3 reads commands, fd 4 writes answers
            os.dup2(fds[0], 3)
            os.dup2(fds[1], 4)

        self.process = subprocess.Popen(
            [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=place_pipes, pass_fds=(3, 4))
        for fd in fds:
            os.close(fd)
        self._buffer = b""
        self._id = 0
        page = next(t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        self.session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=width, height=height,
                  deviceScaleFactor=1, mobile=False)

    def call(self, method: str, session: bool = False, **params: object) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if session:
            message["sessionId"] = self.session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                chunk = os.read(self._read, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium closed the DevTools pipe during {method}")
                self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            answer = json.loads(raw)
            if answer.get("id") == self._id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer["result"]

    def capture(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", session=True, format="png")["data"])

    def close(self) -> None:
        with contextlib.suppress(RuntimeError, OSError):
            self.call("Browser.close")
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._read)
        os.close(self._write)


def settled(browser: DevTools, timeout_s: float) -> bytes:
    """The first capture that STABLE_FRAMES captures in a row repeat and that shows the viewer."""
    deadline = time.monotonic() + timeout_s
    previous, same = b"", 0
    while time.monotonic() < deadline:
        time.sleep(CAPTURE_PERIOD_S)
        png = browser.capture()
        drawn = len(Image.open(io.BytesIO(png)).convert("RGB").getcolors(1 << 24) or ()) >= MIN_COLOURS
        same = same + 1 if drawn and png == previous else 0
        previous = png
        if same >= STABLE_FRAMES - 1:
            return png
    raise RuntimeError(f"the viewer did not settle within {timeout_s:g} s")


def capture(link: str, width: int, height: int, chromium: str, timeout_s: float) -> bytes:
    """The settled page at ``link``."""
    with tempfile.TemporaryDirectory(prefix="spinrig-chromium-") as profile:
        browser = DevTools(chromium, width, height, Path(profile))
        try:
            browser.call("Page.navigate", session=True, url=link)
            return settled(browser, timeout_s)
        finally:
            browser.close()


def save(png: bytes, out: Path, what: str, width: int, height: int) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    print(f"{out}: {what} at {width}x{height}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rrd", nargs="*", type=Path, metavar="REC.rrd")
    parser.add_argument("--link", metavar="URL", help="also capture a running web viewer (e.g. spinrig pipeline "
                                                      "--view web's link) as viewer_live.png")
    parser.add_argument("--out-dir", type=Path, default=Path("docs/figures"), help="PNGs go here as viewer_<name>.png")
    parser.add_argument("--size", default="1920x1080", metavar="WxH", help="browser window size [px]")
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    parser.add_argument("--timeout", type=float, default=TIMEOUT_S, metavar="S")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    if not Path(args.chromium).is_file():
        print(f"screenshot: no chromium at {args.chromium} (apt-get install chromium)", file=sys.stderr)
        return 2
    for rrd in args.rrd:
        with viewer.start(rrd, web=True) as served:
            served.wait_ready()
            png = capture(served.link, width, height, args.chromium, args.timeout)
        save(png, args.out_dir / f"viewer_{rrd.stem}.png", str(rrd), width, height)
    if args.link:
        save(capture(args.link, width, height, args.chromium, args.timeout), args.out_dir / "viewer_live.png",
             args.link, width, height)
    return 0


if __name__ == "__main__":
    sys.exit(main())
