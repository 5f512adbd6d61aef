"""``clickswarm mine``: recordings in, a mined collision-avoidance policy out (paper, 3.2 and 4)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "mine", help="mine recorded games into a decision-tree policy",
        description="Rebuild every tick of the recorded games, make the balanced state vectors, "
                    "train a pruned entropy decision tree and write policy.json, report.md, "
                    "range.png and train.arff into --out.")
    p.add_argument("files", nargs="*", metavar="FILE.rrd", help="recordings (.rrd or .jsonl)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--by-operator", action="store_true",
                   help="one policy per operator (Command.issued_by), in OUT/<operator>/")
    p.add_argument("--folds", type=int, default=10, help="cross-validation folds (default 10)")
    p.add_argument("--features", default="paper",
                   help="state vector: paper (the paper's six features, default) or relative "
                        "(bearing to the other robot from this one's heading, closing speed, "
                        "time and distance of closest approach, the other's mode)")
    p.set_defaults(func=run_mine)


def run_mine(args: argparse.Namespace) -> int:
    from miner.mine import mine_files

    if args.folds < 2:
        raise ValueError(f"--folds is {args.folds}, expected at least 2")
    start = time.perf_counter()
    many = len(args.files) > 1

    def progress(i: int, n: int, path: Path, game) -> None:
        if many:
            print(f"mine: [{i}/{n}] {path}: {len(game.seq)} ticks, {len(game.clicks)} clicks",
                  file=sys.stderr, flush=True)

    for m in mine_files(args.files, args.out, by_operator=args.by_operator, folds=args.folds,
                        features=args.features, progress=progress):
        metrics, tr = m.doc["metrics"], m.doc["training"]
        cv = metrics["cross_validation"]
        print(f"{m.operator or 'all operators'} ({m.doc['feature_set']} features): "
              f"{tr['instances']} instances, "
              f"{m.doc['footprint']['nodes']} nodes; training "
              f"{metrics['training']['correct_pct']:.2f} %, cross-validation "
              f"{cv['correct_pct']:.2f} % (kappa {cv['kappa']:.2f}); minimum action range "
              f"{metrics['min_action_range_cm']:.2f} cm -> {m.out}")
    print(f"mined {len(args.files)} recording(s) in {time.perf_counter() - start:.1f} s",
          file=sys.stderr)
    return 0
