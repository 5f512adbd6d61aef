"""rerun's own web viewer, for hosts without a screen: ``play --viewer web``, ``replay --web``.

The viewer runs in headless Chromium with WebGL through SwiftShader. "Loaded the
recording" is read off the pixels: the arena's walls (the recorder's wall
colour) are drawn only once the recording's static arena has arrived; the page
before that is a dark loading screen, and the viewer without data a welcome page.
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import (
    WEBGL_ARGS,
    Lines,
    clickswarm,
    exit_status_on,
    launch_chromium,
    needs_chromium,
    pid_alive,
    stop_process,
)

ROOT = Path(__file__).resolve().parents[1]
WALL_RGB = (90, 90, 90)  # swarm.recording.rerun_log.log_arena
WALL_PIXELS = 3000  # the arena's walls at 1400 x 820: about 12,000


def wall_pixels(png: bytes) -> int:
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return int((np.abs(rgb - WALL_RGB) <= 6).all(axis=-1).sum())


def wait_drawn(page, timeout_s: float = 120.0) -> tuple[bytes, int]:
    """Screenshots until the arena is drawn; returns the last one and its wall pixels."""
    deadline = time.monotonic() + timeout_s
    while True:
        png = page.screenshot()
        walls = wall_pixels(png)
        if walls >= WALL_PIXELS or time.monotonic() > deadline:
            return png, walls
        page.wait_for_timeout(1000)


@needs_chromium
def test_play_viewer_web_serves_the_game_to_a_browser(tmp_path: Path) -> None:
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    picture = bool(os.environ.get("CLICKSWARM_UPDATE_DOCS"))  # the guide's picture
    # the guide's command (docs/recording.md) plays config A, three robots; intersect's
    # two are a shorter game for ordinary runs
    config = "A" if picture else "intersect"
    proc = clickswarm("play", "--config", config, "--policy", "fixed", "--viewer", "web",
                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        err = Lines(proc.stderr)
        pid = int(err.wait_for(r"started web-viewer rerun pid (\d+)").group(1))
        url = err.wait_for(r"web viewer at (http://127\.0\.0\.1:\d+/\?url=\S+)").group(1)
        assert "rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in url  # its gRPC server, on loopback
        err.wait_for("game over; the web viewer keeps it", timeout=90)  # all of it is there
        with sync_playwright() as p:
            browser = launch_chromium(p, *WEBGL_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1400, "height": 820})
                page.goto(url)
                page.wait_for_selector("canvas", timeout=30_000)
                png, walls = wait_drawn(page)
                if picture and walls >= WALL_PIXELS:  # the rest of the game in, the log at
                    page.wait_for_timeout(8000)       # its end, for the guide's picture
                    png = page.screenshot()
                    walls = wall_pixels(png)
            finally:
                browser.close()
        assert exit_status_on(proc, signal.SIGTERM, 15, err) == 0
        assert proc.stdout is not None
        out = proc.stdout.read()
        assert f"game {config} seed 0 (lockstep): mission complete" in out, out
        if picture:
            assert "; collisions 0;" in out, f"a collision: no picture for the guide\n{out}"
    finally:
        stop_process(proc)
    assert walls >= WALL_PIXELS, f"the viewer did not draw the arena ({walls} wall pixels)"
    assert not pid_alive(pid), "the rerun web viewer outlived play"
    shot = tmp_path / "web_viewer.png"
    shot.write_bytes(png)
    if picture:
        shutil.copyfile(shot, ROOT / "docs" / "web_viewer.png")


def test_replay_web_serves_a_recording_on_loopback(tmp_path: Path) -> None:
    from swarm.arena import load_game
    from swarm.recording.rerun_log import log_arena, open_stream

    recording = tmp_path / "arena.rrd"
    rec = open_stream(str(recording), None)
    log_arena(rec, load_game("intersect"))
    rec.disconnect()
    proc = clickswarm("replay", str(recording), "--web", stdout=subprocess.PIPE,
                      stderr=subprocess.PIPE, text=True)
    try:
        err = Lines(proc.stderr)
        pid = int(err.wait_for(r"started web-viewer rerun pid (\d+)").group(1))
        url = Lines(proc.stdout).wait_for(r"^http://127\.0\.0\.1:\d+/\?url=rerun\S+$").group(0)
        with urllib.request.urlopen(url.split("?")[0], timeout=10) as reply:
            assert reply.status == 200 and b"Rerun" in reply.read()
        assert exit_status_on(proc, signal.SIGTERM, 15, err) == 0
    finally:
        stop_process(proc)
    assert not pid_alive(pid), "the rerun web viewer outlived replay"
