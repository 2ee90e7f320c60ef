"""Rendered overlays play in a real browser (headless Chromium from Debian's packages).

A page served on loopback holds a ``<video>`` element pointing at a file the package
rendered; once a frame is decoded, the page draws it on a canvas and posts the video's
duration, size and the mean of the drawn pixels back to the test server.  A codec the
browser cannot play never fires ``loadeddata`` and reports an error instead.

Chromium is installed by ``.ci/run`` (``apt-get install chromium``); on a developer
machine without it the test skips and says so, but under CI (``CI=true``) it fails.
"""

from __future__ import annotations

import http.server
import json
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest

from stadnet_keras.pose.keypoints import PoseSequence
from stadnet_keras.render import render_overlay, write_overlay_video

PAGE = """<!doctype html><html><body>
<video id="v" src="/video{suffix}" muted preload="auto"></video><canvas id="c"></canvas>
<script>
const v = document.getElementById('v');
function report(body) {{ fetch('/report', {{method: 'POST', body: JSON.stringify(body)}}); }}
v.addEventListener('error', () => report({{error: v.error ? v.error.code : -1}}));
v.addEventListener('loadeddata', () => {{ v.currentTime = {seek}; }});
v.addEventListener('seeked', () => {{
  const c = document.getElementById('c');
  c.width = v.videoWidth; c.height = v.videoHeight;
  const g = c.getContext('2d'); g.drawImage(v, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let sum = 0; for (let i = 0; i < d.length; i += 4) sum += d[i] + d[i + 1] + d[i + 2];
  report({{time: v.currentTime, duration: v.duration, width: v.videoWidth, height: v.videoHeight,
          mean: sum / (3 * d.length / 4)}});
}});
</script></body></html>"""


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("CI must have Chromium (.ci/run installs Debian's chromium package). Received: none on PATH")
    pytest.skip("headless Chromium is not installed (apt-get install chromium); CI installs it")


def play_in_chromium(video: Path, seek: float, timeout: float = 60.0) -> dict:
    """Serve ``video`` on loopback, open it in headless Chromium and return what the page reported."""
    chromium = _chromium()
    page = PAGE.format(suffix=video.suffix, seek=seek).encode()
    payload = video.read_bytes()
    reports: list[dict] = []
    received = threading.Event()
    mime = {".webm": "video/webm", ".mp4": "video/mp4"}[video.suffix]

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 (http.server's naming)
            body, kind = (page, "text/html") if self.path == "/" else (payload, mime)
            wanted = self.headers.get("Range", "")
            if kind != "text/html" and wanted.startswith("bytes="):  # seeking needs byte ranges, as any web server serves
                first, _, last = wanted[len("bytes="):].partition("-")
                start, end = int(first or 0), int(last) if last else len(body) - 1
                self.send_response(206)
                self.send_header("Content-Range", f"bytes {start}-{end}/{len(body)}")
                body = body[start:end + 1]
            else:
                self.send_response(200)
            self.send_header("Accept-Ranges", "bytes")
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_POST(self):  # noqa: N802
            length = int(self.headers.get("Content-Length", 0))
            reports.append(json.loads(self.rfile.read(length)))
            self.send_response(204)
            self.end_headers()
            received.set()

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    command = [
        chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--autoplay-policy=no-user-gesture-required", f"--user-data-dir={profile}",
        f"http://127.0.0.1:{server.server_address[1]}/",
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        received.wait(timeout)
    finally:
        process.kill()
        process.wait()
        server.shutdown()
        server.server_close()
        shutil.rmtree(profile, ignore_errors=True)
    assert reports, f"{video}: Chromium reported nothing within {timeout:.0f} s"
    return reports[0]


def _overlay_frames(count: int, brightness_step: int = 12):
    """Overlay frames of a still skeleton on backgrounds that get brighter frame by frame."""
    height, width = 120, 160
    body = np.zeros((count, 25, 3), np.float32)
    body[:, 1] = (80, 40, 0.9)  # Neck
    body[:, 2] = (60, 42, 0.9)
    body[:, 5] = (100, 42, 0.9)
    sequence = PoseSequence(body, fps=10.0, width=width, height=height)
    images = [np.full((height, width, 3), 10 + brightness_step * index, np.uint8) for index in range(count)]
    return render_overlay(images, sequence, np.zeros((count, 2, 4), np.float32))


@pytest.mark.slow
def test_rendered_webm_plays_in_chromium(tmp_path):
    frames = _overlay_frames(16)
    video = write_overlay_video(tmp_path / "overlay.webm", frames, fps=8.0)
    seek = 1.5  # frame 12 of 16 at 8 fps
    report = play_in_chromium(video, seek=seek)
    assert "error" not in report, f"Chromium could not play {video.name}: media error {report}"
    assert report["width"] == 160 and report["height"] == 120
    assert report["duration"] == pytest.approx(16 / 8.0, abs=0.2)
    # the decoded frame is the one at the seek time, not a blank canvas: its mean matches
    # the frame written there (VP9 is lossy; frames differ from their neighbours by 12)
    expected = float(np.mean(frames[int(seek * 8)]))
    assert report["time"] == pytest.approx(seek)
    assert report["mean"] == pytest.approx(expected, abs=8.0)


@pytest.mark.slow
def test_mp4v_does_not_play_in_chromium(tmp_path):
    """The control: the old MPEG-4 Part 2 output is what browsers refuse, so the test can fail."""
    video = write_overlay_video(tmp_path / "overlay.mp4", _overlay_frames(8), fps=8.0)
    report = play_in_chromium(video, seek=0.5, timeout=30.0)
    assert "error" in report


if __name__ == "__main__":  # python tests/test_browser_video.py demo_output/prediction.webm
    import sys

    for argument in sys.argv[1:]:
        print(argument, play_in_chromium(Path(argument), seek=0.5))
