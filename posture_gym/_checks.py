"""Argument checks shared by the package, so that every refusal reads the same.

Each check takes the argument's name as the user spells it and its value, and returns
the value as the type the code works with, or raises a ``ValueError`` that names the
argument, says what it must be and shows what it got::

    >>> integer("horizon", 0, minimum=1)
    Traceback (most recent call last):
    ...
    ValueError: horizon must be an integer >= 1, got 0

Booleans are not numbers here (``True`` is an ``int`` to Python, never a weight or a
step count to a user), strings are not numbers, and NaN is not finite.
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Callable, Collection, Iterable
from difflib import get_close_matches
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


def is_number(value: Any) -> bool:
    """Whether ``value`` is one real number: a Python or numpy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def is_integer(value: Any) -> bool:
    """Whether ``value`` is one Python or numpy integer, not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def article(noun: str) -> str:
    """``noun`` after its indefinite article, for a message: ``an integer``, ``a number``,
    ``an 8-link robot``."""
    spoken_vowel = noun[:1].lower() in "aeiou8" or re.match(r"1[18](\D|$)", noun) is not None  # an 11-link
    return f"{'an' if spoken_vowel else 'a'} {noun}"


def _bounds(minimum: float | None, maximum: float | None, strict: bool) -> str:
    low = "" if minimum is None else f" {'>' if strict else '>='} {minimum:g}"
    high = "" if maximum is None else f" <= {maximum:g}"
    return low + ("" if not (low and high) else " and") + high


def real(name: str, value: Any) -> float:
    """One real number (see :func:`is_number`) as a float; inf and NaN pass."""
    if not is_number(value):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an int past float's range
        return math.inf if value > 0 else -math.inf


def finite(
    name: str,
    value: Any,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strict: bool = False,
) -> float:
    """One finite number within ``[minimum, maximum]`` (``(minimum, maximum]`` if
    ``strict``), as a float."""
    v = real(name, value)
    if (
        not math.isfinite(v)
        or (minimum is not None and (v <= minimum if strict else v < minimum))
        or (maximum is not None and v > maximum)
    ):
        raise ValueError(
            f"{name} must be a finite number{_bounds(minimum, maximum, strict)}, got {value!r:.40}"
        )
    return v


def positive(name: str, value: Any, *, allow_zero: bool = False, maximum: float | None = None) -> float:
    """One finite number > 0 (``>= 0`` with ``allow_zero``), at most ``maximum``."""
    return finite(name, value, minimum=0.0, maximum=maximum, strict=not allow_zero)


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """One integer (see :func:`is_integer`) within ``[minimum, maximum]``, as an int."""
    if (
        not is_integer(value)
        or (minimum is not None and value < minimum)
        or (maximum is not None and value > maximum)
    ):
        raise ValueError(f"{name} must be an integer{_bounds(minimum, maximum, False)}, got {value!r}")
    return int(value)


def flag(name: str, value: Any) -> bool:
    """``True`` or ``False`` (a numpy bool too), as a bool."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def choice(name: str, value: Any, choices: Collection[str]) -> str:
    """One of ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")
    return value


def known(what: str, keys: Iterable[Any], allowed: Collection[str]) -> None:
    """Every one of ``keys`` in ``allowed``; else a ``ValueError`` naming the first that is
    not (``what`` says what the keys are, e.g. ``setting``) and the close match if any::

        >>> known("setting", ["horizn"], ["horizon", "dt"])
        Traceback (most recent call last):
        ...
        ValueError: unknown setting 'horizn' (did you mean 'horizon'?)
    """
    for key in keys:
        if key not in allowed:
            close = get_close_matches(key, list(allowed), 1) if isinstance(key, str) else []
            hint = f" (did you mean {close[0]!r}?)" if close else f"; known: {', '.join(sorted(allowed))}"
            raise ValueError(f"unknown {what} {key!r}{hint}")


def distinct(values: Iterable[Any], key: Callable[[Any], Any] | None = None) -> tuple[Any, ...]:
    """``values`` without repeats (equal ``key(value)``, by default equal values), in the
    order first given: a list option given one entry twice means it once::

        >>> distinct(["closed", "open", "closed"])
        ('closed', 'open')
    """
    first: dict[Any, Any] = {}
    for value in values:
        first.setdefault(value if key is None else key(value), value)
    return tuple(first.values())


def same_file(path: Any) -> Any:
    """A key under which two spellings of one file are equal (for :func:`distinct`); what
    is not a path is its own key."""
    return Path(path).resolve() if isinstance(path, (str, Path)) else path


def real_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a float64 array, refusing strings, booleans, complex and other
    non-numbers."""
    try:
        raw = np.asarray(value) if not isinstance(value, str) else None
    except ValueError:  # ragged nested sequences
        got = reprlib.repr(value)
        raise ValueError(f"{name} must be a rectangular array of real numbers, got {got}") from None
    if raw is None or raw.dtype.kind not in "iuf":
        got = f"{raw.dtype} values of shape {raw.shape}" if raw is not None and raw.size > 8 else repr(value)
        raise ValueError(f"{name} must be real numbers, got {got}")
    return np.array(raw, dtype=np.float64)


def vector(name: str, value: ArrayLike, n: int, *, positive: bool = False) -> NDArray[np.float64]:
    """``n`` finite numbers (a scalar is repeated ``n`` times), each > 0 if ``positive``."""
    arr = real_array(name, value)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have {n} entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be positive, got {arr.tolist()}")
    return arr


def fast_path_applies(obj: object, fast: str, plain: str) -> bool:
    """Whether ``obj``'s method ``fast`` (an optimised path of ``plain``) may stand in for
    ``plain``: only where ``fast`` is defined at least as far down ``obj``'s class tree as
    ``plain``, so that a subclass overriding ``plain`` alone is called through its override,
    and not where ``plain`` alone is set on ``obj`` itself (a patch, a spy)."""
    own = getattr(obj, "__dict__", {})
    if plain in own and fast not in own:
        return False
    mro = type(obj).__mro__
    fast_at = next((c for c in mro if fast in c.__dict__), None)
    plain_at = next((c for c in mro if plain in c.__dict__), None)
    return fast_at is not None and (plain_at is None or issubclass(fast_at, plain_at))
