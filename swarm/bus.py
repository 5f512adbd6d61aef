"""The zenoh bus: session configuration, key names, and the per-process inbox.

Topology (DESIGN.md "The bus"): one ``clickswarm router`` listens, every other
process opens a ``client`` session connected to it. Multicast scouting is
always off (it sends to 224.0.0.224), endpoints are explicit, and the link lease
is short (1 s) so a hung process is seen lost quickly.
"""

from __future__ import annotations

import _thread
import argparse
import functools
import ipaddress
import json
import logging
import queue
import re
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any

import zenoh

if TYPE_CHECKING:
    from swarm.messages import Message

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 1000
ROUTER_BLOCK_CLOSE_US = 250_000
# a lost connection (a host router's to the main one, a client's to its router) is
# tried again at least this often, so a host whose cable returns rejoins within ~1 s
RECONNECT_MS = 1000
# every clickswarm message goes at this one zenoh priority: one priority keeps the
# order of the lockstep exchange (zenoh orders per priority), and a priority above
# zenoh's default (DATA) gives the game its own queue on every link, so bulk or
# foreign traffic at the default priority cannot crowd it out of the router
GAME_PRIORITY = zenoh.Priority.INTERACTIVE_HIGH
# where the README tells how to give a session credentials (user/password, TLS)
HOSTS_SECTION = "README: 'Running the processes by hand, on one or several hosts'"
NOTHING_ANSWERED = ("nothing answered there (start one with `clickswarm router`, or give the "
                    "game's bus with --connect: `play` prints it)")
# how long a refused session's endpoint is given to accept a plain TCP connection
ANSWER_TIMEOUT_S = 1.0
# batches a link may queue at that priority (zenoh's default is 2, its maximum 16):
# when a flooded consumer's socket is full, each burst of the game takes a batch,
# and a message finding no free batch within 1 ms is dropped
GAME_QUEUE_BATCHES = 16


@dataclass(frozen=True)
class BusOptions:
    """Where a process finds the bus: what every subcommand takes."""

    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    zenoh_config: str | None = None
    session: str = "default"

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> BusOptions:
        return cls(tuple(args.connect or ()), tuple(args.listen or ()), args.zenoh_config,
                   args.session)


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--connect/--listen/--zenoh-config/--session`` flags of every process."""
    group = parser.add_argument_group("bus")
    group.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help=f"zenoh endpoint to connect to (default {DEFAULT_ENDPOINT})")
    group.add_argument("--listen", action="append", metavar="ENDPOINT",
                       help="zenoh endpoint to listen on")
    group.add_argument("--zenoh-config", metavar="FILE",
                       help="zenoh configuration file (JSON5), applied before the flags")
    group.add_argument("--session", default="default",
                       help="game session name: keys live under clickswarm/<session>/")


def make_config(options: BusOptions, mode: str = "client") -> zenoh.Config:
    """A zenoh config with multicast scouting off and explicit endpoints."""
    if options.zenoh_config:
        path = FilePath(options.zenoh_config)
        if not path.is_file():
            raise ValueError(f"zenoh config {path}: no such file")
        try:
            conf = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises its own error type
            raise ValueError(f"zenoh config {path}: {_one_line(str(exc))}") from None
    else:
        conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    conf.insert_json5("transport/link/tx/keep_alive", "4")
    conf.insert_json5("transport/link/tx/queue/size/interactive_high", str(GAME_QUEUE_BATCHES))
    # zenoh's shared memory puts every payload over 3 KB (a relayed tick with many robots)
    # in a 16 MB pool made on the first one, which every receiver on the host maps and
    # keeps resident; a full pool stalls put(). A hundred robots' ticks: a relay of 100 ms
    # to 240 ms now and then, and RSS of up to 16 MB more per agent. Without it lockstep
    # games are no slower (bench/sim_speed.py, 12 and 48 robots).
    conf.insert_json5("transport/shared_memory/enabled", "false")
    conf.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": RECONNECT_MS // 4, "period_max_ms": RECONNECT_MS,
         "period_increase_factor": 2}))
    connect = list(options.connect)
    if not connect and mode == "client" and not options.zenoh_config:
        connect = [DEFAULT_ENDPOINT]
    _set_endpoints(conf, "connect", connect)
    listen = list(options.listen)
    if not listen and mode == "router" and not options.zenoh_config:
        listen = [DEFAULT_ENDPOINT]
    _set_endpoints(conf, "listen", listen)
    if mode == "router":
        # messages that cannot be dropped (declarations, liveliness) wait this long for a
        # dead link's queue before the router closes that link, instead of zenoh's 5 s
        # during which it forwards nothing to anyone (eclipse-zenoh/zenoh#1876)
        conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                          str(ROUTER_BLOCK_CLOSE_US))
    if mode == "client":
        conf.insert_json5("connect/timeout_ms", "5000")
    return conf


def _one_line(text: str) -> str:
    """A zenoh error on one line: without zenoh's source-file location, the excerpt of a
    bad JSON5 file (its position and reason kept), runs of white space."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", text.strip())
    syntax = re.search(r"-->\s*(\d+):(\d+).*?=\s*(.+)$", text, re.DOTALL)
    field = re.search(r'msg: "(.*)", location: Some\(Location \{ line: (\d+), column: (\d+)',
                      text)
    if syntax:  # pest's layout: ' --> 1:1', the offending line, '= expected ...'
        text = f"line {syntax[1]}, column {syntax[2]}: {syntax[3]}"
    elif field:  # serde's: 'JSON error: Message { msg: "...", location: Some(...) }'
        text = f"line {field[2]}, column {field[3]}: {field[1]}"
    return " ".join(text.split())


def _set_endpoints(conf: zenoh.Config, section: str, endpoints: list[str]) -> None:
    if not endpoints:
        return
    try:
        conf.insert_json5(f"{section}/endpoints", json.dumps(endpoints))
    except zenoh.ZError:
        raise ValueError(f"--{section} {' '.join(endpoints)}: expected endpoints such as "
                         f"{DEFAULT_ENDPOINT} (<protocol>/<address>:<port>)") from None


def endpoints(conf: zenoh.Config, section: str) -> list[str]:
    """The ``connect`` or ``listen`` endpoints of ``conf``, of every mode."""
    found = json.loads(conf.get_json(f"{section}/endpoints")) or []
    if isinstance(found, dict):  # per mode: {"router": [...], "peer": [...]}
        found = [e for mode in found.values() for e in mode or []]
    return [str(e) for e in found]


def _is_local(endpoint: str) -> bool:
    """``tcp/127.0.0.1:7447``, ``tls/localhost:7447``, ``tcp/[::1]:7447``, a unix socket."""
    proto, _, address = endpoint.partition("/")
    if proto.startswith("unixsock"):
        return True
    host = address.split("#", 1)[0].rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it can be reached from elsewhere
        return False


def exposure_warning(conf: zenoh.Config) -> str | None:
    """Why a router listening with ``conf`` lets anyone who reaches it read the team and
    command its robots (None when it listens on loopback only, or checks who connects:
    user/password authentication, or TLS with client certificates)."""
    exposed = [e for e in endpoints(conf, "listen") if not _is_local(e)]
    if not exposed or json.loads(conf.get_json("transport/auth/usrpwd")).get("dictionary_file"):
        return None
    tls = [e for e in exposed if e.startswith(("tls/", "quic/"))]
    if tls and len(tls) == len(exposed) and json.loads(conf.get_json("transport/link/tls")).get(
            "enable_mtls"):
        return None
    what = ("TLS without client certificates (enable_mtls) nor user/password authentication"
            if len(tls) == len(exposed) else "neither user/password authentication nor TLS")
    return (f"listening on {', '.join(exposed)} with {what}: anyone who reaches this host "
            f"can read the team's messages and command its robots ({HOSTS_SECTION})")


def set_on_signals(event: threading.Event) -> dict[int, Any]:
    """Have SIGINT and SIGTERM set ``event``; returns the handlers they had.

    Not with ``event.set()`` in the handler itself: Python runs a handler on the main
    thread between two bytecodes, which may be inside that thread's own
    ``event.wait()`` while it holds the event's lock, and ``set()`` would then wait for
    that lock forever (the process hangs on its first signal, and every later one). A
    new thread sets the event instead, once the main thread lets go of the lock."""
    def handler(*_: Any) -> None:
        try:
            _thread.start_new_thread(event.set, ())
        except RuntimeError:  # no new threads as the interpreter exits: nobody waits then
            pass

    return {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}


def stop_on_signals(stop: threading.Event | None = None) -> threading.Event:
    """An event that SIGINT and SIGTERM set (handlers go in only on the main thread,
    so a process run from a test thread keeps the test's own handlers)."""
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        set_on_signals(stop)
    return stop


def open_session(options: BusOptions, mode: str = "client") -> zenoh.Session:
    """Open a zenoh session; zenoh's own log goes to stderr when RUST_LOG is set
    (e.g. ``RUST_LOG=zenoh=info``). A router (``clickswarm router``, or the world as
    ``play`` runs it) warns when anyone who reaches it may use it (:func:`exposure_warning`)."""
    zenoh.try_init_log_from_env()
    conf = make_config(options, mode)
    warning = exposure_warning(conf) if mode == "router" else None
    if warning:
        log.warning("router: %s", warning)
    try:
        return zenoh.open(conf)
    except Exception as exc:
        why = _one_line(str(exc))
        if "Unable to connect" in why:
            why = _not_connected(endpoints(conf, "connect"), options.zenoh_config)
        where = ", ".join(endpoints(conf, "listen" if mode == "router" else "connect"))
        raise ConnectionError(f"cannot open a zenoh {mode} session ({where or 'no endpoint'}): "
                              f"{why}") from None


def _not_connected(tried: list[str], zenoh_config: str | None) -> str:
    """Why a client session could not connect to any of ``tried``. zenoh says the same
    ("Unable to connect to any of [...]. Timeout!") whether nothing listens there or a
    router answered and refused the session (user/password it does not take, a client
    without the team's CA or certificate): a router answered if a plain TCP connection
    to one of the endpoints is accepted."""
    answered = next((e for e in tried if _accepts_tcp(e)), None)
    if answered is None:
        return NOTHING_ANSWERED
    given = ("give them with --zenoh-config FILE" if zenoh_config is None else
             f"--zenoh-config {zenoh_config} does not give ones it takes")
    return (f"a router answered at {answered} but refused the session: it asks for "
            f"credentials (user/password or TLS); {given} ({HOSTS_SECTION})")


def _accepts_tcp(endpoint: str, timeout_s: float = ANSWER_TIMEOUT_S) -> bool:
    """Something accepts a TCP connection at a ``tcp/`` or ``tls/`` endpoint's host:port
    (``tcp/127.0.0.1:7447``, ``tls/localhost:7447#...``, ``tcp/[::1]:7447``)."""
    proto, _, address = endpoint.partition("/")
    if proto not in ("tcp", "tls"):
        return False
    host, _, port = re.split(r"[?#]", address, maxsplit=1)[0].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            return True
    except (OSError, ValueError):  # refused, timed out, no such host, no port
        return False


def probe_session(options: BusOptions) -> None:
    """Open a client session with ``options`` and close it: a launcher's check, before it
    starts any process, that the bus it was told to join takes its sessions (a
    ConnectionError of one line, :func:`open_session`, if not)."""
    with open_session(options):
        pass


class Keys:
    """Key expressions of one game session, all under ``clickswarm/<session>/``."""

    def __init__(self, session: str = "default") -> None:
        if not session or any(c in session for c in "/*$#?"):
            raise ValueError(f"session name {session!r}: expected a plain word")
        self.prefix = f"clickswarm/{session}"

    def __call__(self, suffix: str) -> str:
        return f"{self.prefix}/{suffix}"

    @property
    def all(self) -> str:
        return f"{self.prefix}/**"

    @property
    def clock(self) -> str:
        return self("clock")

    @property
    def event(self) -> str:
        return self("event")

    @property
    def fleet_cmd(self) -> str:
        return self("fleet/cmd")

    def robot(self, robot: str, topic: str) -> str:
        return self(f"robot/{robot}/{topic}")

    def relay(self, robot: str) -> str:
        """The world's tick for one robot, ``robot/<id>/@tick``. ``@tick`` is a zenoh
        verbatim chunk: no wildcard matches it, so a process that hears the whole session
        (``**``: the recorder, the tracker, the operators, ``clickswarm echo``) does not
        get the copies the world relays to each robot; ``robot/*/@tick`` names them."""
        return self(f"robot/{robot}/{RELAY}")

    def auction(self, topic: str) -> str:
        return self(f"auction/{topic}")

    def alive(self, role: str, ident: str = "*") -> str:
        return self(f"alive/{role}/{ident}")

    def relative(self, key: str) -> str:
        """``clickswarm/<s>/robot/r1/pose`` -> ``robot/r1/pose``."""
        return key[len(self.prefix) + 1:] if key.startswith(self.prefix + "/") else key


RELAY = "@tick"


@functools.lru_cache(maxsize=4096)  # asked once per message received: keys repeat
def message_type(relative_key: str) -> type[Message] | None:
    """The message class carried on a key (relative to the session prefix)."""
    from swarm import messages as m

    parts = relative_key.split("/")
    if parts == ["clock"]:
        return m.Tick
    if parts == ["event"]:
        return m.Event
    if parts == ["fleet", "cmd"]:
        return m.Command
    if len(parts) == 3 and parts[0] == "robot":
        by_topic: dict[str, type[Message]] = {
            "truth": m.Pose, "pose": m.Pose, "state": m.RobotState, RELAY: m.RobotTick,
            "path": m.Path,
            "cmd": m.Command, "row": m.RightOfWay}
        return by_topic.get(parts[2])
    if parts == ["tracker", "status"]:
        return m.TrackerStatus
    if parts == ["recorder", "status"]:
        return m.RecorderStatus
    if len(parts) == 3 and parts[0] == "operator" and parts[2] == "status":
        return m.OperatorStatus
    if parts[:1] == ["auction"]:
        if parts[1:] == ["announce"]:
            return m.Announce
        if parts[1:] == ["award"]:
            return m.Award
        if len(parts) == 3 and parts[1] == "bid":
            return m.Bid
    return None


class _Waker:
    """Puts an empty sample on the inbox's own wake key when a deadline passes, so a
    main thread blocked in the subscriber channel's ``recv()`` (which has no timeout)
    comes back. One thread per inbox, started at the first timed wait; it sleeps
    until the latest deadline it was given and is told only when one comes sooner."""

    def __init__(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self._cond = threading.Condition()
        self._deadline: float | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="inbox-waker", daemon=True)
        self._thread.start()

    def arm(self, deadline: float) -> None:
        with self._cond:
            sooner = self._deadline is None or deadline < self._deadline
            self._deadline = deadline
            if sooner:
                self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()

    def _run(self) -> None:
        with self._cond:
            while not self._closed:
                left = None if self._deadline is None else self._deadline - time.monotonic()
                if left is None or left > 0:
                    self._cond.wait(left)
                    continue
                self._deadline = None
                self._wake()


class Inbox:
    """One channel for every subscription of a process that hears the whole team (the
    world, the recorder, the tracker, the operators), drained by its main loop.

    Samples of two subscribers of one session can arrive in either order even
    when one publisher sent them in order (zenoh-python calls each subscriber's
    callbacks on a thread of its own). So all data comes through ONE subscriber
    on the session's prefix (order kept per source, and causally through the
    router), filtered here by the key expressions the process asked for, and all
    state lives in the main thread.

    That subscriber hands samples over in a zenoh FIFO channel that the main
    thread reads: zenoh's receiving thread runs no Python (no GIL to take, no
    callback thread), which is the per-message cost of a process that hears a
    whole team. Whether a key is wanted is remembered per key. The channel's
    ``recv()`` has no timeout, so timed waits and liveliness changes (which come
    through their own subscriber, queued in arrival order) put an empty sample on
    the inbox's wake key. Items are ``(kind, key, payload)``.
    """

    MATCH_CACHE = 4096  # keys remembered; a flood of made-up keys only empties it
    CAPACITY = 1 << 14  # samples the channel holds before zenoh's receiving thread waits

    def __init__(self, session: zenoh.Session, prefix: str = "clickswarm/**") -> None:
        self.session = session
        self._wanted: tuple[zenoh.KeyExpr, ...] = ()
        self._match: dict[str, bool] = {}
        self._handles: list[Any] = []
        self._prefix = zenoh.KeyExpr(prefix)
        root = prefix.split("/", 1)[0]
        self._wake_key = f"{root}/_inbox/{session.zid()}/{id(self):x}"
        # a publisher of its own (not session.put: a call on the session while it closes
        # fails), whose samples never leave the session
        self._wake_pub = session.declare_publisher(
            self._wake_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._events: queue.SimpleQueue[tuple[str, str, bytes]] = queue.SimpleQueue()
        self._data: zenoh.Subscriber | None = None
        self._waker: _Waker | None = None

    def subscribe(self, key_expr: str, kind: str = "data") -> None:
        if kind == "liveliness":
            def on_token(sample: zenoh.Sample) -> None:
                put = sample.kind == zenoh.SampleKind.PUT
                self._post((f"liveliness:{'put' if put else 'delete'}", str(sample.key_expr),
                            b""))

            self._channel()
            self._handles.append(self.session.liveliness().declare_subscriber(
                key_expr, on_token, history=True))
            return
        wanted = zenoh.KeyExpr(key_expr)
        if not self._prefix.includes(wanted) and "@" in key_expr:
            # a verbatim chunk (the world's relay, ``robot/*/@tick``): no wildcard of the
            # prefix matches it, so it comes on a subscriber of its own, queued as
            # liveliness is (in order for its own keys, not with the rest)
            def on_sample(sample: zenoh.Sample) -> None:
                if sample.kind == zenoh.SampleKind.PUT:
                    self._post(("data", str(sample.key_expr), sample.payload.to_bytes()))

            self._channel()
            self._handles.append(self.session.declare_subscriber(wanted, on_sample))
            return
        if not self._prefix.includes(wanted):
            raise ValueError(f"key {key_expr} is outside the inbox prefix {self._prefix}")
        self._wanted = (*self._wanted, wanted)
        self._match = {}
        self._channel()

    def _channel(self) -> zenoh.Subscriber:
        if self._data is None:
            self._data = self.session.declare_subscriber(
                self._prefix, zenoh.handlers.FifoChannel(self.CAPACITY))
            self._handles.append(self._data)
        return self._data

    def _post(self, item: tuple[str, str, bytes]) -> None:
        """An item from a subscriber of its own (liveliness, a verbatim key): queued in
        arrival order, and the main thread woken for it."""
        self._events.put(item)
        self._wake()

    def _wake(self) -> None:
        try:
            self._wake_pub.put(b"")
        except zenoh.ZError:  # the session is closing: nobody is waiting any more
            pass

    def get(self, timeout: float | None) -> tuple[str, str, bytes] | None:
        """The next item, or None once ``timeout`` seconds passed (0: do not wait)."""
        channel = self._channel()
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            sample = channel.try_recv()
            if sample is None:
                if deadline is not None:
                    if time.monotonic() >= deadline:
                        return None
                    if self._waker is None:
                        self._waker = _Waker(self._wake)
                    self._waker.arm(deadline)
                sample = channel.recv()
            key = str(sample.key_expr)
            if key == self._wake_key:
                try:
                    return self._events.get_nowait()
                except queue.Empty:
                    continue  # a deadline passed: the loop looks at the clock
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            match = self._match
            wanted = match.get(key)
            if wanted is None:
                if len(match) >= self.MATCH_CACHE:
                    match.clear()
                wanted = match[key] = any(w.intersects(sample.key_expr) for w in self._wanted)
            if wanted:
                return "data", key, sample.payload.to_bytes()

    def drain(self) -> Iterable[tuple[str, str, bytes]]:
        while (item := self.get(0)) is not None:
            yield item

    def close(self) -> None:
        """Stop the waker thread (the subscribers go with the session)."""
        if self._waker is not None:
            self._waker.close()


class Reactor:
    """Runs a process's handler on zenoh's own threads as samples come, one sample at a
    time (a lock), for a process that only reacts to few messages: an agent, which
    hears its ``robot/<id>/@tick`` and little else. There is no hand-over to a main
    thread, so a tick is answered as zenoh's raw ping-pong answers (in the callback
    that received it); the main thread only waits, and does its own periodic work
    under the same lock (:meth:`locked`).

    Each subscription keeps its own order; two do not keep one between them
    (zenoh-python calls each subscriber's callbacks on a thread of its own), so what
    must stay in order comes on one key expression (the world puts everything an
    agent steps by into its tick). ``stop`` ends the process (a signal, the handler
    when it is done, or an exception in the handler, which stops the reactor and is
    raised again by :meth:`wait` in the main thread)."""

    def __init__(self, session: zenoh.Session, handler: Callable[[str, str, bytes], None],
                 stop: threading.Event) -> None:
        self.session = session
        self._handler = handler
        self._lock = threading.Lock()
        self.stop = stop
        self._error: BaseException | None = None
        self._handles: list[Any] = []

    def subscribe(self, key_expr: str) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            with self._lock:
                if self._error is not None:
                    return
                try:
                    self._handler("data", str(sample.key_expr), sample.payload.to_bytes())
                except BaseException as exc:  # raised again in the main thread
                    self._error = exc
                    self.stop.set()

        self._handles.append(self.session.declare_subscriber(key_expr, on_sample))

    def locked(self) -> threading.Lock:
        """The lock the handler runs under, for the main thread's own work."""
        return self._lock

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds or until stopped (True); raise what the handler
        raised."""
        stopped = self.stop.wait(timeout)
        if self._error is not None:
            raise self._error
        return stopped


class Publishers:
    """Publishers declared once per key and reused.

    Every message goes at ``GAME_PRIORITY``, so the game has its own queue on
    every link: a flood at zenoh's default priority (a stray tool, a sprayer of
    garbage) fills and drops only its own queue. Congestion control is zenoh's
    DROP (the link stays reliable; only a queue still full after 1 ms drops).
    BLOCK would be lossless for a slow consumer, but one dead link then stalls
    the router for every other process until the link comes back
    (eclipse-zenoh/zenoh#1876): a cut cable froze a whole team.
    Lossless delivery to healthy consumers comes from flow control instead: in
    lockstep nobody is more than one tick ahead, and the world stays within
    0.9 s of sim time of what the recorder has on disk.

    Nothing goes back to the publishing session itself (no process reads its own
    messages, and an agent would otherwise hear every one of them again).

    Declarations are never droppable, and one that the router must forward to a
    dead link stalls it the same way, so processes declare the publishers they
    know they will need up front (``keys``), not in the middle of a game."""

    def __init__(self, session: zenoh.Session, keys: Iterable[str] = ()) -> None:
        self.session = session
        self._pubs: dict[str, zenoh.Publisher] = {}
        for key in keys:
            self._declare(key)

    def _declare(self, key: str) -> zenoh.Publisher:
        pub = self._pubs[key] = self.session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.DROP, priority=GAME_PRIORITY,
            allowed_destination=zenoh.Locality.REMOTE)
        return pub

    def put(self, key: str, payload: bytes) -> None:
        pub = self._pubs.get(key) or self._declare(key)
        pub.put(payload)


def alive_ids(session: zenoh.Session, keys: Keys, role: str, timeout: float = 1.0) -> list[str]:
    """Ids of the processes of ``role`` whose liveliness tokens are up now."""
    ids = []
    for reply in session.liveliness().get(keys.alive(role), timeout=timeout):
        if reply.ok is not None:
            ids.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return sorted(ids)

