"""The benchmarks' reference worktrees: one per commit and repository."""

from __future__ import annotations

import subprocess
import tempfile

import pytest

from posture_gym._reference_tree import reference_tree


def _git(*args, cwd):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


@pytest.fixture
def two_clones(tmp_path, monkeypatch):
    origin = tmp_path / "origin"
    (origin / "posture_gym").mkdir(parents=True)
    (origin / "posture_gym" / "__init__.py").write_text("")
    _git("init", "-q", cwd=origin)
    _git("add", ".", cwd=origin)
    _git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "first", cwd=origin)
    clone = tmp_path / "clone"
    _git("clone", "-q", str(origin), str(clone), cwd=tmp_path)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(scratch))
    return origin, clone


def test_two_clones_of_one_commit_get_worktrees_of_their_own(two_clones):
    origin, clone = two_clones
    ours, theirs = reference_tree("HEAD", origin), reference_tree("HEAD", clone)
    assert ours != theirs
    assert reference_tree("HEAD", origin) == ours  # reused
    for repository, tree in ((origin, ours), (clone, theirs)):
        common = _git("rev-parse", "--path-format=absolute", "--git-common-dir", cwd=tree)
        assert common == str(repository / ".git")


def test_a_reference_that_is_no_commit_exits_naming_it(two_clones):
    origin, _ = two_clones
    with pytest.raises(SystemExit, match="--reference 'no-such-commit': not a commit"):
        reference_tree("no-such-commit", origin)
