"""The web console in a real browser: Playwright driving Debian's Chromium.

A realtime game of configuration A runs as separate processes (the world and
one agent per robot, no policy, as ``clickswarm play --mode realtime`` starts
them); the console joins it; the test watches the bus: the Commands the page
sends and the RobotStates the agents answer with, and what the page draws.
With CLICKSWARM_UPDATE_DOCS=1 it also takes the guide's pictures: docs/console.png
(the world waits for the console, so the page has every robot's path; r2 is clicked
once it is clear of r1, so the paused r2 is not in r1's way; the team spreads out
before the shot; a game with a collision is no picture), and docs/whole_game.png (a
whole game of configuration A played in the console, collision-free).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from conftest import (
    click_robot,
    free_port,
    launch_chromium,
    needs_chromium,
    stop_process,
    wait_port,
)

from swarm import bus
from swarm.localhost import wait_for
from swarm.messages import Command, DropCounter, RobotState

ROOT = Path(__file__).resolve().parents[1]
SESSION = "browser"
ROBOTS = ("r1", "r2", "r3")
ENV = dict(os.environ, PYTHONUNBUFFERED="1",
           PYTHONPATH=os.pathsep.join([str(ROOT / "operator"), str(ROOT)]))

pytestmark = needs_chromium


def clickswarm(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "clickswarm", *args], env=ENV)


class Observer:
    """What the bus carries: every Command, and each robot's latest RobotState."""

    def __init__(self, session, keys: bus.Keys) -> None:
        self.keys = keys
        self.lock = threading.Lock()
        self.commands: list[tuple[str, Command]] = []
        self.states: dict[str, RobotState] = {}
        self.drops = DropCounter("browser test")
        self.subs = [session.declare_subscriber(keys.all, self.on_sample)]  # order kept

    def on_sample(self, sample) -> None:
        key = self.keys.relative(str(sample.key_expr))
        if not (key.endswith("/cmd") or (key.startswith("robot/") and key.endswith("/state"))):
            return
        cls = RobotState if key.endswith("/state") else Command
        msg = self.drops.decode(cls, key, sample.payload.to_bytes())
        with self.lock:
            if isinstance(msg, RobotState):
                self.states[msg.robot] = msg
            elif msg is not None:
                self.commands.append((key, msg))

    def wait_for(self, what, timeout: float = 10.0):
        """What ``what()`` gives (under the lock) once it is true; None after ``timeout``."""
        def found():
            with self.lock:
                return what()

        try:
            return wait_for(found, timeout, "", 0.05)
        except TimeoutError:
            return None

    def mode(self, robot: str) -> str:
        state = self.states.get(robot)
        return state.mode if state is not None else ""


PICTURES = bool(os.environ.get("CLICKSWARM_UPDATE_DOCS"))  # take the guide's pictures


def test_console_in_chromium(router: str, tmp_path: Path) -> None:
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    connect = ["--connect", router, "--session", SESSION]
    port = free_port()
    # the picture: the world waits for the console, which so hears every robot's first path
    wait = ["--wait-for", "operator:web"] if PICTURES else []
    procs = [clickswarm("world", "--config", "A", "--mode", "realtime", "--max-sim-time",
                        "120", *wait, *connect)]
    procs += [clickswarm("agent", "--id", r, "--config", "A", "--policy", "none", *connect)
              for r in ROBOTS]
    procs.append(clickswarm("operator", "--port", str(port), "--config", "A", *connect))
    try:
        with bus.open_session(bus.BusOptions(connect=(router,))) as session:
            seen = Observer(session, bus.Keys(SESSION))
            wait_port(port)
            assert seen.wait_for(lambda: all(seen.mode(r) == "moving" for r in ROBOTS),
                                 timeout=30.0), "the game did not start"
            with sync_playwright() as p:
                browser = launch_chromium(p)
                try:
                    page = browser.new_page(viewport={"width": 1400, "height": 820})
                    page.goto(f"http://127.0.0.1:{port}/")
                    page.wait_for_function("window.clickswarm && window.clickswarm.ready()",
                                           timeout=10_000)
                    _play(page, seen)
                finally:
                    browser.close()
            for sub in seen.subs:
                sub.undeclare()
    finally:
        for proc in reversed(procs):
            stop_process(proc)


def _play(page, seen: Observer) -> None:
    if PICTURES:  # r2 paused where it starts stands in r1's way: a collision in the picture
        page.wait_for_function(f"({APART})('r1', 'r2', 0.45)", timeout=10_000)
    click_robot(page, "r2")
    toggle = seen.wait_for(lambda: [c for k, c in seen.commands
                                    if k == "robot/r2/cmd" and c.op == "toggle"])
    assert toggle, "no toggle Command for r2 on the bus"
    assert toggle[0].issued_by == "operator:web" and toggle[0].robot == "r2"
    assert toggle[0].view_t_s is not None and toggle[0].view_t_s <= toggle[0].t_s + 0.5
    assert seen.wait_for(lambda: seen.mode("r2") == "paused" and seen.mode("r1") == "moving"), \
        "r2's state did not go to paused on the bus"
    page.wait_for_function(
        "clickswarm.game.states.r2 && clickswarm.game.states.r2.mode === 'paused'",
        timeout=5000)

    page.keyboard.press("Space")
    fleet = seen.wait_for(lambda: [c for k, c in seen.commands if k == "fleet/cmd"])
    assert fleet and fleet[0].op == "pause", "space did not pause all"
    assert seen.wait_for(lambda: all(seen.mode(r) == "paused" for r in ROBOTS)), \
        "not every robot's state went to paused"

    page.keyboard.press("2")
    page.keyboard.press("f")
    policy = seen.wait_for(lambda: [c for k, c in seen.commands
                                    if k == "robot/r2/cmd" and c.op == "set_policy"])
    assert policy and policy[0].policy == "fixed"
    assert seen.wait_for(lambda: seen.states["r2"].policy == "fixed"
                         and seen.states["r1"].policy == "none"), "r2's policy did not change"
    page.keyboard.press("3")
    page.keyboard.press("o")
    assert seen.wait_for(lambda: seen.states["r3"].policy == "orca"), "o did not set orca on r3"

    page.keyboard.press("Space")  # all paused now: space resumes all
    resume = seen.wait_for(lambda: [c for k, c in seen.commands
                                    if k == "fleet/cmd" and c.op == "resume"])
    assert resume, "space with every robot paused did not resume all"
    page.wait_for_function(
        "Object.values(clickswarm.game.states).every(s => s.mode === 'moving')", timeout=5000)
    picture = PICTURES
    if picture:
        page.wait_for_timeout(4000)  # let the team spread out for the guide's picture
    click_robot(page, "r2")  # and pause r2 again
    page.wait_for_function("clickswarm.game.states.r2.mode === 'paused'", timeout=5000)
    page.wait_for_function(DRAWN, arg=["r2", PALETTE[1]], timeout=5000)
    page.wait_for_function(f"({PANEL})().r2 === 'paused'", timeout=5000)
    assert sorted(page.evaluate(PANEL)) == list(ROBOTS), "a robot missing from the table"
    if picture:
        page.wait_for_timeout(300)  # the others a few frames on
        _shoot(page, "console.png")


def _shoot(page, name: str) -> None:
    """The guide's picture docs/NAME of the whole page (the log below the fold too); a
    game with a collision is no picture for the guide."""
    collisions = page.evaluate("clickswarm.game.collisions")
    assert collisions == 0, f"{collisions} collisions: no picture for the guide; run again"
    assert page.inner_text("#totals").startswith("collisions: 0"), page.inner_text("#totals")
    (ROOT / "docs").mkdir(exist_ok=True)
    page.screenshot(path=str(ROOT / "docs" / name), full_page=True)


# the canvas shows a robot (paused, so standing still) where the page has it: its colour
# (the palette's, by its place in the team) inside its disc, half a radius behind its
# heading line, and just outside the disc the orange ring of a paused robot
DRAWN = """([robot, colour]) => {
  const g = clickswarm.game, p = g.poses[robot], canvas = document.getElementById("arena");
  if (!p || !g.states[robot] || g.states[robot].mode !== "paused") return false;
  const box = canvas.getBoundingClientRect(), xy = clickswarm.robotClientXY(robot);
  const px = (xy.x - box.left) * canvas.width / box.width;
  const py = (xy.y - box.top) * canvas.height / box.height;
  const scale = 1 / (clickswarm.toM(1, 0)[0] - clickswarm.toM(0, 0)[0]);  // pixels a metre
  const r = Math.max(g.hello.robot_radius_m * scale, 6);
  const at = (x, y) => "#" + Array.from(canvas.getContext("2d").getImageData(
      Math.round(x), Math.round(y), 1, 1).data.slice(0, 3))
      .map(v => v.toString(16).padStart(2, "0")).join("");
  return at(px - Math.cos(p.yaw_rad) * r / 2, py + Math.sin(p.yaw_rad) * r / 2) === colour
      && at(px + r + 5, py) === "#ff8c00";
}"""
# two robots at least this far apart, as the page has them
APART = """(a, b, m) => {
  const p = clickswarm.game.poses[a], q = clickswarm.game.poses[b];
  return !!p && !!q && Math.hypot(p.x_m - q.x_m, p.y_m - q.y_m) >= m;
}"""
PALETTE = ["#d62728", "#1f77b4", "#2ca02c"]  # console.js's COLOURS, r1 r2 r3 of config A
# the robots table beside the arena: each robot's mode, as the page shows it
PANEL = """() => Object.fromEntries(Array.from(document.querySelectorAll("#robots tbody tr"))
  .map(tr => [tr.cells[0].textContent, tr.cells[1].textContent.split(" ")[0]]))"""


def test_a_whole_game_of_a_played_in_the_console() -> None:
    """``play --config A --operator web``: a page clicks r1 (pause, resume) once it is
    clear of the others, and watches the game to its end: the page's last view agrees
    with play's summary (every point visited, its collisions), every robot is done, and
    the page says game over. The guide's docs/whole_game.png is this page."""
    from playwright.sync_api import sync_playwright

    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "clickswarm", "play", "--config", "A",
                             "--operator", "web", "--port", str(port), "--speed", "2"],
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with sync_playwright() as p:
            browser = launch_chromium(p)
            try:
                wait_for(lambda: _serves(port), 60.0, "the console")
                page = browser.new_page(viewport={"width": 1400, "height": 820})
                page.goto(f"http://127.0.0.1:{port}/")
                page.wait_for_function("window.clickswarm && window.clickswarm.ready() && "
                                       "Object.keys(clickswarm.game.states).length === 3",
                                       timeout=20_000)
                page.wait_for_function(f"({APART})('r1', 'r2', 0.45) && "
                                       f"({APART})('r1', 'r3', 0.45) && "
                                       "clickswarm.game.states.r1.mode === 'moving'",
                                       timeout=20_000)
                click_robot(page, "r1")
                page.wait_for_function("clickswarm.game.states.r1.mode === 'paused'",
                                       timeout=5000)
                click_robot(page, "r1")
                page.wait_for_function("clickswarm.game.states.r1.mode !== 'paused'",
                                       timeout=5000)
                out, err = proc.communicate(timeout=120)
                assert proc.returncode == 0, err
                summary = re.search(r"^game A seed 0 \(realtime\): mission complete .*; "
                                    r"collisions (\d+);", out, re.M)
                assert summary, out
                page.wait_for_function("document.getElementById('notice').textContent === "
                                       "'game over'", timeout=10_000)
                assert page.inner_text("#totals") == \
                    f"collisions: {summary.group(1)} · points visited: 8/8"
                assert set(page.evaluate(PANEL).values()) == {"done"}
                log = page.inner_text("#log")
                assert "you: toggle r1" in log and "mission_complete" in log, log
                if PICTURES:
                    _shoot(page, "whole_game.png")
            finally:
                browser.close()
    finally:
        stop_process(proc)


def test_two_console_games_in_a_row_on_one_port():
    """``play --operator web --port P``, a page loaded, the game to its end; then the same
    again on P at once: the first console's closed connections (TIME-WAIT) do not make
    play refuse the port, and the second page gets the second game."""
    from playwright.sync_api import sync_playwright

    port = free_port()
    with sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            for game in (1, 2):
                proc = subprocess.Popen(
                    [sys.executable, "-m", "clickswarm", "play", "--config", "intersect",
                     "--operator", "web", "--port", str(port), "--speed", "4", "--seed",
                     str(game)], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    text=True)
                try:
                    wait_for(lambda: _serves(port), 60.0, f"game {game}'s console")
                    page = browser.new_page()
                    page.goto(f"http://127.0.0.1:{port}/")
                    page.wait_for_function("window.clickswarm && window.clickswarm.ready()",
                                           timeout=20_000)
                    page.wait_for_function("Object.keys(clickswarm.game.states).length === 2",
                                           timeout=20_000)
                    out, err = proc.communicate(timeout=120)
                    assert proc.returncode == 0, err
                    assert "mission complete" in out, out
                    page.close()
                finally:
                    stop_process(proc)
        finally:
            browser.close()


def _serves(port: int) -> bool:
    import urllib.request

    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as reply:
            return reply.status == 200
    except OSError:
        return False
