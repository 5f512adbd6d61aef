"""Rebuild a recorded game, tick by tick, from its message stream.

The paper's section 3.1: "The log file for any run can be used to reconstruct
the state of the environment, at each timestep recorded." A recording is an
iterable of ``(key, message)`` pairs in publication order (keys relative to the
session prefix, as :func:`swarm.recording.reader.read_messages` yields them). This module
turns it into arrays: per tick and robot the pose, velocity, next waypoint and mode;
the operator clicks, each assigned to the tick the operator was looking at; and
the collision states, which the miner leaves out.
"""

from __future__ import annotations

import bisect
import logging
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm.features import mode_code
from swarm.messages import Command, Event, Pose, RobotState, Tick

log = logging.getLogger(__name__)

CLICK_OPS = ("pause", "resume", "toggle")
ROBOT_RADIUS_M = 0.06
COLLISION_RANGE_M = 2 * ROBOT_RADIUS_M


@dataclass(frozen=True)
class Click:
    """A per-robot operator command, placed at tick index ``tick`` of its game."""

    tick: int
    robot: int
    op: str
    issued_by: str
    t_s: float
    intervention: bool = False  # a correction of the robot's policy (Command.intervention)
    policy_said: str = ""  # what the policy had decided ("go", "pause"; "": not known)


def click_effects(clicks: Iterable[Click]) -> Iterator[tuple[Click, str | None]]:
    """Each click in time order with what it did to its robot: ``"pause"`` (a pause, or a
    toggle of a moving robot, starts a pause), ``"resume"`` (a resume, or a toggle of a
    paused robot, ends one) or None (a pause of a paused robot, a resume of a moving one)."""
    paused: set[int] = set()
    for c in sorted(clicks, key=lambda c: c.t_s):
        if c.robot not in paused and c.op in ("pause", "toggle"):
            paused.add(c.robot)
            yield c, "pause"
        elif c.robot in paused and c.op in ("resume", "toggle"):
            paused.discard(c.robot)
            yield c, "resume"
        else:
            yield c, None


def releases(clicks: Iterable[Click]) -> set[Click]:
    """The clicks that let a robot go: every resume, and a toggle that ends a pause."""
    return {c for c, effect in click_effects(clicks) if effect == "resume" or c.op == "resume"}


@dataclass
class Game:
    """One recording as arrays over ``(tick, robot)``; ``have`` marks pose+state present."""

    source: str
    robots: list[str]
    seq: np.ndarray          # (T,) tick numbers
    t_s: np.ndarray          # (T,) world time of each tick
    pos_m: np.ndarray        # (T, R, 2)
    vel_mps: np.ndarray      # (T, R, 2)
    wp_m: np.ndarray         # (T, R, 2) the robot's next waypoint
    have: np.ndarray         # (T, R) bool
    clicks: list[Click]
    mode: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    # (T, R) the robot's mode as swarm.features.MODES index
    held: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    # (T, R) its policy held it (RobotState.paused_by policy or right_of_way)
    collisions: set[tuple[int, int, int]] = field(default_factory=set)  # (tick, a, b), a < b
    collision_ticks: set[int] = field(default_factory=set)  # collision events naming no pair
    fleet_commands: int = 0

    @property
    def operators(self) -> list[str]:
        return sorted({c.issued_by for c in self.clicks})


def game_from_messages(items: Iterable[tuple[str, object]], source: str = "<stream>") -> Game:
    """Rebuild a :class:`Game` from ``(key, message)`` pairs; ValueError if it has no ticks."""
    ticks: dict[int, float] = {}
    poses: dict[tuple[int, str], Pose] = {}
    states: dict[tuple[int, str], RobotState] = {}
    commands: list[tuple[str, Command]] = []
    events: list[Event] = []
    fleet = 0
    for key, msg in items:
        if isinstance(msg, Pose):
            if key.endswith("/pose"):
                poses[(msg.seq, msg.robot)] = msg
        elif isinstance(msg, RobotState):
            states[(msg.seq, msg.robot)] = msg
        elif isinstance(msg, Tick):
            ticks[msg.seq] = msg.t_s
        elif isinstance(msg, Command):
            if key.startswith("robot/") and msg.op in CLICK_OPS:
                commands.append((msg.robot or key.split("/")[1], msg))
            elif key == "fleet/cmd":
                fleet += 1
        elif isinstance(msg, Event) and msg.kind == "collision":
            events.append(msg)
    if not ticks:
        raise ValueError(f"recording {source}: no clock ticks; is it a clickswarm recording?")
    game = _arrays(source, ticks, poses, states)
    game.fleet_commands = fleet
    game.clicks = _place_clicks(game, commands)
    _place_collisions(game, events)
    return game


def _arrays(source: str, ticks: dict[int, float], poses: dict, states: dict) -> Game:
    seqs = sorted(ticks)
    index = {s: i for i, s in enumerate(seqs)}
    robots = sorted({r for _, r in poses})
    rindex = {r: j for j, r in enumerate(robots)}
    shape = (len(seqs), len(robots))
    pos, vel, wp = np.zeros(shape + (2,)), np.zeros(shape + (2,)), np.zeros(shape + (2,))
    have = np.zeros(shape, dtype=bool)
    held = np.zeros(shape, dtype=bool)
    mode = np.zeros(shape, dtype=np.int64)
    for (s, r), p in poses.items():
        st = states.get((s, r))
        i = index.get(s)
        if st is None or i is None:
            continue
        j = rindex[r]
        pos[i, j] = p.x_m, p.y_m
        vel[i, j] = p.vx_mps, p.vy_mps
        wp[i, j] = st.wp_x_m, st.wp_y_m
        mode[i, j] = mode_code(st.mode)
        held[i, j] = st.mode == "paused" and st.paused_by in ("policy", "right_of_way")
        have[i, j] = True
    return Game(source=source, robots=robots, seq=np.array(seqs, dtype=np.int64),
                t_s=np.array([ticks[s] for s in seqs]), pos_m=pos, vel_mps=vel, wp_m=wp,
                have=have, clicks=[], mode=mode, held=held)


def tick_at(t_s: Sequence[float], when: float, exact: bool = False) -> int | None:
    """Index of the tick at world time ``when`` (exact: equal within 1 us; else latest <=)."""
    i = bisect.bisect_right(t_s, when + 1e-6) - 1
    if i < 0:
        return None
    if exact and abs(t_s[i] - when) > 1e-6:
        return None
    return i


def _place_clicks(game: Game, commands: list[tuple[str, Command]]) -> list[Click]:
    rindex = {r: j for j, r in enumerate(game.robots)}
    t_list = game.t_s.tolist()
    clicks = []
    for robot, cmd in commands:
        if robot not in rindex:
            log.warning("%s: click on unknown robot %r ignored", game.source, robot)
            continue
        i = None
        if cmd.view_t_s is not None:
            i = tick_at(t_list, cmd.view_t_s, exact=True)
        if i is None:
            i = tick_at(t_list, cmd.t_s)
        if i is None:
            log.warning("%s: click at t=%.3f s before the first tick ignored", game.source,
                        cmd.t_s)
            continue
        clicks.append(Click(tick=i, robot=rindex[robot], op=cmd.op, issued_by=cmd.issued_by,
                            t_s=cmd.t_s, intervention=cmd.intervention,
                            policy_said=cmd.policy_said))
    return clicks


def _place_collisions(game: Game, events: list[Event]) -> None:
    rindex = {r: j for j, r in enumerate(game.robots)}
    t_list = game.t_s.tolist()
    for ev in events:
        i = tick_at(t_list, ev.t_s)
        if i is None:
            continue
        named = [rindex[r] for r in ev.robots if r in rindex]
        if len(named) < 2:
            game.collision_ticks.add(i)
        for a in named:
            for b in named:
                if a < b:
                    game.collisions.add((i, a, b))
