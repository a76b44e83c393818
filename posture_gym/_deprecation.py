"""The warning of a module or a name of posture-gym that moved: one wording for all of them."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from types import ModuleType
from typing import Any


def warn_moved(old: str, new: str) -> None:
    """Warn that module ``old`` is deprecated and its names are imported from ``new`` now."""
    warnings.warn(
        f"{old} is deprecated (removed in posture-gym 0.3); import from {new}",
        DeprecationWarning,
        stacklevel=3,
    )


def moved_names(old: str, new: ModuleType, names: tuple[str, ...]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for module ``old``, whose ``names`` moved to module ``new``:
    each is looked up there, with a ``DeprecationWarning``."""

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        warnings.warn(
            f"{old}.{name} is deprecated (removed in posture-gym 0.3); import it from {new.__name__}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(new, name)

    return __getattr__
