import os

import matplotlib

matplotlib.use("Agg")  # headless: tests never open a window
# a kernel's first compilation writes a line to stderr; tests that read stderr see only their own
os.environ.setdefault("POSTURE_GYM_COMPILE_NOTICE", "0")

import pytest

from posture_gym.cli import main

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
