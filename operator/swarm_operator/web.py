"""``clickswarm operator``: the web console a person plays in (the paper's Fig. 1).

An aiohttp server (loopback unless told otherwise) serves a static page and a
WebSocket bridge. Bus -> page: the arena and interest points once, then the
latest poses, states, paths, events and clock, coalesced to at most
``UPDATE_HZ`` updates a second so the page keeps up with a lockstep game.
Page -> bus: clicks and keys become Commands (``issued_by`` ``operator:web``, or
the player's name in a study, ``t_s`` the latest world tick seen, ``view_t_s``
the sim time of what the page showed), so the recorder logs them. WebSockets
from another origin get 403.

A study (``swarm_launch.study``) keeps one console up across a player's games:
``new_game`` starts the page over with the next game's arena, ``show_study``
puts the player's name and "game k of N" on it, and the page's start button
calls the study's ``on_start``. Those two run on the server's event loop
(``post`` hands them over from another thread). In an assisted study (``--assist``) the
console marks each click as a correction of the robots' policy (``corrections``): a
click on a robot the policy lets go is a pause, on one it holds a release (a resume),
each with ``Command.intervention`` and ``policy_said``, what the robot's latest state
showed the policy had decided (:func:`swarm_operator.personas.policy_said`); without,
a click is a toggle.

One server can host many consoles (``swarm_launch.serve``: one per player): a
:class:`Room` is a console with the pages that show it and its :class:`Link` to a
game's bus (a session of its own, none between games); :func:`make_app` finds a
request's room (or refuses it) and its pump runs a round of every room. The
operator and a study serve one room.
"""

from __future__ import annotations

import asyncio
import html
import json
import logging
import queue
import re
import signal
import ssl
import threading
from collections.abc import Callable, Iterable
from importlib import resources
from typing import Any
from urllib.parse import urlencode

import msgspec
from aiohttp import WSMsgType, web
from aiohttp.log import access_logger

from swarm import bus, policies
from swarm.arena import ROBOT_RADIUS_M, GameConfig, load_game
from swarm.datafile import convert, explain
from swarm.messages import (
    Command,
    DropCounter,
    Event,
    Path,
    Pose,
    Real,
    RobotState,
    Tick,
    encode,
    to_dict,
)

log = logging.getLogger(__name__)

UPDATE_HZ = 25.0
ISSUED_BY = "operator:web"
MAX_EVENTS_KEPT = 200
# a correction's pause or release not yet in the robot's state is taken as done for up
# to this long (sim s): a second click meanwhile undoes it instead of repeating it
PENDING_S = 1.0
# a link of the page to its own script or style sheet: console.js, console.css
OWN_LINK = re.compile(r'\b(href|src)="([\w-]+\.(?:css|js))"')


class PageAction(msgspec.Struct, frozen=True):
    """What the page sends (``send`` in console.js): ``click`` a robot, ``fleet`` pause or
    resume, ``policy`` by key, ``start`` (a study's button); msgspec checks the fields'
    types, :meth:`Console.command` the rest."""

    type: str | None = None
    robot: str = ""
    op: str | None = None
    key: str = ""
    view_t_s: Real | None = None  # the sim time of what the page showed


def page_action(text: str) -> PageAction:
    """A WebSocket text from the page; ValueError says what was wrong with it."""
    try:
        return msgspec.json.decode(text, type=PageAction)
    except msgspec.ValidationError as exc:
        raise ValueError(f"action: {explain(exc)}") from None
    except msgspec.DecodeError as exc:
        raise ValueError(f"action: not JSON ({exc})") from None


class Console:
    """The console's view of the game and the translation of page actions to Commands."""

    def __init__(self, game: GameConfig, keys: bus.Keys, mined: str | None = None,
                 issued_by: str = ISSUED_BY, corrections: bool = False) -> None:
        self.game, self.keys, self.mined, self.issued_by = game, keys, mined, issued_by
        self.corrections = corrections  # a click corrects the policy (an assisted study)
        self.drops = DropCounter("operator web")
        self.study: dict[str, Any] | None = None  # what the page shows of a study
        self.on_start: Callable[[], str] | None = None  # the page's start button
        self.clicks = 0  # Commands to one robot (pause/resume/toggle) in this game
        self._posted: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._due: set[str] = set()  # messages the pump sends to every page: hello, study
        self.new_game(game)

    def new_game(self, game: GameConfig) -> None:
        """Start over with another game (a study's next one): the page gets a new hello."""
        self.game = game
        self.poses: dict[str, Pose] = {}
        self.states: dict[str, RobotState] = {}
        self.paths: dict[str, Path] = {}
        self.events: list[Event] = []
        self.tick: Tick | None = None
        self.collisions = 0
        self.visited: set[str] = set()
        self.over = False
        self.clicks = 0
        self._pending: dict[str, tuple[str, float]] = {}  # robot -> (op, sent at t_s)
        self._dirty: dict[str, Any] = {}
        self._due.add("hello")

    def show_study(self, status: dict[str, Any]) -> None:
        self.study = status
        self._due.add("study")

    def post(self, action: Callable[[], None]) -> None:
        """Run ``action`` on the server's loop (thread-safe), before its next update."""
        self._posted.put(action)

    def run_posted(self) -> None:
        while not self._posted.empty():
            self._posted.get()()

    def take(self, what: str) -> bool:
        """Whether ``what`` (hello, study) is due to be sent to every page; clears it."""
        due = what in self._due
        self._due.discard(what)
        return due

    def hello(self) -> dict[str, Any]:
        arena = self.game.arena
        return {
            "type": "hello", "config": self.game.name,
            "arena": {"name": arena.name, "width_m": arena.width_m, "height_m": arena.height_m,
                      "wall_thickness_m": arena.wall_thickness_m,
                      "walls": [[w.x0, w.y0, w.x1, w.y1] for w in arena.walls],
                      "rooms": [list(r) for r in arena.rooms]},
            "robot_radius_m": ROBOT_RADIUS_M,
            "robots": [r.id for r in self.game.robots],
            "points": [{"id": p.id, "x_m": p.x_m, "y_m": p.y_m} for p in self.game.points],
            "mined": self.mined,
            "corrections": self.corrections,
            "study": self.study,
            # the policy keys and the help of "how to play" (console.js), from the registry
            "policies": [{"key": e.key, "name": e.name, "help": e.help}
                         for e in policies.entries()],
        }

    def absorb(self, key: str, payload: bytes) -> None:
        rel = self.keys.relative(key)
        cls = bus.message_type(rel)
        if cls not in (Tick, Event, Pose, RobotState, Path):
            return
        msg = self.drops.decode(cls, key, payload)
        if msg is None:
            return
        if isinstance(msg, Tick):
            self.tick = msg
            self._dirty["clock"] = True
        elif isinstance(msg, Event):
            self._event(msg)
        elif msg.robot != rel.split("/")[1]:
            self.drops.drop(key, f"robot {msg.robot!r} on another robot's key")
        elif isinstance(msg, Pose):
            if rel.endswith("/pose"):
                self.poses[msg.robot] = msg
                self._dirty.setdefault("poses", set()).add(msg.robot)
        elif isinstance(msg, RobotState):
            self.states[msg.robot] = msg
            if msg.steering_pose is not None:
                self.poses[msg.robot] = msg.steering_pose
                self._dirty.setdefault("poses", set()).add(msg.robot)
            self.visited.update(msg.visited)
            self._dirty.setdefault("states", set()).add(msg.robot)
        else:
            self.paths[msg.robot] = msg
            self._dirty.setdefault("paths", set()).add(msg.robot)

    def _event(self, event: Event) -> None:
        if event.kind == "collision":
            self.collisions += 1
        if event.kind == "game_end":
            self.over = True
        if event.kind == "goal_reached":
            point = event.detail.get("point", event.detail.get("goal"))
            if isinstance(point, str):
                self.visited.add(point)
        self.events = (self.events + [event])[-MAX_EVENTS_KEPT:]
        self._dirty.setdefault("events", []).append(event)

    def update(self, full: bool = False) -> dict[str, Any] | None:
        """The changes since the last update (or everything), or None if nothing changed."""
        dirty, self._dirty = self._dirty, {}
        if not dirty and not full:
            return None
        pick = (lambda d, name: d) if full else (lambda d, name: {
            r: v for r, v in d.items() if r in dirty.get(name, ())})
        return {
            "type": "update",
            "t_s": self.view_t_s(),
            "tick": to_dict(self.tick) if self.tick else None,
            "poses": {r: to_dict(p) for r, p in pick(self.poses, "poses").items()},
            "states": {r: to_dict(s) for r, s in pick(self.states, "states").items()},
            "paths": {r: p.waypoints for r, p in pick(self.paths, "paths").items()},
            "events": [to_dict(e) for e in (self.events if full else dirty.get("events", []))],
            "collisions": self.collisions,
            "visited": sorted(self.visited),
        }

    def view_t_s(self) -> float:
        times = [s.t_s for s in self.states.values()] + [p.t_s for p in self.poses.values()]
        return max(times, default=self.tick.t_s if self.tick else 0.0)

    def world_t_s(self) -> float:
        return self.tick.t_s if self.tick is not None else self.view_t_s()

    def robot_ids(self) -> list[str]:
        ids = [r.id for r in self.game.robots]
        return ids + sorted((set(self.states) | set(self.poses)) - set(ids))

    def command(self, action: PageAction | dict[str, Any]) -> tuple[str, Command]:
        """A page action as (bus key, Command); ValueError says what was wrong."""
        if isinstance(action, dict):
            action = convert(action, PageAction, "action")
        kind, robot, view_t_s = action.type, action.robot, action.view_t_s
        if robot and robot not in self.robot_ids():
            raise ValueError(f"robot {robot!r}: not in this game")
        if self.over:
            raise ValueError("the game is over")
        if kind == "click":
            if not robot:
                raise ValueError("click: which robot?")
            if self.corrections:
                return self._correction(robot, view_t_s)
            return self._cmd("toggle", robot, "", view_t_s)
        if kind == "fleet":
            op = action.op
            if op not in ("pause", "resume"):
                raise ValueError(f"fleet: op {op!r}, expected pause or resume")
            return self._cmd(op, "", "", view_t_s)
        if kind == "policy":
            keys = {e.key: e.name for e in policies.entries()}
            policy = keys.get(action.key.lower())
            if policy is None:
                raise ValueError(f"policy key {action.key!r}: expected one of "
                                 f"{', '.join(keys)}")
            if policy == "mined":
                if not self.mined:
                    raise ValueError("no mined policy: start the console with --mined FILE")
                policy = f"mined:{self.mined}"
            return self._cmd("set_policy", robot, policy, view_t_s)
        raise ValueError(f"action {kind!r}: expected click, fleet or policy")

    def shown_state(self, robot: str) -> RobotState | None:
        """The robot's latest state, with a correction sent since taken as done (until
        its state shows it, or ``PENDING_S`` has passed)."""
        state = self.states.get(robot)
        pending = self._pending.get(robot)
        if state is None or pending is None:
            return state
        op, since = pending
        if (state.mode == "paused") == (op == "pause") or state.t_s > since + PENDING_S:
            del self._pending[robot]
            return state
        return msgspec.structs.replace(state, mode="paused", paused_by="operator") \
            if op == "pause" else msgspec.structs.replace(state, mode="moving", paused_by="")

    def _correction(self, robot: str, view_t_s: float | None) -> tuple[str, Command]:
        """A click as a correction: pause a moving robot, release a paused one (a resume,
        which also overrides its policy's hold); a robot neither (done, idle, lost, or
        not seen yet) gets a toggle, no correction."""
        from swarm_operator.personas import policy_said

        state = self.shown_state(robot)
        if state is None or state.mode not in ("moving", "paused"):
            return self._cmd("toggle", robot, "", view_t_s)
        op = "pause" if state.mode == "moving" else "resume"
        said = policy_said(state)
        self._pending[robot] = (op, state.t_s)
        # as the scripted players' (personas.ScriptedPlayer): against what the policy said
        return self._cmd(op, robot, "", view_t_s, said,
                         (op, said) in (("pause", "go"), ("resume", "pause")))

    def _cmd(self, op: str, robot: str, policy: str, view_t_s: float | None,
             policy_said: str = "", intervention: bool = False) -> tuple[str, Command]:
        cmd = Command(op=op, issued_by=self.issued_by, t_s=self.world_t_s(),  # type: ignore[arg-type]
                      robot=robot, policy=policy, view_t_s=view_t_s,
                      intervention=intervention, policy_said=policy_said)  # type: ignore[arg-type]
        if robot and op != "set_policy" and self.tick is not None:
            self.clicks += 1
        return (self.keys.robot(robot, "cmd") if robot else self.keys.fleet_cmd), cmd


def allowed_origins(host: str, port: int, scheme: str = "http") -> set[str]:
    hosts = {host}
    if host in ("127.0.0.1", "localhost", "::1"):
        hosts |= {"127.0.0.1", "localhost", "[::1]"}
    return {f"{scheme}://{h}:{port}" for h in hosts}


def origin_check(host: str, port: int, scheme: str = "http") -> Callable[[web.Request], bool]:
    """Whether a WebSocket request comes from the page this server serves at HOST:PORT
    (on a wildcard address, whatever host name the browser used for it)."""
    origins = allowed_origins(host, port, scheme)

    def same(request: web.Request) -> bool:
        origin = request.headers.get("Origin", "")
        return origin in origins or (host in ("0.0.0.0", "::") and
                                     origin == f"{scheme}://{request.host}")
    return same


class Link:
    """A console's session on a game's bus: one inbox for what the page shows, a
    publisher for each key a Command can go to (declared up front: a declaration
    mid-game can stall the router, see bus.Publishers) and the console's liveliness
    token."""

    def __init__(self, session: Any, keys: bus.Keys, robots: Iterable[str]) -> None:
        self.session = session
        self.inbox = bus.Inbox(session)
        for key in (keys.clock, keys.event, keys.robot("*", "pose"), keys.robot("*", "state"),
                    keys.robot("*", "path")):
            self.inbox.subscribe(key)
        self.token = session.liveliness().declare_token(keys.alive("operator", "web"))
        self.pubs = bus.Publishers(session, [keys.fleet_cmd,
                                             *(keys.robot(r, "cmd") for r in robots)])

    @classmethod
    def open(cls, options: bus.BusOptions, keys: bus.Keys, robots: Iterable[str]) -> Link:
        session = bus.open_session(options)
        try:
            return cls(session, keys, robots)
        except BaseException:
            session.close()
            raise

    def close(self) -> None:
        self.token.undeclare()
        self.inbox.close()
        self.session.close()


class Room:
    """One console and the pages that show it. Each round of the server's pump sends the
    pages what changed; what a page sends goes on the bus through the room's
    :class:`Link` (none while there is no game: between a served player's games)."""

    def __init__(self, console: Console, link: Link | None = None) -> None:
        self.console, self.link = console, link
        self.sockets: set[web.WebSocketResponse] = set()

    async def broadcast(self, message: dict[str, Any]) -> None:
        text = json.dumps(message)
        await asyncio.gather(*(ws.send_str(text) for ws in list(self.sockets)),
                             return_exceptions=True)

    async def round(self) -> None:
        console = self.console
        console.run_posted()
        if console.take("hello"):
            await self.broadcast(console.hello())
            await self.broadcast(console.update(full=True) or {})
        if console.take("study"):
            await self.broadcast({"type": "study", "study": console.study})
        if self.link is not None:
            for _, key, payload in self.link.inbox.drain():
                console.absorb(key, payload)
        update = console.update()
        if update is not None and self.sockets:
            await self.broadcast(update)

    async def attend(self, ws: web.WebSocketResponse) -> None:
        """A page's socket, until it closes: the game so far, then its actions."""
        self.sockets.add(ws)
        await ws.send_json(self.console.hello())
        await ws.send_json(self.console.update(full=True))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await ws.send_json(_act(self.console, self.link, msg.data))
        finally:
            self.sockets.discard(ws)


def make_app(room_of: Callable[[web.Request], Room], rooms: Callable[[], Iterable[Room]],
             same_origin: Callable[[web.Request], bool],
             routes: Iterable[web.RouteDef] = ()) -> web.Application:
    """The console's page and socket for the room ``room_of(request)`` gives (it raises
    an HTTP error for a request that has none: a served player's unknown token), and
    the pump that runs a round of every room of ``rooms()`` ``UPDATE_HZ`` times a
    second; ``routes`` go before the page's own. The page's own links carry the query
    it was asked with (a served player's token)."""
    static = resources.files("swarm_operator") / "static"

    async def page(request: web.Request) -> web.Response:
        room_of(request)
        name = request.match_info.get("name", "index.html")
        kinds = {"html": "text/html", "js": "text/javascript", "css": "text/css"}
        kind = kinds.get(name.rsplit(".", 1)[-1])
        if kind is None or "/" in name or not (static / name).is_file():
            raise web.HTTPNotFound()
        text = (static / name).read_text()
        if kind == "text/html" and request.query:
            query = html.escape(urlencode(request.query))
            text = OWN_LINK.sub(lambda m: f'{m[1]}="{m[2]}?{query}"', text)
        return web.Response(text=text, content_type=kind,
                            headers={"Cache-Control": "no-store"})

    async def socket(request: web.Request) -> web.WebSocketResponse:
        room = room_of(request)
        if not same_origin(request):
            origin = request.headers.get("Origin", "")
            log.warning("refused a WebSocket from origin %r", origin)
            raise web.HTTPForbidden(text=f"origin {origin!r} not allowed")
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        await room.attend(ws)
        return ws

    async def pump(app: web.Application) -> Any:
        async def loop() -> None:
            while True:
                for room in list(rooms()):
                    await room.round()
                await asyncio.sleep(1.0 / UPDATE_HZ)

        task = asyncio.create_task(loop())
        yield
        task.cancel()

    async def close_pages(app: web.Application) -> None:
        # on shutdown, before the server waits for the requests still open (a page's
        # socket is one until it closes); a last round first, so that what came since the
        # pump's last one (the game's end, when play stops the console after the world)
        # reaches the pages before their sockets close
        for room in list(rooms()):
            await room.round()
        await asyncio.gather(*(ws.close() for room in rooms() for ws in list(room.sockets)),
                             return_exceptions=True)

    app = web.Application()
    app.add_routes(list(routes))
    app.router.add_get("/", page)
    app.router.add_get("/ws", socket)
    app.router.add_get("/{name}", page)
    app.cleanup_ctx.append(pump)
    app.on_shutdown.append(close_pages)
    return app


def _act(console: Console, link: Link | None, text: str) -> dict[str, Any]:
    try:
        action = page_action(text)
        if action.type == "start":
            if console.on_start is None:
                raise ValueError("start: there is no study; the game starts by itself")
            return {"type": "notice", "text": console.on_start()}
        if link is None:
            raise ValueError("the game has not started")
        key, cmd = console.command(action)
    except ValueError as exc:
        return {"type": "notice", "text": str(exc)}
    link.pubs.put(key, encode(cmd))
    log.debug("web: %s %s%s at t=%.2f s", cmd.op, cmd.robot or "fleet",
              f" {cmd.policy}" if cmd.policy else "", cmd.t_s)
    return {"type": "sent", "key": console.keys.relative(key), "command": to_dict(cmd)}


def main(options: bus.BusOptions, host: str = "127.0.0.1", port: int = 8080,
         config: str = "A", robots: int | None = None, mined: str | None = None,
         stop: threading.Event | None = None) -> int:
    """Serve the console on http://HOST:PORT/ until SIGINT/SIGTERM or ``stop``."""
    game = load_game(config, robots)
    console = Console(game, bus.Keys(options.session), mined)
    return serve(options, console, host, port, stop)


def serve(options: bus.BusOptions, console: Console, host: str = "127.0.0.1",
          port: int = 8080, stop: threading.Event | None = None,
          robots: Iterable[str] = (),
          announce: Callable[[str], None] = lambda url: print(url, flush=True)) -> int:
    """Serve ``console`` on the bus until SIGINT/SIGTERM or ``stop``; ``announce`` gets the
    URL once the page is served. Commands can go to ``robots`` (default: the game's)."""
    link = Link.open(options, console.keys, robots or console.robot_ids())
    try:
        room = Room(console, link)
        app = make_app(lambda request: room, lambda: (room,), origin_check(host, port))
        asyncio.run(run_app(app, host, port, stop, announce))
    finally:
        link.close()
    return 0


async def run_app(app: web.Application, host: str, port: int, stop: threading.Event | None,
                  announce: Callable[[str], None], ssl_context: ssl.SSLContext | None = None,
                  access_log: bool = True) -> None:
    """Serve ``app`` on HOST:PORT (over TLS with ``ssl_context``) until SIGINT/SIGTERM
    (from the main thread) or ``stop``; ``announce`` gets the URL once it listens."""
    runner = web.AppRunner(app, handle_signals=False,
                           access_log=access_logger if access_log else None)
    await runner.setup()
    site = web.TCPSite(runner, host, port, ssl_context=ssl_context)
    await site.start()
    shown = f"[{host}]" if ":" in host else host
    announce(f"{'https' if ssl_context else 'http'}://{shown}:{port}/")
    done = asyncio.Event()
    loop = asyncio.get_running_loop()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, done.set)
    try:
        while not done.is_set() and not (stop is not None and stop.is_set()):
            try:
                await asyncio.wait_for(done.wait(), timeout=0.2)
            except TimeoutError:
                pass
    finally:
        await runner.cleanup()
