"""DAgger's rounds (``clickswarm learn``, ``study --assist``): the tree of a round mined
from all of a player's games so far, and the round's record.

A round's games are played elsewhere (:mod:`deploy.learn` for a scripted player,
:mod:`swarm_launch.study` for a person in the browser); here their recordings, as the
miner reads them (:class:`miner.game.Game`), become the round's tree
(``relative`` features, each tick labelled with the player's decision:
:mod:`miner.vectors`' dagger path) and rounds.json's record of it: interventions and
clicks per minute, mission and pause time, collisions, and the agreement of the tree
that ran, and of the tree mined after it, with the player on the round's own data.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.mined_tree import MinedTree

if TYPE_CHECKING:
    from miner.game import Game
    from miner.report import Source
    from miner.vectors import Dataset

FEATURES = "relative"  # the set the deployed mined:FILE@hold is mined with (deploy.demo)


@dataclass
class GameResult:
    """One played game: its summary and, when recorded, what the miner made of it."""

    config: str
    seed: int
    summary: dict[str, Any]
    game: Game | None = None
    source: Source | None = None

    @property
    def interventions(self) -> int:
        return sum(c.intervention for c in self.game.clicks) if self.game else 0

    @property
    def clicks(self) -> int:
        return len(self.game.clicks) if self.game else 0


def agreement_pct(policy: str, ds: Dataset) -> float | None:
    """Percent of the labelled vectors ``ds`` on which the policy's tree says what the
    player did (``none``: never a pause); None without vectors, or for a policy that is
    no tree (``clickswarm study --assist fixed``)."""
    if len(ds) == 0 or not (policy == "none" or policy.startswith("mined:")):
        return None
    if policy == "none":
        said = np.zeros(len(ds), dtype=np.int64)
    else:
        path, _, mode = policy.removeprefix("mined:").rpartition("@")
        tree = MinedTree.load(path if mode in ("hold", "toggle") else policy[len("mined:"):])
        said = np.array([tree.predict(row.tolist()) for row in ds.X], dtype=np.int64)
    return round(float(100.0 * np.mean(said == ds.y)), 2)


def round_record(k: int, policy: str, results: list[GameResult], ds: Dataset,
                 mined: str, doc: dict, wall_s: float, out: Path) -> dict[str, Any]:
    """rounds.json's record of round ``k``."""
    sim_s = sum(r.summary["sim_time_s"] for r in results)
    minutes = sim_s / 60.0
    n = len(results)
    pause_s = [sum(rb["pause_time_s"] for rb in r.summary["robots"].values()) for r in results]
    return {
        "round": k,
        "policy": policy.replace(str(out) + os.sep, ""),
        "games": n,
        "missions_complete": sum(bool(r.summary["mission_complete"]) for r in results),
        "interventions": sum(r.interventions for r in results),
        "interventions_per_min": round(sum(r.interventions for r in results) / minutes, 3),
        "clicks": sum(r.clicks for r in results),
        "clicks_per_min": round(sum(r.clicks for r in results) / minutes, 3),
        "mission_time_s": round(sim_s / n, 3),
        "pause_time_s": round(sum(pause_s) / n, 3),
        "collisions": sum(int(r.summary["collisions"]) for r in results),
        "agreement_pct": agreement_pct(policy, ds),  # the tree that ran, on this round
        "mined_agreement_pct": agreement_pct(mined, ds),  # the tree mined after it
        "vectors": len(ds),
        "training_instances": doc["training"]["instances"],
        "tree_nodes": doc["footprint"]["nodes"],
        "wall_time_s": round(wall_s, 1),
    }


def mine_round(k: int, policy: str, results: list[GameResult],
               so_far: Sequence[GameResult], folder: Path, out: Path, played_s: float,
               player: str) -> dict[str, Any]:
    """Round ``k``'s tree, mined from the games of ``so_far`` with clicks (every round's
    so far, this round's ``results`` among them; DAgger's aggregate) into
    ``folder/policy.json``; rounds.json's record of the round, which ran ``policy``
    (``played_s``: the wall time its games took). ``clickswarm study --assist`` mines a
    person's rounds with it too. ValueError when ``player`` clicked in none of them."""
    from miner.mine import mine_games
    from miner.vectors import training_set

    start = time.monotonic()
    with_clicks = [r for r in so_far if r.game is not None and r.game.clicks]
    if not with_clicks:
        raise ValueError(f"round {k}: {player} clicked in none of the games so far; "
                         "nothing to mine")
    mined = mine_games([r.game for r in with_clicks if r.game is not None],
                       [r.source for r in with_clicks if r.source is not None], folder,
                       features=FEATURES, dagger=True)[0]
    ds = training_set([r.game for r in results if r.game is not None and r.game.clicks],
                      None, FEATURES, dagger=True)
    return round_record(k, policy, results, ds, f"mined:{mined.out / 'policy.json'}",
                        mined.doc, played_s + time.monotonic() - start, out)


def describe(r: dict[str, Any]) -> str:
    agree = "-" if r["agreement_pct"] is None else f"{r['agreement_pct']:.1f} %"
    return (f"{r['policy']}: {r['interventions']} interventions "
            f"({r['interventions_per_min']:.2f}/min, {r['clicks']} clicks), mission "
            f"{r['mission_time_s']:.1f} s, pauses {r['pause_time_s']:.1f} s, "
            f"{r['collisions']} collisions, agreement {agree}")


def write_rounds(out: Path, rounds: list[dict[str, Any]]) -> None:
    (out / "rounds.json").write_text(json.dumps(rounds, indent=1) + "\n", encoding="utf-8")
