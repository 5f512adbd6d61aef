"""Read a clickswarm recording (.rrd) back: the bus messages, in the order they arrived.

The recorder (:mod:`swarm.recording`) stores every bus payload verbatim as the
text component ``payload`` of entity ``bus``, next to its relative ``key``
(``robot/r1/pose``), indexed by the ``arrival`` sequence timeline (plus ``tick``
and ``sim_time``); every liveliness change as ``liveliness`` (``put``/``delete``)
with its key (``alive/<role>/<id>``) on ``bus/alive``. This
module reads them with rerun's own reader (``rerun.chunk.RrdReader``, rerun 0.41)
and decodes them with the schema in :mod:`swarm.messages`.

A recorder with no live viewer writes a journal during the game and the .rrd from it
at the end (:mod:`swarm.recording.journal`); one stopped before it finished leaves the
journal (``FILE.rrd.journal``), which is read instead, with a warning, as the recorder
would have recorded it (malformed messages dropped). A recorder killed mid-write of
an .rrd leaves a file with no footer and possibly half a frame at the end; the
complete frames before it are read (with a warning). Anything else wrong with a file
is a :class:`ValueError` naming the file.
"""

from __future__ import annotations

import logging
import os
import struct
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm import bus, messages
from swarm.recording.journal import journal_of, read_journal

log = logging.getLogger(__name__)

BUS_ENTITY = "bus"
ALIVE_ENTITY = "bus/alive"
KEY = "key"
ARRIVAL = "arrival"
PAYLOAD = "payload"
LIVELINESS = "liveliness"

_FILE_HEADER = 12  # b"RRF2" + version + options
_FRAME_HEADER = struct.Struct("<QQ")  # kind, payload length


@dataclass(frozen=True)
class Alive:
    """A liveliness change: process ``role``/``ident`` came up (``alive``) or went away."""

    arrival: int
    role: str
    ident: str
    alive: bool


@dataclass(frozen=True)
class _Row:
    arrival: int
    key: str
    component: str
    value: str


def read_messages(path: str | os.PathLike[str]) -> Iterator[tuple[str, messages.Message]]:
    """``(relative key, message)`` for every message in the recording, in arrival order."""
    where = f"recording {path}"
    out: list[tuple[str, messages.Message]] = []
    for row in _rows(path):
        if row.component != PAYLOAD:
            continue
        cls = bus.message_type(row.key)
        if cls is None:
            raise ValueError(f"{where}: key {row.key!r} (arrival {row.arrival}) carries no "
                             f"known message type")
        try:
            out.append((row.key, messages.decode(cls, row.value.encode())))
        except messages.MessageError as exc:
            raise ValueError(f"{where}: message {row.arrival} on {row.key} does not decode "
                             f"({exc})") from None
    return iter(out)


def read_liveliness(path: str | os.PathLike[str]) -> list[Alive]:
    """Every liveliness change the recorder saw (history first), in arrival order."""
    out = []
    for row in _rows(path):
        if row.component == LIVELINESS:
            parts = row.key.split("/")
            if len(parts) == 3 and parts[0] == "alive":
                out.append(Alive(row.arrival, parts[1], parts[2], row.value == "put"))
    return out


def read_payloads(path: str | os.PathLike[str]) -> list[tuple[int, str, bytes]]:
    """``(arrival, relative key, exact payload bytes)`` of every bus message, in order."""
    return [(r.arrival, r.key, r.value.encode()) for r in _rows(path) if r.component == PAYLOAD]


def _rows(path: str | os.PathLike[str]) -> list[_Row]:
    where = f"recording {path}"
    file = Path(path)
    journal = journal_of(file)
    if journal.is_file():
        log.warning("%s: not finished (the recorder was stopped before the game's end); "
                    "reading its journal %s", where, journal)
        return _journal_rows(journal)
    if not file.is_file():
        raise ValueError(f"{where}: no such file")
    cut = _complete_length(file)
    if cut is None:
        return _read_rows(file, where, file)
    log.warning("%s: truncated after byte %d of %d (the recorder was killed?); reading the "
                "complete part", where, cut, file.stat().st_size)
    with tempfile.TemporaryDirectory(prefix="clickswarm-rrd-") as tmp:
        part = Path(tmp) / "part.rrd"
        with file.open("rb") as src, part.open("wb") as dst:
            dst.write(src.read(cut))
        return _read_rows(part, where, file)


def _journal_rows(journal: Path) -> list[_Row]:
    """The rows a recorder would have written of the journal's samples: liveliness
    changes, and every message that decodes (the rest dropped, as the recorder drops
    them)."""
    header, frames = read_journal(journal)
    keys = bus.Keys(header["session"])
    rows: list[_Row] = []
    for kind, key, payload in frames:
        rel = keys.relative(key)
        if kind != "data":
            rows.append(_Row(len(rows), rel, LIVELINESS, kind.rsplit(":", 1)[-1]))
            continue
        cls = bus.message_type(rel)
        if cls is None:
            continue
        try:
            messages.decode(cls, payload)
        except messages.MessageError:
            continue
        rows.append(_Row(len(rows), rel, PAYLOAD, payload.decode()))
    return rows


def _complete_length(file: Path) -> int | None:
    """Length of the complete frames if the file ends in half a frame, else None.

    An .rrd is a 12-byte header then frames ``(kind u64, length u64, payload)``."""
    size = file.stat().st_size
    if size < _FILE_HEADER:
        return None  # the reader says what is wrong
    offset = _FILE_HEADER
    with file.open("rb") as f:
        if f.read(3) != b"RRF":  # no rerun file at all (FourCC RRF2): the reader says so
            return None
        f.seek(offset)
        while offset < size:
            header = f.read(_FRAME_HEADER.size)
            if len(header) < _FRAME_HEADER.size:
                return offset
            kind, length = _FRAME_HEADER.unpack(header)
            if offset + _FRAME_HEADER.size + length > size:
                return offset
            if kind == 0:  # end of stream, whole (the footer's trailer follows)
                return None
            offset += _FRAME_HEADER.size + length
            f.seek(offset)
    return None


def _read_rows(file: Path, where: str, original: Path) -> list[_Row]:
    """The rows of ``file``: ``original`` itself, or the complete part of it copied."""
    import rerun as rr

    rows: list[_Row] = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer": a recorder killed mid-game
            reader = rr.chunk.RrdReader(file)
            if not reader.recordings():
                raise ValueError(f"{where}: no recording in the file")
            stream = reader.stream().filter(content=f"/{BUS_ENTITY}/**", is_static=False)
            for chunk in stream:
                rows.extend(_chunk_rows(chunk))
    except ValueError as exc:
        if str(exc).startswith(where):
            raise
        raise ValueError(f"{where}: {exc}") from None
    except (RuntimeError, OSError) as exc:
        why = str(exc).replace(str(file), str(original))  # not the copy's temporary name
        raise ValueError(f"{where}: not a readable rerun file ({why})") from None
    rows.sort(key=lambda r: r.arrival)
    return rows


def _chunk_rows(chunk: Any) -> Iterator[_Row]:
    batch = chunk.to_record_batch()
    names = batch.schema.names
    if ARRIVAL not in names or KEY not in names:
        return
    arrivals = batch.column(ARRIVAL).to_pylist()
    keys = batch.column(KEY).to_pylist()
    for component in (PAYLOAD, LIVELINESS):
        if component not in names:
            continue
        values = batch.column(component).to_pylist()
        for arrival, key, value in zip(arrivals, keys, values, strict=True):
            if key and value:
                yield _Row(int(arrival), key[0], component, value[0])
