"""MPCPolicy: a receding-horizon ILQR that replans from the measured state."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.control import ILQRPolicy, MPCPolicy, PushObserver, discretize
from posture_gym.control.mpc import DEFAULT_WEIGHTS
from posture_gym.model import FourLinkModel
from posture_gym.tuning import load_mpc_policy, load_policy

WEIGHTS = [2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6]


def episode(env, policy, steps, seed=0):
    """Actions and observations of ``steps`` steps of ``policy`` in ``env`` (stops at a fall)."""
    obs, _ = env.reset(seed=seed)
    state, start, actions, observations = None, True, [], [obs]
    for _ in range(steps):
        action, state = policy.predict(obs, state, start)
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        actions.append(action)
        observations.append(obs)
        if terminated or truncated:
            break
    return np.array(actions), np.array(observations), terminated


def test_over_the_whole_episode_without_replanning_it_is_the_one_shot_ilqr_policy():
    env = gym.make("FourLinkImpulse-v0")
    one_shot = episode(env, ILQRPolicy(WEIGHTS), 120)[0]
    mpc = MPCPolicy(
        WEIGHTS,
        horizon=5.0,
        period=None,
        feasibility=None,
        box="clamp",
        start_iterations=3,
        terminal="weights",
    )  # the paper's terminal cost: the LQR value beyond the horizon is another controller
    assert mpc.horizon_steps == 500
    np.testing.assert_allclose(episode(env, mpc, 120)[0], one_shot, rtol=0, atol=1e-12)
    assert mpc.timing()["replans"] == 0 and mpc.timing()["starts"] == 1


def replanned(horizon, iterations):
    """A plan converged from the post-push state, and the plan of a warm replan from the
    state it predicted one step on."""
    mpc = MPCPolicy(tol=1e-9, start_iterations=50, iterations=iterations, horizon=horizon)
    obs, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    mpc.predict(obs, episode_start=True)
    u = mpc.plan.u[0].copy()
    mpc.predict(mpc.plan.x[0, 1].copy(), np.array([1]), episode_start=False)
    assert mpc.timing()["replans"] == 1
    return u, mpc.plan.u[0].copy()


def test_a_warm_replan_from_the_state_the_plan_predicted_keeps_the_plan():
    old, new = replanned(2.0, 2)
    assert np.abs(new[:-1] - old[1:]).max() < 0.1  # N m, against limits of 500
    # with a short horizon the plan moves as its horizon recedes, but two warm iterations
    # land where fifty do: the warm start is converged, not a guess
    old, warm = replanned(0.5, 2)
    _, converged = replanned(0.5, 50)
    assert np.abs(warm[:-1] - old[1:]).max() > 1.0
    np.testing.assert_allclose(warm, converged, rtol=0, atol=0.1)  # N m: 0.02 % of the limits


@pytest.mark.parametrize("observer", [None, PushObserver(gain=0.5)])
def test_a_batch_replans_together_as_its_robots_would_alone(threads, observer):
    pushes = [{"force": f, "duration": 0.5} for f in (10.0, 20.0, 25.0)]
    push_mode = "unactuated" if observer is None else "actuated"  # an observer sees the push
    envs = [gym.make("FourLinkImpulse-v0", push=p, push_mode=push_mode) for p in pushes]
    observations = np.array([e.reset(seed=0)[0] for e in envs])
    batched = MPCPolicy(horizon=0.3, observer=observer)
    alone = [MPCPolicy(horizon=0.3, observer=observer) for _ in envs]
    state, start = None, True
    for _ in range(6):
        actions, state = batched.predict(observations, state, start)
        singles = [p.predict(o, None, start)[0] for p, o in zip(alone, observations, strict=True)]
        np.testing.assert_allclose(actions, np.array(singles), rtol=0, atol=1e-9)
        start = False
        observations = np.array([e.step(a)[0] for e, a in zip(envs, actions, strict=True)])
    assert batched.timing()["replans"] == 5  # one batched solve per step, not one per robot
    if observer is not None:  # each robot's own push, as it would see it alone
        assert np.all(np.diff(batched.force_estimate) > 0)
        np.testing.assert_allclose(batched.force_estimate, [p.force_estimate[0] for p in alone], atol=1e-9)
    # a new episode for one robot plans it alone, cold; the others replan warm together
    batched.predict(observations, state, np.array([False, True, False]))
    assert batched.timing()["starts"] == 2 and batched.timing()["replans"] == 6


@pytest.mark.parametrize("push_mode", ["unactuated", "actuated"])
def test_the_default_stands_on_the_papers_push_in_the_chain_and_on_a_real_foot(push_mode):
    for env_id in ("FourLinkImpulse-v0", "FourLinkImpulseMuJoCo-v0"):
        actions, observations, fell = episode(gym.make(env_id, push_mode=push_mode), MPCPolicy(), 500)
        assert not fell and len(actions) == 500, env_id
        assert np.abs(observations[-1][:4] - [np.pi / 2, 0, 0, np.pi]).max() < 0.01
    assert np.allclose(MPCPolicy().weights, DEFAULT_WEIGHTS)


def test_timing_is_kept_for_every_replan_beside_the_control_period():
    mpc = MPCPolicy(horizon=0.2, period=3)
    actions = episode(gym.make("FourLinkImpulse-v0"), mpc, 10)[0]
    timing = mpc.timing()
    assert len(actions) == 10 and timing["starts"] == 1 and timing["replans"] == 3  # steps 3, 6, 9
    assert 0 < timing["median"] <= timing["p99"] <= timing["worst"] and timing["dt"] == 0.01
    assert len(mpc.observer_seconds) == 9 and 0 < timing["observer_median"]  # every step after the first
    assert np.isnan(MPCPolicy().timing()["median"])
    blind = MPCPolicy(horizon=0.2, observer=None)
    episode(gym.make("FourLinkImpulse-v0"), blind, 3)
    assert np.isnan(blind.timing()["observer_median"])


def test_a_replan_that_diverges_keeps_the_robot_on_its_last_plan(monkeypatch):
    mpc = MPCPolicy(horizon=0.2)
    obs, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    mpc.predict(obs, episode_start=True)
    kept = mpc.plan.u[0, 1].copy()
    real = mpc.ilqr.solve

    def diverging(*args, **kwargs):
        result = real(*args, **kwargs)
        result.u[:] = np.nan
        return result

    monkeypatch.setattr(mpc.ilqr, "solve", diverging)
    action, _ = mpc.predict(obs, np.array([1]), episode_start=False)
    assert np.all(np.isfinite(action))
    np.testing.assert_allclose(mpc.plan.u[0, 1], kept)
    action, _ = mpc.predict(obs, episode_start=True)  # a cold plan that diverges: zero torque
    np.testing.assert_array_equal(action, np.zeros(4, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": 0.0}, "horizon must be"),
        ({"horizon": 0.004}, "at least one control step"),
        ({"horizon": 6.0}, r"at most the episode \(5 s\)"),
        ({"period": 0}, "period must be"),
        ({"period": 0.5}, "period must be"),
        ({"iterations": 0}, "iterations must be"),
        ({"weights": [1.0] * 11}, r"shape \(12,\)"),
        ({"weights": [-1.0] * 12}, "finite and >= 0"),
        ({"box": "cube"}, "box"),
        ({"model": "robot"}, "PlanarChain"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MPCPolicy(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"state": np.zeros(3), "episode_start": False}, r"state must be one whole step count per env \(2\)"),
        ({"state": [np.nan, 1]}, "state must be one whole step count"),
        ({"state": [0.7, 1.9]}, "whole step counts >= 0"),
        ({"episode_start": np.zeros(3, bool)}, r"episode_start must be one bool, or one per env \(2\)"),
        ({"episode_start": "no"}, "episode_start must be one bool"),
        ({"episode_start": [2, 0]}, "episode_start must be one bool"),
    ],
)
def test_bad_predict_arguments_are_refused_by_name(kwargs, message):
    upright = np.array([np.pi / 2, 0, 0, np.pi, 0, 0, 0, 0])
    for policy in (MPCPolicy(horizon=0.1), ILQRPolicy(WEIGHTS)):  # one check for both
        with pytest.raises(ValueError, match=message):
            policy.predict(np.tile(upright, (2, 1)), **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"normalize_actions": "no"}, "normalize_actions must be True or False"),
        ({"weights": np.ones(12) * (1 + 1j)}, "weights must be 12 real numbers"),
        ({"weights": "abc"}, "weights must be 12 real numbers"),
        ({"cost_terms": 5}, "cost_terms must be a sequence of CostTerm"),
        ({"horizon": 0.016}, "a whole number of control steps of 0.01 s"),
    ],
)
def test_more_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MPCPolicy(**kwargs)


def test_bad_observations_are_refused_by_name():
    mpc = MPCPolicy(horizon=0.1)
    with pytest.raises(ValueError, match=r"observation must have shape \(8,\)"):
        mpc.predict(np.zeros(7))
    obs = np.zeros(8)
    obs[3] = np.nan
    with pytest.raises(ValueError, match="env 0, entry 3 is nan"):
        mpc.predict(obs)
    with pytest.raises(ValueError, match=r"observation holds no env: shape \(0, 8\)"):
        mpc.predict(np.zeros((0, 8)))


def test_a_tuned_pick_is_rebuilt_from_its_run_record():
    mpc = load_mpc_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible", horizon=0.4)
    one_shot = load_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible")
    np.testing.assert_array_equal(mpc.weights, one_shot.weights)
    assert mpc.horizon_steps == 40 and mpc.feasibility is not None and mpc.tol == one_shot.tol
    with pytest.raises(ValueError, match="name must be a string"):
        load_mpc_policy("docs/reproduction/run.json", ["Case 1 (belief)"], "feasible")
    with pytest.raises(ValueError, match="has no controller 'Case 9'"):
        load_mpc_policy("docs/reproduction/run.json", "Case 9", "feasible")
    with pytest.raises(
        ValueError, match=r"run.json: experiment 'feasible', controller 'Case 1 \(belief\)': horizon"
    ):
        load_mpc_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible", horizon=9.0)


def test_the_lqr_value_beyond_the_horizon_is_the_riccati_solution_of_each_robots_weights():
    from scipy.linalg import solve_discrete_are

    W = np.array([WEIGHTS, 0.5 * np.asarray(WEIGHTS)])
    mpc = MPCPolicy(W)
    A, B = mpc.ilqr.dynamics.linearize(mpc.model.upright_state[None], np.zeros((1, 4)))
    for i, w in enumerate(W):
        P = solve_discrete_are(A[0], B[0], np.diag(w[:8]), np.diag(w[8:]))
        np.testing.assert_allclose(mpc._values[i], P, rtol=1e-8)
    assert MPCPolicy(WEIGHTS, terminal="weights")._values is None
    with pytest.raises(ValueError, match="terminal must be one of"):
        MPCPolicy(terminal="infinite")


def test_the_observer_measures_the_push_the_robot_feels_and_forgets_it_after():
    """With gain 1 the estimate is the last step's force: the env's RK4 step of the chain
    under a 60 N push, read through the plan's Euler model (within 3 N), then none."""
    env = gym.make("FourLinkImpulse-v0", push={"force": 60.0, "duration": 0.5}, push_mode="actuated")
    policy = MPCPolicy(horizon=0.3, observer=PushObserver(gain=1.0))
    obs, _ = env.reset(seed=0)
    state, start, estimates = None, True, []
    for _ in range(80):
        action, state = policy.predict(obs, state, start)
        start = False
        estimates.append(float(policy.force_estimate[0]))
        obs, *_ = env.step(action)
    estimates = np.array(estimates)  # [k]: the push felt over step k - 1; the push is steps 0-49
    assert estimates[0] == 0.0
    assert np.abs(estimates[1:51] - 60.0).max() < 3.0
    assert np.abs(estimates[52:]).max() < 3.0
    policy.predict(obs, state, True)  # a new episode: nothing felt yet
    assert policy.force_estimate[0] == 0.0


def test_the_observer_s_measurement_is_exact_for_the_plan_s_own_model():
    model = FourLinkModel()
    dynamics = discretize(model, 0.01)
    rng = np.random.default_rng(5)
    x = model.upright_state + rng.normal(0.0, 0.05, (4, 8))
    tau, push = rng.normal(0.0, 50.0, (4, 4)), np.array([-80.0, -5.0, 0.0, 120.0])
    after = dynamics.step(x, tau, np.column_stack([push, np.zeros(4)]))
    force, explained, total = PushObserver.measure(dynamics, x, tau, after)
    np.testing.assert_allclose(force, push, rtol=1e-9)
    np.testing.assert_allclose(explained[[0, 1, 3]], total[[0, 1, 3]], rtol=1e-9)  # a push explains it all
    observer = PushObserver(gain=0.25, limit=100.0)
    estimate, history = observer.step(np.zeros(4), observer.history(4), dynamics, x, tau, after)
    np.testing.assert_allclose(estimate, [-20.0, -1.25, 0.0, 30.0])
    np.testing.assert_allclose(observer.update(np.zeros(4), 10 * push), [-100.0, -12.5, 0.0, 100.0])
    assert history.shape == (4, 5, 2) and np.all(history[:, :-1] == 0.0)


def test_the_observer_reads_velocity_errors_no_push_makes_as_no_push():
    """A jolt in no push's pattern (a rocking foot, sensor noise) counts as no push, even
    when one step of it happens to fit a push: the fit pools the last five steps."""
    model = FourLinkModel()
    dynamics = discretize(model, 0.01)
    rng = np.random.default_rng(6)
    x, tau = model.upright_state + rng.normal(0.0, 0.05, (8, 8)), rng.normal(0.0, 50.0, (8, 4))
    observer = PushObserver()
    free = dynamics.step(x, tau)
    estimate, history = np.zeros(8), observer.history(8)
    for _ in range(5):  # five steps of sensor noise (0.05 rad/s)
        jolt = free + np.concatenate([np.zeros((8, 4)), rng.normal(0.0, 0.05, (8, 4))], axis=1)
        estimate, history = observer.step(estimate, history, dynamics, x, tau, jolt)
        assert np.all(estimate == 0.0)
    lucky = dynamics.step(x, tau, np.tile([300.0, 0.0], (8, 1)))  # one step that fits a push exactly
    estimate, _ = observer.step(estimate, history, dynamics, x, tau, lucky)
    assert np.all(estimate == 0.0)  # its force is not taken: the window's fit is poor
    fresh, _ = observer.step(np.zeros(8), observer.history(8), dynamics, x, tau, lucky)
    np.testing.assert_allclose(fresh, 150.0)  # alone (nothing before it), it would be


def test_with_the_observer_it_stands_on_the_real_foot_where_it_fell_without():
    """80 N at the shoulder for 0.5 s, the controller acting (more than the ankle strategy's
    capture-point bound of 39.2 N s): planned for a robot that is not pushed, it falls;
    planned against the push it measures (the default), it stands."""
    push = {"force": 80.0, "duration": 0.5}
    env = gym.make("FourLinkImpulseMuJoCo-v0", push=push, push_mode="actuated")
    assert episode(env, MPCPolicy(observer=None), 500)[2]
    actions, _, fell = episode(env, MPCPolicy(), 500)
    assert not fell and len(actions) == 500


@pytest.mark.parametrize("seed", [1, 2])
def test_sensor_noise_is_not_read_as_a_push_in_the_twin(seed):
    """Sensor noise (0.005 rad, 0.05 rad/s) on a 5 N push, acting: an observer that trusts
    one step's fit reads noise as pushes of hundreds of newtons and falls; the default,
    which pools five steps, stands."""
    from posture_gym.tuning.scoring import run_episode

    rng = np.random.default_rng(seed)
    noise = rng.normal(size=(300, 8)) * np.r_[np.full(4, 0.005), np.full(4, 0.05)]
    kwargs = dict(push={"force": 5.0, "duration": 0.5}, simulator="mujoco", push_mode="actuated", steps=300)
    assert run_episode(MPCPolicy(observer=PushObserver(window=1)), sensor_noise=noise, **kwargs)[2]
    assert not run_episode(MPCPolicy(), sensor_noise=noise, **kwargs)[2]


@pytest.mark.parametrize(
    ("observer", "message"),
    [
        ("yes", "observer must be a PushObserver"),
        ({"gain": 0.0}, "gain must be"),
        ({"gain": 2.0}, r"gain must be a finite number > 0 and <= 1"),
        ({"window": 0}, "window must be an integer >= 1"),
        ({"window": 10**9}, "window must be an integer >= 1 and <= 1000"),
        ({"limit": -1.0}, "limit must be"),
        ({"gian": 0.1}, r"unknown observer option\(s\) \['gian'\]"),
        ({"min_fit": 1.5}, "min_fit must be a finite number >= 0 and <= 1"),
    ],
)
def test_a_bad_observer_is_refused_by_name(observer, message):
    with pytest.raises(ValueError, match=message):
        MPCPolicy(observer=observer)


@pytest.mark.parametrize("make", [lambda: MPCPolicy(), lambda: ILQRPolicy(WEIGHTS)])
def test_without_episode_start_a_returned_state_continues_the_episode(make):
    """SB3's ``predict(obs, state)`` with no ``episode_start``: the first call (no state)
    starts an episode, the later ones (their state passed back) continue it, as with
    ``episode_start=False``; they do not plan cold every step."""
    env = gym.make("FourLinkImpulse-v0", push={"force": 60.0, "duration": 0.5}, push_mode="actuated")
    runs = []
    for given in (True, False):
        policy, (obs, _), state, actions = make(), env.reset(seed=0), None, []
        for k in range(30):
            start = {"episode_start": k == 0} if given else {}
            action, state = policy.predict(obs, state, **start)
            obs = env.step(action)[0]
            actions.append(action)
        runs.append(np.array(actions))
        if isinstance(policy, MPCPolicy):
            assert len(policy.replan_seconds) == 29 and np.any(policy.force_estimate != 0.0)
    np.testing.assert_array_equal(runs[0], runs[1])
