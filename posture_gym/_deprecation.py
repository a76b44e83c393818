"""The warning of a module of posture-gym 0.1 that moved: one wording for all of them."""

from __future__ import annotations

import warnings


def warn_moved(old: str, new: str) -> None:
    """Warn that module ``old`` is deprecated and its names are imported from ``new`` now."""
    warnings.warn(
        f"{old} is deprecated (removed in posture-gym 0.3); import from {new}",
        DeprecationWarning,
        stacklevel=3,
    )
