"""Train the pruned entropy decision tree and evaluate it as WEKA does (paper, Table 1).

The paper used WEKA's J48 (Quinlan's C4.5): information-gain splits and
pessimistic-error pruning with a fixed confidence. Here it is scikit-learn's
CART with ``criterion='entropy'`` and cost-complexity pruning, the amount of
pruning (``ccp_alpha``, ``min_samples_leaf``) chosen by stratified 10-fold
cross-validation. The reported cross-validation is nested: in every outer fold
the pruning is chosen again on that fold's training part only, (by an inner
5-fold CV), so the figure is an honest estimate, like J48's fixed-parameter
cross-validation. Above ``NESTED_MAX_ROWS`` rows the outer folds reuse the
pruning chosen on all rows (slightly optimistic; the report says which).

Metrics follow WEKA's ``Evaluation``: percent correct, Cohen's kappa, root
mean squared error from the class probabilities (sum over classes of the
squared error, divided by the number of classes, averaged, square root), and
the confusion matrix pooled over the folds.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from sklearn.model_selection import StratifiedKFold
from sklearn.tree import DecisionTreeClassifier

log = logging.getLogger(__name__)

SEED = 0
FOLDS = 10
INNER_FOLDS = 5
MIN_SAMPLES_LEAF = (1, 3, 8)
MAX_ALPHAS = 8
NESTED_MAX_ROWS = 2000   # above this the CV reuses the pruning chosen on all rows (speed)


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
    grid: list[dict] = field(default_factory=list)
    nested: bool = True


def scores(y: np.ndarray, proba: np.ndarray) -> Scores:
    """WEKA-style scores of class probabilities ``proba`` (n, 2) against labels ``y``."""
    pred = proba.argmax(axis=1)
    cm = np.zeros((2, 2), dtype=np.int64)
    np.add.at(cm, (y, pred), 1)
    n = len(y)
    observed = np.trace(cm) / n
    expected = float((cm.sum(axis=0) * cm.sum(axis=1)).sum()) / n**2
    kappa = (observed - expected) / (1 - expected) if expected < 1 else 0.0
    onehot = np.eye(2)[y]
    rmse = float(np.sqrt(((proba - onehot) ** 2).sum(axis=1).mean() / 2))
    return Scores(correct_pct=float(100.0 * observed), kappa=float(kappa), rmse=rmse,
                  confusion=cm.tolist())


def _tree(params: dict, seed: int) -> DecisionTreeClassifier:
    return DecisionTreeClassifier(criterion="entropy", random_state=seed, **params)


def candidate_params(X: np.ndarray, y: np.ndarray, seed: int = SEED) -> list[dict]:
    """The pruning grid: cost-complexity alphas of the full tree x minimum leaf sizes."""
    path = _tree({}, seed).cost_complexity_pruning_path(X, y)
    alphas = np.unique(np.clip(path.ccp_alphas[:-1], 0.0, None))  # the last: root only
    if len(alphas) > MAX_ALPHAS:
        alphas = np.unique(np.quantile(alphas, np.linspace(0, 1, MAX_ALPHAS)))
    return [{"ccp_alpha": float(a), "min_samples_leaf": m}
            for m in MIN_SAMPLES_LEAF for a in alphas]


def choose_params(X: np.ndarray, y: np.ndarray, folds: int, seed: int = SEED
                  ) -> tuple[dict, list[dict]]:
    """Pick the pruning with the best stratified-CV accuracy (ties: the smaller tree)."""
    grid = candidate_params(X, y, seed)
    splits = list(StratifiedKFold(folds, shuffle=True, random_state=seed).split(X, y))
    table = []
    for params in grid:
        correct, nodes = 0, 0
        for tr, te in splits:
            t = _tree(params, seed).fit(X[tr], y[tr], check_input=False)
            correct += int((t.predict(X[te], check_input=False) == y[te]).sum())
            nodes += t.tree_.node_count
        table.append({**params, "cv_correct_pct": 100.0 * correct / len(y),
                      "mean_nodes": nodes / len(splits)})
    best = max(table, key=lambda r: (round(r["cv_correct_pct"], 9), -r["mean_nodes"]))
    return {k: best[k] for k in ("ccp_alpha", "min_samples_leaf")}, table


def fit(X: np.ndarray, y: np.ndarray, folds: int = FOLDS, seed: int = SEED,
        nested: bool | None = None) -> Result:
    """Choose the pruning by CV, fit on all rows, and evaluate (training and CV)."""
    counts = np.bincount(y, minlength=2)
    if counts.min() < 2:
        raise ValueError(f"training set has {counts[0]} no-action and {counts[1]} action rows; "
                         "need at least 2 of each")
    folds = int(min(folds, counts.min()))
    X = np.ascontiguousarray(X, dtype=np.float32)     # what the tree compares anyway
    params, grid = choose_params(X, y, folds, seed)
    if nested is None:
        nested = len(y) <= NESTED_MAX_ROWS
    tree = _tree(params, seed).fit(X, y)
    training = scores(y, tree.predict_proba(X))
    proba = np.zeros((len(y), 2))
    outer = StratifiedKFold(folds, shuffle=True, random_state=seed + 1)
    for tr, te in outer.split(X, y):
        inner = int(min(INNER_FOLDS, np.bincount(y[tr], minlength=2).min()))
        p = choose_params(X[tr], y[tr], inner, seed)[0] if nested and inner >= 2 else params
        proba[te] = _tree(p, seed).fit(X[tr], y[tr]).predict_proba(X[te])
    log.info("tree: %s, %d nodes; training %.2f %%", params, tree.tree_.node_count,
             training.correct_pct)
    return Result(tree=tree, params=params, training=training,
                  cross_validation=scores(y, proba), folds=folds, grid=grid, nested=nested)
