"""The rerun web viewer shows a session recording in a real browser: `picking-cli view --web` serves it on
127.0.0.1, headless Debian chromium (SwiftShader, driven by playwright) loads the page, and the test waits
until the viewer holds the recording (its WebHandle can save it back) and a screenshot shows a rendered
scene (many distinct colours, not the loading splash or empty panels).

Skipped, with the reason, where /usr/bin/chromium or playwright is missing (`apt-get install chromium`).
The screenshot is kept as ``viewer.png`` in the test's tmp folder (path printed; ``-s`` to see it).
About 40-90 s on 2 shared cores; PICKING_BROWSER_TIMEOUT (s, default 150) bounds the wait for the viewer.
"""

from __future__ import annotations

import os
import queue
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
# From ../shared/notes/rerun-web-viewer.md: what made Chromium render the viewer headless, as root,
# without reaching the internet.
CHROMIUM_FLAGS = [
    "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
    "--ignore-gpu-blocklist",
]
VIEWPORT = {"width": 1280, "height": 800}
MIN_COLOURS = 2000  # a loaded viewer with a 3D scene and images: ~4000; splash or empty panels: < 1000
# How many bytes of recording the viewer holds (0 while it has none; <0 for errors).
RECORDING_BYTES_JS = """() => {
  const h = window._handle;
  if (!h) return -1;
  try { if (h.has_panicked()) return -2; } catch (e) { return -3; }
  try { return h.save_recording().length; } catch (e) { return 0; }
}"""

pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.timeout(400)]


MIN_OBJECT_PIXELS = 150  # measured: 0 for the last frame of an emptied bin, 424 for this recording (a rod, a cube)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _colours(png: bytes) -> int:
    import cv2

    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return len(np.unique(image.reshape(-1, 3), axis=0))


def _object_pixels(png: bytes) -> int:
    """Pixels of the training objects' colours (red cubes, green rods) in the 3D view's part of the page,
    after an erosion that removes thin lines (the decision's axes), so only solid shapes count."""
    import cv2

    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].astype(float)
    h, w, _ = image.shape
    view = image[int(0.075 * h):int(0.7 * h), :int(0.6 * w)]  # the blueprint's "Cell" view, top left
    share = view / (view.sum(axis=2, keepdims=True) + 1e-6)
    saturated = view.max(axis=2) - view.min(axis=2) > 80
    red = (share[..., 0] > 0.55) & saturated & (view[..., 2] < 120)
    green = (share[..., 1] > 0.5) & saturated & (view[..., 0] < 120)
    kernel = np.ones((5, 5), np.uint8)
    return int(cv2.erode((red | green).astype(np.uint8), kernel).sum())


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    if not CHROMIUM.is_file():
        pytest.skip(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install -y chromium) to run "
                    "the browser test")
    pytest.importorskip("playwright.sync_api", reason="the playwright package is missing (pip install playwright)")
    path = tmp_path_factory.mktemp("browser") / "session.rrd"
    result = subprocess.run(
        # Two actions into a randomized bin, so the last frame, where the viewer opens, has objects in the bin.
        [sys.executable, "-m", "cli.main", "run", "--scene", "random", "--seed", "0", "--policy", "heuristic",
         "--teleport", "--max-actions", "2", "--record", str(path)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    return path


@pytest.fixture()
def web_viewer(recording):
    """Runs `picking-cli view --web` on free ports; yields the address it prints."""
    web_port, grpc_port = _free_port(), _free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "view", "--web", "--web-port", str(web_port), "--grpc-port",
         str(grpc_port), str(recording)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue[str] = queue.Queue()
    output: list[str] = []

    def read():
        for line in process.stdout:
            output.append(line)
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    try:
        url, deadline = None, time.monotonic() + 120
        while url is None and time.monotonic() < deadline and process.poll() is None:
            try:
                line = lines.get(timeout=1)
            except queue.Empty:
                continue
            if line.startswith("web viewer:"):
                url = line.split(":", 1)[1].strip()
        assert url, "picking-cli view --web printed no address:\n" + "".join(output)
        assert url.startswith(f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}")
        while time.monotonic() < deadline:  # the page is up once it answers
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                time.sleep(0.5)
        yield url
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def test_web_viewer_shows_the_recording(web_viewer, tmp_path):
    from playwright.sync_api import sync_playwright

    timeout = float(os.environ.get("PICKING_BROWSER_TIMEOUT", "150"))
    screenshot = tmp_path / "viewer.png"
    console: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_FLAGS, headless=True)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
            page.goto(web_viewer, timeout=60_000)
            start = time.monotonic()
            held, colours, png, history = 0, 0, b"", []
            while time.monotonic() - start < timeout:
                page.wait_for_timeout(3000)  # (a playwright wait: console events keep flowing)
                held = page.evaluate(RECORDING_BYTES_JS)
                assert held not in (-2, -3), "the viewer crashed:\n" + "\n".join(console[-30:])
                history.append(held)
                # The recording streams in over seconds: judge the picture once it stopped growing.
                if held > 50_000 and history[-3:] == [held] * 3:
                    png = page.screenshot(timeout=120_000)
                    colours = _colours(png)
                    if colours >= MIN_COLOURS:
                        break
            if not png:  # the stream was still growing at the timeout (busy cores): judge the picture as it is
                png = page.screenshot(timeout=120_000)
                colours = _colours(png)
            screenshot.write_bytes(png)
        finally:
            browser.close()
    print(f"web viewer screenshot: {screenshot} ({colours} colours, viewer holds {held} bytes, "
          f"{time.monotonic() - start:.0f} s)")
    assert held > 50_000, (f"the viewer never received the recording ({held}); screenshot {screenshot}; console:\n"
                           + "\n".join(console[-30:]))
    assert colours >= MIN_COLOURS, f"the viewer looks empty ({colours} colours): see {screenshot}"
    objects = _object_pixels(screenshot.read_bytes())
    assert objects >= MIN_OBJECT_PIXELS, f"no objects to be seen in the 3D view ({objects} pixels): see {screenshot}"
