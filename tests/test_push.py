"""The push: one PushSpec from every outside form to the kernels, and one function that
simulates it for the envs, the problem and the envelopes."""

from __future__ import annotations

import numpy as np
import pytest

from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.model import FourLinkModel
from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH, PushSpec
from posture_gym.task import post_push
from posture_gym.tuning import PostureProblem, Scenario


@pytest.mark.parametrize(
    "form",
    [
        {"force": 20.0, "duration": 0.5},
        {"force": 20},
        {"kind": "force", "magnitude": 20.0, "duration": 0.5},
        "force=20,duration=0.5",
        PushSpec.force(20.0, 0.5),
    ],
)
def test_every_form_of_the_papers_push_is_one_push(form):
    push = PushSpec.from_text(form) if isinstance(form, str) else PushSpec.parse(form)
    assert push == PAPER_PUSH and hash(push) == hash(PAPER_PUSH)


@pytest.mark.parametrize(
    "push", [PAPER_PUSH, PushSpec.impulse(8.0), PushSpec(), PushSpec.force((10, 30), 0.4)]
)
def test_the_recorded_and_the_options_forms_round_trip(push):
    assert PushSpec.parse(push.to_dict()) == push
    assert PushSpec.parse(push.to_options()) == push


def test_labels_and_what_counts_as_a_push():
    assert PAPER_PUSH.label() == "20 N x 0.5 s" and PushSpec.impulse(8).label() == "impulse 8 N s"
    one, other = PushSpec.impulse(1.0000001), PushSpec.impulse(1.0000002)
    assert one.label() == other.label() and one.label(exact=True) != other.label(exact=True)
    assert PAPER_PUSH.is_push and not PushSpec().is_push and not PushSpec.force(20, 0).is_push
    assert len(set(HELD_OUT_PUSHES)) == 10 and PAPER_PUSH not in HELD_OUT_PUSHES


@pytest.mark.parametrize(
    ("form", "message"),
    [
        ({"force": 20, "duration": 1e17}, "duration must be at most"),
        ({"force": 1e300}, "force must be at most 1e\\+06 in size"),
        ({"impulse": 10**400}, "impulse must be a finite number"),
        ({"force": True}, "must be a number or a"),
        ({"force": "20"}, "must be a number or a"),
        ({"force": (3, 1)}, "low <= high"),
        ({"impulse": 1, "force": 2}, "either"),
        ({"kind": "kick"}, "kind must be"),
        ({"wind": 3}, "unknown push option"),
    ],
)
def test_bad_pushes_are_refused_naming_what_is_wrong(form, message):
    with pytest.raises(ValueError, match=message):
        PushSpec.parse(form)


def test_a_kind_without_a_duration_or_size_refuses_one():
    with pytest.raises(ValueError, match="kind 'impulse' has no duration"):
        PushSpec("impulse", 8.0, 0.5)
    with pytest.raises(ValueError, match="has no magnitude"):
        PushSpec("none", 8.0)


def test_the_recorded_form_is_checked_as_the_others_are():
    with pytest.raises(ValueError, match="has no magnitude"):
        PushSpec.parse({"kind": "none", "magnitude": 5.0})
    with pytest.raises(ValueError, match="has no duration"):
        PushSpec.parse({"kind": "impulse", "magnitude": 5.0, "duration": 0.5})
    assert PushSpec.force((10.0, 30.0), (0.2, 0.6)).label() == "10-30 N x 0.2-0.6 s"


def test_bad_text_is_refused():
    for text in ("force=twenty", "force=1,force=2", "force"):
        with pytest.raises(ValueError, match="key=value pairs"):
            PushSpec.from_text(text)


def test_one_post_push_state_for_the_env_the_problem_and_a_scenario():
    model = FourLinkModel()
    x, fell = post_push(model, PAPER_PUSH, 0.01)
    env_x, info = FourLinkImpulseEnv(push=PAPER_PUSH).reset(seed=0)
    problem = PostureProblem(record_history=False, horizon=20)
    scenario = PostureProblem(record_history=False, horizon=20, scenarios=[Scenario(PAPER_PUSH)])
    np.testing.assert_array_equal(x[0], env_x)
    np.testing.assert_array_equal(x[0], problem.x0)
    np.testing.assert_array_equal(x[0], scenario.scenario_x0[0])
    assert not fell[0] and info["push"] == PAPER_PUSH.to_dict() == problem.settings["push"]


def test_per_robot_sizes_match_one_push_each_and_a_range_needs_them():
    model = FourLinkModel()
    sizes = np.array([5.0, 20.0, 60.0])
    x, fell = post_push(model, PushSpec.force(1.0, 0.5), 0.01, magnitudes=sizes)
    for k, size in enumerate(sizes):
        one, one_fell = post_push(model, PushSpec.force(size, 0.5), 0.01)
        np.testing.assert_array_equal(x[k], one[0])
        assert fell[k] == one_fell[0]
    with pytest.raises(ValueError, match="needs a fixed push"):
        post_push(model, PushSpec.force((10.0, 30.0)), 0.01)
    with pytest.raises(ValueError, match="an impulse has no duration"):
        post_push(model, PushSpec.impulse(5.0), 0.01, durations=[0.5, 0.5])
    with pytest.raises(ValueError, match="magnitudes must be numbers"):
        post_push(model, PushSpec.force(1.0), 0.01, magnitudes=[True])
    with pytest.raises(ValueError, match="as many"):
        post_push(model, PAPER_PUSH, 0.01, magnitudes=[1.0, 2.0], durations=[0.5])
