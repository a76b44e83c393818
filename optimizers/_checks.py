"""Argument checks of the optimizers (their own: ``optimizers`` never imports ``posture_gym``).

Booleans are not numbers, and every refusal is a ``ValueError`` naming the argument.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from difflib import get_close_matches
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


def keywords(*functions: Callable[..., Any]) -> list[str]:
    """The named parameters of ``functions`` (``self`` and ``**kwargs`` aside)."""
    names = []
    for function in functions:
        for name, parameter in inspect.signature(function).parameters.items():
            if name != "self" and parameter.kind not in (parameter.VAR_KEYWORD, parameter.VAR_POSITIONAL):
                names.append(name)
    return names


def refuse_unknown(owner: str, kwargs: Mapping[str, Any], accepted: list[str], known: list[str]) -> None:
    """A ``TypeError`` naming the keyword arguments of ``kwargs`` that are not in
    ``accepted`` (what pymoo's base class takes), each with its closest match in ``known``
    (every keyword of ``owner``): a misspelt ``measur=`` or ``pop_sise=`` would otherwise
    vanish into pymoo's ``**kwargs`` and the defaults run instead."""
    unknown = [k for k in kwargs if k not in accepted]
    if unknown:
        hints = [
            f"{k!r}" + "".join(f" (did you mean {m!r}?)" for m in get_close_matches(k, known, 1))
            for k in unknown
        ]
        raise TypeError(f"{owner} got unexpected keyword argument(s) {', '.join(hints)}")
