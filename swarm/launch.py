"""``clickswarm play``: start a whole game as separate processes, like ``ros2 launch``.

It checks every flag first (:func:`check`: a child's own checks would only fail
after processes started), starts the world, which is also the game's zenoh
router, on a free loopback port (or joins ``--connect``, once a session of its own
got in: a router that refuses it is one line, not a child's crash; every child gets
``--zenoh-config``), prints where the bus is
and how to listen in, then one agent process per robot (and, on request, the
tracker, an operator and the recorder), each with the
``spawn`` start method, logs one line per process it starts (the console's URL
once it serves the page), waits for the world to end the game, prints the
summary and stops every child by its pid: on the game's end, on Ctrl-C, and
when any child crashes, saying what the child said last. Children also die with
the launcher (``PR_SET_PDEATHSIG``), so none is left behind even if it is killed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import multiprocessing as mp
import os
import re
import shlex
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm import bus, policies, ros2
from swarm.arena import load_game
from swarm.host import die_with_parent, free_port, http_ok, port_free, wait_port
from swarm.world import LOOKAHEAD_TICKS, format_summary

log = logging.getLogger(__name__)

class _LastLine:
    """The child's stderr, remembering its last non-blank line."""

    def __init__(self, stream: Any) -> None:
        self.stream, self.last = stream, ""

    def write(self, text: str) -> int:
        lines = [ln for ln in text.splitlines() if ln.strip()]
        if lines:
            self.last = lines[-1]
        return int(self.stream.write(text))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


def _child(argv: list[str], last_line: str | None = None, stdout: bool = True) -> None:
    """Entry point of every child: die with the parent, then run the CLI; on an error exit,
    leave the last line it wrote to stderr in the file ``last_line`` for the launcher.
    Without ``stdout`` what it prints there is dropped (the world's summary: the
    launcher prints its own)."""
    die_with_parent()
    from swarm import cli

    if not stdout:
        sys.stdout = open(os.devnull, "w")  # the process's own, until it ends

    err = _LastLine(sys.stderr)
    sys.stderr = err  # type: ignore[assignment]
    code: int | str | None = 1
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    except BaseException:
        traceback.print_exc()
    finally:
        if code not in (0, None) and last_line:
            Path(last_line).write_text(err.last)
    sys.exit(code)


ERROR_PREFIX = re.compile(r"^clickswarm [\w-]+: error: ")


@dataclass
class Children:
    """The processes of one game, started with ``spawn`` and stopped by pid; each leaves its
    last stderr line in ``folder`` (if given) when it exits with an error."""

    folder: Path | None = None
    procs: list[tuple[str, str, Any]] = field(default_factory=list)

    def start(self, role: str, ident: str, argv: list[str]) -> Any:
        proc = mp.get_context("spawn").Process(
            target=_child, args=(argv, self._last_line(role, ident), role != "world"),
            name=f"{role}-{ident}",
            daemon=False)
        proc.start()
        self.procs.append((role, ident, proc))
        print(f"clickswarm: started {role} {ident} pid {proc.pid}", file=sys.stderr, flush=True)
        return proc

    def crashed(self) -> str | None:
        """What happened to a child the game cannot go on without that has exited with an
        error: not an agent (a lost robot is the world's business), unless it stopped on
        bad input (status 2), before it could join."""
        for role, ident, proc in self.procs:
            code = proc.exitcode
            if code not in (None, 0) and (role != "agent" or code == 2):
                name = role if ident == role else f"{role} {ident}"
                last = self._last_line(role, ident)
                said = ERROR_PREFIX.sub("", Path(last).read_text().strip()) \
                    if last and Path(last).exists() else ""
                return f"{name} exited with status {code}" + (f": {said}" if said else "")
        return None

    def _last_line(self, role: str, ident: str) -> str | None:
        return str(self.folder / f"{role}-{ident}.err") if self.folder else None

    def stop(self, timeout_s: float = 3.0) -> None:
        """Agents first (a ROS 2 agent stops its robot as it exits), then the other
        processes, the router last."""
        agents = [p for p in self.procs if p[0] == "agent"]
        routers = [p for p in self.procs if p[0] == "router"]
        others = [p for p in self.procs if p[0] not in ("agent", "router")]
        for group in (agents, others, routers):
            for _, _, proc in group:
                if proc.is_alive():
                    proc.terminate()
            deadline = time.monotonic() + timeout_s
            for _, _, proc in group:
                proc.join(max(0.0, deadline - time.monotonic()))
                if proc.is_alive():
                    proc.kill()
                    proc.join(1.0)


@dataclass(frozen=True)
class PlayOptions:
    config: str = "A"
    robots: int | None = None
    policy: str = "none"
    seed: int = 0
    mode: str = "lockstep"
    max_sim_time_s: float = 600.0
    dt_s: float = 0.1
    session: str = "default"
    connect: str | None = None  # an endpoint: join that router instead of starting one
    zenoh_config: str | None = None  # every child's --zenoh-config (the world's too)
    record: str | None = None  # .rrd file
    viewer: str | None = None  # spawn or URL (without record: recorded to a temporary file)
    tracker: str | None = None  # a tracker --source, e.g. synthetic
    tracker_scale: float = 0.5
    operator: str | None = None  # web or scripted:NAME
    port: int = 8080
    mined: str | None = None  # the policy file the console's m key uses
    speed: float = 1.0  # realtime: sim seconds per wall second
    drive: str = "sim"  # sim, or ros2: a stand-in ROS 2 base per robot, driven over the wire
    ros2_wire: str = "rmw_zenoh"
    ros2_domain: int | None = None
    lookahead: int = LOOKAHEAD_TICKS  # lockstep: ticks at most in one window (world --lookahead)


def check(o: PlayOptions) -> dict[str, str]:
    """Every flag a child would check, checked before any process starts; returns the team's
    policies. ValueError names what is wrong."""
    from swarm.world import WorldOptions

    game = load_game(o.config, o.robots)
    ids = [r.id for r in game.robots]
    team = policies.parse_team(o.policy, ids)
    bus.make_config(bus_options(o))  # a bad --connect or --zenoh-config
    WorldOptions(o.config, o.robots, o.mode, o.dt_s, o.max_sim_time_s, o.seed, speed=o.speed,
                 lookahead=o.lookahead)
    if o.operator == "web":
        if not 0 < o.port < 65536:
            raise ValueError(f"--port {o.port}: expected 1-65535")
        if not port_free(o.port):
            raise ValueError(f"--port {o.port}: 127.0.0.1:{o.port} is in use")
        if o.mined:
            policies.make(f"mined:{o.mined}")
    elif o.operator is not None:
        from swarm_operator.personas import PERSONAS

        persona = o.operator.removeprefix("scripted:")
        if not o.operator.startswith("scripted:") or persona not in PERSONAS:
            raise ValueError(f"--operator {o.operator}: expected web or one of "
                             f"{', '.join(f'scripted:{p}' for p in PERSONAS)}")
    if o.tracker:
        from tracker.node import check_scale
        from tracker.sources import parse_source

        parse_source(o.tracker, "--tracker")
        check_scale(o.tracker_scale, "--tracker-scale")
    if o.viewer == "web":
        raise ValueError("viewer 'web' is served by the play command; here pass the URL "
                         "of a running viewer (swarm.webviewer.serve() gives one)")
    if o.record or o.viewer:  # without --record, a viewer's game goes to a temporary file
        from swarm.recording.recorder import check_output

        check_output(o.record or "game.rrd", o.viewer, "--record")
    if o.drive not in ("sim", "ros2"):
        raise ValueError(f"--drive {o.drive}: expected sim or ros2")
    if o.drive == "ros2":
        if o.mode != "realtime":
            raise ValueError("--drive ros2: ROS 2 robots run on wall time; play with "
                             "--mode realtime")
        if o.tracker == "synthetic":
            raise ValueError("--drive ros2 --tracker synthetic: the synthetic camera draws "
                             "sim truth, which ROS 2 robots do not have; use video:PATH or "
                             "device:N")
        ros2.Wire(o.ros2_wire, o.ros2_domain)
    return team


def bus_options(o: PlayOptions) -> bus.BusOptions:
    """The bus every child of the game connects to (``--connect`` if given)."""
    return bus.BusOptions(connect=(o.connect,) if o.connect else (),
                          zenoh_config=o.zenoh_config, session=o.session)


def listen_in(endpoint: str, session: str, zenoh_config: str | None = None) -> str:
    """The line that says where the game's bus is and how to listen in from another shell."""
    flags = f"--connect {endpoint}" + ("" if session == "default" else f" --session {session}") \
        + ("" if zenoh_config is None else f" --zenoh-config {shlex.quote(zenoh_config)}")
    return (f"clickswarm: bus {endpoint} session {session} (listen in: clickswarm echo "
            f"'robot/*/state' {flags})")


def play(o: PlayOptions, verbose: int = 0) -> dict[str, Any]:
    """Run one game; return its summary (with each robot's pid). With ``o.connect``, a bus
    that cannot be joined (nothing answers, or the router refuses the session) is a
    ConnectionError before any child starts."""
    team = check(o)
    if o.connect:
        bus.probe_session(bus_options(o))
    ros2_flags = [] if o.drive != "ros2" else ["--ros2-wire", o.ros2_wire] + \
        (["--ros2-domain", str(o.ros2_domain)] if o.ros2_domain is not None else [])
    common = ["--session", o.session,
              *(["--zenoh-config", o.zenoh_config] if o.zenoh_config else [])]
    flags = ["-v"] * verbose
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    with tempfile.TemporaryDirectory(prefix="clickswarm-") as tmp:
        children = Children(Path(tmp))
        try:
            summary_file = Path(tmp) / "summary.json"
            record = o.record or (str(Path(tmp) / "game.rrd") if o.viewer else None)
            # a game with a bus of its own: the world is its router, so a tick goes from
            # the world straight to each agent and its state straight back (two hops,
            # not four through a router process in between)
            port = free_port() if o.connect is None else None
            endpoint = o.connect or f"tcp/127.0.0.1:{port}"
            connect = ["--connect", endpoint, *common]
            game_args = ["--config", o.config] + (["--robots", str(o.robots)] if o.robots else [])
            wait_for = (["recorder"] if record else []) + (["tracker"] if o.tracker else []) + \
                ([f"operator:scripted-{o.operator.removeprefix('scripted:')}"]
                 if o.operator not in (None, "web") else [])
            world = children.start("world", "world", [
                *flags, "world", *game_args, "--mode", o.mode, "--seed", str(o.seed),
                "--dt", str(o.dt_s), "--max-sim-time", str(o.max_sim_time_s),
                "--summary", str(summary_file), "--speed", str(o.speed),
                "--lookahead", str(o.lookahead),
                *(connect if port is None else ["--listen", endpoint, *common]),
                *(f"--wait-for={w}" for w in wait_for),
                *(["--referee", "pose"] if o.drive == "ros2" else [])])
            if port is not None:
                wait_port(port)
            print(listen_in(endpoint, o.session, o.zenoh_config), file=sys.stderr, flush=True)
            if record:
                children.start("recorder", "recorder", [
                    *flags, "record", "--out", record, "--config", o.config, *connect,
                    *(["--viewer", o.viewer] if o.viewer else [])])
            if o.tracker:
                children.start("tracker", "tracker", [
                    *flags, "tracker", "--source", o.tracker, "--config", o.config,
                    "--seed", str(o.seed), "--scale", str(o.tracker_scale), *connect])
            if o.operator == "web":
                children.start("operator", "web", [
                    *flags, "operator", "--port", str(o.port), *game_args,
                    *(["--mined", o.mined] if o.mined else []), *connect])
            elif o.operator is not None:
                persona = o.operator.removeprefix("scripted:")
                children.start("operator", f"scripted-{persona}", [
                    *flags, "operator", "--scripted", persona, "--seed", str(o.seed),
                    *game_args, *connect])
            pids = {}
            pose_source = ["--pose-source", "tracker"] if o.tracker else []
            for robot in team:
                drive: list[str] = []
                if o.drive == "ros2":
                    children.start("ros2-robot", robot, [
                        *flags, "ros2-robot", "--namespace", f"/{robot}", *game_args,
                        "--robot", robot, "--speed", str(o.speed), *ros2_flags, *connect])
                    drive = ["--drive", f"ros2:/{robot}", *ros2_flags]
                pids[robot] = children.start("agent", robot, [
                    *flags, "agent", "--id", robot, *game_args, "--policy", team[robot],
                    "--seed", str(o.seed), *pose_source, *drive, *connect]).pid
            if o.operator == "web":
                url = f"http://127.0.0.1:{o.port}/"
                wait_until(lambda: http_ok(url), children, f"the console at {url}")
                print(f"clickswarm: console at {url}", file=sys.stderr, flush=True)
            while world.exitcode is None:
                crash = children.crashed()
                if crash is not None:
                    raise RuntimeError(crash)
                world.join(0.05)
            if world.exitcode != 0 or not summary_file.exists():
                raise RuntimeError(children.crashed() or
                                   f"world exited with status {world.exitcode}")
            summary = json.loads(summary_file.read_text())
        finally:
            children.stop()
            signal.signal(signal.SIGTERM, previous)
    for robot, pid in pids.items():
        summary["robots"][robot] = {"pid": pid, **summary["robots"][robot]}
    return summary


def wait_until(ready: Any, children: Children, what: str, timeout_s: float = 30.0) -> None:
    """Poll ``ready()`` until it holds; a crashed child or the time-out is a RuntimeError."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        crash = children.crashed()
        if crash is not None:
            raise RuntimeError(crash)
        if time.monotonic() > deadline:
            raise RuntimeError(f"{what} did not answer within {timeout_s:.0f} s")
        time.sleep(0.05)


def comparable(summary: dict[str, Any]) -> dict[str, Any]:
    """A summary without what differs between two plays of one game (wall time, realtime
    factor, pids): equal for the same game."""
    s = json.loads(json.dumps(summary))  # a copy of its own: callers may edit it further
    for key in ("wall_time_s", "realtime_factor"):
        s.pop(key)
    for robot in s["robots"].values():
        robot.pop("pid")
    return s


def _play_command(args: argparse.Namespace) -> int:
    mode = args.mode or ("realtime" if args.drive == "ros2" else "lockstep")
    options = PlayOptions(
        config=args.config, robots=args.robots, policy=args.policy, seed=args.seed, mode=mode,
        max_sim_time_s=args.max_sim_time, dt_s=args.dt, session=args.session,
        connect=args.connect, zenoh_config=args.zenoh_config, record=args.record,
        viewer=args.viewer, tracker=args.tracker, tracker_scale=args.tracker_scale,
        operator=args.operator, port=args.port, mined=args.mined, speed=args.speed,
        drive=args.drive, ros2_wire=args.ros2_wire, ros2_domain=args.ros2_domain,
        lookahead=args.lookahead)
    if options.viewer == "web":
        return _play_with_web_viewer(args, options)
    return _play_and_print(args, options)


def _play_and_print(args: argparse.Namespace, options: PlayOptions) -> int:
    try:
        summary = play(options, args.verbose)
    except KeyboardInterrupt:
        print("clickswarm play: interrupted; every process stopped", file=sys.stderr)
        return 130
    except (RuntimeError, TimeoutError) as exc:
        print(f"clickswarm play: error: {exc}; every process stopped", file=sys.stderr)
        return 1
    print(format_summary(summary))
    if args.json:
        print(json.dumps(summary))
    return 0


def _play_with_web_viewer(args: argparse.Namespace, options: PlayOptions) -> int:
    """Serve rerun's web viewer, stream the game to it, and keep serving until Ctrl-C:
    a lockstep game is often over before a browser gets there."""
    from swarm import webviewer

    with webviewer.serve() as viewer:
        print(f"clickswarm: web viewer at {viewer.url}", file=sys.stderr, flush=True)
        status = _play_and_print(args, dataclasses.replace(options, viewer=viewer.grpc_url))
        if status == 0:
            sys.stdout.flush()
            print(f"clickswarm: game over; the web viewer keeps it at {viewer.url} until "
                  "Ctrl-C", file=sys.stderr, flush=True)
            webviewer.hold(viewer)
        return status


def add_join_arguments(parser: argparse.ArgumentParser, starts: str, *aliases: str) -> None:
    """``--connect`` and ``--zenoh-config`` of a command that starts a game's processes
    (``play``, ``study``): what every one of them gets; ``starts`` names the bus the
    command starts without ``--connect``."""
    group = parser.add_argument_group("bus")
    group.add_argument("--connect", *aliases, dest="connect", metavar="ENDPOINT",
                       help=f"join the router at ENDPOINT (e.g. tcp/127.0.0.1:7447, "
                       f"tls/HOST:7447) instead of starting {starts}; every process connects "
                       "there")
    group.add_argument("--zenoh-config", metavar="FILE",
                       help="zenoh configuration (JSON5) every process opens its session "
                       "with: a client's credentials, transport/auth/usrpwd user and password, "
                       "or transport/link/tls root_ca_certificate (with enable_mtls also "
                       "connect_private_key, connect_certificate). Without --connect, the "
                       "bus started here (tcp on loopback) is opened with it too, as its "
                       "router: the file then also holds usrpwd's dictionary_file (TLS "
                       f"settings apply to tls/ endpoints only). {bus.HOSTS_SECTION}")


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help="run one game: router, world and one process per robot")
    p.add_argument("--config", default="A", help="game configuration: A, C, D, intersect, "
                   "close, or a TOML file")
    p.add_argument("--robots", type=int, help="number of robots (default: the configuration's)")
    p.add_argument("--policy", default="none",
                   help="policy for all robots (none, fixed, ttc, mined:FILE) or "
                   "r1=fixed,r2=ttc,... (others none)")
    p.add_argument("--seed", type=int, default=1, help="seed for start-pose noise")
    p.add_argument("--mode", default=None, choices=["lockstep", "realtime"],
                   help="lockstep (default; reproducible, as fast as it goes) or realtime "
                   "(default with --drive ros2)")
    p.add_argument("--max-sim-time", type=float, default=600.0, help="end the game at S sim s")
    p.add_argument("--dt", type=float, default=0.1, help="tick length in sim seconds")
    p.add_argument("--speed", type=float, default=1.0,
                   help="realtime mode: sim seconds per wall second (default 1)")
    p.add_argument("--lookahead", type=int, default=LOOKAHEAD_TICKS, metavar="TICKS",
                   help="lockstep: step robots that cannot meet up to this many ticks at once "
                   f"(default {LOOKAHEAD_TICKS}; 1: one tick at a time; the game is the same)")
    p.add_argument("--session", default="default", help="session name on the bus")
    add_join_arguments(p, "a bus of its own, the world its router", "--router")
    p.add_argument("--record", metavar="FILE.rrd", help="record the game with rerun")
    p.add_argument("--viewer", metavar="spawn|web|URL", help="also stream the game to a rerun "
                   "viewer: spawn one, serve rerun's web viewer on 127.0.0.1 (web: prints its "
                   "URL, serves until Ctrl-C), or a URL such as rerun+http://127.0.0.1:9876/proxy;"
                   " without --record the game is recorded to a temporary file")
    p.add_argument("--tracker", metavar="SOURCE", help="steer by the camera tracker's poses: "
                   "synthetic, video:PATH or device:N")
    p.add_argument("--tracker-scale", type=float, default=0.5,
                   help="tracker frame scale for synthetic frames (default 0.5)")
    p.add_argument("--operator", metavar="web|scripted:PERSONA",
                   help="a web console a person plays in, or a scripted player")
    p.add_argument("--port", type=int, default=8080, help="web console port (default 8080)")
    p.add_argument("--mined", metavar="FILE", help="policy file for the console's m key")
    p.add_argument("--drive", choices=["sim", "ros2"], default="sim",
                   help="sim bodies, or a stand-in ROS 2 base per robot (clickswarm "
                   "ros2-robot, namespace /<id>) driven over the ROS 2 wire")
    ros2.add_wire_arguments(p, "with --drive ros2: ")
    p.add_argument("--json", action="store_true", help="end with the summary as one JSON line")
    p.set_defaults(func=_play_command)
