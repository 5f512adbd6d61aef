"""WEKA J48 (C4.5, as the paper used) vs our tree (miner.train) on the same train.arff files.

For each ARFF file: ``java -cp weka.jar weka.classifiers.trees.J48 -t train.arff -x 10``
(WEKA's stratified 10-fold cross-validation, J48's defaults: confidence 0.25,
2 instances per leaf) against our miner.train.fit on the very rows of the file
(its 10-fold CV on the folds WEKA draws, miner.folds); then J48 again on OUR
ten folds (``-t`` fold train, ``-T`` fold test), which checks that the folds
are WEKA's (then it equals J48's own CV), and whether our tree is J48's tree
on the whole file (the trees as WEKA prints them, thresholds to 4 digits).
One line per file with the differences. Without java or weka.jar it says so
and exits 0.
Usage: ``python bench/weka_compare.py [train.arff ...]`` (default: a training
set mined from synthetic games).
"""

from __future__ import annotations

import argparse
import difflib
import glob
import logging
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Run:
    """One learner's figures on one file: 10-fold CV as in Table 1, the whole-file tree."""

    correct_pct: float
    kappa: float
    rmse: float
    tree: str       # as WEKA prints a J48 tree, thresholds to 4 significant digits
    seconds: float


def _weka_tree(out: str) -> str:
    """The pruned tree of J48's output in miner.report.tree_rules' form."""
    body = out.split("J48 pruned tree\n------------------\n", 1)[1]
    body = body.split("\n\nNumber of Leaves", 1)[0].strip("\n")
    body = re.sub(r"(<=|>) ([^\s:]+)", lambda m: f"{m.group(1)} {float(m.group(2)):.4g}", body)
    return re.sub(r"\((\d+)\.0(?:/(\d+)\.0)?\)",
                  lambda m: f"({m.group(1)}/{m.group(2)})" if m.group(2) else f"({m.group(1)})",
                  body)


def run_j48(arff: Path, folds: int = 10) -> Run:
    """J48 on ``arff``: its stratified CV figures, its tree and its wall time."""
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
    figures = [re.search(pattern, cv) for pattern in (
        r"Correctly Classified Instances\s+\d+\s+([\d.]+)\s*%",
        r"Kappa statistic\s+(-?[\d.]+)", r"Root mean squared error\s+([\d.]+)")]
    if None in figures:
        raise RuntimeError(f"no CV figures in J48 output:\n{out}")
    correct, kappa, rmse = (float(m.group(1)) for m in figures if m is not None)
    return Run(correct, kappa, rmse, _weka_tree(out), took)


def j48_on_our_folds(arff: Path, folds: int = 10) -> float:
    """J48's accuracy (%) on the stratified folds miner.train.fit uses."""
    from miner.folds import weka_folds

    java, jar = find_weka() or ("", "")
    head, data = arff.read_text().split("@data", 1)
    rows = data.split()
    _, y = read_arff(arff)
    correct = 0
    with tempfile.TemporaryDirectory() as tmp:
        train, test = Path(tmp) / "train.arff", Path(tmp) / "test.arff"
        for tr, te in weka_folds(y, folds):
            for path, idx in ((train, tr), (test, te)):
                path.write_text(head + "@data\n" + "\n".join(rows[i] for i in idx) + "\n")
            out = subprocess.run([java, "-Xmx512m", "-cp", jar, "weka.classifiers.trees.J48",
                                  "-t", str(train), "-T", str(test)], capture_output=True,
                                 text=True, check=True, timeout=300).stdout
            found = re.findall(r"Correctly Classified Instances\s+(\d+)", out)
            correct += int(found[-1])
    return 100.0 * correct / len(y)


def ours(arff: Path, folds: int = 10) -> Run:
    from miner.report import tree_arrays, tree_rules
    from miner.train import fit
    from swarm.mined_tree import CLASSES

    X, y = read_arff(arff)
    start = time.perf_counter()
    result = fit(X, y, folds=folds)
    took = time.perf_counter() - start
    names = re.findall(r"^@attribute (\S+) numeric", arff.read_text(), flags=re.M)
    doc = {"tree": tree_arrays(result), "features": [{"name": n} for n in names],
           "classes": list(CLASSES)}
    cv = result.cross_validation
    return Run(cv.correct_pct, cv.kappa, cv.rmse, tree_rules(doc), took)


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
    weka, mine = run_j48(path), ours(path)
    same = j48_on_our_folds(path)
    n = len(read_arff(path)[1])
    print(f"{label}: {n} instances; 10-fold CV: correct, kappa, RMSE")
    print(f"  WEKA J48 (-C 0.25 -M 2), its CV:  {weka.correct_pct:6.2f} %  {weka.kappa:6.4f}  "
          f"{weka.rmse:6.4f}  in {weka.seconds:5.2f} s (incl. JVM start)")
    print(f"  ours (C4.5 in sklearn):           {mine.correct_pct:6.2f} %  {mine.kappa:6.4f}  "
          f"{mine.rmse:6.4f}  in {mine.seconds:5.2f} s")
    print(f"  WEKA J48 on our 10 folds:         {same:6.2f} %")
    leaves = weka.tree.count(": ") or 1
    print(f"  tree on the whole file: {'the same as' if mine.tree == weka.tree else 'NOT'} "
          f"J48's ({leaves} leaves)")
    if mine.tree != weka.tree:
        print("\n".join(difflib.unified_diff(weka.tree.splitlines(), mine.tree.splitlines(),
                                             "J48", "ours", lineterm="")))
    diff = round(mine.correct_pct - weka.correct_pct, 2) + 0.0
    print(f"  difference: {diff:+.2f} points against J48's CV, "
          f"{round(mine.correct_pct - same, 2) + 0.0:+.2f} on the same folds")
    return diff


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
