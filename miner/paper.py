"""The paper's own mining figures, as data, to print beside ours (section 4).

Table 1: J48 trained on the games of two human players, on the training set
and by stratified 10-fold cross-validation, with the cross-validation
confusion matrix. Table 4: the minimum range at which each player clicked,
against the fixed-range policy's 35 cm.
"""

from __future__ import annotations

from dataclasses import dataclass

FIXED_RANGE_CM = 35.0


@dataclass(frozen=True)
class PaperPlayer:
    """One human player's column of Table 1 and row of Table 4."""

    name: str
    instances: int
    correct_pct: tuple[float, float]   # (training, cross-validation)
    kappa: tuple[float, float]
    rmse: tuple[float, float]
    confusion: tuple[tuple[int, int], tuple[int, int]]  # cross-validation; rows actual
    min_action_range_cm: float


PLAYERS = (
    PaperPlayer("human player #1", 186, (82.80, 72.58), (0.66, 0.46), (0.34, 0.44),
                ((76, 17), (34, 59)), 21.10),
    PaperPlayer("human player #2", 364, (79.95, 71.43), (0.60, 0.43), (0.38, 0.45),
                ((111, 71), (33, 149)), 15.13),
)
