"""C4.5's pessimistic-error pruning, as a post-pass over a scikit-learn tree.

Quinlan's C4.5 (and WEKA's J48, which the paper used) grows a tree and then
prunes it bottom up: a subtree becomes a leaf when the leaf's estimated error
is no worse than the subtree's. The estimate is pessimistic: for a node that
holds N training rows, E of them misclassified, it is the upper limit of the
binomial confidence interval at confidence CF (J48's ``-C``, default 0.25),
times N. This module applies J48's pruning to the arrays of a fitted
``DecisionTreeClassifier`` (grown as C4.5 grows it by :mod:`miner.c45`): the
"collapse" pass (a subtree that makes no fewer training errors than a leaf
goes), then pessimistic-error pruning with subtree raising (a node may be
replaced by its largest branch, the node's rows then all sent down that
branch), split thresholds at a training value (the largest of all training
rows not above the split point, as J48 sets them). It returns a new classifier
with the pruned tree.

The estimate follows WEKA's ``weka.classifiers.trees.j48.Stats.addErrs``
(Quinlan's C4.5 source, ``stats.c``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
from sklearn.tree import DecisionTreeClassifier

from swarm.mined_tree import LEAF

CONFIDENCE = 0.25
MIN_LEAF = 2  # J48's -M
SLACK = 0.1  # J48 prunes when the leaf's estimate is within this of the subtree's


def added_errors(n: float, e: float, cf: float = CONFIDENCE) -> float:
    """Extra errors the pessimistic estimate adds to ``e`` observed in ``n`` rows."""
    if cf > 0.5:
        raise ValueError(f"confidence {cf} > 0.5; C4.5 needs CF <= 0.5")
    if n <= 0:
        return 0.0
    if e < 1:
        base = n * (1 - cf ** (1 / n))
        return base if e == 0 else base + e * (added_errors(n, 1, cf) - base)
    if e + 0.5 >= n:
        return max(n - e, 0.0)
    z = NormalDist().inv_cdf(1 - cf)
    f = (e + 0.5) / n
    r = (f + z * z / (2 * n) + z * math.sqrt(f / n - f * f / n + z * z / (4 * n * n))) \
        / (1 + z * z / n)
    return r * n - e


def leaf_estimate(counts: np.ndarray, cf: float) -> float:
    n = float(counts.sum())
    e = n - float(counts.max()) if n else 0.0
    return e + added_errors(n, e, cf)


@dataclass
class Arrays:
    """A binary tree as scikit-learn stores it: node i tests ``x[feature[i]] <= threshold[i]``."""

    left: list[int]
    right: list[int]
    feature: list[int]
    threshold: list[float]

    @classmethod
    def of(cls, clf: DecisionTreeClassifier) -> Arrays:
        t = clf.tree_
        return cls(t.children_left.tolist(), t.children_right.tolist(), t.feature.tolist(),
                   t.threshold.tolist())


class _Pruner:
    def __init__(self, tree: Arrays, X: np.ndarray, y: np.ndarray, cf: float,
                 raising: bool) -> None:
        self.t = tree
        self.X, self.y, self.cf, self.raising = X, y, cf, raising
        self.k = max(int(y.max()) + 1, 2)

    def is_leaf(self, node: int) -> bool:
        return self.t.left[node] == LEAF

    def make_leaf(self, node: int) -> None:
        self.t.left[node] = self.t.right[node] = LEAF

    def split(self, node: int, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        go_left = self.X[rows, self.t.feature[node]] <= self.t.threshold[node]
        return rows[go_left], rows[~go_left]

    def counts(self, rows: np.ndarray) -> np.ndarray:
        return np.bincount(self.y[rows], minlength=self.k).astype(np.float64)

    def training_errors(self, node: int, rows: np.ndarray) -> float:
        if self.is_leaf(node):
            c = self.counts(rows)
            return float(c.sum() - c.max()) if len(rows) else 0.0
        a, b = self.split(node, rows)
        return self.training_errors(self.t.left[node], a) + \
            self.training_errors(self.t.right[node], b)

    def collapse(self, node: int, rows: np.ndarray) -> None:
        if self.is_leaf(node):
            return
        c = self.counts(rows)
        if self.training_errors(node, rows) >= c.sum() - c.max() - 1e-3:
            self.make_leaf(node)
            return
        a, b = self.split(node, rows)
        self.collapse(self.t.left[node], a)
        self.collapse(self.t.right[node], b)

    def estimate(self, node: int, rows: np.ndarray) -> float:
        """Estimated errors of the subtree at ``node`` on ``rows`` (sum over its leaves)."""
        if self.is_leaf(node):
            return leaf_estimate(self.counts(rows), self.cf)
        a, b = self.split(node, rows)
        return self.estimate(self.t.left[node], a) + self.estimate(self.t.right[node], b)

    def prune(self, node: int, rows: np.ndarray) -> int:
        """Prune the subtree at ``node`` holding ``rows``; returns the node that replaces it."""
        if self.is_leaf(node):
            return node
        a, b = self.split(node, rows)
        self.t.left[node] = self.prune(self.t.left[node], a)
        self.t.right[node] = self.prune(self.t.right[node], b)
        largest = self.t.left[node] if len(a) >= len(b) else self.t.right[node]
        as_leaf = leaf_estimate(self.counts(rows), self.cf)
        as_tree = self.estimate(node, rows)
        raised = self.estimate(largest, rows) if self.raising else math.inf
        if as_leaf <= as_tree + SLACK and as_leaf <= raised + SLACK:
            self.make_leaf(node)
            return node
        if raised <= as_tree + SLACK:
            return self.prune(largest, rows)
        return node


def _compact(clf: DecisionTreeClassifier, p: _Pruner, root: int) -> DecisionTreeClassifier:
    """A copy of ``clf`` holding the reachable nodes from ``root``, depth first, with
    class distributions recomputed from the training rows."""
    # (old node, counts, rows, depth, threshold)
    order: list[tuple[int, np.ndarray, int, int, float]] = []

    def walk(node: int, rows: np.ndarray, depth: int, parent: np.ndarray) -> None:
        c = p.counts(rows) if len(rows) else parent     # an empty branch: its parent's class
        if p.is_leaf(node):
            order.append((node, c, len(rows), depth, -2.0))
        else:
            a, b = p.split(node, rows)
            # C4.5 splits at a value seen in training: the largest of all rows not above
            column = p.X[:, p.t.feature[node]]
            seen = column[column <= p.t.threshold[node]]
            thr = float(seen.max()) if len(seen) else p.t.threshold[node]
            order.append((node, c, len(rows), depth, thr))
            walk(p.t.left[node], a, depth + 1, c)
            walk(p.t.right[node], b, depth + 1, c)

    walk(root, np.arange(len(p.y)), 0, np.ones(p.k))
    state = clf.tree_.__getstate__()
    nodes = np.zeros(len(order), dtype=state["nodes"].dtype)
    values = np.zeros((len(order), 1, p.k))
    new_id: dict[int, int] = {}
    for i, (old, c, n, _, _) in enumerate(order):
        new_id[old] = i
        values[i, 0] = c / c.sum()
        nodes[i]["n_node_samples"] = nodes[i]["weighted_n_node_samples"] = n
        nodes[i]["impurity"] = float(-sum(q * math.log2(q) for q in values[i, 0] if q > 0))
    for i, (old, _, _, _, thr) in enumerate(order):
        leaf = p.is_leaf(old)
        nodes[i]["left_child"] = LEAF if leaf else new_id[p.t.left[old]]
        nodes[i]["right_child"] = LEAF if leaf else new_id[p.t.right[old]]
        nodes[i]["feature"] = -2 if leaf else p.t.feature[old]
        nodes[i]["threshold"] = -2.0 if leaf else thr
    # a new Tree as unpickling makes one: __setstate__ on a Tree that holds nodes already
    # does not grow its buffers (scikit-learn 1.9), so a larger tree would overrun them
    make, args = clf.tree_.__reduce__()[:2]
    tree = make(*args)
    tree.__setstate__({"max_depth": max(d for _, _, _, d, _ in order),
                       "node_count": len(order), "nodes": nodes, "values": values})
    pruned = copy.copy(clf)
    pruned.tree_ = tree
    return pruned


def _float32(X: np.ndarray) -> np.ndarray:
    """X as scikit-learn compares it: rounded to float32, against a float64 threshold."""
    return np.asarray(X, dtype=np.float32).astype(np.float64)


def assemble(tree: Arrays, X: np.ndarray, y: np.ndarray) -> DecisionTreeClassifier:
    """A fitted ``DecisionTreeClassifier`` holding ``tree``, its class distributions those
    of the training rows ``X``, ``y``."""
    # a fitted classifier for its shapes (its tree is replaced), parameters those of C4.5's
    template = DecisionTreeClassifier(criterion="entropy", min_samples_leaf=MIN_LEAF,
                                      max_depth=1).fit(X, y).set_params(max_depth=None)
    p = _Pruner(tree, _float32(X), np.asarray(y, dtype=np.int64), CONFIDENCE, False)
    return _compact(template, p, 0)


def c45_prune(clf: DecisionTreeClassifier, X: np.ndarray, y: np.ndarray,
              cf: float = CONFIDENCE, raising: bool = True) -> DecisionTreeClassifier:
    """``clf`` (fitted on X, y) pruned as J48 prunes: collapse, then pessimistic-error
    pruning at confidence ``cf`` with subtree raising; thresholds at training values."""
    p = _Pruner(Arrays.of(clf), _float32(X), np.asarray(y, dtype=np.int64), cf, raising)
    rows = np.arange(len(p.y))
    p.collapse(0, rows)
    root = p.prune(0, rows)
    return _compact(clf, p, root)
