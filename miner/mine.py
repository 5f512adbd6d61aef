"""The miner's pipeline: recordings -> games -> balanced state vectors -> tree -> outputs.

The paper's sections 3.2 and 4: the clickstream of each recorded game is
replayed to rebuild the state at every tick; state vectors are balanced, a
pruned entropy decision tree (C4.5's criterion) is trained and reported as
Tables 1 and 4 and Figs. 3 and 7. With ``by_operator`` the clicks are grouped by
``Command.issued_by`` and each operator gets a policy of their own, as the
paper's human players #1 and #2 did. Fleet-wide commands (``fleet/cmd``) are not
clicks on a robot and are left out.

Recordings are .rrd files read by :func:`swarm.recording.reader.read_messages`, or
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
    """``(key, message)`` pairs of a recording (.rrd via swarm.recording.reader, or .jsonl), each
    robot state followed by the poses it carries on their own keys
    (:func:`swarm.messages.with_poses`)."""
    from swarm import messages

    path = Path(path)
    if str(path).endswith(".jsonl"):
        return messages.with_poses(read_jsonl(path))
    from swarm.recording import reader

    return messages.with_poses(reader.read_messages(path))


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
    """One recording, checked: it must exist and read cleanly (it may hold no clicks)."""
    if not path.exists():
        raise ValueError(f"recording {path}: no such file")
    if not path.is_file():
        raise ValueError(f"recording {path}: not a file")
    game = game_from_messages(read_recording(path), source=str(path))
    source = Source(path=str(path), sha256=sha256_file(path), ticks=len(game.seq),
                    clicks=len(game.clicks), fleet_commands=game.fleet_commands)
    return game, source


def no_clicks(source: Source) -> str:
    """Why a recording gives nothing to mine."""
    extra = f" ({source.fleet_commands} fleet-wide commands do not count)" \
        if source.fleet_commands else ""
    return (f"recording {source.path}: no operator clicks (per-robot pause/resume/toggle "
            f"commands){extra}")


def operator_dir(name: str) -> str:
    """A folder name for an operator id (``operator:web`` -> ``operator_web``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "operator"


def mine_games(games: Sequence[Game], sources: Sequence[Source], out: Path,
               by_operator: bool = False, folds: int = FOLDS,
               skipped: Sequence[Source] = (), features: str = DEFAULT_SET,
               dagger: bool = False) -> list[Mined]:
    """Mine games that hold clicks; ``skipped`` (recordings without) are listed in the report
    (``dagger``: :func:`miner.vectors.training_set`)."""
    groups: list[str | None] = [None]
    if by_operator:
        groups = sorted({op for g in games for op in g.operators})  # type: ignore[assignment]
    mined = []
    for operator in groups:
        ds = training_set(games, operator, features, dagger)
        if len(ds) == 0:
            raise ValueError(f"operator {operator or 'all'}: no usable clicks (all in "
                             "collision states or without poses)")
        result = fit(ds.X, ds.y, folds=folds)
        where = out / operator_dir(operator) if operator else out
        srcs = [s for s, g in zip(sources, games, strict=True)
                if operator is None or operator in g.operators]
        doc = write_outputs(where, result, ds, srcs, operator, skipped)
        mined.append(Mined(out=where, operator=operator, doc=doc))
    return mined


def mine_files(paths: Sequence[str | Path], out: Path, by_operator: bool = False,
               folds: int = FOLDS, features: str = DEFAULT_SET,
               progress: Callable[[int, int, Path, Game], None] | None = None) -> list[Mined]:
    """Mine recordings into ``out`` (one policy, or one per operator under ``out/<operator>``).

    A recording without operator clicks (an ordinary game a player did not click in) is
    skipped with a warning and listed in the report; only when none has a click is there
    nothing to mine (ValueError)."""
    if not paths:
        raise ValueError("no recordings given; expected one or more FILE.rrd")
    feature_set(features)
    games, sources, skipped = [], [], []
    for i, p in enumerate(paths):
        game, source = load_game(Path(p))
        if game.clicks:
            games.append(game)
            sources.append(source)
        else:
            skipped.append(source)
        if progress:
            progress(i + 1, len(paths), Path(p), game)
    if not games:
        if len(skipped) == 1:
            raise ValueError(f"{no_clicks(skipped[0])}; nothing to mine")
        raise ValueError(f"none of the {len(skipped)} recordings holds an operator click "
                         f"({', '.join(s.path for s in skipped)}); nothing to mine")
    for source in skipped:
        log.warning("%s; skipped", no_clicks(source))
    return mine_games(games, sources, out, by_operator=by_operator, folds=folds,
                      skipped=skipped, features=features)
