"""``clickswarm learn``: corrections as data, the DAgger loop with a scripted expert.

DAgger (Ross, Gordon and Bagnell 2011) trains a policy on the states it visits
itself, labelled by the expert, and aggregates every round's data; HG-DAgger (Kelly
et al. 2019) lets the learner drive and takes as new data the expert's takeovers.
Here the learner is the mined tree (the paper's section 3.2, :mod:`miner`) and the
expert a scripted player (:mod:`swarm_operator.personas`):

1. Round 1 is free play: the player plays with the robots on ``none``, recorded, as
   mining data is made for ``clickswarm mine``. Under ``none`` every pause is an
   intervention (the policy lets every robot go).
2. After round k the tree is mined from ALL of the player's games so far (free play
   and corrections) into ``DIR/round-k/policy.json``, with the ``relative`` feature set
   (what the deployed ``mined:FILE`` holds by, :mod:`miner.vectors`). The scripted
   player decides every tick, so every tick is labelled with its decision (DAgger's
   expert labels): a robot it let move is no action, one it kept paused (its own pause,
   or the tree's hold it let stand) an action, and its clicks as clicks.
3. Round k + 1 runs that tree (``mined:DIR/round-k/policy.json``) and the player
   corrects it: it pauses a robot the tree lets go that it would pause, and releases
   (a resume, which overrides the policy: :mod:`swarm.agent`) one the tree holds that
   it would let go. Each such click is a Command with ``intervention`` set and the
   policy's decision (``policy_said``); the recorder keeps both and the miner reads
   them (:class:`miner.game.Click`). A click that the policy has made itself by the
   time it goes out (a pause of a robot the tree, deciding from the same view, holds
   already) is no intervention (:mod:`swarm_operator.personas`).

Each round's figures go to ``DIR/rounds.json`` (one record a round) and
``DIR/learning.png``; with evaluation seeds (seeds the rounds never played), the
last tree alone and the player's own free play are compared on them in
``DIR/evaluation.json``. Games are lockstep, so the same seeds give the same files
(apart from ``wall_time_s``).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from deploy.runner import GameTask, Played, games
from miner.dagger import GameResult, describe, mine_round, write_rounds
from swarm import commandline

if TYPE_CHECKING:  # the miner (scikit-learn) is loaded when a loop runs, not for --help
    pass

log = logging.getLogger(__name__)

DEFAULT_CONFIGS = ("A", "C", "D")
DEFAULT_SEEDS = (1, 2, 3)
DEFAULT_EVAL_SEEDS = (101, 102, 103)
RETRIES = 1  # a game whose process crashed (not one that played badly) is played again


@dataclass(frozen=True)
class LearnOptions:
    player: str  # scripted:NAME
    out: Path
    rounds: int = 6
    configs: tuple[str, ...] = DEFAULT_CONFIGS
    seeds: tuple[int, ...] = DEFAULT_SEEDS  # every round plays these
    eval_seeds: tuple[int, ...] = DEFAULT_EVAL_SEEDS  # () : no evaluation
    max_sim_time_s: float = 600.0
    jobs: int = 1

    def __post_init__(self) -> None:
        from swarm_operator.personas import get_persona

        if not self.player.startswith("scripted:"):
            raise ValueError(f"--player {self.player}: expected scripted:NAME")
        get_persona(self.player)
        if self.rounds < 1:
            raise ValueError(f"--rounds {self.rounds}: expected 1 or more")
        if not self.configs or not self.seeds:
            raise ValueError("--configs and --seeds: expected at least one of each")
        if seen := set(self.seeds) & set(self.eval_seeds):
            raise ValueError(f"--eval-seeds {sorted(seen)} are also --seeds; expected seeds "
                             "the rounds never play")

    @property
    def persona(self) -> str:
        return self.player.removeprefix("scripted:")


def policy_of(out: Path, k: int) -> str:
    """The policy round ``k`` runs: ``none`` (free play), then the tree of round k - 1."""
    return "none" if k == 1 else f"mined:{out / f'round-{k - 1}' / 'policy.json'}"


def play_games(o: LearnOptions, folder: Path, policy: str, seeds: Sequence[int],
               persona: str | None, record: bool) -> list[GameResult]:
    """Every configuration and seed under ``policy`` (with the player if ``persona``), in
    the order configs x seeds; a game that fails is a RuntimeError naming it."""
    tag = folder.name.replace("_", "-")
    tasks = [GameTask(label=tag, config=c, seed=s, team=policy, persona=persona,
                      max_sim_time_s=o.max_sim_time_s,
                      session=f"learn-{os.getpid()}-{tag}-{c}-{s}",
                      rrd=f"{c}-{s}.rrd" if record else None)
             for c in o.configs for s in seeds]
    done: dict[tuple[str, int], Played] = {}
    for attempt in range(1 + RETRIES):
        todo = [t for t in tasks if (t.config, t.seed) not in done]
        for played in games(todo, folder, o.jobs):
            t = played.task
            if played.summary is not None:
                done[(t.config, t.seed)] = played
            elif attempt < RETRIES:  # a lockstep game is its seed's: played again, the same
                log.warning("%s: game %s seed %d failed (%s); playing it again", tag,
                            t.config, t.seed, played.error)
            else:
                raise RuntimeError(f"{tag}: game {t.config} seed {t.seed} failed: "
                                   f"{played.error}")
    from miner.mine import load_game

    results = []
    for t in tasks:
        result = GameResult(t.config, t.seed, done[(t.config, t.seed)].summary or {})
        if t.rrd:
            result.game, result.source = load_game(folder / "rrd" / t.rrd)
        results.append(result)
    return results


def learn(o: LearnOptions) -> list[dict[str, Any]]:
    """Run the rounds; write DIR/round-k/, rounds.json, learning.png (and
    evaluation.json with evaluation seeds); return the rounds' records."""
    o.out.mkdir(parents=True, exist_ok=True)
    rounds: list[dict[str, Any]] = []
    so_far: list[GameResult] = []
    for k in range(1, o.rounds + 1):
        start = time.monotonic()
        folder = o.out / f"round-{k}"
        policy = policy_of(o.out, k)
        results = play_games(o, folder, policy, o.seeds, o.persona, record=True)
        so_far += results
        record = mine_round(k, policy, results, so_far, folder, o.out,
                            time.monotonic() - start, o.player)
        rounds.append(record)
        log.info("round %d: %s", k, describe(record))
        write_rounds(o.out, rounds)
    plot(rounds, o.out / "learning.png", o.player)
    if o.eval_seeds:
        evaluate(o, policy_of(o.out, o.rounds + 1))
    return rounds


def evaluate(o: LearnOptions, policy: str) -> dict[str, Any]:
    """The last tree alone against the player's own free play, on the evaluation seeds;
    written to DIR/evaluation.json."""
    def figures(results: list[GameResult]) -> dict[str, Any]:
        return {"collisions": sum(int(r.summary["collisions"]) for r in results),
                "missions_complete": sum(bool(r.summary["mission_complete"])
                                         for r in results),
                "mission_time_s": round(float(np.mean([r.summary["sim_time_s"]
                                                       for r in results])), 3),
                "games": [{"config": r.config, "seed": r.seed,
                           "mission_time_s": r.summary["sim_time_s"],
                           "collisions": r.summary["collisions"]} for r in results]}

    tree = figures(play_games(o, o.out / "eval_tree", policy, o.eval_seeds, None, False))
    own = figures(play_games(o, o.out / "eval_player", "none", o.eval_seeds, o.persona,
                             False))
    doc = {"policy": policy.replace(str(o.out) + os.sep, ""), "player": o.player,
           "configs": list(o.configs), "seeds": list(o.eval_seeds), "tree": tree,
           "player_own": own,
           "mission_time_ratio": round(tree["mission_time_s"] / own["mission_time_s"], 4)}
    (o.out / "evaluation.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    log.info("evaluation on seeds %s: tree %d collisions, mission %.1f s; %s alone %d "
             "collisions, %.1f s (ratio %.3f)", ",".join(map(str, o.eval_seeds)),
             tree["collisions"], tree["mission_time_s"], o.player, own["collisions"],
             own["mission_time_s"], doc["mission_time_ratio"])
    return doc


def plot(rounds: list[dict[str, Any]], path: Path, player: str) -> None:
    """Interventions per minute and mission time, round by round."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = [r["round"] for r in rounds]
    per_min = [r["interventions_per_min"] for r in rounds]
    fig, (left, right) = plt.subplots(1, 2, figsize=(8.4, 3.4))
    left.plot(k, per_min, "o-")
    left.axhline(per_min[0] / 2, color="grey", ls="--", lw=1, label="half of round 1")
    left.set(xlabel="round", ylabel="interventions / min", ylim=(0, 1.15 * max(per_min) or 1),
             title="corrections")
    left.legend(loc="upper right", fontsize="small")
    right.plot(k, [r["mission_time_s"] for r in rounds], "o-", color="tab:green")
    right.axhline(rounds[0]["mission_time_s"], color="grey", ls="--", lw=1,
                  label="round 1 (free play)")
    right.set(xlabel="round", ylabel="mission time (s)", title="mission time (mean a game)")
    right.legend(loc="upper right", fontsize="small")
    for ax in (left, right):
        ax.set_xticks(k)
        ax.grid(alpha=0.3)
    fig.suptitle(f"clickswarm learn: {player} (round 1 free play)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _ints(text: str, flag: str) -> tuple[int, ...]:
    if text.strip().lower() in ("", "none"):
        return ()
    try:
        return tuple(int(s) for s in text.split(","))
    except ValueError:
        raise ValueError(f"{flag} {text}: expected comma-separated integers") from None


def _command(args: argparse.Namespace) -> int:
    o = LearnOptions(player=args.player, out=Path(args.out), rounds=args.rounds,
                     configs=tuple(c.strip() for c in args.configs.split(",") if c.strip()),
                     seeds=_ints(args.seeds, "--seeds"),
                     eval_seeds=_ints(args.eval_seeds, "--eval-seeds"),
                     max_sim_time_s=args.max_sim_time, jobs=args.jobs)
    for r in learn(o):
        print(f"round {r['round']}: {describe(r)}")
    print(f"{o.out / 'rounds.json'}, {o.out / 'learning.png'}"
          + (f", {o.out / 'evaluation.json'}" if o.eval_seeds else ""))
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "learn", """
            the correction loop (DAgger): a scripted player corrects the tree mined from it,
            round by round

            DAgger with a scripted expert: round 1 is free play, recorded; after each round the
            tree is mined from all of the player's games so far, and the next round runs that
            tree while the player corrects it (pauses it would make, releases of robots it would
            let go). Each round's figures go to DIR/rounds.json and DIR/learning.png; with
            --eval-seeds the last tree alone and the player's own play are compared in
            DIR/evaluation.json. Games are lockstep: the same seeds, the same files.""",
        examples=["clickswarm learn --player scripted:ranger --out learn",
                  "clickswarm learn --player scripted:ranger --rounds 3 --out learn3"],
        func=_command)
    p.add_argument("--player", required=True, metavar="scripted:NAME",
                   help="the expert: a scripted player")
    p.add_argument("--rounds", type=int, default=6, metavar="N",
                   help="rounds, the first free play")
    p.add_argument("--configs", default=",".join(DEFAULT_CONFIGS), metavar="CONFIG[,CONFIG...]",
                   help="game configurations every round plays")
    p.add_argument("--seeds", default=",".join(map(str, DEFAULT_SEEDS)), metavar="SEED[,SEED...]",
                   help="seeds every round plays")
    p.add_argument("--eval-seeds", default=",".join(map(str, DEFAULT_EVAL_SEEDS)),
                   metavar="SEED[,SEED...]|none",
                   help="after the last round, the tree alone and the player's own play on "
                   "these seeds (none: no evaluation)")
    p.add_argument("--out", required=True, metavar="DIR", help="where the rounds go")
    p.add_argument("--max-sim-time", type=float, default=600.0, metavar="S",
                   help="end each game at this sim time, s")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="games at once on this host")
