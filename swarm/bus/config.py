"""How a process joins the zenoh bus: its options and flags, the zenoh configuration made
from them, the warning for a router anyone may use, and opening a session (with an
error of one line that says why it could not be opened).

Topology (docs/design.md "The bus"): one ``clickswarm router`` listens, every other
process opens a ``client`` session connected to it. Multicast scouting is
always off (it sends to 224.0.0.224), endpoints are explicit, and the link lease
is short (1 s) so a hung process is seen lost quickly.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import re
import socket
from dataclasses import dataclass
from pathlib import Path as FilePath

import zenoh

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
# where the guide tells how to give a session credentials (user/password, TLS)
HOSTS_SECTION = "docs/hosts.md: 'Who may use the bus'"
NOTHING_ANSWERED = ("nothing answered there (start one with `clickswarm router`, or give the "
                    "game's bus with --connect: `play` prints it)")
# how long a client session tries to reach its endpoints unless told (--connect-timeout)
CONNECT_TIMEOUT_S = 5.0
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
    # how long a client session tries its endpoints: a process ``play`` starts with a
    # hundred others, on a router that is coming up, is given longer
    connect_timeout_s: float = CONNECT_TIMEOUT_S

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> BusOptions:
        return cls(tuple(args.connect or ()), tuple(args.listen or ()), args.zenoh_config,
                   args.session, args.connect_timeout)


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--connect/--listen/--zenoh-config/--session`` flags of every process."""
    group = parser.add_argument_group("bus")
    group.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help=f"zenoh endpoint to connect to (default: {DEFAULT_ENDPOINT})")
    group.add_argument("--listen", action="append", metavar="ENDPOINT",
                       help="zenoh endpoint to listen on")
    group.add_argument("--zenoh-config", metavar="FILE",
                       help="zenoh configuration file (JSON5), applied before the flags")
    group.add_argument("--session", default="default",
                       help="game session name: keys live under clickswarm/<session>/")
    group.add_argument("--connect-timeout", type=_seconds, default=CONNECT_TIMEOUT_S,
                       metavar="S", help="how long to try to reach --connect (s)")


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected seconds > 0")
    return value


def make_config(options: BusOptions, mode: str = "client") -> zenoh.Config:
    """A zenoh config with multicast scouting off and explicit endpoints."""
    conf = _from_file(options.zenoh_config)
    _set_transport(conf, mode)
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
        conf.insert_json5("connect/timeout_ms", str(round(options.connect_timeout_s * 1000)))
    return conf


def _from_file(zenoh_config: str | None) -> zenoh.Config:
    """The ``--zenoh-config`` file's configuration (zenoh's defaults without one)."""
    if not zenoh_config:
        return zenoh.Config()
    path = FilePath(zenoh_config)
    if not path.is_file():
        raise ValueError(f"zenoh config {path}: no such file")
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises its own error type
        raise ValueError(f"zenoh config {path}: {_one_line(str(exc))}") from None


def _set_transport(conf: zenoh.Config, mode: str) -> None:
    """The mode, and what every clickswarm session's links do whatever the file says."""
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
