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
