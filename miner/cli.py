"""``clickswarm mine``: recordings in, a mined collision-avoidance policy out (paper, 3.2 and 4)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from swarm import commandline


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        subparsers, "mine", """
            mine recorded games into a decision-tree policy

            Rebuild every tick of the recorded games, make the balanced state vectors, train a
            C4.5 (WEKA J48) decision tree and write policy.json, report.md, range.png and
            train.arff into --out.""",
        examples=["clickswarm mine study/alice/*.rrd --out mined",
                  "clickswarm mine study/*/*.rrd --by-operator --out mined"],
        func=run_mine)
    p.add_argument("files", nargs="*", metavar="FILE.rrd", help="recordings (.rrd or .jsonl)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    p.add_argument("--by-operator", action="store_true",
                   help="one policy per operator (Command.issued_by), in OUT/<operator>/")
    p.add_argument("--folds", type=int, default=10, metavar="K", help="cross-validation folds")
    p.add_argument("--features", default="paper", metavar="paper|relative",
                   help="state vector: paper (the paper's six features) or relative "
                        "(bearing to the other robot from this one's heading, closing speed, "
                        "time and distance of closest approach, the other's mode)")


def run_mine(args: argparse.Namespace) -> int:
    from miner.mine import mine_files
    from swarm.progress import Progress

    if args.folds < 2:
        raise ValueError(f"--folds is {args.folds}, expected at least 2")
    start = time.perf_counter()
    with Progress(len(args.files), "mine", unit="recording",
                  quiet=len(args.files) < 2) as bar:
        mined = mine_files(args.files, args.out, by_operator=args.by_operator,
                           folds=args.folds, features=args.features,
                           progress=lambda i, n, path, game: bar.done(
                               f"{path}: {len(game.seq)} ticks, {len(game.clicks)} clicks"))
    for m in mined:
        metrics, tr = m.doc["metrics"], m.doc["training"]
        cv = metrics["cross_validation"]
        print(f"{m.operator or 'all operators'} ({m.doc['feature_set']} features): "
              f"{tr['instances']} instances, "
              f"{m.doc['footprint']['nodes']} nodes; training "
              f"{metrics['training']['correct_pct']:.2f} %, cross-validation "
              f"{cv['correct_pct']:.2f} % (kappa {cv['kappa']:.2f}); minimum action range "
              f"{metrics['min_action_range_cm']:.2f} cm -> {m.out}")
    skipped = len(mined[0].doc["skipped"])
    print(f"mined {len(args.files) - skipped} recording(s)"
          + (f", skipped {skipped} without operator clicks" if skipped else "")
          + f" in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return 0
