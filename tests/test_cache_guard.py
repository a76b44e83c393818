"""A change to any kernel source drops the cached kernels (numba checks each kernel's own file only)."""

import os
import subprocess
import sys
from pathlib import Path

from posture_gym.kernels import cache_guard
from posture_gym.kernels.cache_guard import KEY_FILE, guard_cache, sources_key

OURS = ("dynamics.accelerations_one-214.py311.nbi", "dynamics.accelerations_one-214.py311.1.nbc")
THEIRS = ("other.f-1.py311.nbi", "posture-gym-compiled-env-abc.stamp", "posture-gym-compile.lock")


def populate(folder: Path) -> None:
    for name in (*OURS, *THEIRS):
        (folder / name).write_bytes(b"x")


def test_a_new_key_drops_this_package_s_cached_kernels_and_nothing_else(tmp_path):
    populate(tmp_path)
    assert guard_cache(tmp_path, "a", {"dynamics", "task"})
    assert not any((tmp_path / n).exists() for n in OURS)
    assert all((tmp_path / n).exists() for n in THEIRS)
    assert (tmp_path / KEY_FILE).read_text().strip() == "a"
    populate(tmp_path)
    assert not guard_cache(tmp_path, "a", {"dynamics", "task"})  # the same sources: kept
    assert all((tmp_path / n).exists() for n in OURS)
    assert guard_cache(tmp_path, "b", {"dynamics", "task"})  # a source changed: dropped
    assert not any((tmp_path / n).exists() for n in OURS)


def test_the_key_changes_with_any_kernel_source(tmp_path):
    for source in Path(cache_guard.__file__).parent.glob("*.py"):
        (tmp_path / source.name).write_bytes(source.read_bytes())
    before = sources_key(tmp_path)
    assert before == sources_key(Path(cache_guard.__file__).parent)
    helper = tmp_path / "dynamics.py"
    helper.write_text(helper.read_text() + "\n# an edit\n")
    assert sources_key(tmp_path) != before


def test_importing_the_package_guards_the_cache_numba_uses(tmp_path):
    """In a process whose ``NUMBA_CACHE_DIR`` is fresh: cache files of another build of the
    sources (no key recorded) go at the import; once the key is recorded they stay."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}

    def run(code: str) -> str:
        argv = [sys.executable, "-c", code]
        done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    folder = Path(run("from posture_gym.kernels import cache_guard as g; print(g.cache_folder(g._probe))"))
    assert folder.is_relative_to(tmp_path)
    populate(folder)
    (folder / KEY_FILE).unlink()
    run("import posture_gym")
    assert not any((folder / n).exists() for n in OURS) and (folder / KEY_FILE).exists()
    populate(folder)
    run("import posture_gym")
    assert all((folder / n).exists() for n in (*OURS, *THEIRS))
