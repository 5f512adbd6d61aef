"""``clickswarm cmd``: an operator's commands to a running game, from a shell or a script.

``cmd pause r1``, ``cmd resume all``, ``cmd set-policy r2 ttc`` publish the
:class:`~swarm.messages.Command` the web console sends, on the same key
(``robot/<id>/cmd``; ``fleet/cmd`` for ``all``), stamped with the world time of the
game's latest clock tick (as the console stamps its commands; the miner places a
pause or resume at that tick). Then it waits for each robot's :class:`RobotState`
to show the command:

- ``pause``: ``paused_by`` is ``operator`` (a robot without a goal, done or idle,
  cannot show a pause: its state newer than the command is taken as the answer);
- ``resume``: ``paused_by`` is no longer ``operator``;
- ``set_policy``: ``policy`` is the new spec, as the agent reports the spec it was sent.

Only a state newer than the command (``t_s`` after its tick) counts. It prints one
line per robot, and exits 0 once every robot it waited for answered; 1 when the
game does not answer in time (no clock tick: no game on that bus and session; no
state showing the command) or the robot is not in the game; 2 for a bad command
line (a policy spec is checked with the policy registry before anything is sent).

The core (what to send, whether a state shows it, the line it prints) is plain
functions and :class:`Awaiting`; the bus is in :func:`main`.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import zenoh

from swarm import bus, commandline, policies
from swarm.messages import Command, DropCounter, Name, RobotId, RobotState, Tick, encode

Op = Literal["pause", "resume", "set_policy"]
OPS: dict[str, Op] = {"pause": "pause", "resume": "resume", "set-policy": "set_policy"}
FLEET = "all"
ISSUED_BY = "cli"
WAIT_S = 2.0
ROBOT_ID = re.compile(get_args(RobotId)[1].pattern)
NAME_MAX = get_args(Name)[1].max_length
PARKED = ("done", "idle")  # no goal: the agent's state shows no pause


class NoAnswer(Exception):
    """The game did not answer as the command expects: one line, exit status 1."""


@dataclass(frozen=True)
class Request:
    """What the command line asks for, checked."""

    op: Op
    target: str  # a robot id, or FLEET
    policy: str = ""
    issued_by: str = ISSUED_BY

    @property
    def fleet(self) -> bool:
        return self.target == FLEET

    @property
    def shown_as(self) -> str:
        """What a state shows when it has this command, for the lines that say so."""
        if self.op == "pause":
            return "paused_by operator"
        if self.op == "resume":
            return "paused_by no longer operator"
        return f"policy {self.policy}"


def policy_spec(spec: str) -> str:
    """``spec`` checked with the policy registry, as ``play --policy`` takes it for one
    robot (ValueError naming what was wrong); a ``mined:FILE`` file as an absolute path,
    since the agent opens it in its own working directory."""
    if policies.is_team(spec) or "," in spec:
        raise ValueError(f"policy {spec!r}: expected one policy spec (none, fixed, ttc, orca, "
                         "mined:FILE[@toggle], fixed:range_cm=25), not a team")
    policies.make(spec)
    name, _, argument = spec.partition(":")
    if name != "mined":
        return spec
    path, at, mode = argument.partition("@")
    absolute = f"mined:{Path(path).absolute()}{at}{mode}"
    policies.check_length(absolute)  # what the agent is sent
    return absolute


def request(op: Op, target: str, policy: str = "", issued_by: str = ISSUED_BY) -> Request:
    """A checked :class:`Request`; ValueError says what was wrong."""
    if op not in get_args(Op):
        raise ValueError(f"command {op!r}: expected one of {', '.join(get_args(Op))}")
    if target != FLEET and not ROBOT_ID.match(target):
        raise ValueError(f"robot {target!r}: expected {FLEET} or a robot id (a letter, then up "
                         "to 31 letters, digits, _ or -)")
    if not issued_by or len(issued_by) > NAME_MAX:
        raise ValueError(f"--as {issued_by!r}: expected a name of 1 to {NAME_MAX} characters")
    if op == "set_policy":
        policy = policy_spec(policy)
    elif policy:
        raise ValueError(f"{op} {target} {policy}: {op} takes no policy")
    return Request(op, target, policy, issued_by)


def command(req: Request, keys: bus.Keys, t_s: float) -> tuple[str, Command]:
    """The bus key and the Command for ``req``, at world time ``t_s`` (as the console's)."""
    robot = "" if req.fleet else req.target
    cmd = Command(op=req.op, issued_by=req.issued_by, t_s=t_s, robot=robot, policy=req.policy)
    return (keys.fleet_cmd if req.fleet else keys.robot(req.target, "cmd")), cmd


def key_of(req: Request, keys: bus.Keys) -> str:
    return command(req, keys, 0.0)[0]


def targets(req: Request, robots: Iterable[str]) -> list[str]:
    """The robots whose states must show ``req``, of the ``robots`` seen in the game (alive
    agents, or states); NoAnswer for a robot id not among them (when any were seen)."""
    seen = sorted(set(robots))
    if req.fleet:
        if not seen:
            raise NoAnswer("no robot in the game: no alive/agent/* token and no robot state")
        return seen
    if seen and req.target not in seen:
        raise NoAnswer(f"robot {req.target}: not among the live robots of this game "
                       f"({', '.join(seen)})")
    return [req.target]


def shows(req: Request, cmd: Command, state: RobotState) -> bool:
    """Whether ``state`` (newer than the command) shows that the robot has ``cmd``."""
    if state.t_s <= cmd.t_s:
        return False
    if req.op == "pause":
        return state.paused_by == "operator" or state.mode in PARKED
    if req.op == "resume":
        return state.paused_by != "operator"
    return state.policy == req.policy


def outcome(req: Request, state: RobotState, before: RobotState | None) -> str:
    """The line that says what happened to ``state.robot``."""
    at = f"at t {state.t_s:.1f} s"
    if req.op == "pause":
        if state.paused_by != "operator":
            return f"{state.robot} {state.mode} (no goal) {at}: a pause shows once it has one"
        return f"{state.robot} paused (operator) {at}"
    if req.op == "resume":
        now = state.mode + (f" by {state.paused_by}" if state.paused_by else "")
        return f"{state.robot} resumed {at} ({now})"
    if before is not None and before.policy == state.policy:
        return f"{state.robot} already runs {state.policy} {at}"
    was = f"{before.policy} -> " if before is not None else ""
    return f"{state.robot} policy {was}{state.policy} {at}"


class Awaiting:
    """Which robots' states have shown a command yet: states in (:meth:`see`), the line
    of each robot that answers out, what is still missing (:meth:`missing`)."""

    def __init__(self, req: Request, cmd: Command, robots: Iterable[str],
                 before: dict[str, RobotState] | None = None) -> None:
        self.req, self.cmd = req, cmd
        self.pending = set(robots)
        self.before = dict(before or {})  # each robot's latest state older than the command
        self.heard: set[str] = set()  # robots that sent a state newer than the command

    def see(self, state: RobotState) -> str | None:
        """The line for ``state.robot`` when this state is the first to show the command."""
        robot = state.robot
        if robot not in self.pending:
            return None
        if state.t_s <= self.cmd.t_s:
            self.before[robot] = state
            return None
        self.heard.add(robot)
        if not shows(self.req, self.cmd, state):
            return None
        self.pending.discard(robot)
        return outcome(self.req, state, self.before.get(robot))

    @property
    def done(self) -> bool:
        return not self.pending

    def missing(self, wait_s: float, key: str) -> str:
        """Why it gave up: the robots that did not answer, and what it waited for."""
        silent = sorted(self.pending - self.heard)
        other = sorted(self.pending & self.heard)
        parts = []
        if silent:
            parts.append(f"no state from {', '.join(silent)}")
        if other:
            why = (" (an agent that cannot load a policy drops the command and counts it in "
                   "its state's dropped)" if self.req.op == "set_policy" else "")
            parts.append(f"the states of {', '.join(other)} do not show it{why}")
        return (f"{'; '.join(parts)} within {wait_s:g} s of the {self.req.op} on {key} "
                f"(waited for {self.req.shown_as} after t {self.cmd.t_s:.1f} s)")


# ---- the bus ----------------------------------------------------------------------------


def _where(options: bus.BusOptions) -> str:
    at = ", ".join(options.connect) or ("its --zenoh-config" if options.zenoh_config
                                         else bus.DEFAULT_ENDPOINT)
    return f"{at} session {options.session}"


class _Game:
    """The game's clock and robot states, decoded, as one inbox hears them (one
    subscriber on the prefix: a state never overtakes the tick before it)."""

    def __init__(self, session: zenoh.Session, keys: bus.Keys) -> None:
        self.keys = keys
        self.drops = DropCounter("cmd")
        self.inbox = bus.Inbox(session)
        self.inbox.subscribe(keys.clock)
        self.inbox.subscribe(keys.robot("*", "state"))

    def messages(self, wait_s: float) -> Iterator[Tick | RobotState]:
        """What comes within ``wait_s`` seconds (0: only what has come already)."""
        deadline = time.monotonic() + wait_s
        while (item := self.inbox.get(max(0.0, deadline - time.monotonic()))) is not None:
            rel = self.keys.relative(item[1])
            cls = bus.message_type(rel)
            msg = self.drops.decode(cls, rel, item[2]) if cls is not None else None
            if isinstance(msg, Tick | RobotState):
                yield msg

    def latest(self, wait_s: float, states: dict[str, RobotState],
               first: bool = False) -> Tick | None:
        """The latest tick within ``wait_s`` s (``first``: the first one), None if none came;
        each robot's latest state into ``states``."""
        tick = None
        for msg in self.messages(wait_s):
            if isinstance(msg, RobotState):
                states[msg.robot] = msg
                continue
            tick = msg
            if first:
                break
        return tick


def main(options: bus.BusOptions, req: Request, wait_s: float = WAIT_S) -> list[str]:
    """Send ``req`` to the game on ``options``' bus and wait for its robots' states; the
    lines of what happened (printed as they come). NoAnswer when the game does not answer
    within ``wait_s`` seconds (each wait: a clock tick, then the states)."""
    keys = bus.Keys(options.session)
    lines: list[str] = []
    with bus.open_session(options) as session:
        pubs = bus.Publishers(session, [key_of(req, keys)])  # declared before it is needed
        game = _Game(session, keys)
        try:
            states: dict[str, RobotState] = {}
            tick = game.latest(wait_s, states, first=True)
            if tick is None:
                raise NoAnswer(f"no game on {_where(options)}: no clock tick on {keys.clock} "
                               f"within {wait_s:g} s")
            robots = targets(req, bus.alive_ids(session, keys, "agent") or states)
            tick = game.latest(0.0, states) or tick  # the latest tick it has heard
            key, cmd = command(req, keys, tick.t_s)
            pubs.put(key, encode(cmd))
            waiting = Awaiting(req, cmd, robots, states)
            for msg in game.messages(wait_s):
                line = waiting.see(msg) if isinstance(msg, RobotState) else None
                if line is not None:
                    print(line, flush=True)
                    lines.append(line)
                if waiting.done:
                    return lines
            raise NoAnswer(waiting.missing(wait_s, key))
        finally:
            game.inbox.close()


def run(args: argparse.Namespace) -> int:
    if not 0 < args.timeout <= 60:
        raise ValueError(f"--timeout {args.timeout:g}: expected 0 < seconds <= 60")
    if args.op == "set-policy" and args.policy is None:
        raise ValueError("set-policy: expected ROBOT POLICY (none, fixed, ttc, orca, "
                         "mined:FILE[@toggle])")
    req = request(OPS[args.op], args.robot, args.policy or "", args.issued_by)
    try:
        main(bus.BusOptions.from_args(args), req, args.timeout)
    except NoAnswer as exc:
        print(f"clickswarm cmd: error: {exc}", file=sys.stderr)
        return 1
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "cmd", f"""
            pause, resume or set the policy of robots in a running game

            Send the web console's commands to a running game from a shell (cmd pause r1,
            cmd resume all, cmd set-policy r2 ttc) and wait until each robot's state shows it
            (exit 0), or {WAIT_S:g} s (exit 1).""",
        examples=["clickswarm cmd pause r1 --connect tcp/127.0.0.1:41234",
                  f"clickswarm cmd set-policy {FLEET} fixed:range_cm=25 --as alice"],
        func=run)
    p.add_argument("op", choices=list(OPS), metavar="OP",
                   help="pause, resume (robots paused by an operator) or set-policy")
    p.add_argument("robot", metavar="ROBOT",
                   help=f"a robot id (r1), or {FLEET} for every robot (fleet/cmd)")
    p.add_argument("policy", metavar="POLICY", nargs="?",
                   help="set-policy: none, fixed, ttc, orca or mined:FILE[@toggle], with "
                        "parameters fixed:range_cm=25 (as play --policy)")
    p.add_argument("--as", dest="issued_by", default=ISSUED_BY, metavar="NAME",
                   help="who issues the command (Command.issued_by)")
    p.add_argument("--timeout", type=float, default=WAIT_S, metavar="S",
                   help="how long to wait for the clock, then for the states, s")
    bus.add_bus_arguments(p)
