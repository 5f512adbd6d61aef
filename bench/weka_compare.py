"""WEKA 3.6 J48 (C4.5, as the paper used) vs our pruned entropy tree on the same train.arff.

Runs ``java -cp weka.jar weka.classifiers.trees.J48 -t train.arff -x 10`` (stratified
10-fold cross-validation, J48's default confidence 0.25 and 2 instances per
leaf) and our miner.train.fit on the very rows of the ARFF file; prints both
cross-validated accuracies and both times. Without java or weka.jar it says so
and exits 0. Usage: ``python bench/weka_compare.py [train.arff]`` (default: a
training set mined from synthetic games).
"""

from __future__ import annotations

import argparse
import glob
import logging
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

log = logging.getLogger("bench.weka_compare")

WEKA_JARS = ("/usr/share/java/weka.jar", *sorted(glob.glob("/usr/share/java/weka*.jar")))


def find_weka() -> tuple[str, str] | None:
    java = shutil.which("java")
    jar = next((j for j in WEKA_JARS if Path(j).is_file()), None)
    return (java, jar) if java and jar else None


def read_arff(path: Path) -> tuple[np.ndarray, np.ndarray]:
    text = path.read_text().split("@data", 1)[1].split()
    rows = [line.split(",") for line in text]
    X = np.array([[float(v) for v in r[:-1]] for r in rows])
    y = np.array([r[-1] == "action" for r in rows], dtype=np.int64)
    return X, y


def run_j48(arff: Path, folds: int = 10) -> tuple[float, float]:
    """J48's stratified CV accuracy (%) and wall time (s)."""
    found = find_weka()
    if found is None:
        raise RuntimeError("java or weka.jar not found")
    java, jar = found
    start = time.perf_counter()
    out = subprocess.run([java, "-Xmx512m", "-cp", jar, "weka.classifiers.trees.J48", "-t",
                          str(arff), "-x", str(folds)], capture_output=True, text=True,
                         check=True, timeout=300).stdout
    took = time.perf_counter() - start
    cv = out.split("=== Stratified cross-validation ===", 1)[1]
    match = re.search(r"Correctly Classified Instances\s+\d+\s+([\d.]+)\s*%", cv)
    if match is None:
        raise RuntimeError(f"no CV accuracy in J48 output:\n{out}")
    return float(match.group(1)), took


def ours(arff: Path, folds: int = 10) -> tuple[float, float]:
    from miner.train import fit

    X, y = read_arff(arff)
    start = time.perf_counter()
    result = fit(X, y, folds=folds)
    return result.cross_validation.correct_pct, time.perf_counter() - start


def synthetic_arff(directory: Path) -> Path:
    from miner.game import game_from_messages
    from miner.report import train_arff
    from miner.synth import game_stream
    from miner.vectors import training_set

    games = [game_from_messages(game_stream("ranger", ticks=3000, seed=s)) for s in (1, 2)]
    path = directory / "train.arff"
    path.write_text(train_arff(training_set(games)))
    return path


def main(arff: Path | None) -> int:
    if find_weka() is None:
        print("WEKA comparison skipped: java or /usr/share/java/weka*.jar not found "
              "(apt-get install weka)")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        path = arff or synthetic_arff(Path(tmp))
        w_acc, w_t = run_j48(path)
        o_acc, o_t = ours(path)
        n = len(read_arff(path)[1])
    print(f"{'synthetic ' if arff is None else ''}{path.name}: {n} instances")
    print(f"WEKA J48 (-C 0.25 -M 2), 10-fold CV: {w_acc:6.2f} %  in {w_t:5.2f} s (incl. JVM start)")
    print(f"ours (entropy, CV-pruned), 10-fold:  {o_acc:6.2f} %  in {o_t:5.2f} s")
    print(f"difference: {o_acc - w_acc:+.2f} points")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("arff", nargs="?", type=Path)
    logging.basicConfig(level=logging.WARNING)
    sys.exit(main(p.parse_args().arff))
