"""Screenshots of robobs' default Rerun layout in the Rerun web viewer, for the docs.

Not part of CI, and not a robobs dependency: it needs headless Chromium (the Debian package
``chromium``, at ``/usr/bin/chromium`` or named by ``--chromium``) and Playwright
(``pip install playwright``; its own browsers are not used); Pillow (matplotlib's) reads
the frames.

For each scenario below it runs the scenario into a temporary recording, serves that file
with ``rerun FILE --serve-web`` on free ports of 127.0.0.1, opens the web viewer in headless
Chromium (software WebGL), waits until it has loaded and drawn (off its welcome screen, two frames alike), and saves the page::

    python docs/screenshot.py                  # docs/viewer.png and docs/viewer_panda.png
    python docs/screenshot.py --only panda --wait 60

The viewer opens on the recording's embedded default layout (``robobs.blueprint``) with the
time cursor at the end of the run.
"""

from __future__ import annotations

import argparse
import io
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import quote

import robobs

DOCS = Path(__file__).resolve().parent
SCENARIOS = DOCS.parent / "scenarios"

#: (scenario, screenshot) pairs
SHOTS = {"paper": (SCENARIOS / "paper.yaml", DOCS / "viewer.png"),
         "panda": (SCENARIOS / "panda.yaml", DOCS / "viewer_panda.png")}

#: s between two frames compared to tell that the viewer has finished drawing
POLL = 8.0

#: ms a screenshot may take (a loaded machine renders slowly in software)
TIMEOUT_MS = 300_000

#: a pixel (x, y) of the welcome screen's selected source, and its colour
WELCOME_PIXEL, WELCOME_BLUE = (99, 75), (24, 106, 221)

#: software rendering in a headless browser without a GPU
_CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--ignore-gpu-blocklist"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise RuntimeError(f"nothing listens on port {port} after {seconds:g} s")


def _welcome(png: bytes) -> bool:
    """Whether the viewer still shows its welcome screen: its "Welcome to rerun" source is
    selected (blue) at the top of the left panel, which the robobs layout collapses."""
    from PIL import Image

    with Image.open(io.BytesIO(png)) as image:
        return image.convert("RGB").getpixel(WELCOME_PIXEL) == WELCOME_BLUE


def screenshot(recording: Path, out: Path, *, chromium: str, wait: float,
               size: tuple[int, int]) -> None:
    """Serve ``recording`` in the web viewer and save what headless Chromium shows."""
    from playwright.sync_api import sync_playwright

    web, grpc = _free_port(), _free_port()
    rerun = Path(sys.executable).with_name("rerun")
    server = subprocess.Popen([str(rerun), str(recording), "--serve-web", "--bind", "127.0.0.1",
                               "--web-viewer-port", str(web), "--port", str(grpc)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_port(web, 30)
        url = (f"http://127.0.0.1:{web}/?renderer=webgl&url="
               + quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe=""))
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, headless=True,
                                        args=_CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(url)
            # the wasm viewer loads, streams and draws (slowly, in software): done when it
            # has left its welcome screen and two frames POLL seconds apart are the same, or
            # after ``wait`` seconds
            shot, end = page.screenshot(timeout=TIMEOUT_MS), time.monotonic() + wait
            while time.monotonic() < end:
                time.sleep(POLL)
                shot, last = page.screenshot(timeout=TIMEOUT_MS), shot
                if shot == last and not _welcome(shot):
                    break
            out.write_bytes(shot)
            browser.close()
    finally:
        server.terminate()
        server.wait(10)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", choices=sorted(SHOTS), action="append",
                   help="take only this screenshot (repeatable; default all)")
    p.add_argument("--chromium", default="/usr/bin/chromium", help="the Chromium binary")
    p.add_argument("--wait", type=float, default=300.0, metavar="S",
                   help="at most this many seconds to let the viewer load and draw "
                   "(default 300)")
    p.add_argument("--size", default="1920x1080", metavar="WxH", help="viewport, pixels")
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only or sorted(SHOTS):
            scenario, out = SHOTS[name]
            recording = Path(tmp) / f"{name}.rrd"
            robobs.run(robobs.load_scenario(scenario), recording=recording)
            screenshot(recording, out, chromium=args.chromium, wait=args.wait, size=size)
            print(f"{out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
