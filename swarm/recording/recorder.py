"""``clickswarm record``: the session, as it comes on the bus, in a rerun .rrd file.

The recorder subscribes to ``clickswarm/<session>/**`` and to liveliness, and
writes one .rrd per game (what it holds: :mod:`swarm.recording`). The world's
relay, ``robot/<id>/@tick``, is not under ``**``: it repeats what is recorded as it
came. :class:`Recorder` turns samples into rows (no zenoh in it); :func:`main` is
the process around it.

Crash safety: a recording to a file alone (no live viewer) appends each sample as it
came to a journal beside the file (:mod:`swarm.recording.journal`, one plain write a
flush, :class:`JournalTaker`) and builds the .rrd from it once the game is over
(:func:`fill`); with a live viewer, buffered rows are written to rerun and the stream
flushed on a thread of its own (:class:`DiskFlusher`). Either way what is on disk is
reported once ``FLUSH_SIM_S`` of sim time went by (but at most every ``FLUSH_S`` = 2 ms
of wall time) or every ``FLUSH_MAX_S`` of wall time (:func:`_due`), so a recorder
killed with SIGKILL loses less than the world's slack of 0.9 s of sim time in a lockstep
game, and at most 0.25 s in a realtime one. Robots, text logs and the closest pair
distance, which the reader does not need, go to a live viewer at most every
``VISUALS_S``.

What a write to rerun costs is mostly per write, not per message (bench/recorder_cpu.py):
each write is a few calls into pyarrow and rerun, tens of us each once their code is out
of the CPU's caches, and a trip through rerun's threads to the file. So the game's path
writes a journal instead, a build from it writes many rows a write (``BUILD_ROWS``), its
columns are built in as few calls as will do, and :meth:`Recorder.handle` keeps rows that
the garbage collector does not track, not the messages.
The recorder stops on SIGINT/SIGTERM or after recording the Event ``game_end``, and
then finalizes the file (footer). ``clickswarm record`` runs ``NICE`` nicer than the
game (``--nice``).
"""

from __future__ import annotations

import argparse
import itertools
import logging
import os
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath
from typing import Any

import msgspec
import numpy as np

from swarm import arena as arena_mod
from swarm import bus, commandline, messages
from swarm import messages as m
from swarm.recording.journal import JournalWriter, journal_of, read_journal
from swarm.recording.reader import ALIVE_ENTITY, BUS_ENTITY, LIVELINESS, PAYLOAD
from swarm.recording.rerun_log import (
    IDLE,
    TRUTH_COLOUR,
    BusRow,
    PathRow,
    RobotRow,
    ScalarRow,
    Stamped,
    TextRow,
    colour_of,
    log_arena,
    log_paths,
    log_raw,
    log_robot_label,
    log_robots,
    log_scalar,
    log_scalars,
    log_texts,
    open_stream,
    rgba,
    set_times,
)

log = logging.getLogger(__name__)

IDLE_RGBA, TRUTH_RGBA = rgba(IDLE), rgba(TRUTH_COLOUR)

# at most this often (wall time) ...: the world stays within RECORDER_SLACK_S (0.9 s) of
# sim time of what the recorder reported; a write every half of it leaves the report the
# other half to come, write and flush included (at 60x real time 0.45 sim s = 7.5 ms)
FLUSH_S = 0.002
FLUSH_SIM_S = 0.45  # ... once this much sim time went by ...
STATUS_KEY = "recorder/status"
FLUSH_MAX_S = 0.25  # ... or this much wall time (realtime games: 4 flushes a second)
# robot visuals (not needed to read the file back) at most this often to a live viewer
VISUALS_S = 0.25
# ``clickswarm record`` runs this much nicer than the game: in lockstep it is no part of the
# tick's critical path (the world waits for it only RECORDER_SLACK_S behind), so its work
# goes where the world and the agents leave a core idle instead of between them
NICE = 10


class Snapshot(Stamped, frozen=True):
    """Where the robots were at a tick, for the closest pair distance."""

    positions: tuple[tuple[float, float], ...]


ROUTES = 4096  # keys a recorder remembers (it forgets them all past this many)


class Route(msgspec.Struct, frozen=True, gc=False):
    """What :meth:`Recorder.handle` needs to know of a key, found once per key: its key
    relative to the session, the message it carries (None: none), whether that has a
    tick (``seq``) and a sim time (``t_s``) of its own and whether it is drawn."""

    rel: str
    cls: type[messages.Message] | None
    has_seq: bool = False
    has_t_s: bool = False
    drawn: bool = False


class Recorder:
    """Turns bus samples into rows and visuals; owns no zenoh state.

    :meth:`handle` decodes each sample strictly (a malformed one is dropped and
    counted, never recorded) and keeps a row of it, and when it is drawn the rows of its
    visuals (points, strips, text), not the message: a row is a Struct the garbage
    collector does not track, while each message kept until the next write was one more
    object for every collection to scan (keeping them doubled what a sample cost).
    :meth:`write` hands the rows to rerun in columns built once per write for
    all entities (:func:`~swarm.recording.rerun_log.send_grouped`: rerun's Python costs
    per call more than per row), the visuals' only when asked. A robot state's pose is
    drawn once: on ``robots/<id>/pose`` when the team steers by it, else (tracked) on
    ``robots/<id>/truth``, beside the tracker's."""

    def __init__(self, rec: Any, keys: bus.Keys, game: arena_mod.GameConfig | None) -> None:
        self.rec = rec
        self.keys = keys
        self._routes: dict[str, Route] = {}  # by full key: keys repeat
        self.drops = messages.DropCounter("recorder")
        self.arrival = itertools.count()
        self.tick = 0
        self.t_s = 0.0
        self.recorded = 0
        self.poses: dict[str, tuple[float, float]] = {}  # the latest, for the closest pair
        self.modes: dict[str, tuple[str, str]] = {}
        self._colours: dict[str, int] = {}  # rgba() of each robot's mode
        self._payloads: list[BusRow] = []
        self._alive: list[BusRow] = []
        self._robots: defaultdict[str, list[RobotRow]] = defaultdict(list)
        self._texts: defaultdict[str, list[TextRow]] = defaultdict(list)
        self._paths: defaultdict[str, list[PathRow]] = defaultdict(list)
        self._entities: dict[str, str] = {}
        self._closest: list[Snapshot] = []
        self._visuals: dict[type, Callable[[BusRow, Any], None]] = {
            m.Tick: self._on_tick, m.Pose: self._on_pose_message, m.RobotState: self._on_state,
            m.Path: self._on_text, m.Command: self._on_text, m.RightOfWay: self._on_text,
            m.Event: self._on_text}
        self.flushed_t_s = 0.0
        self._logged_drops = 0
        if game is not None:
            log_arena(rec, game)

    def _route(self, key: str) -> Route:
        if len(self._routes) >= ROUTES:
            self._routes.clear()
        rel = self.keys.relative(key)
        cls = bus.message_type(rel)
        fields = getattr(cls, "__struct_fields__", ())
        route = self._routes[key] = Route(rel, cls, "seq" in fields, "t_s" in fields,
                                          cls in self._visuals)
        return route

    def handle(self, kind: str, key: str, payload: bytes) -> bool:
        """Record one sample; True when it was the Event ``game_end``."""
        route = self._routes.get(key) or self._route(key)
        rel = route.rel
        if rel == STATUS_KEY:
            return False  # its own report: what it says is in the file already
        if kind.startswith("liveliness"):
            self._alive.append(BusRow(next(self.arrival), self.tick, self.t_s, rel,
                                      kind.rsplit(":", 1)[-1]))
            return False
        cls = route.cls
        if cls is None:
            self.drops.drop(rel, "no message type for this key")
            return False
        try:  # the route knows which fields the message has
            msg: Any = messages.decode(cls, payload)
        except messages.MessageError as exc:
            self.drops.drop(rel, exc)
            return False
        if cls is m.Tick:
            self.tick, self.t_s = msg.seq, msg.t_s
        # a per-tick message's own tick and time
        row = BusRow(next(self.arrival), msg.seq if route.has_seq else self.tick,
                     msg.t_s if route.has_t_s else self.t_s, rel, payload.decode())
        self._payloads.append(row)
        self.recorded += 1
        if route.drawn:  # now, so that only rows (which the GC does not track) are kept
            self._visuals[cls](row, msg)
        return cls is m.Event and msg.kind == "game_end"

    def _on_tick(self, row: BusRow, msg: m.Tick) -> None:
        if len(self.poses) >= 2:
            self._closest.append(Snapshot(row.arrival, row.tick, row.t_s,
                                          tuple(self.poses.values())))

    def _on_pose_message(self, row: BusRow, msg: m.Pose) -> None:
        self._on_pose(row.key, msg, row)

    def _on_pose(self, rel: str, msg: m.Pose, row: BusRow) -> None:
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

    def _on_state(self, row: BusRow, msg: m.RobotState) -> None:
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

    def _on_text(self, row: BusRow, msg: Any) -> None:
        """Paths, and commands, right of way and events as text logs."""
        rel = row.key
        if isinstance(msg, m.Path):
            self._paths["robots/" + rel.removeprefix("robot/")].append(
                PathRow(row.arrival, row.tick, row.t_s, msg))
            return
        if isinstance(msg, m.Command):
            target = msg.robot or ("fleet" if rel == "fleet/cmd" else rel.split("/")[1])
            entity, level = "log/commands", "WARN"
            text = f"{msg.issued_by}: {msg.op} {target}" + (f" {msg.policy}" if msg.policy else "")
        elif isinstance(msg, m.RightOfWay):
            entity, level = f"log/row/{msg.robot}", "DEBUG"
            text = (f"{msg.robot} {msg.kind} vs {msg.other} (remaining {msg.remaining_m:.2f} m, "
                    f"alteration {msg.alteration_cost_m:.2f} m)")
        else:
            entity, level = "log/events", "ERROR" if msg.kind == "collision" else "INFO"
            text = f"{msg.kind} {' '.join(msg.robots)}".strip()
        self._texts[entity].append(TextRow(row.arrival, row.tick, row.t_s, text, level))

    def flush(self, visuals: bool = True) -> None:
        """Write the buffered rows (and robot visuals) and push everything to the file."""
        self.write(visuals)
        self.rec.flush(timeout_sec=5.0)

    def status(self) -> m.RecorderStatus:
        """What :meth:`write` has handed to the stream (on disk once it is flushed)."""
        return m.RecorderStatus(seq=self.tick, t_s=self.t_s, messages=self.recorded,
                                dropped=self.drops.total)

    def write(self, visuals: bool = True) -> None:
        """Hand the buffered rows (and robot visuals) to the stream, without waiting."""
        if self._payloads:
            log_raw(self.rec, BUS_ENTITY, PAYLOAD, self._payloads)
            self._payloads = []
        if self._alive:
            log_raw(self.rec, ALIVE_ENTITY, LIVELINESS, self._alive)
            self._alive = []
        if visuals:
            self._write_visuals()
        self.flushed_t_s = self.t_s
        if self.drops.total != self._logged_drops:
            self._logged_drops = self.drops.total
            set_times(self.rec, next(self.arrival), self.tick, self.t_s)
            log_scalar(self.rec, "recorder/dropped", float(self.drops.total))

    def _write_visuals(self) -> None:
        """Hand robots, text logs, paths and the closest pair distance to the stream."""
        log_robots(self.rec, self._robots)
        log_texts(self.rec, self._texts)
        log_paths(self.rec, self._paths)
        for group in (self._robots, self._texts, self._paths):
            group.clear()
        if self._closest:
            closest = closest_pairs([s.positions for s in self._closest])
            log_scalars(self.rec, "metrics/closest_pair_m",
                        [ScalarRow(s.arrival, s.tick, s.t_s, d)
                         for s, d in zip(self._closest, closest, strict=True)])
            self._closest = []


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


# --- the process -------------------------------------------------------------------------------

class DiskFlusher:
    """Flushes the stream to the file on its own thread, then reports what is on disk.

    A flush waits for the file (tens of ms on a busy disk); done in the main loop it
    stopped the recorder taking in messages meanwhile, and the world, which stays
    within ``RECORDER_SLACK_S`` of the recorder, waited with it. Requests that come
    while a flush runs are folded into the next one (the latest status wins)."""

    def __init__(self, rec: Any, report: Callable[[m.RecorderStatus], None]) -> None:
        self._rec, self._report = rec, report
        self._cond = threading.Condition()
        self._pending: m.RecorderStatus | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="recorder-flush", daemon=True)
        self._thread.start()

    def request(self, status: m.RecorderStatus) -> None:
        """Flush what was written so far, then report ``status``."""
        with self._cond:
            self._pending = status
            self._cond.notify()

    def close(self) -> None:
        """Finish the pending flush and stop."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join()

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._pending is None:
                    return
                status, self._pending = self._pending, None
            self._rec.flush(timeout_sec=5.0)
            self._report(status)


def check_output(out: str, viewer: str | None, flag: str = "--out") -> None:
    """The recording's file name and viewer, checked (``play`` checks them up front)."""
    target = FilePath(out)
    if target.suffix != ".rrd":
        raise ValueError(f"{flag} {out}: expected a .rrd file name")
    if not target.parent.is_dir():
        raise ValueError(f"{flag} {out}: directory {target.parent} does not exist")
    if viewer not in (None, "spawn") and "://" not in viewer:
        raise ValueError(f"--viewer {viewer}: expected 'spawn' or a URL like "
                         "rerun+http://127.0.0.1:9876/proxy")


def main(options: bus.BusOptions, out: str, viewer: str | None, config: str | None,
         stop: threading.Event | None = None, nice: int = 0) -> int:
    stop = bus.stop_on_signals(stop)
    if not 0 <= nice <= 19:
        raise ValueError(f"--nice {nice}: expected 0 (as nice as the game) to 19")
    if nice:
        os.nice(nice)  # before any thread starts (zenoh's, rerun's, a spawned viewer): they
        # inherit it
    check_output(out, viewer)
    game = arena_mod.load_game(config) if config else None
    keys = bus.Keys(options.session)
    # the stream (seconds to load rerun and start it on a busy host) before the recorder
    # says it is up; a file-only game's rows go to it after the game, from the journal
    rec = open_stream(out, viewer, game.arena if game else None)
    recorder = Recorder(rec, keys, game)
    with bus.open_session(options) as session:
        inbox = bus.Inbox(session)
        inbox.subscribe(keys.all)
        inbox.subscribe(keys("alive/**"), kind="liveliness")
        token = session.liveliness().declare_token(keys.alive("recorder", "recorder"))
        log.info("recording session %s to %s", options.session, out)
        status = session.declare_publisher(keys(STATUS_KEY))
        try:
            if viewer is None:
                _journal_game(inbox, keys, FilePath(out), config, stop, status)
            else:
                _stream_game(inbox, recorder, stop, status)
        finally:
            token.undeclare()
    if viewer is None:  # off the bus: the game is over, nobody waits for this
        fill(recorder, journal_of(out))
    rec.disconnect()
    log.info("recorded %d messages to %s (%d dropped)", recorder.recorded, out,
             recorder.drops.total)
    return 0


def _journal_game(inbox: bus.Inbox, keys: bus.Keys, out: FilePath, config: str | None,
                  stop: threading.Event, status: Any) -> None:
    """A file-only game: every sample into the journal, written and reported when due."""
    taker = JournalTaker(JournalWriter(journal_of(out), keys.session, config), keys)
    try:
        _loop(inbox, taker, stop, lambda: status.put(messages.encode(taker.status())))
    finally:
        taker.journal.close()


def _stream_game(inbox: bus.Inbox, recorder: Recorder, stop: threading.Event,
                 status: Any) -> None:
    """A game watched live: rows to rerun as they come, flushed on a thread of its own."""
    flusher = DiskFlusher(recorder.rec, lambda s: status.put(messages.encode(s)))
    try:
        _loop(inbox, recorder, stop, lambda: flusher.request(recorder.status()))
    finally:
        flusher.close()
        recorder.flush()


BUILD_ROWS = 20_000  # samples a write when a recording is built from its journal


def fill(recorder: Recorder, journal: FilePath) -> None:
    """The journal's samples through ``recorder`` (the rows and visuals a recorder
    watching the game would have written, in writes of ``BUILD_ROWS``), then the journal
    deleted: the recording is whole."""
    _, frames = read_journal(journal)
    for n, item in enumerate(frames, 1):
        recorder.handle(*item)
        if n % BUILD_ROWS == 0:
            recorder.write()
    recorder.flush()
    journal.unlink()


def finish(out: FilePath) -> None:
    """Build the recording ``out`` anew from the journal a stopped recorder left."""
    header, _ = read_journal(journal_of(out))
    game = arena_mod.load_game(header["config"]) if header.get("config") else None
    rec = open_stream(str(out), None, game.arena if game else None)
    fill(Recorder(rec, bus.Keys(header["session"]), game), journal_of(out))
    rec.disconnect()


class JournalTaker:
    """A file-only game's samples into the journal as they come (:meth:`handle`), each
    written at :meth:`write` (one plain write: no rerun in the game's path), keeping the
    game's tick and sim time from its clock for the report."""

    def __init__(self, journal: JournalWriter, keys: bus.Keys) -> None:
        self.journal = journal
        self.tick, self.t_s, self.flushed_t_s, self.taken = 0, 0.0, 0.0, 0
        self._clock, self._event, self._status = keys.clock, keys.event, keys(STATUS_KEY)

    def handle(self, kind: str, key: str, payload: bytes) -> bool:
        """Take one sample; True when it was the Event ``game_end``."""
        if key == self._status:
            return False  # its own report
        self.journal.add(kind, key, payload)
        if kind != "data":
            return False
        self.taken += 1
        try:  # a malformed one is dropped and counted when the recording is built
            if key == self._clock:
                tick = messages.decode(m.Tick, payload)
                self.tick, self.t_s = tick.seq, tick.t_s
            elif key == self._event:
                return messages.decode(m.Event, payload).kind == "game_end"
        except messages.MessageError:
            pass
        return False

    def write(self, visuals: bool = True) -> None:
        self.journal.flush()
        self.flushed_t_s = self.t_s

    def status(self) -> m.RecorderStatus:
        """What is on disk: the game up to this tick, ``taken`` messages (their checks,
        and what they drop, come when the recording is built)."""
        return m.RecorderStatus(seq=self.tick, t_s=self.t_s, messages=self.taken, dropped=0)


def _due(recorder: Recorder | JournalTaker, last: float) -> float:
    """When (monotonic time) the next write is due, the last one at ``last``: ``FLUSH_S``
    after it once ``FLUSH_SIM_S`` of sim time went by unwritten, else ``FLUSH_MAX_S``."""
    behind = recorder.t_s - recorder.flushed_t_s >= FLUSH_SIM_S
    return last + (FLUSH_S if behind else FLUSH_MAX_S)


def _loop(inbox: bus.Inbox, recorder: Recorder | JournalTaker, stop: threading.Event,
          report: Callable[[], None]) -> None:
    """Take in samples, write (visuals at most every ``VISUALS_S``) and ``report`` when
    :func:`_due`, until ``stop`` or the game's end."""
    last = last_visuals = time.monotonic()
    while not stop.is_set():
        item = inbox.get(timeout=max(0.0, _due(recorder, last) - time.monotonic()))
        if item is not None and recorder.handle(*item):
            log.debug("game_end: stopping")
            return
        now = time.monotonic()
        if now >= _due(recorder, last):
            visuals = now - last_visuals >= VISUALS_S
            recorder.write(visuals)
            report()
            last = now
            last_visuals = now if visuals else last_visuals
    for item in inbox.drain():  # what arrived before the signal
        if recorder.handle(*item):
            return


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "record", """
            record the session to a rerun .rrd file

            Record every message of a game's session (and who is up, from the liveliness
            tokens) to a rerun .rrd file, with the arena and the robots drawn for the rerun
            viewer; in lockstep the world waits for it, so a recorder killed at any moment
            loses less than a second of the game. Ends on game_end, SIGINT or SIGTERM.
            play --record FILE starts one.""",
        examples=["clickswarm record --out game.rrd --config A --connect tcp/127.0.0.1:7447",
                  "clickswarm record --out game.rrd --viewer spawn --connect "
                  "tcp/127.0.0.1:7447"],
        func=lambda a: main(bus.BusOptions.from_args(a), a.out, a.viewer, a.config,
                            nice=a.nice))
    p.add_argument("--out", required=True, metavar="FILE.rrd", help="the recording to write")
    p.add_argument("--viewer", metavar="spawn|URL",
                   help="also stream to a rerun viewer: 'spawn' one, or a gRPC URL")
    p.add_argument("--config", metavar="GAME",
                   help="game configuration whose arena and points are logged (A, C, ...)")
    p.add_argument("--nice", type=int, default=NICE, metavar="N",
                   help="run N nicer than the game (0: as nice as it)")
    bus.add_bus_arguments(p)
