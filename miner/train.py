"""Train the pruned entropy decision tree and evaluate it as WEKA does (paper, Table 1).

The paper used WEKA's J48 (Quinlan's C4.5) with its defaults: binary tests
on numeric attributes chosen by gain ratio among those of at least average
MDL-corrected information gain, at least 2 rows per leaf (``-M 2``) and
pessimistic-error pruning with subtree raising at confidence 0.25 (``-C
0.25``). The tree is grown by :mod:`miner.c45` (scikit-learn finds each
attribute's best threshold, C4.5's rule picks the attribute) and pruned by
:mod:`miner.prune`, so on the same rows it is J48's tree. The parameters are
J48's fixed defaults, not chosen from the data, so the stratified 10-fold
cross-validation is J48's protocol: a tree fitted on nine folds, tested on the
tenth, the folds those WEKA draws (:mod:`miner.folds`), so that the figures
are the ones J48 prints for the same train.arff.

Metrics follow WEKA's ``Evaluation``, computed by ``sklearn.metrics``: percent
correct, Cohen's kappa (0 when undefined: labels and predictions all of one
class), root mean squared error from the class probabilities (WEKA's: squared
errors summed over the classes, divided by the number of classes, averaged over
the rows, square root; that mean is ``mean_squared_error`` of the one-hot labels
against the probabilities, over all n x 2 entries), and the confusion matrix
pooled over the folds.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from sklearn.metrics import (
    accuracy_score,
    cohen_kappa_score,
    confusion_matrix,
    mean_squared_error,
)
from sklearn.tree import DecisionTreeClassifier

from miner import c45
from miner.folds import SEED, weka_folds
from miner.prune import CONFIDENCE, MIN_LEAF, c45_prune

log = logging.getLogger(__name__)

FOLDS = 10
ALGORITHM = ("C4.5 as WEKA's J48 in a sklearn DecisionTreeClassifier (gain ratio over "
             "MDL-corrected gain, sklearn stumps for the thresholds; pessimistic-error pruning "
             "with subtree raising; WEKA's folds)")


@dataclass(frozen=True)
class Scores:
    """One evaluation, in the rows of the paper's Table 1."""

    correct_pct: float
    kappa: float
    rmse: float
    confusion: list[list[int]]   # rows: actual no_action, action; columns: predicted

    def as_dict(self) -> dict:
        return {"correct_pct": self.correct_pct, "kappa": self.kappa, "rmse": self.rmse,
                "confusion": self.confusion}


@dataclass
class Result:
    tree: DecisionTreeClassifier
    params: dict
    training: Scores
    cross_validation: Scores
    folds: int


def scores(y: np.ndarray, proba: np.ndarray) -> Scores:
    """WEKA-style scores of class probabilities ``proba`` (n, 2) against labels ``y``."""
    pred = proba.argmax(axis=1)
    onehot = np.eye(2)[y]
    return Scores(correct_pct=float(100.0 * accuracy_score(y, pred)),
                  kappa=float(cohen_kappa_score(y, pred, labels=[0, 1], replace_undefined_by=0.0)),
                  rmse=float(np.sqrt(mean_squared_error(onehot, proba))),
                  confusion=confusion_matrix(y, pred, labels=[0, 1]).tolist())


def grow(X: np.ndarray, y: np.ndarray, confidence: float = CONFIDENCE) -> DecisionTreeClassifier:
    """The tree of X (float32), y: grown and pruned as C4.5."""
    return c45_prune(c45.grow(X, y), X, y, confidence)


def fit(X: np.ndarray, y: np.ndarray, folds: int = FOLDS, seed: int = SEED) -> Result:
    """Fit on all rows and evaluate (training and stratified cross-validation)."""
    counts = np.bincount(y, minlength=2)
    if counts.min() < 2:
        raise ValueError(f"training set has {counts[0]} no-action and {counts[1]} action rows; "
                         "need at least 2 of each")
    folds = int(min(folds, counts.min()))
    X = np.ascontiguousarray(X, dtype=np.float32)     # what the tree compares anyway
    tree = grow(X, y)
    training = scores(y, tree.predict_proba(X))
    proba = np.zeros((len(y), 2))
    for tr, te in weka_folds(y, folds, seed):
        proba[te] = grow(X[tr], y[tr]).predict_proba(X[te])
    params = {"confidence": CONFIDENCE, "min_samples_leaf": MIN_LEAF}
    log.info("tree: %d nodes; training %.2f %%", tree.tree_.node_count, training.correct_pct)
    return Result(tree=tree, params=params, training=training,
                  cross_validation=scores(y, proba), folds=folds)
