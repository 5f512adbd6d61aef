"""``clickswarm serve``: one server, several players at once, in Chromium.

Two players play a two-game series each at the same time, each clicking the robot of
the closest pair when the two close in (tests/test_study_browser.py's player, a step
at a time so that one thread plays both pages); each recording holds exactly the
clicks that player's page saw become Commands, issued by that player, and the admin
page shows both mined reports. Requests without a player's token get 403 and start
nothing. With ``--max-games 1`` the second player waits at place 1 in the queue until
the first game ends; a page closed mid-game and opened again finds that game; SIGTERM
mid-game stops every process. The players file, ``--invite`` and the lobby are
checked without a browser.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import aiohttp
import pytest
from conftest import (
    Lines,
    click_robot,
    clickswarm,
    exit_status_on,
    free_port,
    launch_chromium,
    needs_chromium,
    pid_alive,
    stop_process,
)
from test_study_browser import APART_M, HOLD_MAX_S, NEAR_M, SNAPSHOT, closest_pair

from swarm.messages import Command
from swarm.recording import reader
from swarm_launch.serve import Lobby, invite, load_players
from swarm_launch.study import Study

TOKENS = {"alice": "alice-token-0123456789", "bob": "bob-token-0123456789ab"}
ADMIN = "admin-token-0123456789"
GAME = ["--games", "1", "--configs", "intersect", "--speed", "5", "--max-sim-time", "30"]
CONFIGS = ("intersect", "close")
# over GAME's: two pauses to mine, and at --speed 2 a page sees the pair close in for
# 0.6 s of wall time (close: 12 ticks), not 0.24 s: a player stepping two pages on a
# loaded host missed it at --speed 5 and never clicked
SERIES = ["--games", "2", "--configs", ",".join(CONFIGS), "--speed", "2"]
SNAP = ("() => Object.assign((" + SNAPSHOT + ")(), {config: clickswarm.game.hello && "
        "clickswarm.game.hello.config, state: clickswarm.study().state})")
SENT_TOGGLES = "clickswarm.game.sent.filter((m) => m.command.op === 'toggle').length"


# ---- without a browser --------------------------------------------------------------

def write_players(path: Path, tokens: dict[str, str] = TOKENS) -> Path:
    path.write_text("".join(f'[players.{name}]\ntoken = "{token}"\n\n'
                            for name, token in tokens.items()))
    return path


@pytest.mark.parametrize("text, message", [
    ('[players.alice]\ntoken = "short"\n',
     "$.players.alice.token: expected a string of length >= 16"),
    ('[players.alice]\ntokn = "alice-token-0123456789"\n', "$.players.alice.tokn: no such field"),
    ('[players.alice]\n', "$.players.alice.token: missing"),
    ('[players."al ice"]\ntoken = "alice-token-0123456789"\n', "$.players.al ice: expected a name"),
    ('[players.a]\ntoken = "alice-token-0123456789"\n[players.b]\ntoken = '
     '"alice-token-0123456789"\n', "$.players.b.token: the same as a's"),
    ('players = 3\n', "$.players: expected tables [players.NAME]"),
    ('[player.alice]\ntoken = "alice-token-0123456789"\n', "$.player: no such field"),
    ('[players.alice\n', "not valid TOML"),
])
def test_a_bad_players_file_is_one_line_naming_the_file_and_field(tmp_path: Path, text: str,
                                                                   message: str) -> None:
    path = tmp_path / "players.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_players(path)
    assert str(err.value).startswith(f"players file {path}: ") and message in str(err.value)


def test_the_command_says_it_in_one_line_and_exit_status_2(tmp_path: Path) -> None:
    path = tmp_path / "players.toml"
    path.write_text('[players.alice]\ntoken = "short"\n')
    run = subprocess.run([sys.executable, "-m", "clickswarm", "serve", "--players", str(path)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        f"clickswarm serve: error: players file {path}: $.players.alice.token: expected a "
        "string of length >= 16"]


def test_invite_adds_a_player_with_a_fresh_token(tmp_path: Path) -> None:
    path = tmp_path / "players.toml"
    run = subprocess.run([sys.executable, "-m", "clickswarm", "serve", "--players", str(path),
                          "--invite", "carol", "--port", "8123"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    link = re.fullmatch(r"http://127\.0\.0\.1:8123/\?token=([\w-]{32})\n", run.stdout)
    assert link, run.stdout
    assert load_players(path) == {"carol": link.group(1)}
    assert path.stat().st_mode & 0o777 == 0o600
    dave = invite(path, "dave")
    assert load_players(path) == {"carol": link.group(1), "dave": dave} and dave != link.group(1)
    with pytest.raises(ValueError, match=r"\$\.players\.dave: already there"):
        invite(path, "dave")


def test_the_lobby_admits_up_to_max_games_first_come_first_served() -> None:
    lobby = Lobby(max_games=2)
    for name in ("a", "b", "c", "d"):
        lobby.ask(name)
    assert lobby.admit() == ["a", "b"] and lobby.admit() == []
    assert (lobby.place("c"), lobby.place("d")) == (1, 2)
    with pytest.raises(ValueError, match="already has a game"):
        lobby.ask("a")
    lobby.done("b")
    assert lobby.admit() == ["c"] and lobby.place("d") == 1


def test_a_queued_study_shows_its_place_then_plays(tmp_path: Path) -> None:
    study = Study("bob", ("intersect",), 1, tmp_path)
    study.queued(2)
    assert study.status()["state"] == "queued" and study.status()["place"] == 2
    study.queued(1)
    assert study.start() == "game 1 of 1 is starting"
    assert study.status()["state"] == "playing" and "place" not in study.status()
    with pytest.raises(ValueError, match="cannot wait: the study is playing"):
        study.queued(1)


# ---- a server and its players in Chromium ---------------------------------------------

class Server:
    """``clickswarm serve`` in a child process, its output read on threads."""

    def __init__(self, tmp_path: Path, *flags: str) -> None:
        self.out = tmp_path / "out"
        self.proc = clickswarm(
            "serve", "--players", str(write_players(tmp_path / "players.toml")), "--port",
            str(free_port()), "--admin-token", ADMIN, "--out", str(self.out), *GAME, *flags,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.said, self.err = Lines(self.proc.stdout), Lines(self.proc.stderr)
        self.url = self.said.wait_for(r"serve: (http://127\.0\.0\.1:\d+)/\?token=").group(1)
        self.said.wait_for(r"admin page ")

    def page_url(self, player: str) -> str:
        return f"{self.url}/?token={TOKENS[player]}"

    def status(self) -> dict:
        with urllib.request.urlopen(f"{self.url}/admin/status?token={ADMIN}") as reply:
            return json.loads(reply.read())

    def stop(self) -> None:
        """SIGTERM; it exits 0 and no process it started is left."""
        assert exit_status_on(self.proc, signal.SIGTERM, 30.0, self.err) == 0
        self.err.rest()
        started = [int(pid) for pid in re.findall(r"started \S+ \S+ pid (\d+)",
                                                  "\n".join(self.err.seen))]
        assert started and not [pid for pid in started if pid_alive(pid)]


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    with sync_playwright() as p:
        chromium = launch_chromium(p)
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def server(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Server]:
    failed = request.session.testsfailed
    served = Server(tmp_path, *request.param)
    try:
        yield served
        if request.session.testsfailed > failed:  # say what the server said, to see why
            stop_process(served.proc)
            raise AssertionError("the server's stderr:\n" + "\n".join(
                [*served.err.seen, *served.err.rest(5.0)][-40:]))
        served.stop()
    finally:
        stop_process(served.proc)


def forbidden(url: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(url) as reply:
            return reply.status, reply.read().decode()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode()


def socket_status(url: str) -> int:
    """The status of a WebSocket handshake at ``url`` (101: open), from the page's origin;
    on a thread of its own (Playwright's loop runs on this one)."""
    async def attempt() -> int:
        async with aiohttp.ClientSession() as http:
            try:
                async with http.ws_connect(url, headers={"Origin": url.split("/ws")[0]}):
                    return 101
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status

    with ThreadPoolExecutor(1) as thread:
        return thread.submit(asyncio.run, attempt()).result()


class Player:
    """One page's player, a step at a time: pause the robot of the closest pair when the
    pair closes in, resume it once they are apart (or after HOLD_MAX_S)."""

    def __init__(self, page, config: str) -> None:
        self.page, self.config, self.clicks, self.over = page, config, 0, False
        self.paused: str | None = None
        self.since, self.last_d = 0.0, math.inf

    def step(self) -> None:
        snap = self.page.evaluate(SNAP)
        if snap["config"] != self.config or snap["state"] != "playing" and not snap["over"]:
            return  # not this game yet: the last one's page, or the game still starting
        self.over = snap["over"]
        if self.over or len(snap["poses"]) < 2:
            return
        d, a, _ = closest_pair(snap["poses"])
        if self.paused is None and d < NEAR_M and d < self.last_d \
                and snap["modes"].get(a) == "moving":
            click_robot(self.page, a)
            self.clicks, self.paused, self.since = self.clicks + 1, a, time.monotonic()
        elif self.paused is not None and (d > APART_M and d > self.last_d
                                          or time.monotonic() - self.since > HOLD_MAX_S):
            click_robot(self.page, self.paused)
            self.clicks, self.paused = self.clicks + 1, None
        self.last_d = d


def open_page(browser, url: str):
    page = browser.new_page(viewport={"width": 1200, "height": 760})
    page.goto(url)
    page.wait_for_function("clickswarm.study() && clickswarm.study().state === 'ready'",
                           timeout=30_000)
    return page


def wait_playing(page, config: str = "intersect", timeout_ms: int = 60_000) -> None:
    # each part only once the one before holds: a page just loaded has no study and no
    # hello yet (the server's first messages are on their way)
    page.wait_for_function(
        "window.clickswarm && clickswarm.study() && clickswarm.study().state === 'playing' "
        f"&& clickswarm.ready() && clickswarm.game.hello.config === '{config}' && "
        "!clickswarm.game.over && clickswarm.game.tick && clickswarm.game.hello.robots.every("
        "id => clickswarm.game.states[id])", timeout=timeout_ms)


def play_all(players: dict[str, Player], server: Server, timeout_s: float = 90.0) -> int:
    """Step every player's page until each game is over; the most games the admin page
    saw running at once meanwhile."""
    deadline, polled, most = time.monotonic() + timeout_s, 0.0, 0
    while not all(p.over for p in players.values()):
        assert time.monotonic() < deadline, f"the games did not end within {timeout_s} s"
        for p in players.values():
            p.step()
        if time.monotonic() - polled > 0.5:
            polled, most = time.monotonic(), max(most, len(server.status()["running"]))
        next(iter(players.values())).page.wait_for_timeout(30)
    return most


@needs_chromium
@pytest.mark.parametrize("server", [["--max-games", "2", *SERIES]], indirect=True)
def test_two_players_at_once_each_recorded_and_mined(server: Server, browser) -> None:
    for url in (server.url + "/", f"{server.url}/?token=made-up-token-0123",
                f"{server.url}/admin?token={TOKENS['alice']}", f"{server.url}/console.js",
                f"{server.url}/admin/status?token={TOKENS['bob']}"):
        assert forbidden(url) == (403, "403: Forbidden"), url
    assert socket_status(f"{server.url}/ws?token=made-up-token-0123") == 403
    assert socket_status(f"{server.url}/ws") == 403
    status = server.status()
    assert status["running"] == [] and status["queue"] == []
    assert {p["state"] for p in status["players"]} == {"ready"} and not server.out.exists()

    pages = {name: open_page(browser, server.page_url(name)) for name in TOKENS}
    for k, config in enumerate(CONFIGS, 1):
        before = {}  # the clicks each page saw become Commands, before this game
        for name, page in pages.items():
            page.wait_for_function(f"clickswarm.study().game === {k} && "
                                   "clickswarm.study().state === 'ready'", timeout=60_000)
            assert f"player {name}" in page.inner_text("#study")
            assert f"game {k} of 2" in page.inner_text("#study")
            before[name] = page.evaluate(SENT_TOGGLES)
            page.click("#start")
        players = {name: Player(page, config) for name, page in pages.items()}
        assert play_all(players, server) == 2  # both games at once
        for name, page in pages.items():
            sent = page.evaluate(SENT_TOGGLES) - before[name]
            line = server.said.wait_for(rf"^{name}: game {k} of 2 \({config}\): .* (\d+) "
                                        r"clicks -> ", again=True)
            assert int(line.group(1)) == sent >= 2, (name, k, sent)
            commands = [msg for _, msg in reader.read_messages(
                server.out / name / f"{config}-{k}.rrd") if isinstance(msg, Command)]
            assert len(commands) == sent
            assert {c.issued_by for c in commands} == {name}

    for name, page in pages.items():
        report = server.said.wait_for(rf"^{name}: report: (\S+)", timeout=90, again=True)
        assert report.group(1) == str(server.out / name / "report.md")
        page.wait_for_function("clickswarm.study().state === 'done'", timeout=10_000)
    mined = {p["player"]: p for p in server.status()["players"]}
    for name in TOKENS:
        assert f"Mined policy: {name}" in mined[name]["report_text"]
        assert "cross-validation" in mined[name]["report_text"]
    with urllib.request.urlopen(f"{server.url}/admin?token={ADMIN}") as reply:
        assert "Mined policy: alice" in reply.read().decode()


@needs_chromium
# bob's game must still run when his page comes back: intersect's mission (about 15 sim s),
# not an 8-s game, which a fresh clone's busy suite once ended before the new page was up
@pytest.mark.parametrize("server", [["--max-games", "1", "--max-sim-time", "30"]], indirect=True)
def test_the_second_player_waits_in_the_queue_and_comes_back_to_their_game(
        server: Server, browser) -> None:
    alice, bob = (open_page(browser, server.page_url(name)) for name in TOKENS)
    alice.click("#start")
    wait_playing(alice)
    bob.click("#start")
    bob.wait_for_function("clickswarm.study().state === 'queued'", timeout=10_000)
    assert "place 1 in the queue" in bob.inner_text("#study")
    assert bob.is_hidden("#start")
    assert server.status()["queue"] == ["bob"]
    while not alice.evaluate("clickswarm.game.over"):  # bob waits as long as alice plays
        assert bob.evaluate("[clickswarm.study().state, clickswarm.study().place]") == [
            "queued", 1]
        alice.wait_for_timeout(200)
    wait_playing(bob)
    assert [g["player"] for g in server.status()["running"]] == ["bob"]
    bob.close()  # bob leaves mid-game and comes back: the same game, still running
    again = browser.new_page()
    again.goto(server.page_url("bob"))
    wait_playing(again)
    assert "game 1 of 1" in again.inner_text("#study")
    assert [g["player"] for g in server.status()["running"]] == ["bob"]
    # the fixture's SIGTERM stops bob's game in the middle: no process may be left
