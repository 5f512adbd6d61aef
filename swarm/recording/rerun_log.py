"""What the recorder writes to rerun, and how: the only module of the recorder that calls it.

After Rerun's examples, logging is a thin, named layer: entity paths mirror the bus
keys (``robots/r1/pose`` for ``robot/r1/pose``), the arena is logged once, static
(:func:`log_arena`), every rerun call is in a small ``log_*`` function, and one
:func:`blueprint` lays the views out. Entities:

- ``bus`` and ``bus/alive``: the lossless layer (:func:`log_raw`), read back by
  :mod:`swarm.recording.reader`;
- ``arena/{walls,rooms,points,starts}``, static;
- ``robots/<id>/pose`` (and ``robots/<id>/truth``): points with a heading arrow,
  coloured by mode (:func:`colour_of`); ``robots/<id>/path``: line strips;
- ``metrics/closest_pair_m`` and ``recorder/dropped``: scalars;
- ``log/state/<id>``, ``log/row/<id>``, ``log/commands``, ``log/events``: text logs.

Each temporal row is on the timelines ``arrival`` (sequence), ``tick`` (sequence) and
``sim_time`` (duration). Many rows go in one ``send_columns`` per entity
(:func:`send_grouped`): rerun's Python costs per call, not per row. A row is a
:class:`Stamped`: those three, then its values, by name.
"""

from __future__ import annotations

import functools
import logging
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, TypeVar

import msgspec
import numpy as np

from swarm import arena as arena_mod
from swarm import messages as m
from swarm.recording.reader import ARRIVAL, KEY

log = logging.getLogger(__name__)

APPLICATION_ID = "clickswarm"
VIEW_MARGIN_M = 0.15  # around the arena's outer walls in the 2D view

MODE_COLOURS = {
    "idle": (150, 150, 150),
    "moving": (40, 170, 60),
    "paused": (230, 140, 20),
    "done": (60, 110, 220),
    "lost": (30, 30, 30),
}
IDLE = MODE_COLOURS["idle"]
OPERATOR_PAUSE_COLOUR = (220, 30, 30)
TRUTH_COLOUR = (170, 170, 170)  # a simulated robot's truth, when it is not the pose drawn

RGB = tuple[int, int, int]


# --- rows: one value per column, after the three timelines -------------------------------------

class Stamped(msgspec.Struct, frozen=True, gc=False):
    """A row on the three timelines (what :func:`time_columns` reads of it); each kind of
    row adds its values, one a column. The recorder makes a row per message: a Struct is
    made about as fast as a tuple, a NamedTuple (its ``__new__`` is Python) several times
    slower; ``gc=False``, as a row refers to nothing that refers back to it."""

    arrival: int
    tick: int
    t_s: float


class BusRow(Stamped, frozen=True):
    """A bus sample as recorded: its relative key and its payload (or liveliness change)."""

    key: str
    value: str


class RobotRow(Stamped, frozen=True):
    """A robot's pose as drawn: a point of ``radius_m`` with a heading arrow, in colour
    ``rgba`` (:func:`rgba`)."""

    x_m: float
    y_m: float
    yaw_rad: float
    radius_m: float
    rgba: int


class PathRow(Stamped, frozen=True):
    path: m.Path


class TextRow(Stamped, frozen=True):
    text: str
    level: str


class ScalarRow(Stamped, frozen=True):
    value: float


R = TypeVar("R", bound=Stamped)


# --- the stream and its layout -----------------------------------------------------------------

def blueprint(arena: arena_mod.Arena | None = None) -> Any:
    """Arena from above (robots, paths, points), closest pair distance, event/command log.

    The 2D view's bounds are the whole arena (default: the default arena) with a margin;
    rerun's own fit to the data cut off the right wall."""
    import rerun.blueprint as rrb

    a = arena or arena_mod.load_arena()
    (x0, y0), (x1, y1) = up(-VIEW_MARGIN_M, a.height_m + VIEW_MARGIN_M), \
        up(a.width_m + VIEW_MARGIN_M, -VIEW_MARGIN_M)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="arena", origin="/",
                              contents=["/arena/**", "/robots/**"],
                              visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1],
                                                               y_range=[y0, y1])),
            rrb.Vertical(
                rrb.TimeSeriesView(name="closest pair distance", origin="/metrics",
                                   contents=["/metrics/**"]),
                rrb.TextLogView(name="events and commands", origin="/log",
                                contents=["/log/**"]),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


class Tee:
    """The file stream, and a live viewer stream that may lag or vanish.

    Both have the same recording id, so the viewer shows one recording. The file
    is flushed with a wait (crash safety); the viewer never blocks the recorder."""

    def __init__(self, file: Any, viewer: Any) -> None:
        self.file, self.viewer = file, viewer

    def log(self, *args: Any, **kwargs: Any) -> None:
        self.file.log(*args, **kwargs)
        self.viewer.log(*args, **kwargs)

    def send_columns(self, *args: Any, **kwargs: Any) -> None:
        self.file.send_columns(*args, **kwargs)
        self.viewer.send_columns(*args, **kwargs)

    def set_time(self, *args: Any, **kwargs: Any) -> None:
        self.file.set_time(*args, **kwargs)
        self.viewer.set_time(*args, **kwargs)

    def flush(self, timeout_sec: float = 5.0) -> None:
        self.file.flush(timeout_sec=timeout_sec)
        try:
            self.viewer.flush(timeout_sec=0.0)
        except RuntimeError as exc:  # the viewer is gone or not there yet
            log.debug("viewer: %s", exc)

    def disconnect(self) -> None:
        self.file.disconnect()
        self.viewer.disconnect()


def open_stream(out: str, viewer: str | None, arena: arena_mod.Arena | None = None) -> Any:
    """A recording stream writing ``out`` (and a viewer: ``spawn`` or a gRPC URL)."""
    import rerun as rr

    recording_id = str(uuid.uuid4())
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    rec.save(out, default_blueprint=blueprint(arena))
    if viewer is None:
        return rec
    live = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    url = viewer
    if viewer == "spawn":  # the binary itself, which outlives the recorder on purpose
        from swarm.webviewer import rerun_command

        rr.spawn(connect=False, executable_path=rerun_command()[0], recording=live)
        url = "rerun+http://127.0.0.1:9876/proxy"
    live.connect_grpc(url, default_blueprint=blueprint(arena))
    return Tee(rec, live)


def up(x: float, y: float) -> tuple[float, float]:
    """Arena (y up) to rerun's 2D view (y down): the visual layer draws (x, -y) so the
    arena looks as it does from above in the console. Stored payloads are untouched."""
    return (x, -y)


def colour_of(mode: str, paused_by: str) -> RGB:
    """A robot's colour in the arena view: by mode, red when the operator paused it."""
    if mode == "paused" and paused_by == "operator":
        return OPERATOR_PAUSE_COLOUR
    return MODE_COLOURS.get(mode, IDLE)


def rgba(rgb: RGB) -> int:
    """An opaque colour as rerun packs it, ``0xRRGGBBAA``: a column of these is one array
    (rerun converts a column of ``(r, g, b)`` triples row by row)."""
    r, g, b = rgb
    return r << 24 | g << 16 | b << 8 | 0xFF


# --- columns: many rows in one call ------------------------------------------------------------

class Column:
    """A ready arrow array of many rows, as rerun's ``send_columns`` takes a timeline
    (``rr.TimeColumnLike``: ``name`` is the timeline) or a component (``rr.ComponentColumn``:
    ``name`` is its descriptor)."""

    def __init__(self, name: Any, values: Any) -> None:
        self.name, self.values = name, values

    def timeline_name(self) -> Any:
        return self.name

    def component_descriptor(self) -> Any:
        return self.name

    def as_arrow_array(self) -> Any:
        return self.values


def time_columns(rows: Sequence[Stamped]) -> list[Column]:
    """The three timelines of many rows, an array each in one pyarrow call (a call into
    pyarrow costs tens of us when its code is out of the CPU's caches, more than the rows
    of a write). Sim times are rounded to nanoseconds as :func:`set_times` rounds them
    (``rr.TimeColumn`` converts a list of durations one by one in Python, 2 us a row,
    and truncates an array of float seconds)."""
    import pyarrow as pa

    return [Column(ARRIVAL, pa.array([r.arrival for r in rows], pa.int64())),
            Column("tick", pa.array([r.tick for r in rows], pa.int64())),
            Column("sim_time", pa.array([round(r.t_s * 1e9) for r in rows], pa.duration("ns")))]


@functools.lru_cache(maxsize=256)  # a write has about as many rows as the one before
def unit_offsets(n: int) -> Any:
    """The offsets of ``n`` one-element lists (a component column of one value a row)."""
    import pyarrow as pa

    return pa.array(range(n + 1), pa.int32())


@functools.lru_cache(maxsize=64)
def descriptor(component: str) -> Any:
    """Rerun's descriptor of a component of no archetype (``key``, ``payload``)."""
    import rerun as rr

    return rr.ComponentDescriptor(component)


def text_column(name: str, values: Sequence[str]) -> Column:
    """One text value per row of component ``name``: what ``rr.AnyValues.columns`` makes,
    in two pyarrow calls (a third of its cost)."""
    import pyarrow as pa

    return Column(descriptor(name), pa.ListArray.from_arrays(unit_offsets(len(values)),
                                                             pa.array(values, pa.string())))


def send_grouped(rec: Any, groups: Mapping[str, Sequence[R]],
                 columns: Callable[[list[R]], Iterable[Any]]) -> None:
    """One ``send_columns`` per entity of ``groups`` (entity: rows), the columns built
    once for all rows (``columns(rows)``, one value per row, e.g. an archetype's
    ``columns``) and sliced per entity: rerun's Python costs per call, not per row."""
    entities = [e for e, rows in groups.items() if rows]
    rows = [row for e in entities for row in groups[e]]
    if not rows:
        return
    built = [(c.timeline_name(), c.as_arrow_array()) for c in time_columns(rows)]
    built += [(c.component_descriptor(), c.as_arrow_array()) for c in columns(rows)]
    start = 0
    for entity in entities:
        n = len(groups[entity])
        sliced = [Column(name, values if n == len(rows) else values.slice(start, n))
                  for name, values in built]
        rec.send_columns(entity, indexes=sliced[:3], columns=sliced[3:])
        start += n


# --- the log_* functions -----------------------------------------------------------------------

def log_arena(rec: Any, game: arena_mod.GameConfig) -> None:
    import rerun as rr

    a = game.arena
    rec.log("arena/walls", rr.LineStrips2D([[up(w.x0, w.y0), up(w.x1, w.y1)] for w in a.walls],
                                           radii=a.wall_thickness_m / 2,
                                           colors=(90, 90, 90)), static=True)
    if a.rooms:
        rec.log("arena/rooms", rr.Boxes2D(mins=[up(r[0], r[3]) for r in a.rooms],
                                          sizes=[(r[2] - r[0], r[3] - r[1]) for r in a.rooms],
                                          colors=(200, 200, 200)), static=True)
    rec.log("arena/points", rr.Points2D([up(p.x_m, p.y_m) for p in game.points],
                                        labels=[p.id for p in game.points],
                                        radii=0.03, colors=(230, 200, 0)), static=True)
    rec.log("arena/starts", rr.Points2D([up(r.x_m, r.y_m) for r in game.robots],
                                        labels=[r.id for r in game.robots],
                                        radii=0.02, colors=(120, 120, 200)), static=True)


def set_times(rec: Any, arrival: int, tick: int, t_s: float) -> None:
    rec.set_time(ARRIVAL, sequence=arrival)
    rec.set_time("tick", sequence=tick)
    rec.set_time("sim_time", duration=t_s)


def log_raw(rec: Any, entity: str, component: str, rows: Sequence[BusRow]) -> None:
    """Many bus samples in one call (about 1 us a row, not 50): the key and the value of
    each, the value as component ``component``."""
    rec.send_columns(entity, indexes=time_columns(rows),
                     columns=[text_column(KEY, [r.key for r in rows]),
                              text_column(component, [r.value for r in rows])])


def log_robot_label(rec: Any, entity: str, robot: str) -> None:
    import rerun as rr

    rec.log(entity, rr.Points2D.from_fields(labels=[robot], show_labels=True), static=True)


def log_robots(rec: Any, robots: Mapping[str, Sequence[RobotRow]]) -> None:
    """Poses of each robot (entity: rows) as points with a heading arrow."""
    import rerun as rr

    def columns(rows: list[RobotRow]) -> list[Any]:
        x, y, yaw, radius = (np.array(values, np.float64) for values in (
            [r.x_m for r in rows], [r.y_m for r in rows], [r.yaw_rad for r in rows],
            [r.radius_m for r in rows]))
        xy = np.column_stack([x, -y])  # see up()
        heading = 2 * radius[:, None] * np.column_stack([np.cos(yaw), -np.sin(yaw)])
        colours = np.array([r.rgba for r in rows], np.uint32)
        return [*rr.Points2D.columns(positions=xy, radii=radius, colors=colours),
                *rr.Arrows2D.columns(origins=xy, vectors=heading, colors=colours)]

    send_grouped(rec, robots, columns)


def log_paths(rec: Any, paths: Mapping[str, Sequence[PathRow]]) -> None:
    """Paths (entity: rows) as line strips labelled with their goal (an empty path: a
    strip without points)."""
    import rerun as rr

    def columns(rows: list[PathRow]) -> Any:
        return rr.LineStrips2D.columns(
            strips=[[up(x, y) for x, y in r.path.waypoints] for r in rows],
            radii=[0.008] * len(rows), colors=[(60, 110, 220)] * len(rows),
            labels=[r.path.goal for r in rows])

    send_grouped(rec, paths, columns)


def log_texts(rec: Any, logs: Mapping[str, Sequence[TextRow]]) -> None:
    """Lines of text logs (entity: rows)."""
    import rerun as rr

    send_grouped(rec, logs, lambda rows: rr.TextLog.columns(text=[r.text for r in rows],
                                                            level=[r.level for r in rows]))


def log_scalar(rec: Any, entity: str, value: float) -> None:
    import rerun as rr

    rec.log(entity, rr.Scalars(value))


def log_scalars(rec: Any, entity: str, rows: Sequence[ScalarRow]) -> None:
    """Many values of one scalar."""
    import rerun as rr

    send_grouped(rec, {entity: rows},
                 lambda rows: rr.Scalars.columns(scalars=[r.value for r in rows]))
