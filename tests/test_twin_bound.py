"""``benchmarks/twin_open_loop_bound.py``: its searches count standing as the env does, and
its torque splines are ``np.interp``'s."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from posture_gym.push import HELD_OUT_PUSHES

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "twin_open_loop_bound.py"


@pytest.fixture(scope="module")
def bound():
    return runpy.run_path(str(SCRIPT), run_name="benchmark_under_test")


@pytest.mark.parametrize("seconds", [1.0, 0.55])
def test_knot_expansion_is_np_interp(bound, seconds):
    steps, dt = round(seconds / 0.01), 0.01
    expand, knots = bound["knot_expansion"](seconds, steps, dt)
    params = np.random.default_rng(0).normal(size=(5, len(knots), 4))
    high = np.full(4, 10.0)
    got = expand(np.zeros((steps, 4)), params, high)
    t = np.arange(steps) * dt
    want = np.stack([[np.interp(t, knots, p[:, j]) for j in range(4)] for p in params], axis=0)
    np.testing.assert_allclose(got, np.clip(want.transpose(0, 2, 1), -high, high), rtol=0, atol=1e-12)


@pytest.mark.parametrize("push", [0, 1], ids=["10 N x 0.3 s", "10 N x 0.7 s"])
def test_receding_search_stands_as_long_as_the_env_says(bound, push):
    """The search's own count of the steps stood (its rollouts' copy of the fall test, in a
    model of many robots) is what ``FourLinkImpulseMuJoCo-v0`` gives for the torques it
    committed, replayed through float32 actions."""
    row = bound["receding"](HELD_OUT_PUSHES[push], 0.4, 16, 1, 0, 0.2, 5)
    torques = row.pop("torques")
    stood = round(row["search_stood_s"] / 0.01)
    assert torques.shape[1] == 4 and len(torques) % 5 == 0 and stood <= len(torques) <= 40  # whole commits
    assert np.all(np.abs(torques) <= 500.0)
    replayed = bound["replay_in_env"](HELD_OUT_PUSHES[push], torques)
    assert replayed["env_stood_s"] == pytest.approx(row["search_stood_s"], abs=0.011)
    assert row["standable_for_seconds"] == (row["search_stood_s"] >= 0.4 - 1e-9)


def test_a_stricter_tip_test_keeps_the_foot_flatter(bound):
    """``tip_deg=1``: the search counts a foot pitched past 1 degree as fallen, so what it
    finds standing keeps the foot within that in the env's replay too (the env tests 10)."""
    row = bound["receding"](HELD_OUT_PUSHES[0], 0.4, 16, 1, 0, 0.2, 5, 1.0)
    assert row["standable_for_seconds"]
    replayed = bound["replay_in_env"](HELD_OUT_PUSHES[0], row.pop("torques"))
    assert replayed["env_stood_s"] == pytest.approx(0.4) and replayed["max_foot_pitch_deg"] <= 1.0 + 1e-6


def test_a_replay_cut_short_is_not_an_episode_stood(bound):
    """Torques that run out before the episode's end (a search stopped by a stricter tip
    test) leave the env standing but not ``env_fell``, and give no last-second measures."""
    row = bound["receding"](HELD_OUT_PUSHES[0], 0.4, 16, 1, 0, 0.2, 5)
    torques = row.pop("torques")
    assert row["standable_for_seconds"] and row["unstable_rollouts"] == 0
    short = bound["replay_in_env"](HELD_OUT_PUSHES[0], torques[:20], seconds=0.4)
    assert not short["env_fell"] and short["env_stood_s"] == pytest.approx(0.2)
    assert short["last_second_nearest_upright_deg"] is None and short["last_second_joint_ranges_deg"] is None
    with pytest.raises(ValueError, match="keep"):
        bound["Rollouts"](*bound["start_of"](HELD_OUT_PUSHES[0]), 2).standing_steps(torques[None, :5], keep=6)
