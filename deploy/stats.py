"""The experiment's statistics: a confidence interval per cell, a test per comparison.

- 95 % confidence interval of a mean over games: the bias-corrected and accelerated
  (BCa) bootstrap (Efron & Tibshirani, *An Introduction to the Bootstrap*, 1993, ch. 14),
  ``scipy.stats.bootstrap`` with ``RESAMPLES`` resamples from a fixed seed, so a table
  is the same every time it is made from the same games. The paper's average pause time
  (mean total / mean number) gets one too, resampling whole games (paired) that paused.
- A condition against ``fixed``: the two-sided Mann-Whitney U test (Mann & Whitney,
  1947; ``scipy.stats.mannwhitneyu``: exact for small samples without ties, else the
  normal approximation with the tie correction), no assumption of normal figures, and
  its effect size, Cliff's delta (Cliff, 1993), equal to the rank-biserial correlation:
  2 U / (n m) - 1, from -1 (every game of the condition below every game of ``fixed``)
  to +1 (every one above).
- The p-values of one table corrected together with Holm's step-down (Holm, "A simple
  sequentially rejective multiple test procedure", 1979), which controls the family-wise
  error rate without assuming the tests independent (:func:`holm`; statsmodels'
  ``multipletests(method="holm")`` computes the same, scipy has only Benjamini-Hochberg).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

CONFIDENCE = 0.95
RESAMPLES = 9999
# every interval from the same seed, of the games sorted: a table does not depend on the
# order of its cells nor on the order the games finished in
SEED = 20120


def _rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def mean_ci(values: Sequence[float]) -> tuple[float, float] | None:
    """The 95 % BCa bootstrap interval of the mean (None for fewer than two games; the
    value itself when every game has it, where BCa is undefined)."""
    from scipy import stats

    if len(values) < 2:
        return None
    if len(set(values)) == 1:
        return float(values[0]), float(values[0])
    for method in ("BCa", "percentile"):  # BCa undefined (a degenerate resampling): percentile
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ci = stats.bootstrap((np.sort(np.asarray(values, dtype=float)),), np.mean,
                                 method=method,
                                 confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                                 rng=_rng()).confidence_interval
        if math.isfinite(ci.low) and math.isfinite(ci.high):
            break
    return float(ci.low), float(ci.high)


def ratio_ci(numbers: Sequence[float], totals: Sequence[float]) -> tuple[float, float] | None:
    """The 95 % BCa interval of mean(totals) / mean(numbers) (sum / sum), the games that
    paused resampled whole (a game without a pause adds nothing to either sum, and a
    resample of only those would have no ratio)."""
    from scipy import stats

    paired = sorted((float(n), float(t)) for n, t in zip(numbers, totals, strict=True) if n > 0)
    if len(paired) < 2:
        return None
    if len(set(paired)) == 1:
        n, t = paired[0]
        return t / n, t / n

    def ratio(n: np.ndarray, t: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.sum(t, axis=axis) / np.sum(n, axis=axis)

    data = (np.array([n for n, _ in paired]), np.array([t for _, t in paired]))
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ci = stats.bootstrap(data, ratio, paired=True, vectorized=True, method=method,
                                 confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                                 rng=_rng()).confidence_interval
        if math.isfinite(ci.low) and math.isfinite(ci.high):
            break
    return float(ci.low), float(ci.high)


@dataclass(frozen=True)
class Test:
    """A condition's games against the reference's on one metric."""

    u: float  # Mann-Whitney U of the condition's sample
    p: float  # two-sided, uncorrected
    delta: float  # Cliff's delta = rank-biserial correlation, 2 U / (n m) - 1
    n: int
    m: int


def mann_whitney(x: Sequence[float], y: Sequence[float]) -> Test | None:
    """``x`` (a condition) against ``y`` (the reference); None if either has no game."""
    from scipy import stats

    if not x or not y:
        return None
    if len(set(x) | set(y)) == 1:  # every game alike: no difference to find
        return Test(len(x) * len(y) / 2, 1.0, 0.0, len(x), len(y))
    r = stats.mannwhitneyu(x, y, alternative="two-sided")
    u = float(r.statistic)
    return Test(u, float(r.pvalue), 2 * u / (len(x) * len(y)) - 1, len(x), len(y))


def cliffs_delta(x: Sequence[float], y: Sequence[float]) -> float:
    """Cliff's delta by its definition, P(X > Y) - P(X < Y) over every pair (for tests)."""
    above = sum(1 for a in x for b in y if a > b)
    below = sum(1 for a in x for b in y if a < b)
    return (above - below) / (len(x) * len(y))


def holm(p: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values: sorted ascending, the i-th (from 0) times
    (m - i), kept at least the one before it, at most 1; in the order given."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    adjusted = [0.0] * len(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def format_ci(ci: tuple[float, float] | None) -> str:
    return "-" if ci is None else f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def format_p(p: float) -> str:
    return "<0.001" if p < 0.001 else f"{p:.3f}"
