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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from swarm import bus, commandline, policies, ros2
from swarm import options as opts
from swarm.agent import AgentOptions
from swarm.arena import load_game
from swarm.localhost import (
    die_with_parent,
    fork_server,
    free_port,
    http_ok,
    name_process,
    port_problem,
    wait_for,
    wait_port,
)
from swarm.options import add_arguments, argv_of, derive, opt, shared
from swarm.ros2_robot import RobotOptions
from swarm.world import STARTUP_TIMEOUT_S, WorldOptions, format_summary
from swarm_launch import CHILDREN
from swarm_launch import team as team_file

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
    """Entry point of every child: die with the parent, then run its subcommand (one of
    :data:`swarm_launch.CHILDREN`); on an error exit, leave the last line it wrote to
    stderr in the file ``last_line`` for the launcher. Without ``stdout`` what it prints
    there is dropped (the world's summary: the launcher prints its own)."""
    die_with_parent()
    name_process(mp.current_process().name)  # "agent-r1": ps and top tell them apart
    if not stdout:
        sys.stdout = open(os.devnull, "w")  # the process's own, until it ends

    err = _LastLine(sys.stderr)
    sys.stderr = err  # type: ignore[assignment]
    code: int | str | None = 1
    try:
        code = commandline.main(argv, list(CHILDREN.values()), CHILDREN)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    except BaseException:
        traceback.print_exc()
    finally:
        if code not in (0, None) and last_line:
            Path(last_line).write_text(err.last)
    sys.exit(code)


ERROR_PREFIX = re.compile(r"^clickswarm [\w-]+: error: ")
VIEWERS = ("spawn", "web")  # --viewer's words; any other is a viewer's URL
RECORDER_FINISH_S = 120.0  # a recorder's time to build its file once the game is over


# what a game's children import, once for all of them (fork_server)
PRELOAD = ("swarm_launch.launch", "swarm.world", "swarm.agent", "swarm.recording.recorder")


@dataclass
class Children:
    """The processes of one game, forked by a fork server and stopped by pid; each leaves
    its last stderr line in ``folder`` (if given) when it exits with an error."""

    folder: Path | None = None
    procs: list[tuple[str, str, Any]] = field(default_factory=list)

    def start(self, role: str, ident: str, argv: list[str]) -> Any:
        proc = fork_server(PRELOAD).Process(
            target=_child, args=(argv, self._last_line(role, ident), role != "world"),
            name=role if ident == role else f"{role}-{ident}",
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
        processes, the router last. A recorder is given ``RECORDER_FINISH_S``: it builds
        the recording from its journal once the game is over."""
        agents = [p for p in self.procs if p[0] == "agent"]
        routers = [p for p in self.procs if p[0] == "router"]
        others = [p for p in self.procs if p[0] not in ("agent", "router")]
        for group in (agents, others, routers):
            for _, _, proc in group:
                if proc.is_alive():
                    proc.terminate()
            start = time.monotonic()
            for role, _, proc in group:
                wait_s = RECORDER_FINISH_S if role == "recorder" else timeout_s
                proc.join(max(0.0, start + wait_s - time.monotonic()))
                if proc.is_alive():
                    proc.kill()
                    proc.join(1.0)


@dataclass(frozen=True)
class PlayOptions:
    """One game as ``play`` runs it: each field is a ``play`` flag of the same name (and
    a key of a team file, :mod:`swarm_launch.team`); the defaults here are the only ones, and
    the world's, agents' and stand-ins' options are made from them (:func:`derive`)."""

    config: str = shared(opts.CONFIG)
    robots: int | None = shared(opts.ROBOTS)
    policy: str = opt("none", "every robot's policy (none, fixed, ttc, orca, "
                      "mined:FILE[@toggle], with parameters fixed:range_cm=25) or one per "
                      "robot, r1=mined:FILE,*=fixed (*: every robot not named; without it, "
                      "none)", metavar="POLICY|ROBOT=POLICY,...")
    seed: int = shared(opts.SEED)
    mode: str = shared(opts.MODE, default="", help="lockstep (reproducible, as fast as it goes; "
                       "the default) or realtime (wall time; the default with --operator web "
                       "or a ROS 2 robot)")
    max_sim_time_s: float = shared(opts.MAX_SIM_TIME)
    dt_s: float = shared(opts.DT)
    speed: float = shared(opts.SPEED)
    lookahead: int = shared(opts.LOOKAHEAD)
    session: str = opt("default", "session name on the bus: keys under clickswarm/<session>/")
    connect: str | None = None  # an endpoint: join that router instead of starting one
    zenoh_config: str | None = None  # every child's --zenoh-config (the world's too)
    listen: str | None = opt(None, "the game's own bus listens here (e.g. tcp/0.0.0.0:7447, "
                             "for robots on other hosts) instead of a free loopback port",
                             metavar="ENDPOINT")
    record: str | None = opt(None, "record the game with rerun", metavar="FILE.rrd")
    viewer: str | None = opt(None, "also stream the game to a rerun viewer: spawn one, serve "
                             "rerun's web viewer on 127.0.0.1 (web: prints its URL, serves "
                             "until Ctrl-C), or a URL such as "
                             "rerun+http://127.0.0.1:9876/proxy; without --record the game "
                             "is recorded to a temporary file", metavar="spawn|web|URL")
    tracker: str | None = opt(None, "steer by the camera tracker's poses: synthetic, "
                              "video:PATH or device:N", metavar="SOURCE")
    tracker_grid: str | None = opt(None, "the tracker's camera grid (clickswarm tracker "
                                   "calibrate writes one; default: built in)", metavar="FILE")
    tracker_scale: float = opt(0.5, "tracker frame scale for synthetic frames, 0.2..1 (0.5: "
                               "640x360 px)", metavar="SCALE")
    operator: str | None = opt(None, "a web console a person plays in, or a scripted player",
                               metavar="web|scripted:PERSONA")
    port: int = opt(8080, "web console port", metavar="PORT")
    mined: str | None = opt(None, "policy file for the console's m key", metavar="FILE")
    drive: str = opt("sim", "sim bodies, or a stand-in ROS 2 base per robot (clickswarm "
                     "ros2-robot, namespace /<id>) driven over the ROS 2 wire; a team file's "
                     "robots with drive = \"ros2:NS\" are real bases and get no stand-in",
                     choices=("sim", "ros2"))
    ros2_wire: str = opt("rmw_zenoh", "with --drive ros2: ROS 2 on zenoh, rmw_zenoh's keys or "
                         "zenoh-bridge-ros2dds's", choices=ros2.WIRES)
    ros2_domain: int | None = opt(None, "with --drive ros2: ROS domain id (default: "
                                  "ROS_DOMAIN_ID, else 0)", metavar="ID")
    # the agent flags of the robots a team file names (the others: simulated, or stand-ins)
    agents: Mapping[str, team_file.Robot] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.mode:
            object.__setattr__(self, "mode", "realtime" if self.ros2() or self.console()
                               else "lockstep")

    def console(self) -> bool:
        """A person plays in the web console: on wall time."""
        return self.operator == "web"

    def real_robots(self) -> list[str]:
        """The robots the team file drives on a ROS 2 base of its own (no stand-in)."""
        return [r for r, a in self.agents.items() if a.drive.startswith("ros2:")]

    def ros2(self) -> bool:
        """Some robot is a ROS 2 base (a stand-in, or a real one of the team file)."""
        return self.drive == "ros2" or bool(self.real_robots())


def check(o: PlayOptions) -> dict[str, str]:
    """Every flag a child would check, checked before any process starts; returns the team's
    policies. ValueError names what is wrong."""
    game = load_game(o.config, o.robots)
    ids = [r.id for r in game.robots]
    team = policies.parse_team(o.policy, ids)
    team.update(check_agents(o, ids))
    for robot in ids:
        agent_of(robot, o, team[robot])
    _check_bus(o)
    world_of(o)
    _check_mode(o)
    _check_watchers(o)
    if o.drive not in ("sim", "ros2"):
        raise ValueError(f"--drive {o.drive}: expected sim or ros2")
    if o.ros2():
        _check_ros2(o)
    return team


def _check_bus(o: PlayOptions) -> None:
    bus.make_config(bus_options(o))  # a bad --connect or --zenoh-config
    if o.listen is not None:
        if o.connect:
            raise ValueError(f"--listen {o.listen} with --connect {o.connect}: the game "
                             "either has a bus of its own (--listen) or joins one (--connect)")
        bus.make_config(bus.BusOptions(listen=(o.listen,), zenoh_config=o.zenoh_config),
                        "router")


def _check_mode(o: PlayOptions) -> None:
    if o.mode == "lockstep" and o.speed != opts.SPEED[0]:
        raise ValueError(f"--speed {o.speed:g} in a lockstep game, which goes as fast as it "
                         "can: --speed is for --mode realtime")
    if o.console() and o.mode == "lockstep":
        raise ValueError("--operator web with --mode lockstep: the console is a person's, "
                         "who plays on wall time; play with --mode realtime")


def _check_watchers(o: PlayOptions) -> None:
    """The viewer, the operator, the tracker and the recording."""
    if o.viewer is not None and o.viewer not in VIEWERS and "://" not in o.viewer:
        raise ValueError(f"--viewer {o.viewer}: expected {', '.join(VIEWERS)} or a URL such as "
                         "rerun+http://127.0.0.1:9876/proxy")
    if o.viewer == "web":
        raise ValueError("viewer 'web' is served by the play command; here pass the URL "
                         "of a running viewer (swarm.webviewer.serve() gives one)")
    if o.operator == "web":
        if not 0 < o.port < 65536:
            raise ValueError(f"--port {o.port}: expected 1-65535")
        problem = port_problem(o.port)
        if problem:
            raise ValueError(f"--port {o.port}: {problem}")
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
    if o.record or o.viewer:  # without --record, a viewer's game goes to a temporary file
        from swarm.recording.recorder import check_output

        check_output(o.record or "game.rrd", o.viewer, "--record")


def _check_ros2(o: PlayOptions) -> None:
    which = "--drive ros2" if o.drive == "ros2" else \
        f"robot {', '.join(o.real_robots())} on a ROS 2 base"
    if o.mode != "realtime":
        raise ValueError(f"{which}: ROS 2 robots run on wall time; play with --mode realtime")
    if o.tracker == "synthetic":
        raise ValueError(f"{which} with --tracker synthetic: the synthetic camera draws "
                         "sim truth, which ROS 2 robots do not have; use video:PATH or "
                         "device:N")
    ros2.Wire(o.ros2_wire, o.ros2_domain)


def check_agents(o: PlayOptions, ids: list[str]) -> dict[str, str]:
    """The robots a team file names, checked as their agents will check them; returns the
    policies of those that have one of their own. ValueError names the robot's table."""
    own = {}
    for robot, flags in o.agents.items():
        try:
            if robot not in ids:
                raise ValueError(f"no such robot in game {o.config} ({', '.join(ids)})")
            if flags.policy is not None:
                own[robot] = policies.parse_team(flags.policy, [robot])[robot]
            agent_of(robot, o, own.get(robot, "none"))
        except ValueError as exc:
            raise ValueError(f"$.robots.{robot}: {exc}") from None
    return own


def world_of(o: PlayOptions, wait_for: tuple[str, ...] = (),
             summary: str | None = None) -> WorldOptions:
    """The world of the game, from the game's own options (checked as the world checks
    them); with ROS 2 robots, no truth: the referee judges the poses they steer by."""
    return derive(WorldOptions, o, wait_for=wait_for, summary=summary,
                  referee="pose" if o.ros2() else "truth")


def agent_of(robot: str, o: PlayOptions, policy: str) -> AgentOptions:
    """A robot's agent: as the team file says (its agent flags), else simulated, or
    driving its stand-in base with ``--drive ros2``; by the tracker's poses with one."""
    flags = o.agents.get(robot)
    body: dict[str, Any] = {}
    if flags is not None:
        body = {f.name: getattr(flags, f.name) for f in msgspec.structs.fields(flags)
                if f.name != "policy" and getattr(flags, f.name) is not None}
    elif o.drive == "ros2":
        body = {"drive": f"ros2:/{robot}", "ros2_wire": o.ros2_wire,
                "ros2_domain": o.ros2_domain}
    if o.tracker:
        body.setdefault("pose_source", "tracker")
    return AgentOptions(robot, config=o.config, robots=o.robots, seed=o.seed, policy=policy,
                        **body)


def own_bus(o: PlayOptions) -> tuple[str | None, str, int | None]:
    """Where the game's bus is: what the world listens on (None: it joins ``--connect``),
    the endpoint every other process connects to (loopback for a wildcard address), and
    the port to wait for (a free loopback one unless ``--listen`` names one)."""
    if o.connect:
        return None, o.connect, None
    if o.listen is None:
        port = free_port()
        return f"tcp/127.0.0.1:{port}", f"tcp/127.0.0.1:{port}", port
    proto, _, address = o.listen.partition("/")
    host, _, port_text = address.rpartition(":")
    here = "127.0.0.1" if host in ("0.0.0.0", "[::]", "") else host
    wait = here == "127.0.0.1" and proto in ("tcp", "tls") and port_text.isdigit()
    return o.listen, f"{proto}/{here}:{port_text}", int(port_text) if wait else None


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
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    with tempfile.TemporaryDirectory(prefix="clickswarm-") as tmp:
        game = _Game(o, Children(Path(tmp)), verbose)
        try:
            record = o.record or (str(Path(tmp) / "game.rrd") if o.viewer else None)
            summary_file = Path(tmp) / "summary.json"
            world = game.start_world(record, summary_file)
            game.start_watchers(record)
            pids = {robot: game.start_robot(robot, policy) for robot, policy in team.items()}
            if o.operator == "web":
                url = f"http://127.0.0.1:{o.port}/"
                wait_until(lambda: http_ok(url), game.children, f"the console at {url}")
                print(f"clickswarm: console at {url}", file=sys.stderr, flush=True)
            summary = game.wait_for_world(world, summary_file)
        finally:
            game.children.stop()
            signal.signal(signal.SIGTERM, previous)
    for robot, pid in pids.items():
        summary["robots"][robot] = {"pid": pid, **summary["robots"][robot]}
    return summary


class _Game:
    """The processes of one game ``play`` starts, each with the flags they all take."""

    def __init__(self, o: PlayOptions, children: Children, verbose: int) -> None:
        self.o, self.children = o, children
        # the children's own lines with -v (play's say what started, where the bus is)
        self.flags = ["-q"] if verbose < 1 else ["-v"] * verbose
        # the children reach a bus play made or probed: a hundred of them starting at once
        # on two cores are given as long as the world gives them to join
        self.common = ["--session", o.session, "--connect-timeout", f"{STARTUP_TIMEOUT_S:g}",
                       *(["--zenoh-config", o.zenoh_config] if o.zenoh_config else [])]
        # a game with a bus of its own: the world is its router, so a tick goes from the
        # world straight to each agent and its state straight back (two hops, not four
        # through a router process in between)
        self.listen, self.endpoint, self.port = own_bus(o)
        self.game_args = ["--config", o.config] + (["--robots", str(o.robots)]
                                                   if o.robots else [])

    def start(self, role: str, ident: str, argv: list[str], bus: list[str] | None = None
              ) -> Any:
        """A child on the game's bus: ``clickswarm [-q] ARGV --connect ENDPOINT ...`` (or
        ``bus`` in place of ``--connect ENDPOINT``)."""
        where = ["--connect", self.endpoint] if bus is None else bus
        return self.children.start(role, ident, [*self.flags, *argv, *where, *self.common])

    def start_world(self, record: str | None, summary_file: Path) -> Any:
        """The world (the bus's router, unless the game joins one), once it listens; it
        waits for the recorder, the tracker and a scripted operator, if there are."""
        o = self.o
        wait_for = (["recorder"] if record else []) + (["tracker"] if o.tracker else []) + \
            ([f"operator:scripted-{o.operator.removeprefix('scripted:')}"]
             if o.operator not in (None, "web") else [])
        argv = ["world", *argv_of(world_of(o, tuple(wait_for), str(summary_file)))]
        world = self.start("world", "world", argv,
                           None if self.listen is None else ["--listen", self.listen])
        if self.port is not None:
            wait_port(self.port)
        print(listen_in(self.endpoint, o.session, o.zenoh_config), file=sys.stderr, flush=True)
        return world

    def start_watchers(self, record: str | None) -> None:
        """The recorder, the tracker and the operator the game has."""
        o = self.o
        if record:
            self.start("recorder", "recorder", ["record", "--out", record, "--config",
                                                o.config, *(["--viewer", o.viewer]
                                                            if o.viewer else [])])
        if o.tracker:
            self.start("tracker", "tracker", [
                "tracker", "--source", o.tracker, "--config", o.config, "--seed", str(o.seed),
                "--scale", str(o.tracker_scale),
                *(["--grid", o.tracker_grid] if o.tracker_grid else [])])
        if o.operator == "web":
            self.start("operator", "web", ["operator", "--port", str(o.port), *self.game_args,
                                           *(["--mined", o.mined] if o.mined else [])])
        elif o.operator is not None:
            persona = o.operator.removeprefix("scripted:")
            self.start("operator", f"scripted-{persona}", [
                "operator", "--scripted", persona, "--seed", str(o.seed), *self.game_args])

    def start_robot(self, robot: str, policy: str) -> int:
        """A robot's agent (and its stand-in ROS 2 base, with ``--drive ros2``); its pid."""
        o = self.o
        if o.drive == "ros2" and robot not in o.agents:
            self.start("ros2-robot", robot, ["ros2-robot", *argv_of(
                derive(RobotOptions, o, namespace=f"/{robot}", robot=robot))])
        return int(self.start("agent", robot, ["agent", *argv_of(
            agent_of(robot, o, policy))]).pid)

    def wait_for_world(self, world: Any, summary_file: Path) -> dict[str, Any]:
        """The world's summary once it ends; a child that crashed first is a RuntimeError."""
        while world.exitcode is None:
            crash = self.children.crashed()
            if crash is not None:
                raise RuntimeError(crash)
            world.join(0.05)
        if world.exitcode != 0 or not summary_file.exists():
            raise RuntimeError(self.children.crashed() or
                               f"world exited with status {world.exitcode}")
        return dict(json.loads(summary_file.read_text()))


def wait_until(ready: Callable[[], object], children: Children, what: str,
               timeout_s: float = 30.0) -> None:
    """Poll ``ready()`` until it holds; a crashed child or the time-out is a RuntimeError."""
    def no_crash() -> None:
        crash = children.crashed()
        if crash is not None:
            raise RuntimeError(crash)

    try:
        wait_for(ready, timeout_s, f"{what} did not answer", 0.05, no_crash)
    except TimeoutError as exc:
        raise RuntimeError(str(exc)) from None  # play's callers expect RuntimeError


def comparable(summary: dict[str, Any]) -> dict[str, Any]:
    """A summary without what differs between two plays of one game (wall time, realtime
    factor, pids): equal for the same game."""
    s = json.loads(json.dumps(summary))  # a copy of its own: callers may edit it further
    for key in ("wall_time_s", "realtime_factor"):
        s.pop(key)
    for robot in s["robots"].values():
        robot.pop("pid")
    return s


FIELDS = {f.name for f in dataclasses.fields(PlayOptions)}


def options_of(args: argparse.Namespace) -> PlayOptions:
    """The game the command line asks for: the team file's keys (``--team``), then the
    flags given on the command line over them, then :class:`PlayOptions`' defaults."""
    team = getattr(args, "team", None)
    given = {k: v for k, v in vars(args).items() if k in FIELDS}
    keys = {**team_options(team_file.load(team)), **given} if team else given
    options = PlayOptions(**keys)
    if team:
        try:
            check_agents(options, [r.id for r in load_game(options.config,
                                                           options.robots).robots])
        except ValueError as exc:
            raise ValueError(f"team file {team}: {exc}") from None
    if options.console() and "mode" not in keys:
        log.info("--operator web plays in realtime (the console is a person's): --mode realtime")
    return options


def team_options(t: team_file.Team) -> dict[str, Any]:
    """A team file as :class:`PlayOptions` fields (the keys it gives)."""
    keys: dict[str, Any] = {
        "config": t.config, "robots": t.team_size, "policy": t.policy, "mode": t.mode,
        "seed": t.seed, "speed": t.speed, "max_sim_time_s": t.max_sim_time,
        "connect": t.bus.connect, "listen": t.bus.listen, "zenoh_config": t.bus.zenoh_config,
        "session": t.bus.session, "agents": t.robots}
    if t.tracker is not None:
        keys.update(tracker=t.tracker.source, tracker_grid=t.tracker.grid,
                    tracker_scale=t.tracker.scale)
    if t.recorder is not None:
        keys.update(record=t.recorder.out, viewer=t.recorder.viewer)
    if t.operator is not None:
        keys.update(operator=t.operator.kind, port=t.operator.port, mined=t.operator.mined)
    return {k: v for k, v in keys.items() if v is not None}


def _play_command(args: argparse.Namespace) -> int:
    options = options_of(args)
    if options.viewer == "web":
        return _play_with_web_viewer(args, options)
    return _play_and_print(args, options)


def _play_and_print(args: argparse.Namespace, options: PlayOptions) -> int:
    try:
        summary = play(options, args.verbose - args.quiet)
    except KeyboardInterrupt:
        print("clickswarm play: interrupted; every process stopped", file=sys.stderr)
        return 130
    except (RuntimeError, TimeoutError) as exc:
        print(f"clickswarm play: error: {exc}; every process stopped", file=sys.stderr)
        return 1
    print(format_summary(summary))
    if getattr(args, "json", False):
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
    """``play``'s flags carry no defaults of their own (:class:`PlayOptions` has them): a
    flag not given is not in the parsed arguments, so a team file's key stands unless
    the command line gives the flag."""
    p = commandline.add_command(
        sub, "play", """
            run one game: router, world and one process per robot

            Start one game as separate processes, as ros2 launch does: the world (the game's
            zenoh router too), one agent per robot and, if asked, the tracker, an operator and
            the recorder. Every flag is checked before any process starts; then play says where
            the bus is, waits for the game to end, prints the summary and stops every process
            (also on Ctrl-C, or when one crashes). A team file (--team) gives the game, the bus
            and which robot is which; flags given override its keys.""",
        examples=["clickswarm play --config A --policy 'r1=mined:policy.json,*=fixed'",
                  "clickswarm play --config intersect --operator web --record game.rrd"],
        func=_play_command, argument_default=argparse.SUPPRESS)
    p.add_argument("--team", metavar="FILE.toml", help="a team file: the game, the bus and "
                   "which robot is which (examples/); flags given here override its keys")
    add_arguments(p, PlayOptions, defaults=False)
    add_join_arguments(p, "a bus of its own, the world its router", "--router")
    p.add_argument("--json", action="store_true", help="end with the summary as one JSON line")
