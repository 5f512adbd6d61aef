"""Exported Python and C trees, and MinedTree.predict, decide exactly as the sklearn tree;
the generator's output for a small hand-written tree is golden text."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import GOLDEN, check_golden

from deploy.export import export, to_c, to_python
from miner.game import game_from_messages
from miner.report import Source, policy_doc
from miner.synth import game_stream
from miner.train import fit
from miner.vectors import training_set
from swarm.mined_tree import LEAF, MinedTree, merge_uniform_subtrees

SMALL_TREE = GOLDEN / "small_tree.json"  # hand-written: 11 nodes, a uniform subtree


@pytest.fixture(scope="module", params=["paper", "relative"])
def mined(request):
    games = [game_from_messages(game_stream("ranger", ticks=1500, seed=s), source=f"synth{s}")
             for s in (3, 4)]
    ds = training_set(games, features=request.param)
    result = fit(ds.X, ds.y)
    doc = json.loads(json.dumps(policy_doc(result, ds, [Source("synth")], "scripted:ranger")))
    return ds, result, MinedTree.from_dict(doc, source="synth")


@pytest.fixture(scope="module")
def small() -> MinedTree:
    return MinedTree.load(SMALL_TREE)


def near_thresholds(features, thresholds, lo, hi, n: int, seed: int) -> np.ndarray:
    """``n`` random rows within ``lo``..``hi``, a third of their values at or next to the
    thresholds of the features tested (each threshold, its float32 value and the float32
    values on either side)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(lo, hi, (n, len(lo)))
    at = []
    for thr in thresholds:
        f32 = np.float32(thr)
        at += [thr, float(f32), float(np.nextafter(f32, np.float32(np.inf))),
               float(np.nextafter(f32, np.float32(-np.inf)))]
    at = np.array(at)
    fi = np.repeat(features, 4)
    mask = rng.random(X.shape) < 0.33
    pick = rng.integers(0, len(at), X.shape)
    for j in range(X.shape[1]):
        usable = np.flatnonzero(fi == j)
        if len(usable):
            sel = mask[:, j]
            X[sel, j] = at[usable[pick[sel, j] % len(usable)]]
    return X


def rows(ds, result, n=10_000, seed=0) -> np.ndarray:
    """Training rows plus random rows, a third of their values at or next to thresholds."""
    t = result.tree.tree_
    internal = t.children_left != -1
    return np.vstack([ds.X, near_thresholds(t.feature[internal], t.threshold[internal],
                                            ds.X.min(axis=0) - 10, ds.X.max(axis=0) + 10,
                                            n, seed)])


def small_rows(tree: MinedTree, n=5000, seed=3) -> np.ndarray:
    """Rows around the small tree's thresholds (-50..60 in every feature)."""
    tests = [i for i, c in enumerate(tree.children_left) if c != LEAF]
    width = len(tree.features)
    return near_thresholds(np.array([tree.feature[i] for i in tests]),
                           [tree.threshold[i] for i in tests], np.full(width, -50.0),
                           np.full(width, 60.0), n, seed)


def test_mined_tree_predict_matches_sklearn(mined):
    ds, result, tree = mined
    X = rows(ds, result)
    want = result.tree.predict(X) == 1
    got = np.array([tree.predict(row) for row in X.tolist()])
    assert (got == want).all()
    small = merge_uniform_subtrees(tree)
    assert small.node_count <= tree.node_count
    assert (np.array([small.predict(row) for row in X.tolist()]) == want).all()


def test_exported_python_matches_sklearn(mined):
    ds, result, tree = mined
    X = rows(ds, result, seed=1)
    namespace: dict = {}
    exec(compile(to_python(tree), "policy.py", "exec"), namespace)
    got = np.array([namespace["predict"](row) for row in X.tolist()])
    assert (got == (result.tree.predict(X) == 1)).all()


HARNESS = r"""
#include <stdio.h>
int clickswarm_mined_policy(const double x[6]);
int main(void) {
    double x[6];
    while (fread(x, sizeof(double), 6, stdin) == 6) putchar('0' + clickswarm_mined_policy(x));
    return 0;
}
"""


def compile_c(tmp_path: Path, code: str, harness: str, opt: str = "-O2") -> Path:
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        pytest.skip("no C compiler (cc) on PATH")
    (tmp_path / "policy.c").write_text(code)
    (tmp_path / "main.c").write_text(harness)
    exe = tmp_path / "policy"
    subprocess.run([cc, opt, "-Wall", "-Werror", "-o", str(exe), str(tmp_path / "policy.c"),
                    str(tmp_path / "main.c")], check=True, capture_output=True)
    return exe


def test_exported_c_matches_sklearn(mined, tmp_path):
    ds, result, tree = mined
    X = rows(ds, result, seed=2)
    exe = compile_c(tmp_path, to_c(tree), HARNESS)
    out = subprocess.run([str(exe)], input=np.ascontiguousarray(X, "<f8").tobytes(),
                         capture_output=True, check=True).stdout
    got = np.frombuffer(out, dtype=np.uint8) == ord("1")
    assert len(got) == len(X)
    assert (got == (result.tree.predict(X) == 1)).all()


def test_footprint_counts_the_merged_tree(mined):
    _, _, tree = mined
    small = merge_uniform_subtrees(tree)
    for lang in ("json", "python", "c"):
        e = export(tree, lang)
        assert (e.nodes, e.depth) == (small.node_count, small.depth)
        assert e.bytes == len(e.code.encode())
    assert json.loads(export(tree, "json").code)["footprint"]["nodes"] == small.node_count
    MinedTree.from_dict(json.loads(export(tree, "json").code))


def test_exported_code_of_a_small_tree_golden(small):
    assert merge_uniform_subtrees(small).node_count == small.node_count - 2  # nodes 4-6: one
    check_golden("export_small_tree.py", to_python(small, origin=SMALL_TREE.name))
    check_golden("export_small_tree.c", to_c(small, origin=SMALL_TREE.name))


def test_exported_python_and_c_of_a_small_tree_decide_as_it_does(small, tmp_path):
    X = small_rows(small)
    want = np.array([small.predict(row) for row in X.tolist()])
    assert 0 < want.sum() < len(want)  # both decisions, many times each
    namespace: dict = {}
    exec(compile(to_python(small), "policy.py", "exec"), namespace)
    assert (np.array([namespace["predict"](row) for row in X.tolist()]) == want).all()
    exe = compile_c(tmp_path, to_c(small), HARNESS)
    out = subprocess.run([str(exe)], input=np.ascontiguousarray(X, "<f8").tobytes(),
                         capture_output=True, check=True).stdout
    assert (np.frombuffer(out, dtype=np.uint8) == ord("1")).tolist() == want.tolist()


def test_deploy_cli_writes_code_and_footprint(mined, tmp_path):
    ds, result, _ = mined
    policy = tmp_path / "policy.json"
    policy.write_text(json.dumps(policy_doc(result, ds, [Source("synth")], None)))
    out = tmp_path / "p.py"
    proc = subprocess.run([sys.executable, "-m", "clickswarm", "deploy", str(policy), "--lang",
                           "python", "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "nodes" in proc.stdout and "depth" in proc.stdout and "bytes of code" in proc.stdout
    assert "def predict(vector)" in out.read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["features"].pop(0), "feature 'range_cm' missing; expected the 6 features"),
    (lambda d: d["tree"]["threshold"].pop(), "has"),
    (lambda d: d.update(format="other"), "format is 'other'"),
    (lambda d: d["tree"]["children_left"].__setitem__(0, 0), "node 0"),
    (lambda d: d["tree"]["threshold"].__setitem__(0, "x"),
     "$.tree.threshold[0]: expected a number, got a string"),
    (lambda d: d.update(feature_set=["paper"]), "$.feature_set: expected a string, got an array"),
    (lambda d: d["tree"].pop("class"), "$.tree.class: missing"),
])
def test_bad_policy_file_names_the_problem(mined, tmp_path, edit, message):
    ds, result, _ = mined
    doc = json.loads(json.dumps(policy_doc(result, ds, [Source("synth")], None)))
    edit(doc)
    path = tmp_path / "x.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=f"policy file {path}") as err:
        MinedTree.load(path)
    assert message in str(err.value)
    proc = subprocess.run([sys.executable, "-m", "clickswarm", "deploy", str(path), "--lang", "c",
                           "--out", str(tmp_path / "p.c")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr


def test_float32_rounding_decides_at_the_threshold(tmp_path):
    """A threshold halfway between two float32 values: x = threshold rounds up, goes right."""
    from sklearn.tree import DecisionTreeClassifier

    up = np.float32(np.inf)
    a = np.float32(100.0)
    b = np.nextafter(a, up)                    # neighbouring float32 values
    if np.float32((float(a) + float(b)) / 2) != b:
        a, b = b, np.nextafter(b, up)          # the halfway value must round up (to even)
    a, b = float(a), float(b)
    X = np.zeros((4, 6))
    X[:, 0] = [a, a, b, b]
    sk = DecisionTreeClassifier(criterion="entropy", random_state=0).fit(X, [0, 0, 1, 1])
    thr = sk.tree_.threshold[0]
    assert float(np.float32(thr)) != thr
    x = np.zeros((1, 6))
    x[0, 0] = thr
    assert sk.predict(x)[0] == 1 and thr <= thr   # a float64 comparison would say 0
    counts = (sk.tree_.value[:, 0, :] * sk.tree_.weighted_n_node_samples[:, None]).tolist()
    tree = MinedTree.from_dict({
        "format": "clickswarm-policy", "classes": ["no_action", "action"],
        "features": ["range_cm", "theta_rad", "vx_cmps", "vy_cmps", "hx_cm", "hy_cm"],
        "tree": {"children_left": sk.tree_.children_left.tolist(),
                 "children_right": sk.tree_.children_right.tolist(),
                 "feature": sk.tree_.feature.tolist(), "threshold": sk.tree_.threshold.tolist(),
                 "value": counts, "class": sk.tree_.value[:, 0, :].argmax(axis=1).tolist()}})
    assert tree.predict(x[0].tolist()) is True
    namespace: dict = {}
    exec(to_python(tree), namespace)
    assert namespace["predict"](x[0].tolist()) is True
    exe = compile_c(tmp_path, to_c(tree), HARNESS)
    out = subprocess.run([str(exe)], input=x.astype("<f8").tobytes(), capture_output=True,
                         check=True).stdout
    assert out == b"1"


def test_json_export_keeps_the_feature_set(mined):
    ds, _, tree = mined
    back = MinedTree.from_dict(json.loads(export(tree, "json").code))
    assert (back.feature_set, back.features) == (ds.feature_set, ds.features.features)
    X = rows(ds, mined[1], n=500)
    assert [back.predict(x) for x in X] == [tree.predict(x) for x in X]
