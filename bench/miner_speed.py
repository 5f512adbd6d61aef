"""Miner speed: state vectors per second on a one-hour, three-robot game (paper, section 3.2).

Generates a synthetic 10 Hz game stream (miner.synth, the `ranger` player) in
memory, then times rebuilding the game, building and balancing the state
vectors, and training the pruned tree. Target: the whole mining under 10 s.
"""

from __future__ import annotations

import argparse
import logging
import time

from miner.game import game_from_messages
from miner.synth import game_stream
from miner.train import fit
from miner.vectors import pair_vectors, training_set

log = logging.getLogger("bench.miner_speed")


def main(hours: float, robots: int) -> None:
    ticks = int(hours * 3600 * 10)
    t0 = time.perf_counter()
    items = list(game_stream("ranger", robots=robots, ticks=ticks, seed=0))
    t1 = time.perf_counter()
    game = game_from_messages(items, source="synthetic")
    t2 = time.perf_counter()
    X, valid, _ = pair_vectors(game)
    ds = training_set([game])
    t3 = time.perf_counter()
    result = fit(ds.X, ds.y)
    t4 = time.perf_counter()
    vectors = X.shape[0] * X.shape[1]
    print(f"game: {ticks} ticks x {robots} robots, {len(items)} messages "
          f"(generated in {t1 - t0:.1f} s, not counted)")
    print(f"rebuild game:        {t2 - t1:6.2f} s")
    print(f"state vectors:       {t3 - t2:6.2f} s  ({vectors} vectors, "
          f"{vectors / (t3 - t2):,.0f} vectors/s; {len(ds)} after balancing, {ds.clicks} clicks)")
    print(f"tree (C4.5 pruning): {t4 - t3:6.2f} s  (10-fold "
          f"CV {result.cross_validation.correct_pct:.2f} %)")
    total = t4 - t1
    print(f"total mining time:   {total:6.2f} s  (target < 10 s: "
          f"{'met' if total < 10 else 'NOT met'}); "
          f"{vectors / total:,.0f} state vectors/s end to end")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hours", type=float, default=1.0)
    p.add_argument("--robots", type=int, default=3)
    a = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    main(a.hours, a.robots)
