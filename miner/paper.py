"""The paper's own figures, as data, to print beside ours (sections 4 and 5).

Table 1: J48 trained on the games of two human players, on the training set
and by stratified 10-fold cross-validation, with the cross-validation
confusion matrix. Table 4: the minimum range at which each player clicked,
against the fixed-range policy's 35 cm. Tables 2 and 3 (the experiment's,
:mod:`deploy.tables`): each cell as the paper prints it, "mean (sd)" over games
or a single figure, as text. Table 2: human player #1 against the policy mined
from that player, one robot deployed with it. Table 3: the test cases of Fig. 5,
(a) both robots mined, (b) one mined and one fixed; the paper does not say how
many games it averages.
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


@dataclass(frozen=True)
class PaperCell:
    """One condition of one of the paper's tables."""

    pauses: str  # number of pauses, mean (sd)
    total_s: str  # total pause time (s), mean (sd)
    average_s: str  # average pause time (s) = total / number
    games: str  # how many games the paper averages


TABLE2_PLAYER = PaperCell("5.00 (1.22)", "63.52 (27.68)", "12.70", "5")
TABLE2_MINED = PaperCell("16.87 (6.84)", "38.36 (25.41)", "2.27", "15")

# Table 3: {case: {condition: cell}}; case is our configuration's name.
TABLE3: dict[str, dict[str, PaperCell]] = {
    "intersect": {"both mined": PaperCell("13.00 (10.40)", "20.37 (7.87)", "1.57", "not stated"),
                  "one of each": PaperCell("7.00 (0.00)", "26.67 (0.00)", "3.81", "not stated")},
    "close": {"both mined": PaperCell("13.33 (16.65)", "27.37 (33.82)", "2.05", "not stated"),
              "one of each": PaperCell("15.33 (10.69)", "43.03 (25.55)", "2.81", "not stated")},
}

# a row of ours that the paper's table does not have
NOT_IN_PAPER = PaperCell("-", "-", "-", "-")
