"""WEKA's stratified cross-validation folds, row for row.

``java weka.classifiers.trees.J48 -t train.arff -x 10`` (the paper's Table 1)
evaluates on folds drawn by ``Evaluation.crossValidateModel`` with
``java.util.Random(1)`` (option ``-s``): ``Instances.randomize`` shuffles the
rows (for j from the last row down to 1, swap j with ``nextInt(j + 1)``),
``Instances.stratify`` groups them by class and deals them round-robin
(``stratStep``), and fold k is a contiguous block of that order
(``Instances.testCV``: the first n mod k folds one row longer). Drawing the same
folds makes our cross-validated figures the ones WEKA prints for the same ARFF
file, so the two learners are compared on identical splits, not on two draws
of the folds (which alone moves a figure on a hundred rows by a point or more).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

SEED = 1  # WEKA's -s default
_MULTIPLIER, _MASK = 0x5DEECE66D, (1 << 48) - 1


class JavaRandom:
    """``java.util.Random``: the 48-bit linear congruential generator of the JDK."""

    def __init__(self, seed: int) -> None:
        self.seed = (seed ^ _MULTIPLIER) & _MASK

    def next_bits(self, bits: int) -> int:
        self.seed = (self.seed * _MULTIPLIER + 0xB) & _MASK
        return self.seed >> (48 - bits)

    def next_int(self, bound: int) -> int:
        if bound & -bound == bound:  # a power of two
            return (bound * self.next_bits(31)) >> 31
        while True:
            bits = self.next_bits(31)
            value = bits % bound
            if bits - value + bound - 1 < 1 << 31:  # Java's int overflow test
                return value


def weka_order(y: np.ndarray, folds: int, seed: int = SEED) -> list[int]:
    """The rows of labels ``y`` in the order WEKA's randomize and stratify leave them."""
    order = list(range(len(y)))
    rand = JavaRandom(seed)
    for j in range(len(order) - 1, 0, -1):
        k = rand.next_int(j + 1)
        order[j], order[k] = order[k], order[j]
    index = 1
    while index < len(order):      # Instances.stratify: bring each class together
        first = y[order[index - 1]]
        for j in range(index, len(order)):
            if y[order[j]] == first:
                order[index], order[j] = order[j], order[index]
                index += 1
        index += 1
    return [order[j] for start in range(folds) for j in range(start, len(order), folds)]


def weka_folds(y: np.ndarray, folds: int,
               seed: int = SEED) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(training rows, test rows) of each of WEKA's ``folds`` stratified folds of ``y``."""
    order = np.array(weka_order(y, folds, seed), dtype=np.int64)
    n = len(order)
    for k in range(folds):
        size, offset = (n // folds + 1, k) if k < n % folds else (n // folds, n % folds)
        first = k * (n // folds) + offset
        test = np.zeros(n, dtype=bool)
        test[first:first + size] = True
        yield order[~test], order[test]
