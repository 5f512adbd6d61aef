"""C4.5's choice of split (Quinlan 1993; release 8, 1996), as WEKA's J48 makes it.

A node of N rows stays a leaf when N < 2 * ``MIN_LEAF`` (J48's ``-M 2``) or all
its rows have one class. Otherwise every numeric attribute offers its best
binary test ``x <= t`` by information gain, among the thresholds with at least
``min_split`` rows on each side (10 % of N per class, between ``MIN_LEAF`` and
25): scikit-learn finds it, as a depth-1 entropy tree with that
``min_samples_leaf`` on the ranks of the attribute's values (values closer than
1e-5 are one value to C4.5). The test's gain, less log2(thresholds tried) / N
(release 8's MDL correction for a numeric attribute), must stay positive.
Among the attributes whose corrected gain is at least their average, the one
of the highest gain ratio (the gain over the entropy of the split itself)
wins; scikit-learn cannot choose so, hence this module. The threshold is then
the largest training value (of all rows, not only the node's) not above the
midpoint between the values either side of the test, as J48 sets it.

The grown tree is a plain ``DecisionTreeClassifier``; :func:`miner.prune.c45_prune`
then prunes it. Follows WEKA 3.6's ``C45ModelSelection`` and ``C45Split``,
tolerances included, so that on the same rows the tree is J48's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from sklearn.tree import DecisionTreeClassifier

from miner.prune import MIN_LEAF, Arrays, assemble
from swarm.mined_tree import LEAF

EPS = 1e-6       # WEKA's Utils.eq / Utils.gr tolerance
DISTINCT = 1e-5  # C45Split: two values closer than this are one value


@dataclass(frozen=True)
class Split:
    """The best test ``x[feature] <= threshold`` of one attribute at one node."""

    feature: int
    threshold: float
    gain: float   # information gain less the MDL correction, bits per row
    ratio: float  # gain ratio


def _bits(counts: np.ndarray) -> float:
    """Sum of n log2 n over ``counts`` (WEKA's ``logFunc``)."""
    c = counts[counts > 0]
    return float((c * np.log2(c)).sum())


def min_split(n: int, classes: int) -> float:
    """C4.5's least rows on each side of a numeric test at a node of ``n`` rows."""
    return min(max(0.1 * n / classes, MIN_LEAF), 25.0)


def attribute_split(x: np.ndarray, y: np.ndarray, feature: int, classes: int) -> Split | None:
    """The best test on attribute values ``x`` (labels ``y``), or None when none is worth it."""
    n, low = len(y), min_split(len(y), classes)
    if n < 2 * low:
        return None
    # C45Split: values closer than DISTINCT are one value, so the stump sees ranks
    order = np.argsort(x, kind="stable")
    new_value = np.r_[False, x[order][:-1] + DISTINCT < x[order][1:]]
    rank = np.empty((n, 1), dtype=np.float32)   # as the stump takes it unchecked
    rank[order, 0] = np.cumsum(new_value)
    stump = DecisionTreeClassifier(criterion="entropy", max_depth=1,
                                   min_samples_leaf=math.ceil(low - EPS))
    t = stump.fit(rank, y, check_input=False).tree_
    if t.node_count < 3:
        return None
    left = rank[:, 0] <= t.threshold[0]
    parts = [np.bincount(y[left], minlength=classes), np.bincount(y[~left], minlength=classes)]
    gained = (_bits(np.array([n])) - _bits(parts[0] + parts[1])) \
        - sum(_bits(np.array([p.sum()])) - _bits(p) for p in parts)
    if gained / n <= EPS:
        return None
    ends = np.flatnonzero(new_value)  # rows left of each boundary between values
    tried = int(((ends >= low - EPS) & (n - ends >= low - EPS)).sum())
    gain = gained / n - math.log2(tried) / n
    if gain <= EPS:
        return None
    midpoint = (x[left].max() + x[~left].min()) / 2
    sizes = np.array([float(left.sum()), float(n - left.sum())])
    split_info = (_bits(np.array([float(n)])) - _bits(sizes)) / n
    return Split(feature, float(midpoint), gain, gain / split_info)


def best_split(X: np.ndarray, y: np.ndarray, classes: int) -> Split | None:
    """C4.5's test at a node holding rows ``X``, ``y``; None: the node is a leaf."""
    if len(y) < 2 * MIN_LEAF or np.bincount(y).max() == len(y):
        return None
    offers = [s for f in range(X.shape[1])
              if (s := attribute_split(X[:, f], y, f, classes)) is not None]
    if not offers:
        return None
    average = sum(s.gain for s in offers) / len(offers)
    best, ratio = None, 0.0
    for s in offers:
        if s.gain >= average - 1e-3 and s.ratio > ratio + EPS:
            best, ratio = s, s.ratio
    return best


def grow(X: np.ndarray, y: np.ndarray) -> DecisionTreeClassifier:
    """The unpruned C4.5 tree of ``X`` (compared as float32, as scikit-learn does), ``y``."""
    x = np.asarray(X, dtype=np.float32).astype(np.float64)
    y = np.asarray(y, dtype=np.int64)
    classes = max(int(y.max()) + 1, 2)
    tree = Arrays([], [], [], [])

    def node(rows: np.ndarray) -> int:
        me = len(tree.left)
        tree.left.append(LEAF)
        tree.right.append(LEAF)
        tree.feature.append(-2)
        tree.threshold.append(-2.0)
        split = best_split(x[rows], y[rows], classes)
        if split is None:
            return me
        column = x[:, split.feature]
        # J48's split point: the largest value of all training rows not above the midpoint
        threshold = float(column[column <= split.threshold + EPS].max())
        go_left = x[rows, split.feature] <= threshold
        tree.feature[me], tree.threshold[me] = split.feature, threshold
        tree.left[me] = node(rows[go_left])
        tree.right[me] = node(rows[~go_left])
        return me

    node(np.arange(len(y)))
    return assemble(tree, x, y)
