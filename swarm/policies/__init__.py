"""Collision-avoidance policies: one protocol, many implementations, a registry.

A policy sees an :class:`Observation` every tick and returns a
:class:`Decision`: go or pause, plus right-of-way messages to send; a policy
that modulates velocity (``orca``) also steers, with ``Decision.velocity``, which
the agent's controller follows instead of heading straight to the waypoint.
Policies are found by spec in one registry: ``none``, ``fixed``, ``ttc``,
``orca`` and ``mined:FILE``. A new policy is one new file: a module of this package
that declares ``POLICY``, an :class:`Entry` (its name, factory, console key, one line
of help and its parameters), is found by discovery (:func:`registry`); a lab's own
package adds one through an entry point of group ``clickswarm.policies`` naming its
``Entry``. The console's key map and its help come from the registry too.

A policy's parameters (:class:`Param`: default, unit, bounds) are set in its spec,
``NAME:PARAM=VALUE[:PARAM=VALUE...]`` (``fixed:range_cm=25``, ``ttc:horizon_s=2``), and
reach its factory as keywords, every one of them (a parameter the spec leaves out at
its default, which is the module's constant: ``fixed`` is ``fixed:range_cm=35``). A spec
travels on the bus (``Command.policy``, ``RobotState.policy``), so it is at most
``MAX_SPEC_CHARS`` long.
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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import entry_points
from typing import Protocol

from swarm.arena import Arena, Grid
from swarm.messages import NAME_MAX_CHARS, PausedBy, RightOfWay
from swarm.neighbour import Neighbour

ENTRY_POINTS = "clickswarm.policies"  # a lab's own policies: NAME = "package.module:ENTRY"
CONSOLE_KEY = re.compile(r"^[a-z]$")  # a console key: one lower-case letter (shift: every robot)
PARAM_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
PARAM_SEP = ":"  # between a spec's parameters: fixed:range_cm=25:...
MAX_SPEC_CHARS = NAME_MAX_CHARS  # what Command.policy and RobotState.policy carry
EVERY_OTHER = "*"  # a team spec's r1=mined:FILE,*=fixed: every robot not named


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
    right_of_way: tuple[RightOfWay, ...] = ()  # right-of-way messages addressed to this robot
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
class Param:
    """A number a policy's spec may set (``fixed:range_cm=25``), in ``unit``, within
    [``lo``, ``hi``]; ``default`` is the module's constant, what a spec without it gets."""

    default: float
    unit: str
    lo: float
    hi: float

    def describe(self, name: str) -> str:
        return f"{name} ({self.unit}, {self.lo:g} to {self.hi:g}, default {self.default:g})"

    def value(self, spec: str, name: str, text: str) -> float:
        """``text`` as this parameter's value; ValueError names the spec and the bounds."""
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"policy {spec!r}: {name}={text!r} is not a number; expected "
                             f"{self.describe(name)}") from None
        if not (math.isfinite(value) and self.lo <= value <= self.hi):
            raise ValueError(f"policy {spec!r}: {name}={text} {self.unit} is out of bounds; "
                             f"expected {self.lo:g} to {self.hi:g} {self.unit}")
        return value


@dataclass(frozen=True)
class Entry:
    """A policy as the registry knows it; a policy module declares one as ``POLICY``."""

    name: str  # the spec's head: ``fixed``, ``mined`` of ``mined:FILE``
    # the spec's argument (``FILE``; "" when none) -> policy; with ``params``, each of them
    # as a keyword too: factory(argument, range_cm=35.0)
    factory: Callable[..., Policy]
    key: str  # the console key that sets it
    help: str  # one line, for the console's "how to play"
    takes_argument: bool = False  # the spec is NAME:ARGUMENT
    params: Mapping[str, Param] = field(default_factory=dict)  # NAME:PARAM=VALUE[:...]

    def describe_params(self) -> str:
        return ", ".join(p.describe(n) for n, p in self.params.items())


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
    if entry.takes_argument and entry.params:
        raise ValueError(f"policy {where}: takes an argument and parameters; expected one "
                         "or the other")
    for name in entry.params:
        if not PARAM_NAME.match(name):
            raise ValueError(f"policy {where}: parameter {name!r}; expected a lower-case "
                             "name with its unit, e.g. range_cm")
    for other_where, other in known:
        if entry.name == other.name or entry.key == other.key:
            raise ValueError(f"policy {where}: name {entry.name!r}, key {entry.key!r}; "
                             f"{other_where} has name {other.name!r}, key {other.key!r}")


def entries() -> list[Entry]:
    """Every policy, by name."""
    return list(registry().values())


def names() -> list[str]:
    return list(registry())


def check_length(spec: str) -> None:
    """A spec the bus can carry (``Command.policy``, ``RobotState.policy``)."""
    if len(spec) > MAX_SPEC_CHARS:
        raise ValueError(f"policy {spec[:40]}...: {len(spec)} characters; a policy spec "
                         f"travels on the bus, which carries at most {MAX_SPEC_CHARS}")


def parse_spec(spec: str) -> tuple[Entry, str, dict[str, float]]:
    """A spec's entry, argument ("" when none) and the parameters it sets; ValueError says
    what was wrong."""
    check_length(spec)
    name, _, rest = spec.partition(":")
    entry = registry().get(name)
    if entry is None:
        known = [e.name + (":FILE" if e.takes_argument else "") for e in entries()]
        raise ValueError(f"policy {spec!r}: unknown; expected one of {', '.join(known)}")
    if entry.takes_argument:
        if not rest:
            raise ValueError(f"policy {spec!r}: expected {name}:FILE")
        return entry, rest, {}
    values: dict[str, float] = {}
    for item in rest.split(PARAM_SEP) if rest else []:
        key, eq, text = item.partition("=")
        if not entry.params or not eq:
            raise ValueError(f"policy {spec!r}: {name} takes no argument" + (
                f"; its parameters: {name}:PARAM=VALUE[{PARAM_SEP}...], PARAM one of "
                f"{entry.describe_params()}" if entry.params else ""))
        param = entry.params.get(key)
        if param is None:
            raise ValueError(f"policy {spec!r}: {name} has no parameter {key!r}; expected "
                             f"one of {entry.describe_params()}")
        if key in values:
            raise ValueError(f"policy {spec!r}: {key} given twice")
        values[key] = param.value(spec, key, text)
    return entry, "", values


def make(spec: str) -> Policy:
    """A policy from its spec: ``none``, ``fixed``, ``ttc``, ``orca``, ``mined:FILE``, with
    parameters ``fixed:range_cm=25``; the factory gets every parameter the entry declares
    (the spec's value, else the default)."""
    entry, argument, values = parse_spec(spec)
    if not entry.params:
        return entry.factory(argument)
    return entry.factory(argument, **{k: values.get(k, p.default)
                                      for k, p in entry.params.items()})


def is_team(spec: str) -> bool:
    """``r1=fixed,r2=ttc`` is a team; ``fixed:range_cm=25`` (an ``=`` after the name's
    ``:``) and ``mined:FILE`` are one policy."""
    return "=" in spec.partition(":")[0]


def expand_team(spec: str, robots: Sequence[str]) -> str:
    """``r1=mined:FILE,*=fixed`` -> ``r1=mined:FILE,r2=fixed,r3=fixed``: ``*=POLICY`` is the
    policy of every robot the spec does not name; a spec without it as it is. Only the
    syntax: :func:`parse_team` checks the robots and the policies."""
    if not is_team(spec):
        return spec
    named, others = [], []
    for part in spec.split(","):
        robot, sep, policy = (s.strip() for s in part.partition("="))
        if robot == EVERY_OTHER:
            others.append(policy)
        else:
            named.append((robot, f"{robot}={policy}" if sep else part.strip()))
    if not others:
        return spec
    if len(others) > 1:
        raise ValueError(f"--policy {spec!r}: {EVERY_OTHER}=POLICY given {len(others)} times; "
                         "expected it once, for every robot not named")
    given = {robot for robot, _ in named}
    return ",".join([*(part for _, part in named),
                     *(f"{r}={others[0]}" for r in robots if r not in given)])


def parse_team(spec: str, robots: list[str]) -> dict[str, str]:
    """``fixed`` for all, or ``r1=fixed,r2=ttc`` (others ``none``; ``*=POLICY``: every other
    robot on POLICY); specs are checked."""
    if not is_team(spec):
        make(spec)
        return dict.fromkeys(robots, spec)
    team = dict.fromkeys(robots, "none")
    for part in expand_team(spec, robots).split(","):
        robot, sep, policy = part.partition("=")
        robot = robot.strip()
        if not sep or robot not in team:
            raise ValueError(f"--policy {spec!r}: {part!r} is not ROBOT=POLICY for a robot of "
                             f"this game ({', '.join(robots)})")
        make(policy.strip())
        team[robot] = policy.strip()
    return team
