import os

import matplotlib

matplotlib.use("Agg")  # headless: tests never open a window
# a kernel's first compilation writes a line to stderr; tests that read stderr see only their own
os.environ.setdefault("POSTURE_GYM_COMPILE_NOTICE", "0")

import time

import numba
import pytest

from posture_gym.cli import main
from posture_gym.experiments.compilation import PATHS, compile_ahead

SMALL = [
    "--generations",
    "0",
    "--pop-size",
    "10",
    "--no-readings",
    "--no-animations",
    "--dpi",
    "30",
    "--quiet",
]


def pytest_configure(config):
    """Before the workers start (``-n auto``), compile every kernel path not yet on disk,
    in one process a core: on a fresh clone the workers then load them instead of each
    compiling the same kernels at once."""
    config.addinivalue_line("markers", "xdist_group(name): tests pytest-xdist runs on one worker")
    if hasattr(config, "workerinput"):  # a worker: the controller has compiled
        # one core a worker: numba's and OpenMP's idle threads spin, and two workers with two
        # threads each slowed each other (and a tutorial's torch) several times over;
        # `threads` gives a test that checks the parallel builds every thread
        numba.set_num_threads(1)
        os.environ["OMP_NUM_THREADS"] = "1"  # torch's threads, here and in subprocesses (tutorials)
        return
    start = time.perf_counter()
    if compile_ahead(list(PATHS), progress=False):
        print(f"posture-gym tests: kernels compiled ahead in {time.perf_counter() - start:.0f} s")


def pytest_collection_modifyitems(items):
    """The docs site's tests share one build: one worker runs them all."""
    for item in items:
        if "site" in item.path.parent.parts[-1:]:
            item.add_marker(pytest.mark.xdist_group("site"))


@pytest.fixture
def threads():
    """Every numba thread of the process for the test (a worker runs on one otherwise)."""
    before = numba.get_num_threads()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    yield numba.get_num_threads()
    numba.set_num_threads(before)


@pytest.fixture(scope="session")
def mid_link_run(tmp_path_factory):
    """A reduced reproduction on another robot (mid-link masses), feasible experiment and
    validation included."""
    out = tmp_path_factory.mktemp("midlink")
    argv = ["reproduce", "--out", str(out), "--com-fraction", "0.5", "--envelope-iterations", "1", *SMALL]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="session")
def default_run(tmp_path_factory):
    """A reduced reproduction on the paper's robot, feasible experiment and validation included."""
    out = tmp_path_factory.mktemp("default")
    assert main(["reproduce", "--out", str(out), "--envelope-iterations", "1", *SMALL]) == 0
    return out
