"""Collision-avoidance policies: one protocol, many implementations, a registry.

A policy sees an :class:`Observation` every tick and returns a
:class:`Decision`: go or pause, plus right-of-way messages to send; a policy
that modulates velocity (``orca``) also steers, with ``Decision.velocity``, which
the agent's controller follows instead of heading straight to the waypoint.
Policies are found by spec in one registry: ``none``, ``fixed``, ``ttc``,
``orca`` and ``mined:FILE``. A new policy is one new file: a module of this package
that declares ``POLICY``, an :class:`Entry` (its name, factory, console key and one line
of help), is found by discovery (:func:`registry`); a lab's own package adds one through
an entry point of group ``clickswarm.policies`` naming its ``Entry``. The console's key
map and its help come from the registry too.
Operator override and fail-safe wrap a policy in the agent instead of editing it.

Each policy says how far it looks (``reach_m``: no robot farther than that from
this one changes its decision; ``math.inf`` when it cannot say). The agent sends
it in its state, and the world sends each robot the others within it (and every
parked robot), so ``Observation.others`` holds every robot the decision depends on.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from importlib.metadata import entry_points
from typing import Protocol

from swarm.arena import Arena, Grid
from swarm.messages import PausedBy, RightOfWay
from swarm.neighbour import Neighbour

ENTRY_POINTS = "clickswarm.policies"  # a lab's own policies: NAME = "package.module:ENTRY"
CONSOLE_KEY = re.compile(r"^[a-z]$")  # a console key: one lower-case letter (shift: every robot)


@dataclass(frozen=True)
class Observation:
    robot: str
    t_s: float
    dt_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    waypoint: tuple[float, float] | None  # next waypoint; None when done
    goal: tuple[float, float] | None
    remaining_m: float
    others: Mapping[str, Neighbour]
    inbox: tuple[RightOfWay, ...] = ()  # right-of-way messages addressed to this robot
    grid: Grid | None = None
    paused: bool = False  # was paused last tick
    arena: Arena | None = None  # the walls (the grid is them inflated by the planner's clearance)

    def range_to(self, other: Neighbour) -> float:
        return math.hypot(other.x_m - self.x_m, other.y_m - self.y_m)

    def intended_velocity(self, speed: float) -> tuple[float, float]:
        """Velocity toward the next waypoint at ``speed`` (what it would do if it goes)."""
        if self.waypoint is None:
            return 0.0, 0.0
        dx, dy = self.waypoint[0] - self.x_m, self.waypoint[1] - self.y_m
        d = math.hypot(dx, dy)
        return (0.0, 0.0) if d < 1e-9 else (speed * dx / d, speed * dy / d)


@dataclass(frozen=True)
class Decision:
    go: bool
    reason: PausedBy = ""  # "policy" or "right_of_way" when paused
    send: tuple[RightOfWay, ...] = ()
    avoid: tuple[tuple[float, float], ...] = ()  # robots to plan around (right of way)
    # when going: follow this velocity (m/s, arena frame) instead of heading straight to
    # the next waypoint; None leaves the waypoint controller in charge. Operator pause
    # and fail-safe override it as they override go.
    velocity: tuple[float, float] | None = None


GO = Decision(True)


class Policy(Protocol):
    name: str
    reach_m: float  # no robot farther than this changes a decision (math.inf: unbounded)

    def decide(self, obs: Observation) -> Decision: ...

    def reset(self, *, seed: int | None = None) -> None: ...


@dataclass(frozen=True)
class Entry:
    """A policy as the registry knows it; a policy module declares one as ``POLICY``."""

    name: str  # the spec's head: ``fixed``, ``mined`` of ``mined:FILE``
    factory: Callable[[str], Policy]  # the spec's argument (``FILE``; "" when none) -> policy
    key: str  # the console key that sets it
    help: str  # one line, for the console's "how to play"
    takes_argument: bool = False  # the spec is NAME:ARGUMENT


@cache
def registry() -> dict[str, Entry]:
    """Every policy by name: the modules of this package that declare ``POLICY``, then the
    entry points of group ``clickswarm.policies``; a name or a console key used twice, or
    an entry point that is not an :class:`Entry`, is a ValueError naming where it came
    from."""
    found = []
    for module in sorted(m.name for m in pkgutil.iter_modules(__path__)):
        entry = getattr(importlib.import_module(f"{__name__}.{module}"), "POLICY", None)
        if entry is not None:
            found.append((f"module {__name__}.{module}", entry))
    for point in entry_points(group=ENTRY_POINTS):
        where = f"entry point {point.name} = {point.value} (group {ENTRY_POINTS})"
        entry = point.load()
        if isinstance(entry, Entry) and entry.name != point.name:
            raise ValueError(f"policy {where}: names policy {entry.name!r}; expected the "
                             "entry point's name")
        found.append((where, entry))
    known: dict[str, tuple[str, Entry]] = {}
    for where, entry in found:
        _check(where, entry, known.values())
        known[entry.name] = (where, entry)
    return {name: entry for name, (_, entry) in sorted(known.items())}


def _check(where: str, entry: object, known: Iterable[tuple[str, Entry]]) -> None:
    if not isinstance(entry, Entry):
        raise ValueError(f"policy {where}: expected a swarm.policies.Entry, got "
                         f"{type(entry).__name__}")
    if not CONSOLE_KEY.match(entry.key):
        raise ValueError(f"policy {where}: console key {entry.key!r}; expected one "
                         "lower-case letter")
    for other_where, other in known:
        if entry.name == other.name or entry.key == other.key:
            raise ValueError(f"policy {where}: name {entry.name!r}, key {entry.key!r}; "
                             f"{other_where} has name {other.name!r}, key {other.key!r}")


def entries() -> list[Entry]:
    """Every policy, by name."""
    return list(registry().values())


def names() -> list[str]:
    return list(registry())


def make(spec: str) -> Policy:
    """A policy from its spec: ``none``, ``fixed``, ``ttc``, ``orca``, ``mined:FILE``."""
    name, _, argument = spec.partition(":")
    entry = registry().get(name)
    if entry is None:
        known = [e.name + (":FILE" if e.takes_argument else "") for e in entries()]
        raise ValueError(f"policy {spec!r}: unknown; expected one of {', '.join(known)}")
    if entry.takes_argument and not argument:
        raise ValueError(f"policy {spec!r}: expected {name}:FILE")
    if not entry.takes_argument and argument:
        raise ValueError(f"policy {spec!r}: {name} takes no argument")
    return entry.factory(argument)


def parse_team(spec: str, robots: list[str]) -> dict[str, str]:
    """``fixed`` for all, or ``r1=fixed,r2=ttc`` (others ``none``); specs are checked."""
    if "=" not in spec:
        make(spec)
        return dict.fromkeys(robots, spec)
    team = dict.fromkeys(robots, "none")
    for part in spec.split(","):
        robot, sep, policy = part.partition("=")
        robot = robot.strip()
        if not sep or robot not in team:
            raise ValueError(f"--policy {spec!r}: {part!r} is not ROBOT=POLICY for a robot of "
                             f"this game ({', '.join(robots)})")
        make(policy.strip())
        team[robot] = policy.strip()
    return team
