"""Push-recovery envelopes: the largest push each controller survives."""

import numpy as np
import pytest

from posture_gym.tuning.envelope import capture_impulse, push_envelope, survives
from posture_gym.tuning.problem import PostureProblem


def test_the_envelope_is_the_largest_push_survived():
    problem = PostureProblem(record_history=False)
    W = np.array([[2000] * 4 + [2] * 4 + [2e-6] * 4, [500] * 4 + [5] * 4 + [1e-5] * 4])
    env = push_envelope(problem, W, "force", "model", high=160.0, iterations=3)
    step = 160.0 / 2**3
    assert np.all(env % step == 0) and np.all(env < 160)
    assert survives(problem, W, "force", env, "model").all()
    assert not survives(problem, W, "force", env + step, "model").any()
    assert capture_impulse(problem) == pytest.approx(
        problem.model.total_mass * 0.2 * np.sqrt(9.81 / problem.model.com(problem.model.upright_q)[1])
    )
    with pytest.raises(ValueError, match="kind"):
        push_envelope(problem, W, "kick")


def test_the_actuated_envelope_is_what_the_actuated_env_survives():
    from posture_gym.control.policy import ILQRPolicy
    from posture_gym.tuning.scoring import run_episode

    limp = PostureProblem(record_history=False)
    acting = PostureProblem(record_history=False, push_mode="actuated")
    w = np.array([2000] * 4 + [2] * 4 + [2e-6] * 4, dtype=float)
    a = push_envelope(acting, w[None], "force", "model", high=240.0, iterations=3)[0]
    u = push_envelope(limp, w[None], "force", "model", high=240.0, iterations=3)[0]
    assert a > u  # acting during the push, it survives a larger one
    policy = ILQRPolicy(w, max_iter=acting.max_iter, init=acting.init)
    for force, stands in ((a, True), (a + 30.0, False)):
        push = {"force": float(force), "duration": 0.5}
        _, _, fell = run_episode(policy, push, push_mode="actuated")
        assert fell != stands and survives(acting, w, "force", [force], "model")[0] == stands
