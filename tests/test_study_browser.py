"""``clickswarm study`` played by a "person" in Chromium: two short realtime games.

The test plays as a player would: it presses each game's start button, watches
the robots the page draws, clicks the robot of the closest pair when the two
close in on each other, and clicks it again once they are apart. Then it checks
what the study left: both recordings, every Command in them issued by the
player, and the mined report naming the player; and that no process the study
started is still alive.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import (
    Lines,
    click_robot,
    clickswarm,
    free_port,
    launch_chromium,
    needs_chromium,
    pid_alive,
)
from conftest import stop_process as stop

from swarm.messages import Command
from swarm.recording import reader

ROOT = Path(__file__).resolve().parents[1]
PLAYER = "alice"
CONFIGS = ("intersect", "close")
NEAR_M, APART_M = 0.35, 0.40
HOLD_MAX_S = 2.0  # a paused robot is resumed after this long anyway (wall s)

pytestmark = needs_chromium

SNAPSHOT = """() => {
  const g = clickswarm.game;
  const poses = Object.fromEntries(Object.entries(g.poses).map(([id, p]) => [id, [p.x_m, p.y_m]]));
  const modes = Object.fromEntries(Object.entries(g.states).map(([id, s]) => [id, s.mode]));
  return { poses, modes, over: !!g.over, robots: g.hello ? g.hello.robots : [] };
}"""


def closest_pair(poses: dict[str, list[float]]) -> tuple[float, str, str]:
    ids = sorted(poses)
    return min((math.dist(poses[a], poses[b]), a, b) for i, a in enumerate(ids)
               for b in ids[i + 1:])


def play_one_game(page, config: str, timeout_s: float = 60.0) -> int:
    """Pause the robot of the closest pair when the pair closes in; resume it when the
    pair is apart again. Returns the clicks made."""
    page.wait_for_function(  # this game's, not the last one's robots
        f"clickswarm.game.hello.config === '{config}' && !clickswarm.game.over && "
        "clickswarm.ready() && clickswarm.game.tick && clickswarm.game.hello.robots.every("
        "id => clickswarm.game.states[id])", timeout=60_000)
    clicks, paused, since, last_d = 0, None, 0.0, math.inf
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        snap = page.evaluate(SNAPSHOT)
        if snap["over"]:
            return clicks
        if len(snap["poses"]) >= 2:
            d, a, _ = closest_pair(snap["poses"])
            if paused is None and d < NEAR_M and d < last_d and snap["modes"].get(a) == "moving":
                click_robot(page, a)
                clicks, paused, since = clicks + 1, a, time.monotonic()
            elif paused is not None and (d > APART_M and d > last_d
                                         or time.monotonic() - since > HOLD_MAX_S):
                click_robot(page, paused)
                clicks, paused = clicks + 1, None
            last_d = d
        page.wait_for_timeout(40)
    raise AssertionError(f"the game did not end within {timeout_s} s")


@contextlib.contextmanager
def study_in_chromium(out: Path, speed: float, *flags: str
                      ) -> Iterator[tuple[Lines, Lines, Any]]:
    """``clickswarm study`` of PLAYER's two games of CONFIGS (``flags`` added), its page
    open in Chromium: its stdout's and stderr's lines and the page; then the browser
    closed, the study's exit (0) waited for, and the study stopped by its pid."""
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    proc = clickswarm("study", "--player", PLAYER, "--games", "2", "--configs",
                      ",".join(CONFIGS), "--speed", f"{speed:g}", "--max-sim-time", "40",
                      "--port", str(free_port()), "--out", str(out), *flags,
                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err = Lines(proc.stderr)
    try:
        said = Lines(proc.stdout)
        url = said.wait_for(r"open (http://127\.0\.0\.1:\d+/)").group(1)
        with sync_playwright() as p:
            browser = launch_chromium(p)
            try:
                page = browser.new_page(viewport={"width": 1400, "height": 820})
                page.goto(url)
                yield said, err, page
            finally:
                browser.close()
        assert proc.wait(30) == 0
    finally:
        stop(proc)


def test_a_players_two_game_study(tmp_path: Path) -> None:
    out = tmp_path / "study"
    made = []
    with study_in_chromium(out, 5) as (said, err, page):
        for k, config in enumerate(CONFIGS, 1):
            page.wait_for_function(
                f"clickswarm.study() && clickswarm.study().game === {k} && "
                "clickswarm.study().state === 'ready'", timeout=60_000)
            banner = page.inner_text("#study")
            assert f"player {PLAYER}" in banner and f"game {k} of 2" in banner, banner
            if k == 2 and os.environ.get("CLICKSWARM_UPDATE_DOCS"):  # the guide's
                # picture, of a clean game 1 (a collision is no picture for it)
                assert "0 collisions" in banner, banner
                assert page.inner_text("#totals").startswith("collisions: 0")
                assert f"next: game 2 of 2 (config {config})" in banner, banner
                page.screenshot(path=str(ROOT / "docs" / "study.png"), full_page=True)
            page.click("#start")
            made.append(play_one_game(page, config))
            line = said.wait_for(rf"^game {k} of 2 \({config}\): .* (\d+) clicks -> ")
            assert int(line.group(1)) == made[-1]
        report = Path(said.wait_for(r"^report: (\S+)$", timeout=120).group(1))
        page.wait_for_function("clickswarm.study().state === 'done'", timeout=10_000)
        assert str(report) in page.inner_text("#study")
    assert all(n >= 2 for n in made), f"clicks per game: {made}"
    assert report == out / PLAYER / "report.md" and PLAYER in report.read_text()
    for k, config in enumerate(CONFIGS, 1):
        commands = [msg for _, msg in reader.read_messages(out / PLAYER / f"{config}-{k}.rrd")
                    if isinstance(msg, Command)]
        assert len(commands) == made[k - 1]
        assert {c.issued_by for c in commands} == {PLAYER}
    err.rest()
    started = [int(pid) for pid in re.findall(r"started \S+ \S+ pid (\d+)", "\n".join(err.seen))]
    assert started and not [pid for pid in started if pid_alive(pid)]
