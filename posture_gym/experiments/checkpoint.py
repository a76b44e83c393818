"""Checkpoints of a long run: written atomically, refused in one line when they do not fit.

A checkpoint is a pickle of ``{"format", "version", "signature", "state"}``: the
layout's number and the package version (another version's checkpoint is refused), the
settings that shape the run (so a checkpoint is never resumed under other settings) and
the live state (a pymoo algorithm: its random generator is inside, so a resumed run
continues exactly where it stopped). It is written to a temporary file in the same
folder, flushed to disk and renamed over the old one, so a run killed mid-write leaves
the previous checkpoint intact. Being a pickle, loading one runs code: resume only
checkpoints you made.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posture_gym._version import __version__
from posture_gym.experiments.outputs import atomic_write

FORMAT = 1
"""Bumped when the layout of a checkpoint changes."""


def refuse_fresh_start(paths: list[Path], force: bool) -> list[Path]:
    """A fresh start must not overwrite the checkpoints of an earlier run: a ``ValueError``
    naming them, unless ``force``. Returns the earlier checkpoints for :func:`remove`, which
    the caller calls once everything else that can fail (the cluster) has not."""
    existing = [p for p in paths if p.exists()]
    if existing and not force:
        more = f" and {len(existing) - 3} more" if len(existing) > 3 else ""
        names = ", ".join(map(str, existing[:3])) + more
        verb = "exists" if len(existing) == 1 else "exist"
        raise ValueError(f"{names} {verb} from an earlier run; --resume continues it, --force starts afresh")
    return existing


def remove(paths: list[Path]) -> None:
    """Remove the earlier run's checkpoints of a forced fresh start."""
    for p in paths:
        p.unlink(missing_ok=True)


@dataclass
class Checkpoint:
    """A checkpoint file for a run with the given ``signature`` (its shaping settings)."""

    path: Path
    signature: dict[str, Any]

    def save(self, state: Any) -> None:
        payload = {"format": FORMAT, "version": __version__, "signature": self.signature, "state": state}
        atomic_write(self.path, pickle.dumps(payload))

    def load(self, ignore: tuple[str, ...] = (), kind: type | None = None) -> Any:
        """The saved state; a file that does not load or fit is a ``ValueError`` naming it.

        Settings in ``ignore`` may differ (e.g. a longer budget to extend a finished run);
        with ``kind``, the state must be an instance of it.
        """
        try:
            saved = pickle.loads(self.path.read_bytes())
        except Exception as exc:  # truncated, empty, garbage, or classes that no longer exist
            raise ValueError(
                f"{self.path} does not load ({type(exc).__name__}: {exc}); remove it or drop --resume"
            ) from None
        if (
            not isinstance(saved, dict)
            or saved.get("format") != FORMAT
            or "state" not in saved
            or not isinstance(saved.get("signature"), dict)
        ):
            raise ValueError(
                f"{self.path} is not a checkpoint of this posture-gym version; remove it or drop --resume"
            )
        if saved.get("version", __version__) != __version__:
            raise ValueError(
                f"{self.path} was made by posture-gym {saved['version']}, this is {__version__}; "
                "remove it or drop --resume"
            )
        mine = {k: v for k, v in self.signature.items() if k not in ignore}
        theirs = {k: v for k, v in saved.get("signature", {}).items() if k not in ignore}
        if mine != theirs:
            changed = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
            raise ValueError(
                f"{self.path} was made with other settings ({', '.join(changed)}); remove it or drop --resume"
            )
        if kind is not None and not isinstance(saved["state"], kind):
            raise ValueError(
                f"{self.path} holds a {type(saved['state']).__name__}, not a {kind.__name__}; remove it"
            )
        return saved["state"]
