"""C4.5's pessimistic pruning over a scikit-learn tree (miner.prune)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.tree import DecisionTreeClassifier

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
