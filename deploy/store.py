"""``OUT/games.jsonl``: every finished game of an experiment, one JSON line each, appended
and flushed to disk as the game ends, so a run that is killed loses at most the games in
flight and ``experiment --resume`` plays only the missing ones.

A record is keyed by its condition's label, configuration and seed, and holds what makes
the game the one it is: each robot's policy (a built-in's spec, ``fixed:range_cm=25``;
a mined policy's file by the sha256 of its bytes, ``mined:sha256:...``), the scripted
operator and the game's end (``--max-sim-time``). A record whose policy or end differs
from the run's is stale: its game is played again (and a line says so), so a table never
mixes games of an old policy file with a new one's; the stale record stays in the file
(the file is only ever appended to), superseded by the new one. A failed game's record
is kept too (its error), and played again on ``--resume``. A line cut short (a run killed
while writing it) is dropped with a warning.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any, BinaryIO

log = logging.getLogger(__name__)

GAMES_JSONL = "games.jsonl"
Key = tuple[str, str, int]  # condition label, configuration, seed


def key_of(record: dict[str, Any]) -> Key:
    return str(record["condition"]), str(record["config"]), int(record["seed"])


def file_hash(path: str) -> str:
    with open(path, "rb") as f:
        return "sha256:" + hashlib.sha256(f.read()).hexdigest()


def policy_of(team: dict[str, str], persona: str | None) -> dict[str, str]:
    """What a record says each robot played: a built-in's spec, a mined file's hash (its
    ``@MODE`` kept), and the scripted operator who clicked, if any."""
    out = {}
    for robot, spec in team.items():
        if spec.startswith("mined:"):
            path, at, mode = spec.removeprefix("mined:").partition("@")
            out[robot] = f"mined{at}{mode}:{file_hash(path)}"
        else:
            out[robot] = spec
    if persona:
        out["operator"] = f"scripted:{persona}"
    return out


def read(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The records of ``path`` and the offset after its last whole line; a line that is
    not a record (a write cut short) is left out with a warning."""
    records: list[dict[str, Any]] = []
    if not path.exists():
        return records, 0
    data = path.read_bytes()
    for number, line in enumerate(data.splitlines(keepends=True), 1):
        try:
            if not line.endswith(b"\n"):
                raise ValueError("no end of line")
            record = json.loads(line)
            key_of(record)
        except (ValueError, KeyError, TypeError):
            where = f"line {number}" + (", the last," if not line.endswith(b"\n") else "")
            log.warning("%s: %s is not a whole game record (%d bytes; a run killed while "
                        "writing it?); ignored (a game it held is played again)", path, where,
                        len(line))
            continue
        records.append(record)
    return records, data.rfind(b"\n") + 1


class GameStore:
    """``OUT/games.jsonl`` open for appending; ``kept``: an earlier run's records by key
    (with ``resume``, the latest of each; else none, and the file starts anew)."""

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.kept: dict[Key, dict[str, Any]] = {}
        if resume:
            records, end = read(path)
            self.kept = {key_of(r): r for r in records}
            if path.exists() and end < path.stat().st_size:
                with path.open("r+b") as f:  # drop a cut line: the next record starts clean
                    f.truncate(end)
        elif path.exists() and path.stat().st_size:
            log.info("%s: starting anew (--resume would keep its games)", path)
            path.write_bytes(b"")
        self._file: BinaryIO = path.open("ab")

    def append(self, record: dict[str, Any]) -> None:
        """Write one record and put it on disk before the next game's."""
        self._file.write(json.dumps(record, separators=(",", ":")).encode() + b"\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> GameStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
