"""C4.5's pessimistic-error pruning, as a post-pass over a scikit-learn tree.

Quinlan's C4.5 (and WEKA's J48, which the paper used) grows a tree and then
prunes it bottom up: a subtree becomes a leaf when the leaf's estimated error
is no worse than the subtree's. The estimate is pessimistic: for a node that
holds N training rows, E of them misclassified, it is the upper limit of the
binomial confidence interval at confidence CF (J48's ``-C``, default 0.25),
times N. This module applies, to the arrays of a fitted ``DecisionTreeClassifier``, what
J48 does beyond an information-gain tree: at growth, a numeric split must gain
more than log2(split points tried) / N (C4.5 release 8's MDL correction), else
the node stays a leaf; then the "collapse" pass (a subtree that makes no fewer
training errors than a leaf goes), pessimistic-error pruning with subtree
raising (a node may be replaced by its largest branch, the node's rows then
all sent down that branch), and split thresholds at a training value (the
largest on the left, as C4.5 prints them) instead of sklearn's midpoints. It
returns a new classifier with the pruned tree. Not reproduced: J48 chooses
among splits by gain ratio, sklearn by gain.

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

LEAF = -1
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


def _entropy(counts: np.ndarray) -> float:
    q = counts[counts > 0] / counts.sum()
    return float(-(q * np.log2(q)).sum())


def leaf_estimate(counts: np.ndarray, cf: float) -> float:
    n = float(counts.sum())
    e = n - float(counts.max()) if n else 0.0
    return e + added_errors(n, e, cf)


@dataclass
class _Tree:
    left: list[int]
    right: list[int]
    feature: list[int]
    threshold: list[float]


class _Pruner:
    def __init__(self, clf: DecisionTreeClassifier, X: np.ndarray, y: np.ndarray,
                 cf: float, raising: bool) -> None:
        t = clf.tree_
        self.t = _Tree(t.children_left.tolist(), t.children_right.tolist(),
                       t.feature.tolist(), t.threshold.tolist())
        self.X, self.y, self.cf, self.raising = X, y, cf, raising
        self.k = int(clf.n_classes_)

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

    def min_split(self, n: int) -> float:
        """C4.5's least rows on each side of a numeric split at a node of ``n`` rows."""
        return min(max(0.1 * n / self.k, MIN_LEAF), 25.0)

    def worth_splitting(self, node: int, rows: np.ndarray) -> bool:
        """C4.5's test at growth: the split's information gain, less log2(split points
        tried) / N (release 8's MDL correction for a numeric attribute), must be positive;
        C4.5 tries the points with at least ``min_split`` rows on each side."""
        n = len(rows)
        a, b = self.split(node, rows)
        low = self.min_split(n)
        values = np.sort(self.X[rows, self.t.feature[node]])
        ends = np.flatnonzero(values[1:] > values[:-1]) + 1   # rows left of each boundary
        tried = int(((ends >= low) & (n - ends >= low)).sum())
        if tried < 1:
            return False
        gain = _entropy(self.counts(rows)) - (len(a) * _entropy(self.counts(a)) +
                                              len(b) * _entropy(self.counts(b))) / n
        return gain - math.log2(tried) / n > 0

    def grow_check(self, node: int, rows: np.ndarray) -> None:
        if self.is_leaf(node):
            return
        if not self.worth_splitting(node, rows):
            self.make_leaf(node)
            return
        a, b = self.split(node, rows)
        self.grow_check(self.t.left[node], a)
        self.grow_check(self.t.right[node], b)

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
            # C4.5 splits at a value seen in training: the largest on the left
            thr = float(p.X[a, p.t.feature[node]].max()) if len(a) else p.t.threshold[node]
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
    pruned = copy.deepcopy(clf)
    pruned.tree_.__setstate__({"max_depth": max(d for _, _, _, d, _ in order),
                               "node_count": len(order), "nodes": nodes, "values": values})
    return pruned


def c45_prune(clf: DecisionTreeClassifier, X: np.ndarray, y: np.ndarray,
              cf: float = CONFIDENCE, raising: bool = True) -> DecisionTreeClassifier:
    """``clf`` (fitted on X, y) cut back as J48 would have grown and pruned it: splits
    that fail the MDL-corrected gain go, then collapse, then pessimistic-error pruning
    at confidence ``cf`` with subtree raising; thresholds moved to training values."""
    # as sklearn compares: the input rounded to float32, against a float64 threshold
    x = np.asarray(X, dtype=np.float32).astype(np.float64)
    p = _Pruner(clf, x, np.asarray(y, dtype=np.int64), cf, raising)
    rows = np.arange(len(p.y))
    p.grow_check(0, rows)
    p.collapse(0, rows)
    root = p.prune(0, rows)
    return _compact(clf, p, root)
