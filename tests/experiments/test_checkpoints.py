"""A checkpoint that cannot be resumed (one without a version, an algorithm never set up or
never run, a state a check finds wrong) is refused in one line naming the file."""

import pickle

import numpy as np
import pytest
from pymoo.core.algorithm import Algorithm

from posture_gym._version import __version__
from posture_gym.cli import main
from posture_gym.experiments.algorithms import make_algorithm
from posture_gym.experiments.checkpoint import FORMAT, Checkpoint, UnfitCheckpoint
from posture_gym.experiments.reproduction import ReproduceConfig
from posture_gym.tuning.problem import PostureProblem

REDUCED = ["--generations", "0", "--pop-size", "10", "--no-readings", "--no-feasible", "--no-validate"]
REDUCED += ["--dpi", "30", "--quiet", "--no-animations"]


def write(path, state, signature, **changes):
    payload = {"format": FORMAT, "version": __version__, "signature": signature, "state": state}
    payload.update(changes)
    path.write_bytes(pickle.dumps({k: v for k, v in payload.items() if v is not ...}))


def refusal(path, signature, **load):
    with pytest.raises(UnfitCheckpoint) as info:
        Checkpoint(path, signature).load(**load)
    message = str(info.value)
    assert message.startswith(f"{path} ") and "\n" not in message
    return message[len(f"{path} ") :]


def test_a_checkpoint_without_a_version_is_refused(tmp_path):
    path = tmp_path / "c.pkl"
    write(path, {"a": 1}, {"seed": 1}, version=...)
    assert refusal(path, {"seed": 1}) == (
        "was written by an older posture-gym without a version; start afresh with --force"
    )


def test_an_algorithm_never_set_up_or_never_run_is_refused(tmp_path):
    path = tmp_path / "c.pkl"
    write(path, make_algorithm("mqea", 10), {})
    assert refusal(path, {}, kind=Algorithm).startswith("holds an algorithm that was never set up")
    algorithm = make_algorithm("mqea", 10)
    algorithm.setup(PostureProblem(horizon=10), termination=("n_eval", 20), seed=1, verbose=False)
    write(path, algorithm, {})
    assert refusal(path, {}, kind=Algorithm).startswith("holds an algorithm that never ran a generation")
    algorithm.next()
    write(path, algorithm, {})
    assert Checkpoint(path, {}).load(kind=Algorithm).evaluator.n_eval == 10


def test_a_state_that_does_not_read_or_compare_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "c.pkl"
    write(path, 3, {"seed": np.arange(3)})
    assert refusal(path, {"seed": 1}).startswith("was made with other settings (seed)")
    write(path, 3, {})
    assert refusal(path, {}, kind=dict).startswith("holds an int, not a dict")
    assert refusal(path, {}, check=lambda s: s["x"]).startswith("holds an unusable state (TypeError")
    assert refusal(path, {}, check=lambda s: "is three").startswith("is three;")


def test_reproduce_refuses_a_hand_made_checkpoint_in_one_line(tmp_path, capsys):
    config = ReproduceConfig(generations=0, pop_size=10, readings=False, feasible=False, validate=False)
    write(tmp_path / "checkpoint.pkl", make_algorithm("mqea", 10), config.signature())
    assert main(["reproduce", "--out", str(tmp_path), *REDUCED, "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "checkpoint.pkl holds an algorithm that was never set up" in err
