"""C4.5 over scikit-learn: its split choice (miner.c45), pruning (miner.prune), WEKA's folds."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.tree import DecisionTreeClassifier

from miner import c45
from miner.folds import JavaRandom, weka_folds
from miner.prune import added_errors, c45_prune, leaf_estimate


def test_pessimistic_estimate():
    assert added_errors(10, 0, 0.25) == pytest.approx(10 * (1 - 0.25 ** 0.1))
    assert added_errors(2, 0, 0.25) == pytest.approx(1.0)
    # more rows at the same error rate: a tighter upper limit
    assert added_errors(380, 20) / 380 < added_errors(38, 2) / 38
    assert leaf_estimate(np.array([36.0, 2.0]), 0.25) == pytest.approx(2 + added_errors(38, 2))
    with pytest.raises(ValueError, match="CF <= 0.5"):
        added_errors(10, 1, 0.6)


def test_noise_is_pruned_to_the_true_split():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 100, (300, 3)).astype(np.float32)
    y = (X[:, 0] < 40).astype(np.int64)
    flip = rng.random(300) < 0.08
    y[flip] = 1 - y[flip]
    full = DecisionTreeClassifier(criterion="entropy", min_samples_leaf=2, random_state=0)
    full.fit(X, y)
    pruned = c45_prune(full, X, y)
    t = pruned.tree_
    assert full.tree_.node_count > 20
    assert t.node_count <= 7 and t.feature[0] == 0
    assert t.threshold[0] == pytest.approx(40, abs=2) and t.threshold[0] in X[:, 0]
    # a valid sklearn tree: predictions and probabilities as its arrays say
    proba = pruned.predict_proba(X)
    assert np.allclose(proba.sum(axis=1), 1) and (pruned.predict(X) == proba.argmax(1)).all()
    assert (pruned.predict(X) == y).mean() > 0.9


def test_c45_splits_by_gain_ratio_among_attributes_of_average_gain():
    """Attribute 0 has the most gain (sklearn's root), 1 the best gain ratio with at least
    average gain (C4.5's root), 2 little gain; two values each, so no MDL correction."""
    action = np.array([0] * 27 + [1] * 3), np.array([0] * 10 + [1] * 20), \
        np.array([0] * 24 + [1] * 6)
    none = np.array([0] * 23 + [1] * 47), np.ones(70), np.array([0] * 26 + [1] * 44)
    X = np.column_stack([np.r_[a, b] for a, b in zip(action, none, strict=True)])
    y = np.r_[np.ones(30), np.zeros(70)].astype(np.int64)
    assert DecisionTreeClassifier(criterion="entropy").fit(X, y).tree_.feature[0] == 0
    split = c45.best_split(X, y, 2)
    assert split is not None and split.feature == 1 and split.threshold == 0.5
    assert split.gain == pytest.approx(0.1935, abs=1e-4)
    tree = c45.grow(X, y).tree_
    assert tree.feature[0] == 1 and tree.threshold[0] == 0.0     # J48's: a training value
    assert tree.n_node_samples[tree.children_left[0]] == 10


def test_c45_min_split_and_mdl_keep_noise_a_leaf():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, (60, 2))
    y = (rng.random(60) < 0.5).astype(np.int64)
    assert c45.min_split(60, 2) == 3 and c45.min_split(1000, 2) == 25
    assert DecisionTreeClassifier(criterion="entropy").fit(X, y).tree_.node_count > 1
    assert c45.grow(X, y).tree_.node_count == 1
    assert c45.best_split(X[:3], y[:3], 2) is None                # under 2 * -M rows


def test_weka_folds_are_javas_draw_stratified():
    rand = JavaRandom(42)
    assert rand.next_bits(32) - (1 << 32) == -1170105035          # new Random(42).nextInt()
    y = np.r_[np.ones(37), np.zeros(71)].astype(np.int64)
    folds = list(weka_folds(y, 10))
    tests = np.concatenate([te for _, te in folds])
    assert sorted(tests.tolist()) == list(range(108))
    assert all(len(set(tr) | set(te)) == 108 and not set(tr) & set(te) for tr, te in folds)
    assert {int(y[te].sum()) for _, te in folds} <= {3, 4}          # stratified
    assert [len(te) for _, te in folds] == [11] * 8 + [10] * 2      # testCV: first n % k longer
    assert [te.tolist() for _, te in weka_folds(y, 10)] == [te.tolist() for _, te in folds]
