"""The recorder's journal: a file-only recording's samples, as they came, until the game
ends and the .rrd is built from them.

Writing a game straight into rerun costs a few hundred us a write whatever it holds,
and the world waits on each write (in lockstep it stays within 0.9 s of sim time of
what the recorder reported on disk). So a recorder with no live viewer appends every
sample to ``FILE.rrd.journal`` instead, one plain ``write`` a flush, and builds
``FILE.rrd`` from the journal once the game is over (:func:`swarm.recording.recorder.build`),
then deletes it. A journal left beside a recording (or instead of it) means the recorder
was stopped before it finished: :mod:`swarm.recording.reader` reads the journal then,
and ``clickswarm replay FILE.rrd`` builds the recording from it first.

The file: ``CSJ1``, a JSON header (u16 length: ``session``, and ``config``, the game
whose arena is drawn, or null), then one frame a sample:
kind (u8: 0 data, 1 liveliness put, 2 liveliness delete), the key as it came
(``clickswarm/<session>/...``; u16 length, UTF-8), the payload (u32 length, the bytes
as they came). A frame
cut short (a recorder killed mid-write) ends the journal; the frames before it stand.
"""

from __future__ import annotations

import json
import logging
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

MAGIC = b"CSJ1"
SUFFIX = ".journal"
KINDS = ("data", "liveliness:put", "liveliness:delete")
_KIND = {k: i for i, k in enumerate(KINDS)}
_NAME = struct.Struct("<H")
_FRAME = struct.Struct("<BHI")  # kind, key length, payload length


def journal_of(recording: str | os.PathLike[str]) -> Path:
    """The journal of a recording: ``game.rrd`` -> ``game.rrd.journal``."""
    path = Path(recording)
    return path.with_name(path.name + SUFFIX)


class JournalWriter:
    """Appends samples in memory (:meth:`add`) and to the file at :meth:`flush`: one
    ``write`` of everything since the last, which a SIGKILL cannot undo."""

    def __init__(self, path: Path, session: str, config: str | None) -> None:
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        header = json.dumps({"session": session, "config": config}).encode()
        self._buffer = bytearray(MAGIC + _NAME.pack(len(header)) + header)
        self.flush()

    def add(self, kind: str, key: str, payload: bytes) -> None:
        k = key.encode()
        self._buffer += _FRAME.pack(_KIND[kind], len(k), len(payload))
        self._buffer += k
        self._buffer += payload

    def flush(self) -> None:
        done = os.write(self._fd, self._buffer)
        while done < len(self._buffer):  # a write cut short (a full disk, a signal)
            done += os.write(self._fd, self._buffer[done:])
        self._buffer.clear()

    def close(self) -> None:
        self.flush()
        os.close(self._fd)


def read_journal(path: Path) -> tuple[dict[str, Any], Iterator[tuple[str, str, bytes]]]:
    """The header (``session``, ``config``) and ``(kind, key, payload)`` of every whole
    frame, as :meth:`JournalWriter.add` took them; ValueError (one line naming the file)
    when it is no journal."""
    data = path.read_bytes()
    at = len(MAGIC) + _NAME.size
    try:
        if not data.startswith(MAGIC):
            raise ValueError
        (n,) = _NAME.unpack_from(data, len(MAGIC))
        header = json.loads(data[at:at + n])
        if not isinstance(header, dict) or not isinstance(header.get("session"), str):
            raise ValueError
    except (ValueError, struct.error):
        raise ValueError(f"journal {path}: not a clickswarm journal") from None
    return header, _frames(path, data, at + n)


def _frames(path: Path, data: bytes, at: int) -> Iterator[tuple[str, str, bytes]]:
    view = memoryview(data)
    while at < len(data):
        if at + _FRAME.size > len(data):
            break
        kind, nk, npay = _FRAME.unpack_from(data, at)
        end = at + _FRAME.size + nk + npay
        if end > len(data) or kind >= len(KINDS):
            break
        key_at = at + _FRAME.size
        yield KINDS[kind], bytes(view[key_at:key_at + nk]).decode(), \
            bytes(view[key_at + nk:end])
        at = end
    if at < len(data):
        log.warning("journal %s: cut after byte %d of %d (the recorder was killed?); "
                    "reading the whole frames before it", path, at, len(data))
