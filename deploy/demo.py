"""``clickswarm demo`` (``make demo``): the paper's whole loop, from nothing, in one command.

1. Training games (section 4): configurations A, C and D played in lockstep by
   the scripted operators ``ranger`` and ``header`` (models of two human
   players) with the robots on policy ``none``, each game recorded.
2. Mining (section 3.2): one policy per player (``mine --by-operator``), with
   the report (Tables 1 and 4, Figs. 3 and 7) of each.
3. Deployment (section 3.3): the first player's tree exported as JSON, Python
   and C into ``deploy/``, footprints printed; the agents load the exported JSON.
4. Comparison (sections 4 and 5): all-fixed, all-mined, one-of-each (r1 mined,
   the others fixed: the paper's condition (b)) and ttc over A, C, D,
   intersect and close (:mod:`deploy.experiment`), tables printed at the end.

Everything goes into ``--out`` (default ``./report``), with ``index.md`` linking
it all. ``--quick`` plays fewer games (a smoke run of about two minutes).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from deploy.conditions import Condition
from deploy.experiment import ExperimentResult, progress_to_stderr, run_experiment

log = logging.getLogger(__name__)

TRAINING_CONFIGS = ("A", "C", "D")
PERSONAS = ("ranger", "header")
COMPARISON_CONFIGS = ("A", "C", "D", "intersect", "close")


@dataclass(frozen=True)
class DemoPlan:
    training_games: int  # per persona and configuration
    comparison_games: int  # per condition and configuration


FULL = DemoPlan(training_games=5, comparison_games=3)
QUICK = DemoPlan(training_games=2, comparison_games=1)


def say(line: str) -> None:
    """A progress line on stderr."""
    print(line, file=sys.stderr, flush=True)


def play_training(out: Path, games: int) -> list[Path]:
    """Record ``games`` games of A, C and D per persona; returns the recordings that hold
    operator clicks (the miner refuses a recording without)."""
    from swarm.launch import PlayOptions, play

    runs = [(p, c, s) for p in PERSONAS for c in TRAINING_CONFIGS for s in range(1, games + 1)]
    files = []
    for n, (persona, config, seed) in enumerate(runs, 1):
        rrd = out / f"{persona}_{config}_{seed}.rrd"
        rrd.parent.mkdir(parents=True, exist_ok=True)
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                s = play(PlayOptions(config=config, policy="none", seed=seed, mode="lockstep",
                                     record=str(rrd), operator=f"scripted:{persona}"))
        except (RuntimeError, TimeoutError) as exc:
            say(f"demo: training [{n:>2}/{len(runs)}] {persona} {config} seed {seed}: "
                f"failed ({exc}); left out")
            continue
        clicks = sum(r["pauses_by"].get("operator", 0) for r in s["robots"].values())
        say(f"demo: training [{n:>2}/{len(runs)}] {persona} {config} seed {seed}: "
            f"{s['collisions']} collisions, {clicks} operator pauses, {s['sim_time_s']} sim s"
            + ("" if clicks else "; no clicks, left out of mining"))
        if clicks:
            files.append(rrd)
    return files


def mine_players(files: list[Path], out: Path) -> dict[str, Path]:
    """One policy per player; returns {operator: policy.json}."""
    from miner.mine import mine_files

    mined = mine_files(files, out, by_operator=True)
    policies = {}
    for m in mined:
        cv = m.doc["metrics"]["cross_validation"]
        say(f"demo: mined {m.operator}: {m.doc['training']['instances']} instances, "
            f"{m.doc['footprint']['nodes']} nodes, cross-validation {cv['correct_pct']:.2f} % "
            f"(kappa {cv['kappa']:.2f}), minimum action range "
            f"{m.doc['metrics']['min_action_range_cm']:.2f} cm")
        policies[str(m.operator)] = m.out / "policy.json"
    return policies


def deploy_policy(policy: Path, out: Path) -> tuple[Path, list[str]]:
    """Export as JSON, Python and C; returns the JSON file and the footprint lines."""
    from deploy.export import export
    from deploy.tree import MinedTree

    tree = MinedTree.load(policy)
    out.mkdir(parents=True, exist_ok=True)
    lines = []
    for lang, name in (("json", "policy.json"), ("python", "policy.py"), ("c", "policy.c")):
        result = export(tree, lang, origin=policy.name)
        (out / name).write_text(result.code, encoding="utf-8")
        lines.append(f"{out / name}: {result.footprint()}")
    return out / "policy.json", lines


def write_index(out: Path, policies: dict[str, Path], deployed: list[str],
                result: ExperimentResult, plan: DemoPlan, wall_s: float) -> Path:
    rel = lambda p: Path(p).resolve().relative_to(out.resolve()).as_posix()  # noqa: E731
    lines = ["# clickswarm demo report", "",
             f"Made by `clickswarm demo` in {wall_s:.0f} s: {plan.training_games} training "
             f"game(s) per player and configuration ({', '.join(TRAINING_CONFIGS)}), "
             f"{plan.comparison_games} comparison game(s) per condition and configuration.",
             "", "## Mined policies (paper, Tables 1 and 4, Figs. 3 and 7)", ""]
    for op, path in policies.items():
        lines.append(f"- {op}: [report]({rel(path.parent / 'report.md')}), "
                     f"[policy]({rel(path)}), [range plot]({rel(path.parent / 'range.png')})")
    lines += ["", "## Deployed tree (paper, section 3.3)", ""]
    lines += [f"- {d.replace(str(out) + '/', '')}" for d in deployed]
    lines += ["", "## Comparison (paper, Tables 2 and 3; Figs. 4 and 6)", "",
              "- [tables.md](comparison/tables.md), [games.csv](comparison/games.csv), "
              "[games.json](comparison/games.json), recordings in `comparison/rrd/`, "
              "training recordings in `training/`", ""]
    lines += [f"![{p.stem}]({rel(p)})" for p in result.plots]
    lines += ["", result.tables]
    index = out / "index.md"
    index.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return index


def run_demo(out: Path, plan: DemoPlan) -> int:
    start = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    say(f"demo: 1/4 training games -> {out / 'training'}")
    files = play_training(out / "training", plan.training_games)
    say(f"demo: 2/4 mining {len(files)} recordings -> {out / 'mined'}")
    policies = mine_players(files, out / "mined")
    first = next((op for op in policies if PERSONAS[0] in op), next(iter(policies)))
    say(f"demo: 3/4 deploying the tree of {first} -> {out / 'deploy'}")
    deployed_json, footprints = deploy_policy(policies[first], out / "deploy")
    for line in footprints:
        print(line)
    mined = f"mined:{deployed_json.resolve()}"
    conditions = [Condition("all-fixed", "fixed"), Condition("all-mined", mined),
                  Condition("one-of-each", f"r1={mined},*=fixed"), Condition("ttc", "ttc")]
    say(f"demo: 4/4 comparison -> {out / 'comparison'}")
    result = run_experiment(conditions, COMPARISON_CONFIGS, plan.comparison_games,
                            out / "comparison", progress=progress_to_stderr)
    wall = time.monotonic() - start
    index = write_index(out, policies, footprints, result, plan, wall)
    print(result.tables)
    print(f"demo: done in {wall:.0f} s; report in {index}")
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="from nothing: train, mine, deploy and compare (make demo)",
        description="Play training games with two scripted players, mine one policy each, "
                    "deploy the first as JSON/Python/C, compare fixed, mined, one-of-each and "
                    "ttc over A, C, D, intersect and close, print the tables and write a "
                    "report folder.")
    p.add_argument("--out", type=Path, default=Path("report"), help="report folder "
                   "(default ./report)")
    p.add_argument("--quick", action="store_true",
                   help=f"fewer games ({QUICK.training_games} training per player and "
                   f"configuration, {QUICK.comparison_games} per comparison cell)")
    p.set_defaults(func=lambda args: run_demo(args.out, QUICK if args.quick else FULL))
