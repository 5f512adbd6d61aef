"""``clickswarm demo`` (``make demo``): the paper's whole loop, from nothing, in one command.

1. Training games (section 4): configurations A, C and D played in lockstep by
   the scripted operators ``ranger`` and ``header`` (models of two human
   players) with the robots on policy ``none``, each game recorded (seeds 1..N).
2. Mining (section 3.2): one policy per player (``mine --by-operator``), with
   the report (Tables 1 and 4, Figs. 3 and 7) of each, on the ``relative``
   feature set (``FEATURES``): on seeds 101..110 of A, C and D its trees came
   within 3 % of each persona's mission time (ranger x1.021, header x1.006),
   the paper set's within 8 and 15 % (x1.078, x1.148), pausing about 12 s a
   game where the players paused 1 to 3 s.
3. Deployment (section 3.3): the first player's tree exported as JSON, Python
   and C into ``deploy/``, footprints printed; the agents load the exported JSON.
4. Comparison (sections 4 and 5), on seeds the training never saw (from 101):
   all-fixed, all-mined, one-of-each (r1 mined, the others fixed: the paper's
   condition (b)) and ttc over A, C, D, intersect and close, and the first player
   itself on A, C and D, as it trained (:mod:`deploy.experiment`, which adds r1
   alone mined there for Table 2).
5. Fidelity (the same seeds): every other player against the policy mined from
   it on A, C and D; the first player's comes from the comparison.

Everything goes into ``--out`` (default ``./report``), with ``index.md`` linking
it all and holding the full tables. On screen it ends with a short summary: per
condition collisions, mission time and pause time; each player's fidelity; each
mined tree's rules; where the report is. ``--quick`` plays fewer games (a smoke
run of about two minutes).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from deploy.conditions import Condition
from deploy.experiment import ExperimentResult, run_experiment
from deploy.plots import COMPARISON_PNG
from deploy.tables import Fidelity, fidelity
from swarm import commandline
from swarm.progress import Progress

log = logging.getLogger(__name__)

TRAINING_CONFIGS = ("A", "C", "D")
PERSONAS = ("ranger", "header")
COMPARISON_CONFIGS = ("A", "C", "D", "intersect", "close")
UNSEEN_SEED_BASE = 101  # comparison and fidelity seeds: the training games use 1..N
FEATURES = "relative"  # the feature set the demo mines (see step 2)


@dataclass(frozen=True)
class DemoPlan:
    training_games: int  # per persona and configuration
    comparison_games: int  # per condition and configuration (also the fidelity games)


FULL = DemoPlan(training_games=5, comparison_games=3)
QUICK = DemoPlan(training_games=2, comparison_games=1)


def say(line: str) -> None:
    """A progress line on stderr."""
    print(line, file=sys.stderr, flush=True)


def play_training(out: Path, games: int) -> list[Path]:
    """Record ``games`` games of A, C and D per persona; returns the recordings (the miner
    skips a game without operator clicks, with a warning)."""
    from swarm_launch.launch import PlayOptions, play

    runs = [(p, c, s) for p in PERSONAS for c in TRAINING_CONFIGS for s in range(1, games + 1)]
    files = []
    with Progress(len(runs), "demo: training", unit="game") as bar:
        for persona, config, seed in runs:
            rrd = out / f"{persona}_{config}_{seed}.rrd"
            rrd.parent.mkdir(parents=True, exist_ok=True)
            try:
                with contextlib.redirect_stderr(io.StringIO()):
                    s = play(PlayOptions(config=config, policy="none", seed=seed,
                                         mode="lockstep", record=str(rrd),
                                         operator=f"scripted:{persona}"))
            except (RuntimeError, TimeoutError) as exc:
                bar.done(f"{persona} {config} seed {seed}: failed ({exc}); left out")
                continue
            clicks = sum(r["pauses_by"].get("operator", 0) for r in s["robots"].values())
            bar.done(f"{persona} {config} seed {seed}: {s['collisions']} collisions, "
                     f"{clicks} operator pauses, {s['sim_time_s']} sim s")
            files.append(rrd)
    return files


def mine_players(files: list[Path], out: Path) -> dict[str, Path]:
    """One policy per player; returns {operator (scripted:NAME): policy.json}."""
    from miner.mine import mine_files

    mined = mine_files(files, out, by_operator=True, features=FEATURES)
    policies = {}
    for m in mined:
        cv = m.doc["metrics"]["cross_validation"]
        say(f"demo: mined {m.operator} ({m.doc['feature_set']} features): "
            f"{m.doc['training']['instances']} instances, "
            f"{m.doc['footprint']['nodes']} nodes, cross-validation {cv['correct_pct']:.2f} % "
            f"(kappa {cv['kappa']:.2f}), minimum action range "
            f"{m.doc['metrics']['min_action_range_cm']:.2f} cm")
        policies[str(m.operator)] = m.out / "policy.json"
    return policies


def deploy_policy(policy: Path, out: Path) -> tuple[Path, list[str]]:
    """Export as JSON, Python and C; returns the JSON file and the footprint lines."""
    from deploy.export import export
    from swarm.mined_tree import MinedTree

    tree = MinedTree.load(policy)
    out.mkdir(parents=True, exist_ok=True)
    lines = []
    for lang, name in (("json", "policy.json"), ("python", "policy.py"), ("c", "policy.c")):
        result = export(tree, lang, origin=policy.name)
        (out / name).write_text(result.code, encoding="utf-8")
        lines.append(f"{out / name}: {result.footprint()}")
    return out / "policy.json", lines


def fidelity_runs(policies: dict[str, Path], first: str, comparison: ExperimentResult,
                  out: Path, plan: DemoPlan) -> tuple[list[Fidelity], list[Path]]:
    """Each player against the policy mined from it on A, C and D: the first player's from
    the comparison, each other's from a run of its own; returns the figures (per
    configuration, then pooled) and the other runs' tables."""
    found = [f for p in comparison.pairings for f in fidelity(comparison.rows, p,
                                                              TRAINING_CONFIGS)]
    tables = []
    for op, policy in policies.items():
        if op == first:
            continue
        persona = op.removeprefix("scripted:")
        say(f"demo: 5/5 fidelity of {op} -> {out / persona}")
        result = run_experiment([Condition(f"player-{persona}", f"player:{op}"),
                                 Condition(f"mined-{persona}", f"mined:{policy.resolve()}")],
                                TRAINING_CONFIGS, plan.comparison_games, out / persona,
                                seed_base=UNSEEN_SEED_BASE,
                                progress=f"demo: fidelity of {persona}", paper_tables=False)
        found += [f for p in result.pairings for f in fidelity(result.rows, p, TRAINING_CONFIGS)]
        tables.append(out / persona / "tables.md")
    return found, tables


def summary_lines(result: ExperimentResult, found: list[Fidelity], policies: dict[str, Path],
                  first: str, index: Path) -> list[str]:
    """The short on-screen summary: per condition, each player's fidelity, each tree."""
    from miner.report import tree_rules

    configs = [k for k in COMPARISON_CONFIGS if any(r["config"] == k for r in result.rows)]
    seeds = sorted({int(r["seed"]) for r in result.rows})
    lines = [f"demo: comparison on seeds {seeds[0]}..{seeds[-1]} (never in training); mission "
             f"time per configuration ({' / '.join(configs)}), means over games", "",
             f"{'condition':16} {'collisions':>12}  {'mission time (s)':40} {'pause time (s)':>14}"]
    for c in result.conditions:
        ok = [r for r in result.rows if r["condition"] == c.label and r["status"] == "ok"]
        times = []
        for k in configs:
            got = [float(r["sim_time_s"]) for r in ok if r["config"] == k]
            times.append(f"{sum(got) / len(got):.1f}" if got else "-")
        pause = sum(float(r["pause_time_s"]) for r in ok) / len(ok) if ok else 0.0
        collisions = f"{sum(int(r['collisions']) for r in ok)} in {len(ok)}"
        lines.append(f"{c.label:16} {collisions:>12}  {' / '.join(times):40} {pause:>14.1f}")
    lines += ["", "demo: fidelity, each player against the policy mined from it on every robot "
              "(collisions, mission time: player / mined)"]
    for f in (f for f in found if f.config == "all"):
        lines.append(f"  {f.player}: collisions {f.collisions[0]} / {f.collisions[1]}, mission "
                     f"time {f.mission_time_s[0]:.1f} / {f.mission_time_s[1]:.1f} s "
                     f"(x{f.time_ratio:.3f}) over {f.games[0]} / {f.games[1]} games: "
                     + ("within (collisions at most, time within 10 %)" if f.within
                        else "NOT within (collisions at most, time within 10 %)"))
    for op in sorted(policies, key=lambda op: op != first):
        doc = json.loads(policies[op].read_text(encoding="utf-8"))
        lines += ["", f"demo: tree mined from {op}" + (" (deployed)" if op == first else "")
                  + ":", *("  " + r for r in tree_rules(doc).splitlines())]
    tables = index.parent / "comparison" / "tables.md"
    lines += ["", f"demo: report in {index} (full tables: {tables})"]
    return lines


def write_index(out: Path, policies: dict[str, Path], deployed: list[str],
                result: ExperimentResult, fidelity_tables: list[Path], plan: DemoPlan,
                wall_s: float) -> Path:
    rel = lambda p: Path(p).resolve().relative_to(out.resolve()).as_posix()  # noqa: E731
    lines = ["# clickswarm demo report", "",
             f"Made by `clickswarm demo` in {wall_s:.0f} s: {plan.training_games} training "
             f"game(s) per player and configuration ({', '.join(TRAINING_CONFIGS)}), "
             f"{plan.comparison_games} comparison game(s) per condition and configuration, on "
             f"seeds from {UNSEEN_SEED_BASE} (the training games' are 1..{plan.training_games}).",
             "", "## Mined policies (paper, Tables 1 and 4, Figs. 3 and 7)", ""]
    for op, path in policies.items():
        lines.append(f"- {op}: [report]({rel(path.parent / 'report.md')}), "
                     f"[policy]({rel(path)}), [range plot]({rel(path.parent / 'range.png')})")
    lines += ["", "## Deployed tree (paper, section 3.3)", ""]
    lines += [f"- {d.replace(str(out) + '/', '')}" for d in deployed]
    lines += ["", "## Comparison (paper, Tables 2 and 3; Figs. 4 and 6)", "",
              "- [tables.md](comparison/tables.md), [games.csv](comparison/games.csv), "
              "[games.json](comparison/games.json), recordings in `comparison/rrd/`, "
              "training recordings in `training/`"]
    lines += [f"- fidelity of another player: [{rel(t)}]({rel(t)})" for t in fidelity_tables]
    lines += [""]
    lines += [f"![{p.stem}]({rel(p)})" for p in result.plots if p.name != COMPARISON_PNG]
    figure = out / "comparison" / COMPARISON_PNG
    lines += ["", result.tables.replace(f"]({COMPARISON_PNG})", f"]({rel(figure)})")]
    index = out / "index.md"
    index.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return index


def run_demo(out: Path, plan: DemoPlan) -> int:
    start = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    say(f"demo: 1/5 training games -> {out / 'training'}")
    files = play_training(out / "training", plan.training_games)
    say(f"demo: 2/5 mining {len(files)} recordings -> {out / 'mined'}")
    policies = mine_players(files, out / "mined")
    first = next((op for op in policies if PERSONAS[0] in op), next(iter(policies)))
    say(f"demo: 3/5 deploying the tree of {first} -> {out / 'deploy'}")
    deployed_json, footprints = deploy_policy(policies[first], out / "deploy")
    for line in footprints:
        print(line)
    mined = f"mined:{deployed_json.resolve()}"
    conditions = [Condition("all-fixed", "fixed"), Condition("all-mined", mined),
                  Condition("one-of-each", f"r1={mined},*=fixed"), Condition("ttc", "ttc"),
                  Condition(f"player-{first.removeprefix('scripted:')}", f"player:{first}",
                            TRAINING_CONFIGS)]
    say(f"demo: 4/5 comparison -> {out / 'comparison'}")
    result = run_experiment(conditions, COMPARISON_CONFIGS, plan.comparison_games,
                            out / "comparison", seed_base=UNSEEN_SEED_BASE,
                            progress="demo: comparison")
    found, fidelity_tables = fidelity_runs(policies, first, result, out / "fidelity", plan)
    wall = time.monotonic() - start
    index = write_index(out, policies, footprints, result, fidelity_tables, plan, wall)
    print("\n".join(summary_lines(result, found, policies, first, index)))
    print(f"demo: done in {wall:.0f} s")
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        subparsers, "demo", """
            from nothing: train, mine, deploy and compare (make demo)

            Play training games with two scripted players, mine one policy each, deploy the
            first as JSON/Python/C, compare fixed, mined, one-of-each, ttc and the first player
            over A, C, D, intersect and close on unseen seeds, measure each player's fidelity to
            its mined policy, print a short summary and write a report folder with the full
            tables.""",
        examples=["clickswarm demo --quick --out report", "clickswarm demo"],
        func=lambda args: run_demo(args.out, QUICK if args.quick else FULL))
    p.add_argument("--out", type=Path, default=Path("report"), metavar="DIR",
                   help="report folder")
    p.add_argument("--quick", action="store_true",
                   help=f"fewer games ({QUICK.training_games} training per player and "
                   f"configuration, {QUICK.comparison_games} per comparison cell)")
