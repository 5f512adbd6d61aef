"""The visual layer of a recording, drawn from its bus layer: robots, paths, text logs and
the closest pair distance.

:class:`Drawing` takes bus rows as the lossless layer holds them (arrival, tick, sim time,
relative key, payload), decodes them in one call per message type (a JSON array of the
payloads: msgspec's cost per call, not per message, is most of a small message's) and
turns them, in arrival order, into the rows of :mod:`.rerun_log`, which sends each entity's
rows in one ``send_columns``. One mechanism for every recording: the recorder draws a live
viewer's game every ``VISUALS_S`` as it goes and a file's once at the end, from the rows
it kept; ``clickswarm replay`` draws a recording whose recorder was killed (SIGKILL) before
it could, from the file's bus layer.

A robot state's pose is drawn once: on ``robots/<id>/pose`` when the team steers by it,
else (tracked) on ``robots/<id>/truth``, beside the tracker's.
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import msgspec
import numpy as np

from swarm import arena as arena_mod
from swarm import bus
from swarm import messages as m
from swarm.recording.rerun_log import (
    IDLE,
    TRUTH_COLOUR,
    PathRow,
    RobotRow,
    ScalarRow,
    Stamped,
    TextRow,
    colour_of,
    log_paths,
    log_robot_label,
    log_robots,
    log_scalars,
    log_texts,
    rgba,
)

IDLE_RGBA, TRUTH_RGBA = rgba(IDLE), rgba(TRUTH_COLOUR)
DRAWN: tuple[type, ...] = (m.Tick, m.Pose, m.RobotState, m.Path, m.Command, m.RightOfWay,
                           m.Event)


class Row(Protocol):
    """A bus row (:class:`~.rerun_log.BusRow`, or one read back from a file)."""

    @property
    def arrival(self) -> int: ...
    @property
    def tick(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def key(self) -> str: ...
    @property
    def value(self) -> str: ...


class Snapshot(Stamped, frozen=True):
    """Where the robots were at a tick, for the closest pair distance."""

    positions: tuple[tuple[float, float], ...]


# what is drawn of each message: a view of it, with these of its fields (their types and
# defaults are the message's own, swarm.messages the one schema) and no others, which the
# decoder skips; a view is not tracked by the garbage collector. Five times cheaper to
# decode than the whole message (a robot state's, 1.5 us against 7.5), and the rows drawn
# were decoded whole once already, by the recorder (or, read back, are checked by the
# reader). A Tick is drawn from its row alone.
DRAWN_FIELDS: dict[type, tuple[str, ...]] = {
    m.Pose: ("robot", "x_m", "y_m", "yaw_rad", "source"),
    m.RobotState: ("robot", "mode", "paused_by", "goal", "tracked", "pose"),
    m.Path: ("goal", "waypoints"),
    m.Command: ("op", "issued_by", "robot", "policy"),
    m.RightOfWay: ("robot", "other", "kind", "remaining_m", "alteration_cost_m"),
    m.Event: ("kind", "robots"),
}


def _view(cls: type, nested: dict[type, Any]) -> Any:
    """The view of ``cls``: a Struct of its :data:`DRAWN_FIELDS` (a nested message's
    field holds that message's view)."""
    fields: list[Any] = []
    for f in msgspec.structs.fields(cls):
        if f.name not in DRAWN_FIELDS[cls]:
            continue
        typ = f.type
        for message, view in nested.items():
            if typ == message | None:
                typ = view | None
        if f.default is not msgspec.NODEFAULT:
            fields.append((f.name, typ, f.default))
        elif f.default_factory is not msgspec.NODEFAULT:
            fields.append((f.name, typ, msgspec.field(default_factory=f.default_factory)))
        else:
            fields.append((f.name, typ))
    return msgspec.defstruct(f"{cls.__name__}View", fields, frozen=True, gc=False)


POSE_VIEW = _view(m.Pose, {})
VIEWS: dict[type, Any] = {cls: POSE_VIEW if cls is m.Pose else _view(cls, {m.Pose: POSE_VIEW})
                          for cls in DRAWN_FIELDS}
_DECODERS = {cls: msgspec.json.Decoder(list[view])  # type: ignore[valid-type]
             for cls, view in VIEWS.items()}
_TICK = object()  # a Tick's "view": nothing of it but its row


def decode_many(rows: Sequence[Row]) -> list[Any]:
    """The view of each row's message (None: a key of no drawn type), decoded in one call
    per message type; a payload that does not decode is a
    :class:`~swarm.messages.MessageError` (the recorder keeps only those that did)."""
    by_type: defaultdict[type, list[int]] = defaultdict(list)
    out: list[Any] = [None] * len(rows)
    for i, row in enumerate(rows):
        cls = bus.message_type(row.key)
        if cls is m.Tick:
            out[i] = _TICK
        elif cls in VIEWS:
            by_type[cls].append(i)
    for cls, where in by_type.items():
        try:
            views = _DECODERS[cls].decode("[" + ",".join(rows[i].value for i in where) + "]")
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise m.MessageError(f"{cls.__name__}: {exc}") from None
        for i, view in zip(where, views, strict=True):
            out[i] = view
    return out


class Drawing:
    """Bus rows in, the visual layer out to ``rec``; what it needs of the rows before
    (each robot's latest pose and mode) is kept from one :meth:`draw` to the next."""

    def __init__(self, rec: Any) -> None:
        self.rec = rec
        self.poses: dict[str, tuple[float, float]] = {}  # the latest, for the closest pair
        self.modes: dict[str, tuple[str, str]] = {}
        self._colours: dict[str, int] = {}  # rgba() of each robot's mode
        self._entities: dict[str, str] = {}
        self._robots: defaultdict[str, list[RobotRow]] = defaultdict(list)
        self._texts: defaultdict[str, list[TextRow]] = defaultdict(list)
        self._paths: defaultdict[str, list[PathRow]] = defaultdict(list)
        self._closest: list[Snapshot] = []
        on_tick, on_pose, on_state = self._on_tick, self._on_pose_message, self._on_state
        on_path, on_command = self._on_path, self._on_command
        on_row, on_event = self._on_right_of_way, self._on_event
        # by the type of a message, or of its view (decoded from a row: :func:`decode_many`)
        self._on: dict[Any, Callable[[Row, Any], None]] = {
            m.Tick: on_tick, m.Pose: on_pose, m.RobotState: on_state, m.Path: on_path,
            m.Command: on_command, m.RightOfWay: on_row, m.Event: on_event, _TICK: on_tick,
            VIEWS[m.Pose]: on_pose, VIEWS[m.RobotState]: on_state, VIEWS[m.Path]: on_path,
            VIEWS[m.Command]: on_command, VIEWS[m.RightOfWay]: on_row,
            VIEWS[m.Event]: on_event}

    def add(self, row: Row, msg: Any) -> None:
        """The visual rows of one message (decoded already: the recorder's, as it comes)
        or its view, kept until :meth:`send`."""
        self._on[_TICK if msg is _TICK else type(msg)](row, msg)

    def draw(self, rows: Sequence[Row]) -> int:
        """Draw ``rows`` (in arrival order; rows of keys not drawn are skipped) and send
        what they make; how many visual rows that was."""
        add = self.add
        for row, msg in zip(rows, decode_many(rows), strict=True):
            if msg is not None:
                add(row, msg)
        return self.send()

    def send(self) -> int:
        """Send the visual rows kept; how many."""
        groups = (self._robots, self._texts, self._paths)
        sent = sum(len(v) for group in groups for v in group.values()) + len(self._closest)
        log_robots(self.rec, self._robots)
        log_texts(self.rec, self._texts)
        log_paths(self.rec, self._paths)
        for group in groups:
            group.clear()
        if self._closest:
            closest = closest_pairs([s.positions for s in self._closest])
            log_scalars(self.rec, "metrics/closest_pair_m",
                        [ScalarRow(s.arrival, s.tick, s.t_s, d)
                         for s, d in zip(self._closest, closest, strict=True)])
            self._closest = []
        return sent

    def _on_tick(self, row: Row, msg: Any) -> None:
        if len(self.poses) >= 2:
            self._closest.append(Snapshot(row.arrival, row.tick, row.t_s,
                                          tuple(self.poses.values())))

    def _on_pose_message(self, row: Row, msg: Any) -> None:
        self._on_pose(row.key, msg, row)

    def _on_pose(self, rel: str, msg: Any, row: Row) -> None:
        truth = rel.endswith("/truth")
        if not truth or msg.robot not in self.poses:
            self.poses[msg.robot] = (msg.x_m, msg.y_m)
        entity = self._entities.get(rel)
        if entity is None:
            entity = self._entities[rel] = "robots/" + rel.removeprefix("robot/")
            if not truth:
                log_robot_label(self.rec, entity, msg.robot)
        if truth:
            radius, colour = arena_mod.ROBOT_RADIUS_M / 3, TRUTH_RGBA
        else:
            radius, colour = arena_mod.ROBOT_RADIUS_M, self._colours.get(msg.robot, IDLE_RGBA)
        self._robots[entity].append(RobotRow(row.arrival, row.tick, row.t_s, msg.x_m, msg.y_m,
                                             msg.yaw_rad, radius, colour))

    def _on_state(self, row: Row, msg: Any) -> None:
        # its pose drawn once, as if it came on its own key (m.poses_of): the pose others
        # steer by, robot/<id>/pose, unless the robot is tracked; then the simulated truth
        pose = msg.pose
        if pose is not None and not (msg.tracked and pose.source != "sim"):
            self._on_pose(f"robot/{msg.robot}/{'truth' if msg.tracked else 'pose'}", pose, row)
        mode = (msg.mode, msg.paused_by)
        if self.modes.get(msg.robot) != mode:
            self.modes[msg.robot] = mode
            self._colours[msg.robot] = rgba(colour_of(*mode))
            self._texts[f"log/state/{msg.robot}"].append(TextRow(
                row.arrival, row.tick, row.t_s, f"{msg.robot} {msg.mode}"
                + (f" by {msg.paused_by}" if msg.paused_by else "") + f" ({msg.goal})", "INFO"))

    def _on_path(self, row: Row, msg: Any) -> None:
        self._paths["robots/" + row.key.removeprefix("robot/")].append(
            PathRow(row.arrival, row.tick, row.t_s, msg.goal, msg.waypoints))

    def _on_command(self, row: Row, msg: Any) -> None:
        rel = row.key
        target = msg.robot or ("fleet" if rel == "fleet/cmd" else rel.split("/")[1])
        text = f"{msg.issued_by}: {msg.op} {target}" + (f" {msg.policy}" if msg.policy else "")
        self._texts["log/commands"].append(TextRow(row.arrival, row.tick, row.t_s, text,
                                                   "WARN"))

    def _on_right_of_way(self, row: Row, msg: Any) -> None:
        text = (f"{msg.robot} {msg.kind} vs {msg.other} (remaining {msg.remaining_m:.2f} m, "
                f"alteration {msg.alteration_cost_m:.2f} m)")
        self._texts[f"log/row/{msg.robot}"].append(TextRow(row.arrival, row.tick, row.t_s,
                                                           text, "DEBUG"))

    def _on_event(self, row: Row, msg: Any) -> None:
        text = f"{msg.kind} {' '.join(msg.robots)}".strip()
        self._texts["log/events"].append(TextRow(row.arrival, row.tick, row.t_s, text,
                                                 "ERROR" if msg.kind == "collision" else "INFO"))


def draw_file(path: str, out: str) -> bool:
    """Draw recording ``path``'s visual layer from its bus layer to ``out``, as more of the
    same recording, when ``path`` has none (its recorder was killed); False when it has
    one, or nothing to draw."""
    from swarm.recording import reader
    from swarm.recording.rerun_log import open_stream

    bus_layer = reader.read_bus(path)
    if bus_layer.visuals or not bus_layer.rows:
        return False
    rec = open_stream(out, None, recording_id=bus_layer.recording_id)
    try:
        Drawing(rec).draw(bus_layer.rows)
    finally:
        rec.disconnect()
    return True


def closest_pairs(snapshots: Sequence[Sequence[tuple[float, float]]]) -> list[float]:
    """The closest pair distance of each snapshot of robot positions (2 robots or more),
    in one array operation per run of snapshots with as many robots."""
    out: list[float] = []
    for _, run in itertools.groupby(snapshots, len):
        xy = np.array(list(run), dtype=np.float64)  # (snapshots, robots, 2)
        d = np.hypot(xy[:, :, None, 0] - xy[:, None, :, 0], xy[:, :, None, 1] - xy[:, None, :, 1])
        d[:, np.arange(xy.shape[1]), np.arange(xy.shape[1])] = np.inf
        out.extend(d.min(axis=(1, 2)).tolist())
    return out
