"""``clickswarm record``: the session, as it comes on the bus, in a rerun .rrd file.

The recorder subscribes to ``clickswarm/<session>/**`` and to liveliness, and
writes one .rrd per game (what it holds: :mod:`swarm.recording`). The world's
relay, ``robot/<id>/@tick``, is not under ``**``: it repeats what is recorded as it
came. :class:`Recorder` turns samples into rows (no zenoh in it); :func:`main` is
the process around it.

Crash safety: the bus layer (what the reader reads) is written and the stream flushed to
the file (on a thread of its own, :class:`DiskFlusher`, which then reports what is on disk)
once ``FLUSH_SIM_S`` of sim time went by (but at most every ``FLUSH_S`` = 2 ms of wall
time) or every ``FLUSH_MAX_S`` of wall time (:func:`_due`), so a recorder killed with
SIGKILL loses less than the world's slack of 0.9 s of sim time in a lockstep game, and at
most 0.25 s in a realtime one. The visual layer (robots, paths, text logs, the closest pair
distance: :mod:`.visuals`), which the reader does not need, is drawn from the rows kept
every ``VISUALS_S`` for a live viewer; for the file alone, once, at the end (on
``game_end``, SIGINT/SIGTERM or any other exit after the bus layer is on disk and the
recorder's liveliness token is gone, so the world does not wait for it). A recorder
killed with SIGKILL leaves a file without it, which ``clickswarm replay`` draws from the
bus layer.

What a recording costs is mostly per write, not per message (bench/recorder_cpu.py):
each write is a few calls into pyarrow and rerun, tens of us each once their code is out
of the CPU's caches, and a trip through rerun's threads to the file. So a write holds as
many rows as crash safety lets it (``FLUSH_SIM_S``), its columns are built in as few calls
as will do, the visual layer of a file is sent in one call per entity for the whole game,
and :meth:`Recorder.handle` keeps rows that the garbage collector does not track, not the
messages. The recorder stops on SIGINT/SIGTERM or after recording the Event ``game_end``,
and then finalizes the file (footer). ``clickswarm record`` runs ``NICE`` nicer than the
game (``--nice``).
"""

from __future__ import annotations

import argparse
import itertools
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path as FilePath
from typing import Any

import msgspec

from swarm import arena as arena_mod
from swarm import bus, messages
from swarm import messages as m
from swarm.recording.reader import ALIVE_ENTITY, BUS_ENTITY, LIVELINESS, PAYLOAD
from swarm.recording.rerun_log import BusRow, log_arena, log_raw, log_scalar, open_stream, set_times
from swarm.recording.visuals import DRAWN, Drawing

log = logging.getLogger(__name__)

# at most this often (wall time) ...: the world stays within RECORDER_SLACK_S (0.9 s) of
# sim time of what the recorder reported; a write every half of it leaves the report the
# other half to come, write and flush included (at 60x real time 0.45 sim s = 7.5 ms)
FLUSH_S = 0.002
FLUSH_SIM_S = 0.45  # ... once this much sim time went by ...
STATUS_KEY = "recorder/status"
FLUSH_MAX_S = 0.25  # ... or this much wall time (realtime games: 4 flushes a second)
# the visual layer (not needed to read the file back) at most this often to a live viewer ...
VISUALS_S = 0.25
# ... and to the file alone, which no one watches grow, never during the game: once, at the
# end (each write of it costs a few ms, an archetype's columns and a send per entity)
VISUALS_FILE_S = math.inf
# ``clickswarm record`` runs this much nicer than the game: in lockstep it is no part of the
# tick's critical path (the world waits for it only RECORDER_SLACK_S behind), so its work
# goes where the world and the agents leave a core idle instead of between them
NICE = 10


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
    """Turns bus samples into rows; owns no zenoh state.

    :meth:`handle` decodes each sample strictly (a malformed one is dropped and
    counted, never recorded) and keeps a row of it, and when it is drawn the rows of its
    visuals (:class:`~swarm.recording.visuals.Drawing`), not the message: a row is a
    Struct the garbage collector does not track. :meth:`write` hands the bus rows to rerun
    in one call per entity (:func:`~swarm.recording.rerun_log.log_raw`), and, when asked,
    the visual rows kept: every ``VISUALS_S`` for a live viewer, and for the file alone
    once, at the end (:meth:`flush`), each entity's in one call for the whole game."""

    def __init__(self, rec: Any, keys: bus.Keys, game: arena_mod.GameConfig | None) -> None:
        self.rec = rec
        self.keys = keys
        self._routes: dict[str, Route] = {}  # by full key: keys repeat
        self.drops = messages.DropCounter("recorder")
        self.arrival = itertools.count()
        self.tick = 0
        self.t_s = 0.0
        self.recorded = 0
        self._payloads: list[BusRow] = []
        self._alive: list[BusRow] = []
        self.drawing = Drawing(rec)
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
                                          cls in DRAWN)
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
        if route.drawn:  # its visual rows now, from the message decoded: not kept
            self.drawing.add(row, msg)
        return cls is m.Event and msg.kind == "game_end"

    def flush(self) -> None:
        """Write every row handed in, the visual layer of those not drawn yet too, and push
        everything to the file."""
        self.write(visuals=True)
        self.rec.flush(timeout_sec=5.0)

    def status(self) -> m.RecorderStatus:
        """What :meth:`write` has handed to the stream (on disk once it is flushed)."""
        return m.RecorderStatus(seq=self.tick, t_s=self.t_s, messages=self.recorded,
                                dropped=self.drops.total)

    def write(self, visuals: bool = True) -> None:
        """Hand the buffered bus rows (and, with ``visuals``, the visual layer of the rows
        not drawn yet) to the stream, without waiting."""
        if self._payloads:
            log_raw(self.rec, BUS_ENTITY, PAYLOAD, self._payloads)
            self._payloads = []
        if self._alive:
            log_raw(self.rec, ALIVE_ENTITY, LIVELINESS, self._alive)
            self._alive = []
        if visuals:
            self.drawing.send()
        self.flushed_t_s = self.t_s
        if self.drops.total != self._logged_drops:
            self._logged_drops = self.drops.total
            set_times(self.rec, next(self.arrival), self.tick, self.t_s)
            log_scalar(self.rec, "recorder/dropped", float(self.drops.total))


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
    with bus.open_session(options) as session:
        inbox = bus.Inbox(session)
        inbox.subscribe(keys.all)
        inbox.subscribe(keys("alive/**"), kind="liveliness")
        rec = open_stream(out, viewer, game.arena if game else None)
        recorder = Recorder(rec, keys, game)
        token = session.liveliness().declare_token(keys.alive("recorder", "recorder"))
        log.info("recording session %s to %s", options.session, out)
        status = session.declare_publisher(keys(STATUS_KEY))
        flusher = DiskFlusher(rec, lambda s: status.put(messages.encode(s)))
        try:
            _loop(inbox, recorder, stop, lambda: flusher.request(recorder.status()),
                  VISUALS_S if viewer else VISUALS_FILE_S)
        finally:
            flusher.close()
            recorder.write(visuals=False)  # the bus layer whole on disk, then the token
            rec.flush(timeout_sec=5.0)  # goes: the world is not kept waiting for the
            token.undeclare()  # visual layer, which a file alone gets now (Recorder.flush)
            recorder.flush()
            rec.disconnect()
    log.info("recorded %d messages to %s (%d dropped)", recorder.recorded, out,
             recorder.drops.total)
    return 0


def _due(recorder: Recorder, last: float) -> float:
    """When (monotonic time) the next write is due, the last one at ``last``: ``FLUSH_S``
    after it once ``FLUSH_SIM_S`` of sim time went by unwritten, else ``FLUSH_MAX_S``."""
    behind = recorder.t_s - recorder.flushed_t_s >= FLUSH_SIM_S
    return last + (FLUSH_S if behind else FLUSH_MAX_S)


def _loop(inbox: bus.Inbox, recorder: Recorder, stop: threading.Event,
          report: Callable[[], None], visuals_s: float = VISUALS_S) -> None:
    """Take in samples, write (visuals at most every ``visuals_s``) and ``report`` when
    :func:`_due`, until ``stop`` or the game's end."""
    last = last_visuals = time.monotonic()
    while not stop.is_set():
        item = inbox.get(timeout=max(0.0, _due(recorder, last) - time.monotonic()))
        if item is not None and recorder.handle(*item):
            log.debug("game_end: stopping")
            return
        now = time.monotonic()
        if now >= _due(recorder, last):
            visuals = now - last_visuals >= visuals_s
            recorder.write(visuals)
            report()
            last = now
            last_visuals = now if visuals else last_visuals
    for item in inbox.drain():  # what arrived before the signal
        if recorder.handle(*item):
            return


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record the session to a rerun .rrd file")
    p.add_argument("--out", required=True, metavar="FILE.rrd", help="the recording to write")
    p.add_argument("--viewer", metavar="spawn|URL",
                   help="also stream to a rerun viewer: 'spawn' one, or a gRPC URL")
    p.add_argument("--config", metavar="GAME",
                   help="game configuration whose arena and points are logged (A, C, ...)")
    p.add_argument("--nice", type=int, default=NICE, metavar="N",
                   help=f"run N nicer than the game (default {NICE}; 0: as nice as it)")
    bus.add_bus_arguments(p)
    p.set_defaults(func=lambda a: main(bus.BusOptions.from_args(a), a.out, a.viewer, a.config,
                                       nice=a.nice))
