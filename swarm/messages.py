"""Every message that crosses the clickswarm bus, in one schema module.

Messages are msgspec Structs encoded as JSON. Units and frames are in the field
names (``x_m``, ``yaw_rad``, ``t_s``); every ``t_s`` is world (simulation) time.
Decoding is strict: unknown types, missing fields, wrong types, non-finite
numbers and malformed ids raise :class:`MessageError`, which callers count and
drop (see :class:`DropCounter`); a bad payload never changes a process's state.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from typing import Annotated, Any, Literal, TypeVar, get_args

import msgspec

log = logging.getLogger(__name__)

RobotId = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")]
Name = Annotated[str, msgspec.Meta(max_length=256)]


_FLOATS: dict[type, tuple[str, ...]] = {}


class MessageError(ValueError):
    """A payload that is not a valid message of the expected type."""


def _float_fields(cls: type) -> tuple[str, ...]:
    """The fields of ``cls`` that can hold a float, the ones that can be non-finite."""
    return tuple(f.name for f in msgspec.structs.fields(cls)
                 if any(t is float for t in (f.type, *get_args(f.type))))


class _Message(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    def __post_init__(self) -> None:
        # runs on every decode, that is N times per message sent to N robots: the float
        # fields are looked up once per class, and ``v - v`` is 0.0 only for a finite float
        names = _FLOATS.get(type(self))
        if names is None:
            names = _FLOATS[type(self)] = _float_fields(type(self))
        for name in names:
            value = getattr(self, name)
            if value is not None and value - value != 0.0:
                raise ValueError(f"field {name!r} is {value}, expected a finite number")


class Tick(_Message, frozen=True):
    """The world clock: tick ``seq`` is world time ``t_s``; agents step to it."""

    seq: int
    t_s: float
    dt_s: float
    mode: Literal["lockstep", "realtime"]


class Pose(_Message, frozen=True):
    """A robot's pose in the arena frame (x right, y up, yaw from +x)."""

    robot: RobotId
    seq: int
    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    source: Literal["sim", "tracker", "odom"]


class RobotState(_Message, frozen=True):
    """What an agent reports once per tick; the lockstep barrier waits for it."""

    robot: RobotId
    seq: int
    t_s: float
    mode: Literal["idle", "moving", "paused", "done", "lost"]
    paused_by: Literal["", "operator", "policy", "right_of_way", "failsafe"]
    policy: Name
    goal: Name
    remaining_m: float
    wp_x_m: float = 0.0
    wp_y_m: float = 0.0
    pauses: int = 0
    pause_time_s: float = 0.0
    path_length_m: float = 0.0
    visited: list[Name] = []
    dropped: int = 0
    pauses_by: dict[Name, int] = {}
    # lockstep: (tick, robot) pairs where a live robot's pose of the tick before was
    # not in when the tick came (lost on the bus): the game then is no longer exact
    late_inputs: int = 0


class Path(_Message, frozen=True):
    """The waypoints an agent follows to ``goal``, sent on every (re)plan."""

    robot: RobotId
    t_s: float
    goal: Name
    waypoints: list[tuple[float, float]]

    def __post_init__(self) -> None:
        super().__post_init__()
        for x, y in self.waypoints:
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError("waypoint is not finite")


class Command(_Message, frozen=True):
    """An operator's command to one robot (``robot/<id>/cmd``) or all (``fleet/cmd``)."""

    op: Literal["pause", "resume", "toggle", "set_policy"]
    issued_by: Name
    t_s: float
    robot: Annotated[str, msgspec.Meta(pattern=r"^([A-Za-z][A-Za-z0-9_-]{0,31})?$")] = ""
    policy: Name = ""
    view_t_s: float | None = None


class RightOfWay(_Message, frozen=True):
    """Right-of-way negotiation between two robots (the paper's section 5)."""

    robot: RobotId
    other: RobotId
    kind: Literal["claim", "yield", "clear"]
    remaining_m: float
    alteration_cost_m: float
    t_s: float


class Point(_Message, frozen=True):
    id: Name
    x_m: float
    y_m: float


class Announce(_Message, frozen=True):
    """Auction round ``round``: the interest points still to allocate."""

    round: int
    points: list[Point]
    robots: list[RobotId]


class Bid(_Message, frozen=True):
    """A robot's bid in a round: its cheapest point and the marginal A* cost."""

    robot: RobotId
    round: int
    point: Name
    cost_m: float


class Award(_Message, frozen=True):
    round: int
    point: Name
    robot: RobotId
    cost_m: float


class Event(_Message, frozen=True):
    """Something that happened: collision, goal_reached, mission_complete, ..."""

    kind: Name
    t_s: float
    robots: list[RobotId] = []
    detail: dict[str, Any] = {}


class TrackerStatus(_Message, frozen=True):
    """The tracker's report for tick ``seq`` (it is in the lockstep barrier)."""

    seq: int
    t_s: float
    frames: int
    robots_seen: list[RobotId] = []
    rms_error_m: float | None = None
    dropped: int = 0


class OperatorStatus(_Message, frozen=True):
    """A scripted operator's report for tick ``seq``, sent after its commands of that tick.

    In lockstep the world waits for it (``clickswarm world --wait-for operator:ID``),
    so scripted games are reproducible."""

    operator: Name
    seq: int
    t_s: float
    commands: int = 0
    dropped: int = 0


class RecorderStatus(_Message, frozen=True):
    """The recorder's report: every message up to tick ``seq`` is on disk.

    In lockstep the world keeps at most ``RECORDER_SLACK_S`` of sim time ahead of
    it (``--wait-for recorder``), so a recorder killed at any moment loses less
    than a second of the game."""

    seq: int
    t_s: float
    messages: int = 0
    dropped: int = 0


Message = (Tick | Pose | RobotState | Path | Command | RightOfWay | Announce | Bid | Award
           | Event | TrackerStatus | OperatorStatus | RecorderStatus)
M = TypeVar("M", bound=_Message)

_encoder = msgspec.json.Encoder()
_decoders: dict[type, msgspec.json.Decoder[Any]] = {}


def encode(message: _Message) -> bytes:
    return _encoder.encode(message)


def decode(cls: type[M], payload: bytes) -> M:
    """Decode ``payload`` as ``cls`` or raise :class:`MessageError` saying why."""
    decoder = _decoders.get(cls)
    if decoder is None:
        decoder = _decoders[cls] = msgspec.json.Decoder(cls)
    try:
        return decoder.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError, ValueError, TypeError) as exc:
        raise MessageError(f"{cls.__name__}: {exc}") from None


def to_dict(message: _Message) -> dict[str, Any]:
    return msgspec.to_builtins(message)


class DropCounter:
    """Counts malformed payloads per key and logs them, at most once a second."""

    def __init__(self, owner: str) -> None:
        self.owner = owner
        self.by_key: Counter[str] = Counter()
        self._last_log = 0.0

    @property
    def total(self) -> int:
        return sum(self.by_key.values())

    def drop(self, key: str, error: Exception | str) -> None:
        self.by_key[key] += 1
        now = time.monotonic()
        if now - self._last_log >= 1.0:
            self._last_log = now
            log.warning("%s: dropped malformed message on %s (%s; %d dropped so far)",
                        self.owner, key, error, self.total)

    def decode(self, cls: type[M], key: str, payload: bytes) -> M | None:
        try:
            return decode(cls, payload)
        except MessageError as exc:
            self.drop(key, exc)
            return None
