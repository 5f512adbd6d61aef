"""WEKA J48 (C4.5, as the paper used) vs our tree (miner.train) on the same train.arff files.

For each ARFF file: ``java -cp weka.jar weka.classifiers.trees.J48 -t train.arff -x 10``
(WEKA's stratified 10-fold cross-validation, J48's defaults: confidence 0.25,
2 instances per leaf) against our miner.train.fit on the very rows of the file
(our stratified 10-fold CV); then, as the fold split alone moves a figure on a
hundred rows by a point or more, J48 again on OUR ten folds (``-t`` fold
train, ``-T`` fold test), so both learners see identical splits. One line per
file with the differences. Without java or weka.jar it says so and exits 0.
Usage: ``python bench/weka_compare.py [train.arff ...]`` (default: a training
set mined from synthetic games).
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


def j48_on_our_folds(arff: Path, folds: int = 10) -> float:
    """J48's accuracy (%) on the stratified folds miner.train.fit uses."""
    from sklearn.model_selection import StratifiedKFold

    from miner.train import SEED

    java, jar = find_weka() or ("", "")
    head, data = arff.read_text().split("@data", 1)
    rows = data.split()
    _, y = read_arff(arff)
    correct = 0
    with tempfile.TemporaryDirectory() as tmp:
        train, test = Path(tmp) / "train.arff", Path(tmp) / "test.arff"
        split = StratifiedKFold(folds, shuffle=True, random_state=SEED + 1)
        for tr, te in split.split(np.zeros(len(y)), y):
            for path, idx in ((train, tr), (test, te)):
                path.write_text(head + "@data\n" + "\n".join(rows[i] for i in idx) + "\n")
            out = subprocess.run([java, "-Xmx512m", "-cp", jar, "weka.classifiers.trees.J48",
                                  "-t", str(train), "-T", str(test)], capture_output=True,
                                 text=True, check=True, timeout=300).stdout
            found = re.findall(r"Correctly Classified Instances\s+(\d+)", out)
            correct += int(found[-1])
    return 100.0 * correct / len(y)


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


def compare(path: Path, label: str) -> float:
    """Print one file's figures; returns ours minus J48 (J48's own CV)."""
    w_acc, w_t = run_j48(path)
    o_acc, o_t = ours(path)
    same = j48_on_our_folds(path)
    n = len(read_arff(path)[1])
    print(f"{label}: {n} instances")
    print(f"  WEKA J48 (-C 0.25 -M 2), its 10-fold CV: {w_acc:6.2f} %  in {w_t:5.2f} s "
          "(incl. JVM start)")
    print(f"  ours (entropy, pruned as C4.5), 10-fold: {o_acc:6.2f} %  in {o_t:5.2f} s")
    print(f"  WEKA J48 on our 10 folds:                {same:6.2f} %")
    print(f"  difference: {o_acc - w_acc:+.2f} points against J48's CV, "
          f"{o_acc - same:+.2f} on the same folds")
    return o_acc - w_acc


def main(arffs: list[Path]) -> int:
    if find_weka() is None:
        print("WEKA comparison skipped: java or /usr/share/java/weka*.jar not found "
              "(apt-get install weka)")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        todo = [(p, str(p)) for p in arffs] or [(synthetic_arff(Path(tmp)), "synthetic")]
        diffs = [compare(path, label) for path, label in todo]
    print(f"worst difference against J48's CV: {min(diffs):+.2f} points over {len(diffs)} "
          "file(s)")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("arff", nargs="*", type=Path)
    logging.basicConfig(level=logging.WARNING)
    sys.exit(main(p.parse_args().arff))
