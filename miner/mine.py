"""The miner's pipeline: recordings -> games -> balanced state vectors -> tree -> outputs.

The paper's sections 3.2 and 4: the clickstream of each recorded game is
replayed to rebuild the state at every tick; state vectors are balanced, a
pruned entropy decision tree (C4.5's criterion) is trained and reported as
Tables 1 and 4 and Figs. 3 and 7. With ``by_operator`` the clicks are grouped by
``Command.issued_by`` and each operator gets a policy of their own, as the
paper's human players #1 and #2 did. Fleet-wide commands (``fleet/cmd``) are not
clicks on a robot and are left out.

Recordings are .rrd files read by :func:`swarm.rrd.read_messages`, or
``.jsonl`` message dumps (one ``{"key": ..., "message": {...}}`` per line; the
type follows from the key), which tests and tools can write without the bus.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from miner.game import Game, game_from_messages
from miner.report import Source, sha256_file, write_outputs
from miner.train import FOLDS, fit
from miner.vectors import training_set
from swarm.features import DEFAULT_SET, feature_set

if TYPE_CHECKING:
    from swarm.messages import Message

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Mined:
    """One written policy: its folder, operator and headline figures."""

    out: Path
    operator: str | None
    doc: dict


def read_recording(path: str | Path) -> Iterator[tuple[str, Message]]:
    """``(key, message)`` pairs of a recording (.rrd via swarm.rrd, or .jsonl)."""
    path = Path(path)
    if str(path).endswith(".jsonl"):
        return read_jsonl(path)
    from swarm import rrd

    return iter(rrd.read_messages(path))


def read_jsonl(path: Path) -> Iterator[tuple[str, Message]]:
    from swarm import bus, messages

    with path.open("rb") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                cls = bus.message_type(row["key"])
                if cls is None:
                    continue
                yield row["key"], messages.decode(cls, json.dumps(row["message"]).encode())
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"recording {path}: line {n} is corrupt or truncated "
                                 f"({exc})") from None


def write_jsonl(items: Iterable[tuple[str, Message]], path: str | Path) -> None:
    from swarm import messages

    with open(path, "w", encoding="utf-8") as f:
        for key, msg in items:
            f.write(json.dumps({"key": key, "message": messages.to_dict(msg)}) + "\n")


def load_game(path: Path) -> tuple[Game, Source]:
    """One recording, checked: it must exist, read cleanly and hold operator clicks."""
    if not path.exists():
        raise ValueError(f"recording {path}: no such file")
    if not path.is_file():
        raise ValueError(f"recording {path}: not a file")
    game = game_from_messages(read_recording(path), source=str(path))
    if not game.clicks:
        extra = f" ({game.fleet_commands} fleet-wide commands do not count)" \
            if game.fleet_commands else ""
        raise ValueError(f"recording {path}: no operator clicks (per-robot pause/resume/"
                         f"toggle commands){extra}; nothing to mine")
    source = Source(path=str(path), sha256=sha256_file(path), ticks=len(game.seq),
                    clicks=len(game.clicks), fleet_commands=game.fleet_commands)
    return game, source


def operator_dir(name: str) -> str:
    """A folder name for an operator id (``operator:web`` -> ``operator_web``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "operator"


def mine_games(games: Sequence[Game], sources: Sequence[Source], out: Path,
               by_operator: bool = False, folds: int = FOLDS,
               features: str = DEFAULT_SET) -> list[Mined]:
    groups: list[str | None] = [None]
    if by_operator:
        groups = sorted({op for g in games for op in g.operators})  # type: ignore[assignment]
    mined = []
    for operator in groups:
        ds = training_set(games, operator, features)
        if len(ds) == 0:
            raise ValueError(f"operator {operator or 'all'}: no usable clicks (all in "
                             "collision states or without poses)")
        result = fit(ds.X, ds.y, folds=folds)
        where = out / operator_dir(operator) if operator else out
        srcs = [s for s, g in zip(sources, games, strict=True)
                if operator is None or operator in g.operators]
        doc = write_outputs(where, result, ds, srcs, operator)
        mined.append(Mined(out=where, operator=operator, doc=doc))
    return mined


def mine_files(paths: Sequence[str | Path], out: Path, by_operator: bool = False,
               folds: int = FOLDS, features: str = DEFAULT_SET,
               progress: Callable[[int, int, Path, Game], None] | None = None) -> list[Mined]:
    """Mine recordings into ``out`` (one policy, or one per operator under ``out/<operator>``)."""
    if not paths:
        raise ValueError("no recordings given; expected one or more FILE.rrd")
    feature_set(features)
    games, sources = [], []
    for i, p in enumerate(paths):
        game, source = load_game(Path(p))
        games.append(game)
        sources.append(source)
        if progress:
            progress(i + 1, len(paths), Path(p), game)
    return mine_games(games, sources, out, by_operator=by_operator, folds=folds,
                      features=features)
