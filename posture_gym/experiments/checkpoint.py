"""Checkpoints of a long run: written atomically, refused in one line when they do not fit.

A checkpoint is a pickle of ``{"format", "version", "signature", "state"}``: the
layout's number and the package version (another version's checkpoint is refused), the
settings that shape the run (so a checkpoint is never resumed under other settings) and
the live state (a pymoo algorithm: its random generator is inside, so a resumed run
continues exactly where it stopped). It is written to a temporary file in the same
folder, flushed to disk and renamed over the old one, so a run killed mid-write leaves
the previous checkpoint intact. A checkpoint that does not load or does not fit (another
version's, one without a version, other settings, an algorithm never set up) is an
:class:`UnfitCheckpoint`, a ``ValueError`` naming the file in one line. Being a pickle,
loading one runs code: resume only checkpoints you made.

A run that finishes lists its checkpoints' SHA-256 digests in ``checkpoints.json`` beside
them (:func:`mark_finished`). A fresh start into the same folder replaces checkpoints
listed there without ``--force``: they hold a finished run (whose outputs are written,
and whose settings give it again bit for bit), so nothing is lost. A checkpoint not listed
(an unfinished run's, or one changed since) is refused as before. Telling the two apart
reads no pickle, so a fresh start never runs a checkpoint's code.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymoo.core.algorithm import Algorithm
from pymoo.core.problem import Problem

from posture_gym._checks import article, is_integer
from posture_gym._version import __version__
from posture_gym.experiments.outputs import atomic_write

FORMAT = 1
"""Bumped when the layout of a checkpoint changes."""
FRESH_START = "start afresh with --force"
"""What to do about a checkpoint that does not fit, unless the caller knows better."""


class UnfitCheckpoint(ValueError):
    """A checkpoint that does not load or does not fit this run: its ``path``, the
    ``reason`` (``"does not load (...)"``), and in the message what to do (``remedy``)."""

    def __init__(self, path: Path, reason: str, remedy: str = FRESH_START) -> None:
        self.path, self.reason = Path(path), reason
        super().__init__(f"{path} {reason}; {remedy}")


def _unset(algorithm: Algorithm) -> str | None:
    """What keeps a loaded pymoo algorithm from resuming, or None: one never set up on a
    problem, or one that never ran a generation (every checkpoint is saved after one)."""
    if not isinstance(getattr(algorithm, "problem", None), Problem):
        return "holds an algorithm that was never set up on a problem"
    if (
        not getattr(algorithm, "is_initialized", False)
        or getattr(algorithm, "termination", None) is None
        or not is_integer(getattr(getattr(algorithm, "evaluator", None), "n_eval", None))
        or getattr(algorithm, "pop", None) is None
        or getattr(algorithm, "opt", None) is None
        or not is_integer(getattr(algorithm, "n_gen", None))
    ):
        return "holds an algorithm that never ran a generation"
    return None


def _differ(a: Any, b: Any) -> bool:
    """Whether two recorded settings differ (ones that do not compare, such as arrays, do)."""
    try:
        return bool(a != b)
    except Exception:
        return True


FINISHED = "checkpoints.json"
"""The file beside a finished run's checkpoints that lists their digests."""


def digest(path: Path) -> str:
    """The SHA-256 of a file's bytes, in hex."""
    sha = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            sha.update(block)
    return sha.hexdigest()


def mark_finished(paths: list[Path]) -> None:
    """Record checkpoints ``paths`` (those that exist) as a finished run's, in
    :data:`FINISHED` beside them (one file a folder, replaced atomically)."""
    folders: dict[Path, dict[str, str]] = {}
    for p in map(Path, paths):
        if p.is_file():
            folders.setdefault(p.parent, {})[p.name] = digest(p)
    for folder, digests in folders.items():
        atomic_write(folder / FINISHED, (json.dumps({"finished": digests}, indent=1) + "\n").encode())


def finished(path: Path) -> bool:
    """Whether checkpoint ``path`` is, byte for byte, one that :func:`mark_finished` recorded
    as a finished run's (a missing, unreadable or malformed record: no)."""
    try:
        record = json.loads((path.parent / FINISHED).read_text(encoding="utf-8"))
        expected = record["finished"][path.name]
        return isinstance(expected, str) and digest(path) == expected
    except (OSError, ValueError, KeyError, TypeError):
        return False


def refuse_fresh_start(paths: list[Path], force: bool) -> list[Path]:
    """A fresh start must not overwrite the checkpoints of an unfinished earlier run: a
    ``ValueError`` naming them, unless ``force``; a finished run's (:func:`finished`) are
    replaced. Returns the earlier checkpoints for :func:`remove`, which the caller calls
    once everything else that can fail (the cluster) has not."""
    existing = [p for p in paths if p.exists()]
    kept = [p for p in existing if not finished(p)]
    if kept and not force:
        more = f" and {len(kept) - 3} more" if len(kept) > 3 else ""
        names = ", ".join(map(str, kept[:3])) + more
        verb = "exists" if len(kept) == 1 else "exist"
        raise ValueError(
            f"{names} {verb} from an earlier run not recorded as finished; --resume continues it, "
            "--force starts afresh"
        )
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

    def load(
        self,
        ignore: tuple[str, ...] = (),
        kind: type | None = None,
        check: Callable[[Any], str | None] | None = None,
    ) -> Any:
        """The saved state; a file that does not load or fit is an :class:`UnfitCheckpoint`
        naming it.

        Settings in ``ignore`` may differ (e.g. a longer budget to extend a finished run);
        with ``kind``, the state must be an instance of it (a pymoo algorithm must also have
        been set up and run); ``check`` returns what else is wrong with the state, or None.
        """
        try:
            saved = pickle.loads(self.path.read_bytes())
        except Exception as exc:  # truncated, empty, garbage, or classes that no longer exist
            raise UnfitCheckpoint(self.path, f"does not load ({type(exc).__name__}: {exc})") from None
        if (
            not isinstance(saved, dict)
            or saved.get("format") != FORMAT
            or "state" not in saved
            or not isinstance(saved.get("signature"), dict)
        ):
            raise UnfitCheckpoint(self.path, "is not a checkpoint of this posture-gym version")
        if "version" not in saved:
            raise UnfitCheckpoint(self.path, "was written by an older posture-gym without a version")
        if saved["version"] != __version__:
            raise UnfitCheckpoint(
                self.path, f"was made by posture-gym {saved['version']!s:.40}, this is {__version__}"
            )
        mine = {k: v for k, v in self.signature.items() if k not in ignore}
        theirs = {k: v for k, v in saved["signature"].items() if k not in ignore}
        if _differ(mine, theirs):
            changed = sorted(str(k) for k in set(mine) | set(theirs) if _differ(mine.get(k), theirs.get(k)))
            raise UnfitCheckpoint(self.path, f"was made with other settings ({', '.join(changed)})")
        state = saved["state"]
        if kind is not None and not isinstance(state, kind):
            held, wanted = article(type(state).__name__), article(kind.__name__)
            raise UnfitCheckpoint(self.path, f"holds {held}, not {wanted}")
        try:
            wrong = _unset(state) if isinstance(state, Algorithm) else None
            wrong = wrong or (check(state) if check is not None else None)
        except Exception as exc:  # a hand-made state: whatever reading it raises
            wrong = f"holds an unusable state ({type(exc).__name__}: {exc})"
        if wrong:
            raise UnfitCheckpoint(self.path, wrong)
        return state


def resume_refusal(unfit: list[UnfitCheckpoint], finished: int) -> str:
    """The way out of a resume with kept files that do not load or fit: deleting just them
    and resuming again recomputes them and keeps the ``finished`` runs that do."""
    first = unfit[0]
    others = len(unfit) - 1
    more = f" (and {others} more such file{'s' * (others > 1)} in {first.path.parent})" if others else ""
    them = "them" if len(unfit) > 1 else "it"
    kept = {0: "no other run had finished", 1: "the other finished run is kept"}.get(
        finished, f"the other {finished} finished runs are kept"
    )
    return f"{first.path} {first.reason}{more}: delete {them} and run again with --resume; {kept}"


def load_kept(
    kept: Mapping[Any, Checkpoint], kind: type | None = None, check: Callable[[Any], str | None] | None = None
) -> dict[Any, Any]:
    """The runs of ``kept`` (key -> checkpoint) whose files exist, loaded (see
    :meth:`Checkpoint.load`) for a resume.

    Raises:
        ValueError: some exist but do not load or fit; the message names the first, says
            how many more, and offers the way out that keeps the good ones (delete just
            those files and resume again) instead of a fresh start that deletes them all.
    """
    finished, unfit = {}, []
    for key, checkpoint in kept.items():
        try:
            if checkpoint.path.exists():
                finished[key] = checkpoint.load(kind=kind, check=check)
        except UnfitCheckpoint as exc:
            unfit.append(exc)
    if unfit:
        raise ValueError(resume_refusal(unfit, len(finished)))
    return finished
