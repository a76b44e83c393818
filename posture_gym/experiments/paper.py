"""The paper's data: its preference cases and Tables III and IV.

Its readings are in :mod:`~posture_gym.experiments.reading`.
"""

from __future__ import annotations

CASES = (
    ("Case 1 (belief)", (10, 2, 1), 0.25),
    ("Case 1 (plausibility)", (10, 2, 1), 0.75),
    ("Case 2 (belief)", (1, 2, 10), 0.25),
    ("Case 2 (plausibility)", (1, 2, 10), 0.75),
)


PAPER_TABLE_III = {
    "Case 1 (belief)": (3.32, 231.03, 1.69),
    "Case 1 (plausibility)": (2.76, 398.03, 2.59),
    "Case 2 (belief)": (4.26, 188.59, 1.11),
    "Case 2 (plausibility)": (4.30, 208.72, 1.06),
}


# Table IV. R's third column is pieced together from fragments of the OCR copy.
_Q_DIAGONALS = {
    "Case 1 (belief)": (2335.58, 2217.02, 1462.69, 1591.24, 0.06, 1.53, 4.15, 4.24),
    "Case 1 (plausibility)": (2071.99, 1252.48, 1474.14, 994.66, 3.36, 0.29, 4.87, 2.61),
    "Case 2 (belief)": (2562.27, 2655.66, 1958.65, 1737.63, 1.81, 1.98, 1.66, 0.44),
    "Case 2 (plausibility)": (2687.34, 2544.51, 374.37, 920.32, 2.05, 1.76, 1.70, 0.43),
}
_R_DIAGONALS_E6 = {
    "Case 1 (belief)": (2.37, 8.52, 7.58, 2.77),
    "Case 1 (plausibility)": (2.65, 1.99, 2.65, 6.27),
    "Case 2 (belief)": (3.88, 7.96, 1.22, 9.34),
    "Case 2 (plausibility)": (4.51, 9.44, 8.52, 2.87),
}
PAPER_TABLE_IV = {case: (q, _R_DIAGONALS_E6[case]) for case, q in _Q_DIAGONALS.items()}
"""Table IV: each case's ``(Q = Qf diagonal, R diagonal x 1e6)``."""
