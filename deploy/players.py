"""A player as an experiment condition (the paper's Table 2): who played, and what it did.

A scripted persona's games are run like any other condition (robots on ``none``,
the persona clicking, as in training). A person's games are read from their
recordings: the world's ``game_end`` event holds the game's summary (mission
time, collisions, ...), and the pauses are the player's own clicks, rebuilt by
:func:`miner.game.game_from_messages`: a pause (or a toggle of a moving robot)
starts a pause, the robot's next resume (or toggle) ends it, the game's end ends
any still open. Fleet-wide commands are not clicks on a robot and do not count.

Table 2 compares a player with the policy mined from that player: a ``mined:FILE``
condition is paired with a player when the file's ``operator`` (written by
``clickswarm mine``) is the player's ``issued_by``; a file that names no operator
(an exported policy) is paired with the only player when there is one.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deploy.conditions import Condition

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecordedGame:
    """One recorded game: its summary, pauses being the player's clicks."""

    path: Path
    summary: dict[str, Any]
    operators: tuple[str, ...]

    @property
    def config(self) -> str:
        return str(self.summary["config"])

    @property
    def seed(self) -> int:
        return int(self.summary["seed"])


@dataclass(frozen=True)
class Pairing:
    """A player condition, the every-robot mined condition of its policy, and why."""

    player: Condition
    mined: Condition
    note: str


def click_pauses(clicks: Iterable[Any], robots: int, end_t_s: float) -> list[tuple[int, float]]:
    """``(pauses, pause time s)`` per robot index from its clicks (``miner.game.Click``)."""
    from miner.game import click_effects

    out = [(0, 0.0)] * robots
    since: list[float | None] = [None] * robots
    for c, effect in click_effects(clicks):
        start = since[c.robot]
        if effect == "pause":
            since[c.robot] = c.t_s
            out[c.robot] = (out[c.robot][0] + 1, out[c.robot][1])
        elif effect == "resume" and start is not None:
            out[c.robot] = (out[c.robot][0], out[c.robot][1] + c.t_s - start)
            since[c.robot] = None
    for j, start in enumerate(since):
        if start is not None:
            out[j] = (out[j][0], out[j][1] + max(0.0, end_t_s - start))
    return out


def read_recorded(path: Path) -> RecordedGame:
    """A recorded game's summary with the player's clicks as its pauses; ValueError names
    the file and what is missing."""
    from miner.game import game_from_messages
    from miner.mine import read_recording
    from swarm.messages import Event

    if not path.is_file():
        raise ValueError(f"recording {path}: no such file")
    items = list(read_recording(path))
    ends = [m.detail for _, m in items if isinstance(m, Event) and m.kind == "game_end"]
    if not ends or "robots" not in ends[-1]:
        raise ValueError(f"recording {path}: no game_end event with the game's summary; "
                         "was the game recorded to its end?")
    summary = json.loads(json.dumps(ends[-1]))
    game = game_from_messages(items, source=str(path))
    pauses = click_pauses(game.clicks, len(game.robots), float(summary["sim_time_s"]))
    for rid, (n, t) in zip(game.robots, pauses, strict=True):
        if rid in summary["robots"]:
            summary["robots"][rid].update(pauses=n, pause_time_s=round(t, 3),
                                          average_pause_s=round(t / n, 3) if n else 0.0)
    return RecordedGame(path, summary, tuple(game.operators))


def read_player_games(condition: Condition, configs: Sequence[str]) -> list[RecordedGame]:
    """Every recording of a ``player:FILE,...`` condition, each of a game in ``configs``."""
    games = []
    for path in condition.recordings:
        game = read_recorded(path)
        if game.config not in configs:
            raise ValueError(f"condition {condition.label}: recording {path} is a game of "
                             f"{game.config}, which --configs leaves out")
        if not game.operators:
            log.warning("recording %s: no clicks of a player; its pauses are 0", path)
        games.append(game)
    return games


def policy_operator(mined_file: str) -> str | None:
    """The ``operator`` a policy file was mined from (None when it does not say)."""
    try:
        doc = json.loads(Path(mined_file).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    op = doc.get("operator") if isinstance(doc, dict) else None
    return str(op) if op else None


def player_operators(condition: Condition, recorded: Sequence[RecordedGame]) -> set[str]:
    if condition.persona is not None:
        return {f"scripted:{condition.persona}"}
    return {op for g in recorded for op in g.operators}


def pair_players(conditions: Sequence[Condition],
                 recorded: dict[str, list[RecordedGame]]) -> list[Pairing]:
    """Each player condition with the every-robot mined conditions mined from that player."""
    players = [c for c in conditions if c.persona is not None or c.recordings]
    mined = [(c, policy_operator(c.mined_file)) for c in conditions if c.mined_file]
    pairs = []
    for p in players:
        ops = player_operators(p, recorded.get(p.label, []))
        found = [Pairing(p, m, f"`{m.mined_file}` was mined from {op}")
                 for m, op in mined if op in ops]
        unnamed = [m for m, op in mined if op is None]
        if not found and len(players) == 1 and len(unnamed) == 1:
            m = unnamed[0]
            found = [Pairing(p, m, f"`{m.mined_file}` does not name its player; taken as "
                                   f"mined from {', '.join(sorted(ops)) or p.label}, the only "
                                   "player")]
        if not found:
            log.warning("condition %s: no mined policy from %s among the conditions; Table 2 "
                        "has only the player", p.label, ", ".join(sorted(ops)) or "this player")
        pairs += found
    return pairs
