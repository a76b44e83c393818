"""A git worktree of another commit, for the benchmarks that time this tree against it.

Not part of the package's API: ``benchmarks/`` scripts (``batch_major.py``,
``compile_times.py``, ``reproduce_time.py``) run a reference commit's package from such a
tree, on ``PYTHONPATH``, beside this one's.
"""

from __future__ import annotations

import hashlib
import subprocess
import tempfile
from pathlib import Path


def reference_tree(commit: str, repository: Path) -> Path:
    """A worktree of ``commit`` of ``repository`` (the calling benchmark's checkout: the
    folder above its ``benchmarks/``), made once in the temporary directory, then reused
    while it is at that commit and moved to it otherwise. Its name holds the commit and the
    repository's path, so that two clones never share (or move) one another's worktree.
    ``SystemExit`` naming ``commit`` if it is no commit there."""
    git = ["git", "-C", str(repository)]
    verify = [*git, "rev-parse", "--verify", f"{commit}^{{commit}}"]
    sha = subprocess.run(verify, capture_output=True, text=True)
    if sha.returncode:
        raise SystemExit(f"--reference {commit!r}: not a commit of the repository at {repository}")
    sha = sha.stdout.strip()
    owner = hashlib.sha256(str(Path(repository).resolve()).encode()).hexdigest()[:8]
    tree = Path(tempfile.gettempdir()) / f"posture-gym-reference-{sha[:12]}-{owner}"
    if not (tree / "posture_gym").is_dir():
        subprocess.run([*git, "worktree", "add", "--detach", str(tree), sha], check=True)
    head = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.stdout.strip() != sha:
        subprocess.run(["git", "-C", str(tree), "checkout", "--quiet", "--detach", sha], check=True)
    return tree
