"""The paper's own figures for the experiment's tables, as data (Tables 2 and 3).

Each cell is what the paper prints: "mean (sd)" over games, or a single figure,
as text. Table 2 (section 4): human player #1 against
the policy mined from that player, one robot deployed with it. Table 3 (section
5): the test cases of Fig. 5, (a) both robots mined, (b) one mined and one fixed.
The paper does not say how many games Table 3 averages.
"""

from __future__ import annotations

from dataclasses import dataclass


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
