"""The paper's data: its preference cases, Tables III and IV, and the readings of its open details."""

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


READINGS = (
    ("paper", "the text: distal masses, 20 N x 0.5 s, 3 ILQR iterations, closed loop (default)", {}),
    ("one-iteration", "1 ILQR iteration", {"max_iter": 1}),
    ("converged", "converged ILQR", {"max_iter": 30, "tol": 1e-6}),
    ("open-loop", "open-loop replay of the planned torques", {"loop": "open"}),
    (
        "mid-link-short-push",
        "mid-link masses, 20 N x 0.1 s",
        {"model_kwargs": {"com_fractions": 0.5}, "push": {"force": 20.0, "duration": 0.1}},
    ),
    ("mid-link", "mid-link masses, 20 N x 0.5 s", {"model_kwargs": {"com_fractions": 0.5}}),
    (
        "feasible",
        "feasible: contact constraints, torque weights to 1e-2, converged ILQR",
        {"feasibility": True, "weight_upper": (3000.0, 5.0, 1e-2), "max_iter": 20, "tol": 1e-6},
    ),
)
