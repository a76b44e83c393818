"""Every import the README of posture-gym 0.1 showed still works: the new homes directly,
the old paths through deprecated re-exports that warn and hand on the same objects."""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import posture_gym
from optimizers import MQEA, PSSA
from posture_gym import control, envs, tuning
from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.kernels import kernel_array
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.rl import NativeVecEnv, ScenarioVecEnv

OLD_IMPORTS = {
    # module of posture-gym 0.1: (names the README imported from it, where they live now)
    "posture_gym.problem": (("PostureProblem",), tuning),
    "posture_gym.policy": (("ILQRPolicy", "Plan"), control),
    "posture_gym.ilqr": (("ILQR",), control),
    "posture_gym.cost": (("Cost", "DiagonalQuadratic"), control),
    "posture_gym.scenarios": (("Scenario", "ScenarioSet"), tuning),
    "posture_gym.scoring": (("score", "score_scenarios"), tuning),
    "posture_gym.env": (("FourLinkImpulseEnv",), importlib.import_module("posture_gym.envs.env")),
    "posture_gym.discretisation": (("discretize",), control),
}


def test_the_names_that_did_not_move_import_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert MQEA and PSSA and kernel_array and NativeVecEnv and ScenarioVecEnv
        assert issubclass(FourLinkModel, PlanarChain)
        assert posture_gym.ENV_ID == envs.ENV_ID == "FourLinkImpulse-v0"
        assert isinstance(gym.make("FourLinkImpulse-v0").unwrapped, FourLinkImpulseEnv)
        gym.make("posture_gym:FourLinkImpulse-v0")


@pytest.mark.parametrize("old", sorted(OLD_IMPORTS))
def test_old_paths_warn_and_hand_on_the_same_objects(old):
    names, new_home = OLD_IMPORTS[old]
    with pytest.deprecated_call(match=old):
        module = importlib.reload(importlib.import_module(old))
    for name in names:
        assert getattr(module, name) is getattr(new_home, name), name


MOVED_NAMES = {
    # module: (names that moved out of it in 0.2, their new module)
    "posture_gym.experiments.outputs": (
        ("output_dir", "output_lock", "LOCK_NAME"),
        "posture_gym.experiments.folders",
    ),
    "posture_gym.cli.arguments": (
        ("NEGATIVE_NUMBER", "negative_numbers_as_values"),
        "posture_gym.cli.parser",
    ),
}


@pytest.mark.parametrize("old", sorted(MOVED_NAMES))
def test_names_that_moved_out_of_a_module_warn_and_hand_on_the_same_objects(old):
    names, new = MOVED_NAMES[old]
    module, home = importlib.import_module(old), importlib.import_module(new)
    for name in names:
        with pytest.deprecated_call(match=f"{old}.{name} is deprecated .* import it from {new}"):
            assert getattr(module, name) is getattr(home, name)
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        module.no_such_name  # noqa: B018


def test_the_deprecated_names_still_work_and_say_what_replaces_them(tmp_path):
    with pytest.deprecated_call():
        discretise = importlib.reload(importlib.import_module("posture_gym.discretisation")).discretise
        ILQRPolicy = importlib.reload(importlib.import_module("posture_gym.policy")).ILQRPolicy
    with pytest.deprecated_call(match="discretize"):
        dynamics = discretise(FourLinkModel(), 0.01)
    assert isinstance(dynamics, type(control.discretize(FourLinkModel(), 0.01)))
    assert ILQRPolicy is control.ILQRPolicy
    with pytest.deprecated_call(match="load_policy"), pytest.raises(ValueError, match="no run record"):
        ILQRPolicy.from_run(tmp_path / "run.json", "Case 1 (belief)")
    run = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "run.json"
    with pytest.deprecated_call(match="load_policy"):
        policy = ILQRPolicy.from_run(run, "Case 1 (belief)", experiment="feasible")
    assert isinstance(policy, control.ILQRPolicy) and policy.max_iter == 20


@pytest.mark.parametrize(
    ("old", "names"),
    [
        ("posture_gym.ilqr", ("STALLED", "MAX_ITER", "CONVERGED", "DIVERGED")),
        ("posture_gym.problem", ("TORQUE_WEIGHT_MAX", "MAX_HORIZON", "MIN_DT", "LOWER", "UPPER", "EXTRAS")),
        ("posture_gym.scenarios", ("MAX_SCENARIOS", "SCENARIO_SETS", "HELD_OUT_PUSHES")),
        ("posture_gym.scoring", ("HELD_OUT_PUSHES", "run_episode")),
        ("posture_gym.env", ("PAPER_PUSH", "check_options", "initial_state")),
    ],
)
def test_the_old_modules_keep_their_other_public_names(old, names):
    with pytest.deprecated_call():
        module = importlib.reload(importlib.import_module(old))
    assert all(hasattr(module, name) for name in names)


def test_the_readme_quick_start_runs_on_the_new_paths():
    problem = tuning.PostureProblem(horizon=50)
    policy = control.ILQRPolicy(np.r_[np.full(4, 2000.0), np.full(4, 2.0), np.full(4, 2e-6)])
    obs, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    action, state = policy.predict(obs, episode_start=True)
    assert problem.n_var == 12 and action.shape == (4,) and state.tolist() == [1]


def test_the_papers_push_still_reads_as_the_dict_it_was():
    from posture_gym.push import PAPER_PUSH

    with pytest.deprecated_call():
        assert dict(PAPER_PUSH) == {"force": 20.0, "duration": 0.5}
    with pytest.deprecated_call():
        assert PAPER_PUSH["force"] == 20.0
    with pytest.raises(KeyError):
        PAPER_PUSH["impulse"]
