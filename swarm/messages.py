"""Every message that crosses the clickswarm bus, in one schema module.

Messages are msgspec Structs encoded as JSON. Units and frames are in the field
names (``x_m``, ``yaw_rad``, ``t_s``); every ``t_s`` is world (simulation) time.
Decoding is strict: unknown types, missing fields, wrong types, non-finite
numbers and malformed ids raise :class:`MessageError`, which callers count and
drop (see :class:`DropCounter`); a bad payload never changes a process's state.
:func:`message_type` says which message a key carries.
"""

from __future__ import annotations

import functools
import logging
import time
from collections import Counter
from collections.abc import Iterable, Iterator
from types import UnionType
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

import msgspec

from swarm.keys import RELAY

log = logging.getLogger(__name__)

RobotId = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")]
NAME_MAX_CHARS = 256  # a name, a goal, a policy spec
Name = Annotated[str, msgspec.Meta(max_length=NAME_MAX_CHARS)]


# every float on the bus is finite: msgspec checks the bounds while it decodes, in C (NaN
# fails every comparison, and JSON numbers beyond them, such as 1e999, are out of range),
# so a decode runs no Python per message
Real = Annotated[float, msgspec.Meta(ge=-1e300, le=1e300)]

RobotMode = Literal["idle", "moving", "paused", "done", "lost"]
# what holds a paused robot ("" while it is not paused): an operator, its fail-safe, or its
# policy (``right_of_way``: a meeting of the fixed policy); a policy's Decision.reason is one
PausedBy = Literal["", "operator", "policy", "right_of_way", "failsafe"]


class MessageError(ValueError):
    """A payload that is not a valid message of the expected type."""


class _Message(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A bus message: strict JSON, no unknown fields, every float finite."""


class Tick(_Message, frozen=True):
    """The world clock: tick ``seq`` is world time ``t_s``; agents step to it."""

    seq: int
    t_s: Real
    dt_s: Real
    mode: Literal["lockstep", "realtime"]

    @classmethod
    def nth(cls, seq: int, dt_s: float, mode: str) -> Tick:
        """Tick ``seq`` of a clock of period ``dt_s``: its time, as the world and an agent
        stepping a window of ticks both count it (rounded to the ns)."""
        return cls(seq=seq, t_s=round(seq * dt_s, 9), dt_s=dt_s, mode=mode)  # type: ignore[arg-type]


class Pose(_Message, frozen=True):
    """A robot's pose in the arena frame (x right, y up, yaw from +x)."""

    robot: RobotId
    seq: int
    t_s: Real
    x_m: Real
    y_m: Real
    yaw_rad: Real
    vx_mps: Real
    vy_mps: Real
    source: Literal["sim", "tracker", "odom"]


class RobotState(_Message, frozen=True):
    """What an agent reports once per tick; the lockstep barrier waits for it.

    It carries the robot's ``pose`` as its drive reports it (source ``sim``: the
    simulated truth; ``odom``: a ROS 2 base's odometry), so a robot sends one message
    per tick, not three. Others steer by that pose, unless the robot is ``tracked``:
    then the tracker's ``robot/<id>/pose`` is the pose to steer by (:func:`poses_of`)."""

    robot: RobotId
    seq: int
    t_s: Real
    mode: RobotMode
    paused_by: PausedBy
    policy: Name
    goal: Name
    remaining_m: Real
    wp_x_m: Real = 0.0
    wp_y_m: Real = 0.0
    pauses: int = 0
    pause_time_s: Real = 0.0
    path_length_m: Real = 0.0
    visited: list[Name] = []
    dropped: int = 0
    pauses_by: dict[Name, int] = {}
    # lockstep: (tick, robot) pairs where the world's tick came with a live robot's
    # state older than the tick before (it went on without it): no longer exact
    late_inputs: int = 0
    pose: Pose | None = None
    tracked: bool = False
    # how far (m) from this robot the others it must hear can be: its policy's reach (and
    # its fail-safe's); None: every robot. The world relays by it (:class:`RobotTick`).
    reach_m: Real | None = None

    @property
    def steering_pose(self) -> Pose | None:
        """The pose others steer by, when this state carries it (not when tracked)."""
        return None if self.tracked else self.pose


def poses_of(key: str, msg: _Message) -> list[tuple[str, Pose]]:
    """The poses ``msg`` (on ``key``, relative to the session) stands for, each on the key
    it would have by itself: a Pose on its own key; a RobotState's pose as
    ``robot/<id>/truth`` when it is the simulated truth and as ``robot/<id>/pose``
    unless the robot steers by the tracker's."""
    if isinstance(msg, Pose):
        return [(key, msg)]
    if not isinstance(msg, RobotState) or msg.pose is None:
        return []
    prefix = f"robot/{msg.robot}/"
    steering = msg.steering_pose
    return ([(prefix + "truth", msg.pose)] if msg.pose.source == "sim" else []) + \
        ([] if steering is None else [(prefix + "pose", steering)])


def with_poses(items: Iterable[tuple[str, Message]]) -> Iterator[tuple[str, Message]]:
    """``(key, message)`` pairs with each state's poses after it, on their own keys (what
    a reader of a recording sees as ``robot/<id>/truth`` and ``robot/<id>/pose``)."""
    for key, msg in items:
        yield key, msg
        if isinstance(msg, RobotState):
            yield from poses_of(key, msg)


class RobotTick(_Message, frozen=True):
    """The world's tick for one robot (``robot/<id>/@tick``): everything the robot steps
    by, as the world had it when it sent the tick (in lockstep: every robot's report of
    the tick before, which it waited for). ``others``: the states of the robots it can
    meet (within its reach) and, while it has a point to go to, of every parked one (done
    or lost); ``rows``: the right-of-way messages addressed to it; ``commands``: the
    operators' commands to it and to the fleet since the tick before; ``poses``: the
    tracker's poses of it and of those others (a tracked game); ``assigned``: the points
    the auction gave it, in order; ``lost``: the robots the world lost. An agent steps
    on this one message, so what it decides by is what the world sent, in the order it
    was sent. ``steps``: how many ticks to step from ``tick`` on, one state each (in
    lockstep, when nothing can reach the robot before the last of them:
    ``World.window``)."""

    tick: Tick
    others: list[RobotState] = []
    rows: list[RightOfWay] = []
    commands: list[Command] = []
    poses: list[Pose] = []
    assigned: list[Name] = []
    lost: list[RobotId] = []
    steps: Annotated[int, msgspec.Meta(ge=1, le=100)] = 1


def encode_robot_tick(tick: msgspec.Raw, others: list[msgspec.Raw], rows: list[msgspec.Raw],
                      commands: list[msgspec.Raw], poses: list[msgspec.Raw],
                      assigned: list[str], lost: list[str], steps: int = 1) -> bytes:
    """A :class:`RobotTick` from payloads already checked (decoded) once, the encoded
    Tick among them (``msgspec.Raw``: the world relays them verbatim, without decoding
    them into it again)."""
    return _encoder.encode(_RobotTickOut(tick, others, rows, commands, poses, assigned, lost,
                                         steps))


class _RobotTickOut(msgspec.Struct, frozen=True):
    tick: msgspec.Raw
    others: list[msgspec.Raw]
    rows: list[msgspec.Raw]
    commands: list[msgspec.Raw]
    poses: list[msgspec.Raw]
    assigned: list[str]
    lost: list[str]
    steps: int


class Path(_Message, frozen=True):
    """The waypoints an agent follows to ``goal``, sent on every (re)plan."""

    robot: RobotId
    t_s: Real
    goal: Name
    waypoints: list[tuple[Real, Real]]


class Command(_Message, frozen=True):
    """An operator's command to one robot (``robot/<id>/cmd``) or all (``fleet/cmd``).

    A ``resume`` also overrides the robot's policy: a robot its policy holds goes until
    its policy lets it go by itself (``swarm.agent``)."""

    op: Literal["pause", "resume", "toggle", "set_policy"]
    issued_by: Name
    t_s: Real
    robot: Annotated[str, msgspec.Meta(pattern=r"^([A-Za-z][A-Za-z0-9_-]{0,31})?$")] = ""
    policy: Name = ""
    view_t_s: Real | None = None
    # a correction of the robot's policy (``clickswarm learn``): a pause of a robot the
    # policy let go, or a resume of one it held; ``policy_said`` is what the policy had
    # decided in the view the operator clicked from ("": not known, as under an operator
    # pause)
    intervention: bool = False
    policy_said: Literal["", "go", "pause"] = ""


class RightOfWay(_Message, frozen=True):
    """Right-of-way negotiation between two robots (the paper's section 5)."""

    robot: RobotId
    other: RobotId
    kind: Literal["claim", "yield", "clear"]
    remaining_m: Real
    alteration_cost_m: Real
    t_s: Real


class Point(_Message, frozen=True):
    id: Name
    x_m: Real
    y_m: Real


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
    cost_m: Real


class Award(_Message, frozen=True):
    round: int
    point: Name
    robot: RobotId
    cost_m: Real


class Event(_Message, frozen=True):
    """Something that happened: collision, goal_reached, mission_complete, ..."""

    kind: Name
    t_s: Real
    robots: list[RobotId] = []
    detail: dict[str, Any] = {}


class TrackerStatus(_Message, frozen=True):
    """The tracker's report for tick ``seq`` (it is in the lockstep barrier)."""

    seq: int
    t_s: Real
    frames: int
    robots_seen: list[RobotId] = []
    rms_error_m: Real | None = None
    dropped: int = 0


class OperatorStatus(_Message, frozen=True):
    """A scripted operator's report for tick ``seq``, sent after its commands of that tick.

    In lockstep the world waits for it (``clickswarm world --wait-for operator:ID``),
    so scripted games are reproducible."""

    operator: Name
    seq: int
    t_s: Real
    commands: int = 0
    dropped: int = 0


class RecorderStatus(_Message, frozen=True):
    """The recorder's report: every message up to tick ``seq`` is on disk.

    In lockstep the world keeps at most ``RECORDER_SLACK_S`` of sim time ahead of
    it (``--wait-for recorder``), so a recorder killed at any moment loses less
    than a second of the game."""

    seq: int
    t_s: Real
    messages: int = 0
    dropped: int = 0


Message = (Tick | Pose | RobotState | RobotTick | Path | Command | RightOfWay | Announce | Bid
           | Award | Event | TrackerStatus | OperatorStatus | RecorderStatus)
M = TypeVar("M", bound=_Message)

_encoder = msgspec.json.Encoder()
_decoders: dict[type, msgspec.json.Decoder[Any]] = {}


_FLOATS: dict[type, tuple[str, ...]] = {}


def _holds_float(annotation: Any) -> bool:
    """``float``, ``Real``, ``Real | None``: a field that can hold a non-finite float
    (floats nested in lists, such as waypoints, are checked by the receiver's decode)."""
    if get_origin(annotation) is Annotated:
        return get_args(annotation)[0] is float
    if get_origin(annotation) in (Union, UnionType):
        return any(_holds_float(a) for a in get_args(annotation))
    return annotation is float


def encode(message: _Message) -> bytes:
    """JSON of ``message``; ValueError naming the field if a float of it is not finite
    (JSON has no NaN: msgspec would send null, which every receiver then drops)."""
    out = _encoder.encode(message)
    if b"null" not in out:  # msgspec writes a non-finite float as null: none here
        return out
    cls = type(message)
    names = _FLOATS.get(cls)
    if names is None:
        names = _FLOATS[cls] = tuple(f.name for f in msgspec.structs.fields(cls)
                                     if _holds_float(f.type))
    for name in names:
        value = getattr(message, name)
        if value is not None and value - value != 0.0:  # 0.0 only for a finite float
            raise ValueError(f"{cls.__name__} field {name!r} is {value}, expected a finite "
                             "number")
    return out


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


# the message each key carries, by its key relative to the session prefix; and on the keys
# of every robot (robot/<id>/TOPIC), operator (operator/<id>/status) and bidder
# (auction/bid/<id>)
_BY_KEY: dict[str, type[Message]] = {
    "clock": Tick, "event": Event, "fleet/cmd": Command, "tracker/status": TrackerStatus,
    "recorder/status": RecorderStatus, "auction/announce": Announce, "auction/award": Award}
# ``truth``: a robot's sim truth, which no process publishes any more; recordings made
# when agents did still hold it, and they stay readable
_BY_ROBOT_TOPIC: dict[str, type[Message]] = {
    "pose": Pose, "state": RobotState, RELAY: RobotTick, "path": Path, "cmd": Command,
    "row": RightOfWay, "truth": Pose}


@functools.lru_cache(maxsize=4096)  # asked once per message received: keys repeat
def message_type(relative_key: str) -> type[Message] | None:
    """The message class carried on a key (relative to the session prefix)."""
    parts = relative_key.split("/")
    if len(parts) == 3:
        kind, ident, topic = parts
        if kind == "robot":
            return _BY_ROBOT_TOPIC.get(topic)
        if kind == "operator" and topic == "status":
            return OperatorStatus
        if kind == "auction" and ident == "bid":
            return Bid
    return _BY_KEY.get(relative_key)
