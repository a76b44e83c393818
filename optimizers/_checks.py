"""Argument checks of the optimizers (their own: ``optimizers`` never imports ``posture_gym``).

Booleans are not numbers, and every refusal is a ``ValueError`` naming the argument.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def integer(name: str, value: Any, minimum: int = 1) -> int:
    """One integer (Python or numpy, not a bool) >= ``minimum``, as an int."""
    if not (
        isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)) and value >= minimum
    ):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def real(name: str, value: Any) -> float:
    """One real number (Python or numpy, not a bool), as a float."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def flag(name: str, value: Any) -> bool:
    """``True`` or ``False`` (a numpy bool too), as a bool."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_budget(termination: Any) -> None:
    """Refuse a pymoo termination of zero or fewer evaluations or generations (pymoo's own
    progress update divides by it: ``ZeroDivisionError`` inside ``minimize``)."""
    for attribute, name in (("n_max_evals", "n_eval"), ("n_max_gen", "n_gen")):
        limit = getattr(termination, attribute, None)
        if limit is not None and not limit >= 1:
            raise ValueError(
                f"the termination ({name!r}, {limit!r}) runs nothing: give ({name!r}, 1) or more"
            )
