"""Decision time per state vector: exported Python tree vs sklearn predict; the C export in ns.

The paper's section 3.2 asks for a small-footprint policy that runs on board a
limited robot; this prints what one decision costs for the tree mined from a
synthetic game (miner.synth), three ways: scikit-learn ``predict`` on one row,
the exported dependency-free Python function (and MinedTree.predict), and the
exported C function timed by a small compiled harness.
"""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from deploy.export import to_c, to_python
from miner.game import game_from_messages
from miner.report import Source, policy_doc
from miner.synth import game_stream
from miner.train import fit
from miner.vectors import training_set
from swarm.mined_tree import MinedTree

log = logging.getLogger("bench.policy_speed")

HARNESS = r"""
#include <stdio.h>
#include <time.h>
int clickswarm_mined_policy(const double x[6]);
int main(void) {
    static double rows[4096][6];
    int n = 0;
    while (n < 4096 && fread(rows[n], sizeof(double), 6, stdin) == 6) n++;
    volatile int sink = 0;
    const long reps = 20000000L;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long i = 0; i < reps; i++) sink += clickswarm_mined_policy(rows[(i & 4095) % n]);
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.3f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / reps);
    return sink < 0;
}
"""


def per_call(fn, rows, reps: int) -> float:
    start = time.perf_counter()
    for i in range(reps):
        fn(rows[i % len(rows)])
    return (time.perf_counter() - start) / reps


def main() -> None:
    games = [game_from_messages(game_stream("ranger", ticks=3000, seed=s)) for s in (1, 2)]
    ds = training_set(games)
    result = fit(ds.X, ds.y)
    tree = MinedTree.from_dict(json.loads(json.dumps(policy_doc(result, ds, [Source("x")], None))))
    rows = ds.X[:4096].tolist()
    ns: dict = {}
    exec(to_python(tree), ns)
    sk_rows = [np.array([r]) for r in rows[:256]]
    t_sk = per_call(result.tree.predict, sk_rows, 2000)
    t_py = per_call(ns["predict"], rows, 200_000)
    t_mt = per_call(tree.predict, rows, 200_000)
    print(f"tree: {tree.node_count} nodes (sklearn), depth {tree.depth}")
    print(f"sklearn predict, one row:   {t_sk * 1e6:9.2f} us")
    print(f"exported Python predict:    {t_py * 1e6:9.3f} us  ({t_sk / t_py:,.0f}x faster)")
    print(f"MinedTree.predict:          {t_mt * 1e6:9.3f} us  ({t_sk / t_mt:,.0f}x faster)")
    cc = shutil.which("cc")
    if cc is None:
        print("C export: skipped (no cc on PATH)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "policy.c").write_text(to_c(tree))
        (d / "main.c").write_text(HARNESS)
        subprocess.run([cc, "-O2", "-o", str(d / "t"), str(d / "policy.c"), str(d / "main.c")],
                       check=True)
        out = subprocess.run([str(d / "t")], input=np.asarray(rows, "<f8").tobytes(),
                             capture_output=True, check=True).stdout
    t_c = float(out) * 1e-9
    print(f"exported C function:        {t_c * 1e9:9.2f} ns  ({t_sk / t_c:,.0f}x faster than "
          "sklearn)")


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
