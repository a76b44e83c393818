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

A run that finishes records its checkpoints in ``checkpoints.json`` beside them
(:func:`mark_finished`): each file's SHA-256 digest and a digest of the settings it was
made with. A fresh start of the same run (the same settings, so the same outputs bit for
bit) into the same folder replaces checkpoints recorded there without ``--force``: nothing
is lost. Any other checkpoint (an unfinished run's, one changed since, one of other
settings or of an experiment this run does not make) is refused as before. Telling them
apart reads no pickle, so a fresh start never runs a checkpoint's code.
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
"""The file beside a finished run's checkpoints that records them."""
FINISHED_MAX_BYTES = 1 << 20
"""A larger record is not one :func:`mark_finished` wrote: it is not read."""


def digest(path: Path) -> str:
    """The SHA-256 of a file's bytes, in hex."""
    sha = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            sha.update(block)
    return sha.hexdigest()


def _settings_digest(signature: Mapping[str, Any]) -> str:
    text = json.dumps(signature, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _entry(checkpoint: Checkpoint) -> dict[str, str]:
    return {"digest": digest(checkpoint.path), "settings": _settings_digest(checkpoint.signature)}


def _record(folder: Path) -> dict[str, Any]:
    """The finished checkpoints recorded in ``folder`` (none if the record is missing, not a
    regular file, too large or malformed)."""
    path = folder / FINISHED
    try:
        if not path.is_file() or path.stat().st_size > FINISHED_MAX_BYTES:
            return {}
        entries = json.loads(path.read_text(encoding="utf-8"))["finished"]
        return entries if isinstance(entries, dict) else {}
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return {}


def finished(checkpoint: Checkpoint) -> bool:
    """Whether ``checkpoint``'s file is, byte for byte, one :func:`mark_finished` recorded as
    a finished run's, made with ``checkpoint``'s settings."""
    try:
        return _record(checkpoint.path.parent).get(checkpoint.path.name) == _entry(checkpoint)
    except OSError:
        return False


def mark_finished(checkpoints: list[Checkpoint]) -> None:
    """Record ``checkpoints`` (those whose files exist) as a finished run's in
    :data:`FINISHED` beside them, keeping the entries of other checkpoints there that still
    match their files (a finished experiment this run resumed without making)."""
    folders: dict[Path, list[Checkpoint]] = {}
    for c in checkpoints:
        folders.setdefault(c.path.parent, []).append(c)
    for folder, mine in folders.items():
        entries = {}
        for name, entry in _record(folder).items():
            try:
                if isinstance(entry, dict) and entry.get("digest") == digest(folder / name):
                    entries[name] = entry
            except OSError:  # gone: so is its entry
                pass
        entries.update({c.path.name: _entry(c) for c in mine if c.path.is_file()})
        text = json.dumps({"finished": dict(sorted(entries.items()))}, indent=1) + "\n"
        atomic_write(folder / FINISHED, text.encode())


def refuse_fresh_start(paths: list[Path], force: bool, replaceable: list[Checkpoint] = ()) -> list[Path]:
    """A fresh start must not overwrite the checkpoints of an earlier run: a ``ValueError``
    naming them, unless ``force`` or they are among ``replaceable`` (this run's own
    checkpoints, with its settings) and recorded as a finished run's (:func:`finished`).
    Returns the earlier checkpoints for :func:`remove`, which the caller calls once
    everything else that can fail (the cluster) has not."""
    existing = [p for p in paths if p.exists()]
    done = {c.path for c in replaceable if c.path.exists() and finished(c)}
    kept = [p for p in existing if p not in done]
    if kept and not force:
        more = f" and {len(kept) - 3} more" if len(kept) > 3 else ""
        names = ", ".join(map(str, kept[:3])) + more
        verb = "exists" if len(kept) == 1 else "exist"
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
