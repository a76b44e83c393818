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


def test_a_table_of_one_kind_is_that_kinds_part_of_the_table_of_both():
    """The envelopes of a reproduction run one task per kind: each the same bit for bit."""
    from posture_gym.tuning.envelope import envelope_table

    problem = PostureProblem(horizon=60, feasibility=True, record_history=False)
    w = np.array([2000] * 4 + [2] * 4 + [2e-6] * 4, dtype=float)
    weights = {"a": w, "b": w * 0.5, "a again": w}
    both = envelope_table(problem, weights, 2)
    parts = [envelope_table(problem, weights, 2, kinds=(kind,)) for kind in ("force", "impulse")]
    assert {name: {**parts[0][name], **parts[1][name]} for name in weights} == both
    assert list(both["a"]) == [k for part in parts for k in part["a"]]  # the record's key order
    assert envelope_table(problem, weights, 2, kinds="force") == parts[0]  # one name, not its letters
    for kinds, message in (
        ((), "at least one"),
        (("kick",), "kind must be one of"),
        (("force",) * 2, "repeat"),
    ):
        with pytest.raises(ValueError, match=message):
            envelope_table(problem, weights, 2, kinds=kinds)
    with pytest.raises(ValueError, match="simulators must name at least one"):
        envelope_table(problem, weights, 2, simulators=[])


def test_trials_that_share_their_starts_are_solved_once_and_judged_apart(monkeypatch):
    """The model's and the twin's bisections of a kind plan from the same starts: one solve,
    and each trial's verdict the same as alone."""
    import posture_gym.tuning.envelope as envelope

    problem = PostureProblem(horizon=60, record_history=False)
    W = np.array([[2000] * 4 + [2] * 4 + [2e-6] * 4, [500] * 4 + [5] * 4 + [1e-5] * 4], dtype=float)
    trials = [(W, "force", np.array([40.0, 120.0]), "model"), (W, "force", np.array([40.0, 120.0]), "mujoco")]
    solved = []
    solve = envelope.solve_started
    monkeypatch.setattr(
        envelope, "solve_started", lambda ilqr, x0, *a: solved.append(len(x0)) or solve(ilqr, x0, *a)
    )
    together = envelope.survives_all(problem, trials)
    assert solved == [2]  # four trials' rows, two distinct starts
    alone = [envelope.survives_all(problem, [trial])[0] for trial in trials]
    for a, b in zip(together, alone, strict=True):
        np.testing.assert_array_equal(a, b)
