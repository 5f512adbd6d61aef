"""``clickswarm serve``: one web server that hosts many players' studies at once.

Each player named in ``--players FILE`` (a ``[players.NAME]`` table with its ``token``)
opens ``/?token=TOKEN`` and plays a study's series there (:mod:`swarm_launch.study`: the
same :class:`~swarm_launch.study.Study`, the same games, recorded to
``OUT/NAME/<config>-<k>.rrd`` and mined into ``OUT/NAME/`` at the end, as ``clickswarm
study`` does), in the console with the study's banner. A request without a player's
token (the page, its script and style sheet, its WebSocket) gets 403 and nothing else;
``/admin?token=ADMIN`` shows the running games, the queue and each player's mined
report. A player who closes the page and comes back with the same token finds the
series where it was: the game in progress if it still runs, else the next one.
With ``--assist`` every series is an assisted study's (:mod:`swarm_launch.study`): after
each game the player's tree is mined from all their games so far (:func:`train`, in a
process of its own as the miner) and their next game runs it, each click a correction;
the admin page shows each player's rounds (``OUT/NAME/rounds.json``).

At most ``--max-games`` games run at once (default: one per two cores). A player who
presses start while all are taken waits in a queue, first come first served, the
page showing their place; the game starts when their turn comes.

Sessions: one bus per game, not one shared router. Each game is ``play``'s team of
processes on a bus of its own: the world is the game's zenoh router, on a free
loopback port the server picks (``play --listen``), and the player's console joins it
as a client for that game only. On one shared router with a key prefix per game
(``--session``), every process that hears a team (the world, the recorder, the
console) would still get every other game's traffic: it has ONE subscriber on
``clickswarm/**`` (``bus.Inbox``), which drops what is not its own in Python, so the
work would grow with the square of the games, on two cores. A bus per game keeps the
games apart by construction (no process of one game can hear or command another's,
whatever the key prefix), costs one loopback port per running game and no router
process (a tick goes from the world to each agent and back, play's two hops), and
each game's routing runs in its own world. The session name is ``serve`` for every
game: the bus, not the prefix, isolates.

A game runs in a process of its own (:class:`Job`, ``spawn``) that calls
:func:`~swarm_launch.launch.play` in its main thread, where play takes SIGTERM and
stops its children by pid; so does the miner (matplotlib is not thread-safe, and
mining keeps its CPU off the server's event loop). On Ctrl-C or SIGTERM the server
stops every one of them by pid; they die with it too (``PR_SET_PDEATHSIG``).

:class:`Lobby` is the queue without I/O, :class:`Server` the edge: pages, games, miner.
"""

from __future__ import annotations

import argparse
import asyncio
import html
import ipaddress
import logging
import multiprocessing as mp
import os
import secrets
import socket
import ssl
import sys
import time
from collections.abc import AsyncIterator, Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import msgspec

from swarm import commandline
from swarm.datafile import TOML_WORDS, convert, read_toml
from swarm.localhost import die_with_parent, fork_server, listens, name_process, wait_for
from swarm_launch.study import (
    GAMES,
    PLAYER_NAME,
    Study,
    add_assist_argument,
    check,
    game_of,
    mine,
    train,
)

if TYPE_CHECKING:
    from aiohttp import web
    from swarm_operator.web import Link, Room

log = logging.getLogger(__name__)

SESSION = "serve"
TOKEN_BYTES = 24  # secrets.token_urlsafe: 32 characters
MIN_TOKEN = 16
JOIN_TIMEOUT_S = 60.0  # for a game's world to listen (spawns, imports: slow on busy cores)
POLL_S = 0.1
STOP_TIMEOUT_S = 10.0  # play stops its children in at most 3 s a group
ADMIN_REFRESH_S = 2


class Player(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A player's table, ``[players.NAME]``."""

    token: Annotated[str, msgspec.Meta(min_length=MIN_TOKEN, pattern=r"^[\x21-\x7e]+$")]


class _PlayersFile(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """The file without its player tables: nothing else is expected in it."""


def load_players(path: Path) -> dict[str, str]:
    """The players of the file at ``path``, name -> token; ValueError names the file and
    the field of what is wrong."""
    where = f"players file {path}"
    data = read_toml(path, where)
    tables = data.pop("players", {})
    if not isinstance(tables, dict):
        raise ValueError(f"{where}: $.players: expected tables [players.NAME], one per player")
    convert(data, _PlayersFile, where, TOML_WORDS)
    players: dict[str, str] = {}
    owners: dict[str, str] = {}  # token -> player
    for name, table in tables.items():
        if not PLAYER_NAME.match(name):
            raise ValueError(f"{where}: $.players.{name}: expected a name of letters, digits, "
                             "'_' or '-', starting with a letter (at most 32)")
        token = convert(table, Player, where, TOML_WORDS, root=f"$.players.{name}").token
        if token in owners:
            raise ValueError(f"{where}: $.players.{name}.token: the same as "
                             f"{owners[token]}'s; each player needs a token of their own")
        players[name], owners[token] = token, name
    return players


def invite(path: Path, name: str) -> str:
    """Add player ``name`` with a fresh random token to the players file (made, readable
    by its owner only, if missing); the token."""
    players = load_players(path) if path.exists() else {}
    if not PLAYER_NAME.match(name):
        raise ValueError(f"--invite {name!r}: expected a name of letters, digits, '_' or '-', "
                         "starting with a letter (at most 32)")
    if name in players:
        raise ValueError(f"players file {path}: $.players.{name}: already there")
    token = secrets.token_urlsafe(TOKEN_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
    with os.fdopen(fd, "a") as out:
        out.write(f'\n[players.{name}]\ntoken = "{token}"\n')
    return token


@dataclass
class Lobby:
    """Who plays and who waits: at most ``max_games`` games at once; the players who
    pressed start while all were taken wait, first come first served."""

    max_games: int
    playing: set[str] = field(default_factory=set)
    waiting: list[str] = field(default_factory=list)

    def ask(self, player: str) -> None:
        """``player`` pressed start."""
        if player in self.playing or player in self.waiting:
            raise ValueError(f"{player} already has a game, or waits for one")
        self.waiting.append(player)

    def admit(self) -> list[str]:
        """The players whose game starts now, in turn (they play from now on)."""
        admitted = []
        while self.waiting and len(self.playing) < self.max_games:
            admitted.append(self.waiting.pop(0))
            self.playing.add(admitted[-1])
        return admitted

    def done(self, player: str) -> None:
        self.playing.discard(player)

    def place(self, player: str) -> int:
        """Where ``player`` waits: 1 is next."""
        return self.waiting.index(player) + 1


def _job(fn: Callable[..., Any], args: tuple[Any, ...], result: Any) -> None:
    """A :class:`Job`'s process: die with the server, in a process group of its own (a
    Ctrl-C in the server's terminal reaches the server only, which stops each job once:
    a second signal would cut play's stopping of its children short), run
    ``fn(*args)``, send back ("ok", what it returned) or ("error", what went wrong)."""
    die_with_parent()
    name_process(mp.current_process().name)  # "game-ada-2"
    os.setpgid(0, 0)
    try:
        outcome: tuple[str, Any] = ("ok", fn(*args))
    except KeyboardInterrupt:  # SIGTERM (play turns it into this) or Ctrl-C
        outcome = ("error", "stopped")
    except Exception as exc:  # noqa: BLE001 - handed to the server as one line
        outcome = ("error", str(exc) or type(exc).__name__)
    try:
        result.send(outcome)
    except OSError:  # the server is gone
        pass


class Job:
    """``fn(*args)`` in a process of its own that dies with the server (its parent, which
    ``PR_SET_PDEATHSIG`` watches, is the server's fork server, which ends with it); what
    it returned, or the error it raised as text, comes back on a pipe. Stopped by pid."""

    def __init__(self, role: str, ident: str, fn: Callable[..., Any], *args: Any) -> None:
        context = fork_server(("swarm_launch.serve", "swarm_launch.launch"))
        self.role, self.ident = role, ident
        self._pipe, self._sender = context.Pipe(duplex=False)
        self.proc = context.Process(target=_job, args=(fn, args, self._sender),
                                    name=f"{role}-{ident}", daemon=False)
        self._got: tuple[str, Any] | None = None

    def start(self) -> None:
        self.proc.start()
        self._sender.close()
        print(f"clickswarm serve: started {self.role} {self.ident} pid {self.proc.pid}",
              file=sys.stderr, flush=True)

    def _take(self) -> tuple[str, Any] | None:
        """What the process sent, once it did (an error once it exited without)."""
        if self._got is None and self._pipe.poll():
            try:
                self._got = self._pipe.recv()
            except EOFError:
                self.proc.join(1.0)
                self._got = ("error", f"{self.role} {self.ident} exited with status "
                             f"{self.proc.exitcode}")
        return self._got

    def check(self) -> None:
        """Raise what went wrong if the process already ended without a result."""
        got = self._take()
        if got is not None and got[0] == "error":
            raise RuntimeError(got[1])
        if got is not None:
            raise RuntimeError(f"{self.role} {self.ident} ended early")

    async def outcome(self) -> Any:
        """What ``fn`` returned, once it did; RuntimeError with what went wrong."""
        while (got := self._take()) is None:
            await asyncio.sleep(POLL_S)
        if got[0] == "error":
            raise RuntimeError(got[1])
        return got[1]

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> None:
        """SIGTERM, then SIGKILL if it still runs after ``timeout_s``; waited for."""
        if self.proc.is_alive():
            self.proc.terminate()
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(2.0)
        self._pipe.close()


@dataclass(frozen=True)
class Series:
    """What every player plays: ``games`` games of ``configs`` in turn, at ``speed``."""

    games: int
    configs: tuple[str, ...]
    speed: float
    max_sim_time_s: float
    out: Path
    assist: str | None = None  # every series assisted (Study.assist)

    def study(self, player: str) -> Study:
        return Study(player, self.configs, self.games, self.out, assist=self.assist)


@dataclass
class Seat:
    """A player on the server: their series, their console and its pages, their game."""

    study: Study
    token: str
    room: Room
    game: Job | None = None
    bus: str = ""  # the running game's endpoint, once the console joined it


class Server:
    """Every player's seat, the lobby, and the games and miners running."""

    def __init__(self, players: dict[str, str], series: Series, admin_token: str,
                 max_games: int, verbose: int = 0) -> None:
        from swarm_operator import web

        from swarm import bus
        from swarm.arena import load_game

        self.series, self.admin_token, self.verbose = series, admin_token, verbose
        template = series.study(next(iter(players)))
        self.games = [load_game(template.config(k)) for k in range(1, series.games + 1)]
        self.lobby = Lobby(max_games)
        self.seats: dict[str, Seat] = {}
        for name, token in players.items():
            console = web.Console(self.games[0], bus.Keys(SESSION), issued_by=name,
                                  corrections=series.assist is not None)
            console.on_start = lambda name=name: self.press_start(name)
            seat = self.seats[name] = Seat(series.study(name), token, web.Room(console))
            console.show_study(seat.study.status())
        self.tasks: set[asyncio.Task[None]] = set()
        self.closing = False

    # ---- who asks ------------------------------------------------------------------

    def seat_of(self, request: web.Request) -> Seat:
        """The seat whose token the request carries; 403 for any other."""
        from aiohttp import web

        given = request.query.get("token", "").encode()
        for seat in self.seats.values():
            if secrets.compare_digest(seat.token.encode(), given):
                return seat
        raise web.HTTPForbidden()

    def room_of(self, request: web.Request) -> Room:
        return self.seat_of(request).room

    def rooms(self) -> Iterable[Room]:
        return [seat.room for seat in self.seats.values()]

    def check_admin(self, request: web.Request) -> None:
        from aiohttp import web

        given = request.query.get("token", "").encode()
        if not secrets.compare_digest(self.admin_token.encode(), given):
            raise web.HTTPForbidden()

    # ---- the series ----------------------------------------------------------------

    def press_start(self, name: str) -> str:
        """The player pressed start (on the server's loop): a game now, or the queue."""
        study = self.seats[name].study
        if study.state != "ready":
            raise ValueError(f"game {study.k} cannot start: the study is {study.state}")
        self.lobby.ask(name)
        self.admit()
        if study.state == "playing":
            return f"game {study.k} of {study.games} is starting"
        return f"waiting for a free game: place {study.place} in the queue"

    def admit(self) -> None:
        """Start the games whose turn it is; tell the others their place."""
        if self.closing:
            return
        for name in self.lobby.admit():
            seat = self.seats[name]
            seat.study.start()
            seat.room.console.new_game(self.games[seat.study.k - 1])
            seat.room.console.show_study(seat.study.status())
            self._spawn(self._play(seat))
        for place, name in enumerate(self.lobby.waiting, 1):
            study = self.seats[name].study
            if study.place != place:
                study.queued(place)
                self.seats[name].room.console.show_study(study.status())

    def _spawn(self, work: Any) -> None:
        task = asyncio.create_task(work)
        self.tasks.add(task)
        task.add_done_callback(self._done)

    def _done(self, task: asyncio.Task[None]) -> None:
        self.tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            log.error("%s", task.exception(), exc_info=task.exception())

    async def _play(self, seat: Seat) -> None:
        """Game k of the seat's series, to its end; then the next player's turn, and the
        miner after the player's last game."""
        from swarm.localhost import free_port
        from swarm_launch.launch import play

        study, console = seat.study, seat.room.console
        k, port = study.k, free_port()
        s = self.series
        game = game_of(study, k, s.speed, s.max_sim_time_s, SESSION,
                       listen=f"tcp/127.0.0.1:{port}")
        study.recording(k).parent.mkdir(parents=True, exist_ok=True)
        job = seat.game = Job("game", f"{study.player}-{k}", play, game, self.verbose)
        start = time.monotonic()
        try:
            job.start()
            seat.room.link = await asyncio.to_thread(self._join, job, port, console)
            seat.bus = f"tcp/127.0.0.1:{port}"
            summary = await job.outcome()
        except (RuntimeError, TimeoutError, ConnectionError, ValueError) as exc:
            log.warning("%s: game %d: %s", study.player, k, exc)
            study.failed(str(exc))
        else:
            played = study.finish(console.clicks, summary, time.monotonic() - start)
            print(f"{study.player}: {played.line(study.games)} -> {played.recording}"
                  + (f" (policy {played.policy})" if study.assisted else ""), flush=True)
        finally:
            link, seat.room.link, seat.game, seat.bus = seat.room.link, None, None, ""
            await asyncio.to_thread(_leave, job, link)
            self.lobby.done(study.player)
        console.show_study(study.status())
        self.admit()
        if study.assisted and study.state in ("training", "mining"):
            self._spawn(self._train(seat))
        elif study.state == "mining":
            self._spawn(self._mine(seat))

    async def _train(self, seat: Seat) -> None:
        """An assisted series: the tree of the game just played, mined (as a study does)
        in a process of its own, for the player's next game; after the last game, the
        series' end."""
        study = seat.study
        job = Job("trainer", f"{study.player}-{len(study.played)}", train, study)
        try:
            job.start()
            record, tree, note = await job.outcome()
        except RuntimeError as exc:
            record, tree, note = None, "", f"no tree mined ({exc})"
        finally:
            await asyncio.to_thread(job.stop)
        study.trained(record, tree, note)
        seat.room.console.show_study(study.status())
        print(f"{study.player}: {note}", flush=True)
        if study.report is not None:
            print(f"{study.player}: report: {study.report}", flush=True)

    def _join(self, job: Job, port: int, console: Any) -> Link:
        """The console's session on the game's bus, once its world listens (a thread)."""
        from swarm_operator import web

        from swarm import bus

        wait_for(lambda: listens(port), JOIN_TIMEOUT_S,
                 f"the game's bus did not listen on 127.0.0.1:{port}", 0.05, job.check)
        options = bus.BusOptions(connect=(f"tcp/127.0.0.1:{port}",), session=SESSION)
        return web.Link.open(options, console.keys, console.robot_ids())

    async def _mine(self, seat: Seat) -> None:
        """Mine the player's games (as a study does) in a process of its own."""
        study = seat.study
        job = Job("miner", study.player, mine, study)
        try:
            job.start()
            report, note = await job.outcome()
        except RuntimeError as exc:
            report, note = None, f"nothing mined: {exc}"
        finally:
            await asyncio.to_thread(job.stop)
        study.mined(report, note)
        seat.room.console.show_study(study.status())
        print(f"{study.player}: {note}", flush=True)
        if report is not None:
            print(f"{study.player}: report: {report}", flush=True)

    async def running(self, app: web.Application) -> AsyncIterator[None]:
        """The app's cleanup context: on the way out, every game and miner stopped."""
        yield
        self.closing = True
        tasks = list(self.tasks)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    # ---- the admin page ------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        """What the admin page shows: the running games, the queue, every player."""
        return {"max_games": self.lobby.max_games, "queue": list(self.lobby.waiting),
                "running": [_running(seat) for seat in self.seats.values() if seat.game],
                "players": [_player(seat) for seat in self.seats.values()]}

    def routes(self) -> list[web.RouteDef]:
        from aiohttp import web

        async def page(request: web.Request) -> web.Response:
            self.check_admin(request)
            return web.Response(text=admin_page(self.status()), content_type="text/html",
                                headers={"Cache-Control": "no-store"})

        async def status(request: web.Request) -> web.Response:
            self.check_admin(request)
            return web.json_response(self.status(), headers={"Cache-Control": "no-store"})

        return [web.get("/admin", page), web.get("/admin/status", status)]


def _running(seat: Seat) -> dict[str, Any]:
    """A running game on the admin page (its bus: where to listen in)."""
    study, console = seat.study, seat.room.console
    return {"player": study.player, "game": study.k, "games": study.games,
            "config": study.config(study.k), "sim_time_s": round(console.world_t_s(), 2),
            "clicks": console.clicks, "collisions": console.collisions, "bus": seat.bus,
            "session": SESSION}


def _player(seat: Seat) -> dict[str, Any]:
    """A player's series on the admin page, with the miner's report once mined."""
    report = seat.study.report
    return {"rounds": [], **seat.study.status(), "played": len(seat.study.played),
            "results": [{"game": p.k, "config": p.config, "recording": str(p.recording),
                         "clicks": p.clicks, "policy": p.policy, "summary": p.summary}
                        for p in seat.study.played],
            "report_text": report.read_text() if report and report.exists() else None}


def rounds_table(rounds: list[dict[str, Any]]) -> str:
    """An assisted series' rounds (rounds.json's records) as an HTML table."""
    esc = html.escape

    def num(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    rows = "".join(
        f"<tr><td>{r['round']}</td><td>{esc(str(r.get('config', '')))}</td>"
        f"<td><code>{esc(r['policy'])}</code></td><td>{r['interventions']}</td>"
        f"<td>{num(r['interventions_per_min'], '.2f')}</td>"
        f"<td>{num(r['mission_time_s'], '.1f')}</td><td>{num(r['pause_time_s'], '.1f')}</td>"
        f"<td>{r['collisions']}</td><td>{num(r['agreement_pct'], '.1f')}</td>"
        f"<td>{num(r['mined_agreement_pct'], '.1f')}</td></tr>" for r in rounds)
    return ('<table class="rounds"><tr><th>round</th><th>config</th><th>policy</th>'
            "<th>interventions</th><th>per min</th><th>mission s</th><th>paused s</th>"
            "<th>collisions</th><th>agreement %</th><th>next tree's %</th></tr>"
            f"{rows}</table>")


def _leave(job: Job, link: Link | None) -> None:
    """The console's session closed, the game's process stopped (a thread)."""
    if link is not None:
        link.close()
    job.stop()


def admin_page(status: dict[str, Any]) -> str:
    """The admin page: running games, the queue, each player's series and report."""
    esc = html.escape
    games = "".join(
        f"<tr><td>{esc(g['player'])}</td><td>{g['game']} of {g['games']} "
        f"({esc(g['config'])})</td><td>{g['sim_time_s']:.1f}</td><td>{g['clicks']}</td>"
        f"<td>{g['collisions']}</td><td><code>{esc(g['bus'])}</code></td></tr>"
        for g in status["running"]) or '<tr><td colspan="6">none</td></tr>'
    players = "".join(
        f"<h3>{esc(p['player'])}: {esc(p['state'])}, {p['played']} of {p['games']} played"
        f"</h3><p>{esc(p['last'])}</p>"
        + (f"<p>{esc(p['assist']['text'])}</p>" if p.get("assist") else "")
        + (rounds_table(p["rounds"]) if p["rounds"] else "")
        + (f"<pre>{esc(p['report_text'])}</pre>" if p["report_text"] else "")
        for p in status["players"])
    queue = ", ".join(esc(name) for name in status["queue"]) or "nobody"
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="refresh" content="{ADMIN_REFRESH_S}">
<title>clickswarm serve: admin</title>
<style>body{{font:14px system-ui;margin:1.5em}}td,th{{padding:2px 10px;text-align:left}}
pre{{background:#f4f1ea;padding:8px;overflow:auto}}</style></head><body>
<h1>clickswarm serve</h1>
<h2>Running games (at most {status['max_games']})</h2>
<table><tr><th>player</th><th>game</th><th>sim s</th><th>clicks</th><th>collisions</th>
<th>bus (session {SESSION})</th></tr>{games}</table>
<h2>Queue</h2><p>{queue}</p>
<h2>Players</h2>{players}
</body></html>
"""


def loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def tls_context(cert: str | None, key: str | None) -> ssl.SSLContext | None:
    """The server's TLS context from ``--tls-cert`` and ``--tls-key`` (None without)."""
    if (cert is None) != (key is None):
        raise ValueError("--tls-cert and --tls-key go together: the certificate (PEM) and "
                         "its private key")
    if cert is None or key is None:
        return None
    context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        context.load_cert_chain(cert, key)
    except (OSError, ssl.SSLError) as exc:
        raise ValueError(f"--tls-cert {cert} --tls-key {key}: {exc}") from None
    return context


def base_url(host: str, port: int, tls: bool) -> str:
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else host
    shown = f"[{shown}]" if ":" in shown else shown
    return f"{'https' if tls else 'http'}://{shown}:{port}"


def main(players_file: Path, series: Series, port: int = 8080, host: str = "127.0.0.1",
         max_games: int | None = None, admin_token: str | None = None,
         tls: tuple[str | None, str | None] = (None, None), verbose: int = 0) -> int:
    """Serve every player of ``players_file`` until SIGINT/SIGTERM; stop every game."""
    from swarm_operator import web

    players = load_players(players_file)
    max_games = default_max_games() if max_games is None else max_games
    context = tls_context(*tls)
    admin_token = admin_token or secrets.token_urlsafe(TOKEN_BYTES)
    _check(players_file, players, series, port, max_games, admin_token)
    if not loopback(host) and context is None:
        log.warning("serving on %s without --tls-cert/--tls-key: the players' tokens and "
                    "games cross the network in the clear", host)
    server = Server(players, series, admin_token, max_games, verbose)
    app = web.make_app(server.room_of, server.rooms,
                       web.origin_check(host, port, "https" if context else "http"),
                       server.routes())
    app.cleanup_ctx.append(server.running)
    url = base_url(host, port, context is not None)

    def announce(_: str) -> None:
        print(f"clickswarm serve: {url}/?token=TOKEN for {len(players)} player(s) "
              f"({', '.join(players)}): {series.games} game(s) of {','.join(series.configs)}"
              f" each, at most {max_games} at once", flush=True)
        print(f"clickswarm serve: admin page {url}/admin?token={admin_token}", flush=True)

    asyncio.run(web.run_app(app, host, port, None, announce, context, access_log=False))
    print("clickswarm serve: stopped; every game's processes stopped", flush=True)
    return 0


def _check(players_file: Path, players: dict[str, str], series: Series, port: int,
           max_games: int, admin_token: str) -> None:
    """Everything the server is given, checked before it serves: one line for what is
    wrong."""
    if not players:
        raise ValueError(f"players file {players_file}: no [players.NAME] table (add one: "
                         f"clickswarm serve --players {players_file} --invite NAME)")
    check(series.study(next(iter(players))), series.speed)
    if series.assist is not None:  # each player's trees travel on the bus: their paths' length
        longest = max(players, key=len)
        check(series.study(longest), series.speed)
    if not 0 < port < 65536:
        raise ValueError(f"--port {port}: expected 1-65535")
    if max_games < 1:
        raise ValueError(f"--max-games {max_games}: expected at least 1")
    if admin_token in players.values():
        raise ValueError("--admin-token: a player's token; the admin needs one of their own")


def default_max_games() -> int:
    """One game per two cores: a game's world, agents and recorder, and its browser."""
    return max(1, (os.cpu_count() or 2) // 2)


def _serve_command(args: argparse.Namespace) -> int:
    if args.invite:
        token = invite(args.players, args.invite)
        url = base_url(args.host, args.port, args.tls_cert is not None)
        print(f"{url}/?token={token}")
        return 0
    series = Series(args.games, tuple(c.strip() for c in args.configs.split(",")),
                    args.speed, args.max_sim_time, args.out, args.assist)
    return main(args.players, series, args.port, args.host, args.max_games, args.admin_token,
                (args.tls_cert, args.tls_key), args.verbose)


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "serve", """
            one web server for many players' studies at once

            Serve the console to every player of a players file at once: each opens
            /?token=TOKEN and plays a study's series (start button per game), recorded to
            OUT/PLAYER/<config>-<k>.rrd and mined into OUT/PLAYER/report.md at the end. At
            most --max-games games run at once, the other players wait in a queue. Requests
            without a player's token get 403; /admin?token=ADMIN shows the games, the queue
            and the reports. --invite NAME adds a player and prints their link.""",
        examples=["clickswarm serve --players players.toml --invite alice",
                  "clickswarm serve --players players.toml --port 8080 --games 4 --assist",
                  "clickswarm serve --players players.toml --host 0.0.0.0 "
                  "--tls-cert cert.pem --tls-key key.pem"],
        func=_serve_command)
    p.add_argument("--players", type=Path, required=True, metavar="FILE.toml",
                   help="the players: a [players.NAME] table each, with token = \"...\"")
    p.add_argument("--invite", metavar="NAME",
                   help="add player NAME with a fresh token to the players file, print their "
                   "link and exit")
    p.add_argument("--port", type=int, default=8080, help="the server's port")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve on; beyond loopback, give --tls-cert and --tls-key")
    p.add_argument("--games", type=int, default=GAMES, metavar="N",
                   help="number of games per player")
    p.add_argument("--configs", default="A,C,D", metavar="CONFIG[,CONFIG...]",
                   help="configurations, played in turn")
    p.add_argument("--speed", type=float, default=1.0, metavar="S",
                   help="sim seconds per wall second")
    p.add_argument("--max-sim-time", type=float, default=600.0, metavar="S",
                   help="end a game at this sim time, s")
    p.add_argument("--max-games", type=int, default=None, metavar="N",
                   help=f"games at once; the other players wait (default: one per two "
                   f"cores, {default_max_games()} here)")
    p.add_argument("--out", type=Path, default=Path("study"), metavar="DIR",
                   help="study folder; each player's games go to OUT/PLAYER/")
    add_assist_argument(p)
    p.add_argument("--admin-token", metavar="TOKEN",
                   help="the admin page's token (default: a fresh one, printed at start)")
    p.add_argument("--tls-cert", metavar="FILE", help="serve HTTPS: the certificate (PEM)")
    p.add_argument("--tls-key", metavar="FILE", help="the certificate's private key (PEM)")
