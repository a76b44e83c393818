"""The batch-major kernels compute what the per-robot ones compute, for any batch, bit for bit.

The env step, the push and the ILQR's Euler linearisation run on blocks of robots laid
out robot-last (:mod:`posture_gym.kernels.blocks`, :mod:`posture_gym.kernels.ilqr_blocks`);
the ILQR's rollouts keep the per-robot bodies of :mod:`posture_gym.kernels.integrators`.
Both take the same operations in the same order, so they agree exactly; and a robot's
step cannot depend on the others in its batch, nor on where the batch's blocks and
threads split it.
"""

from __future__ import annotations

import numpy as np
import pytest

from posture_gym.kernels import ilqr_blocks
from posture_gym.kernels import task as kt
from posture_gym.kernels.blocks import LANES
from posture_gym.kernels.dynamics import MAT_COUNT, VEC_ROWS
from posture_gym.kernels.elementary import sincos
from posture_gym.kernels.integrators import (
    EULER,
    RK4,
    euler_jacobians_serial,
    feedback_rollout_serial,
    pushed_step_one,
    rk4_one,
)
from posture_gym.task import FallLimits, RewardWeights, build_model, post_push, task_data

MODEL = build_model(None, {})
N = MODEL.n
DATA = task_data(MODEL, FallLimits.of(MODEL, 25.0))


def _states(count, seed=0):
    rng = np.random.default_rng(seed)
    x = np.tile(MODEL.upright_state, (count, 1))
    x[:, :N] += rng.normal(0.0, 0.05, (count, N))
    x[:, N:] += rng.normal(0.0, 0.3, (count, N))
    return x


def _step(x, tau, fx, ft, h, substeps, parallel=False, push=False):
    B = len(x)
    out, reward, zmp = np.empty_like(x), np.empty(B), np.empty(B)
    terminated, com = np.empty(B, np.bool_), np.empty((B, 2))
    kernel = kt.env_step_parallel if parallel else kt.env_step_serial
    args = (x, tau, fx, ft, np.zeros(B, np.bool_), h, substeps, push, out, reward, terminated, zmp, com)
    kernel(MODEL.data, DATA, *args)
    return out, reward, terminated, zmp, com


def test_sincos_is_within_two_ulp_of_numpy_and_nan_past_its_range():
    a = np.concatenate([np.linspace(-20.0, 20.0, 20001), np.random.default_rng(1).uniform(-1e4, 1e4, 20000)])
    got = np.array([sincos(v) for v in a])
    np.testing.assert_allclose(got[:, 0], np.sin(a), rtol=0, atol=2.3e-16)
    np.testing.assert_allclose(got[:, 1], np.cos(a), rtol=0, atol=2.3e-16)
    for bad in (np.inf, -np.inf, np.nan, 1e9):
        assert all(np.isnan(sincos(bad)))


@pytest.mark.parametrize("substeps", [1, 3])
def test_the_block_step_is_the_per_robot_step_bit_for_bit(substeps):
    B = 2 * LANES + 5  # two full blocks and a partial one
    rng = np.random.default_rng(2)
    x, tau = _states(B), rng.uniform(-20.0, 20.0, (B, N))
    h = 0.01 / substeps
    # no force, the force for the whole step, and steps the force leaves partway
    fx = rng.uniform(-40.0, 40.0, B)
    ft = rng.choice([0.0, 0.01, 0.0037, 0.0081, 0.0004], B)
    out, *_ = _step(x, tau, fx, ft, h, substeps)
    stage, v, mats = np.empty((5, 2 * N)), np.empty((VEC_ROWS, N)), np.empty((MAT_COUNT, N, N))
    for i in range(B):
        ref = np.empty(2 * N)
        pushed_step_one(MODEL.data, x[i], tau[i], fx[i], ft[i], h, substeps, ref, stage, v, mats)
        np.testing.assert_array_equal(out[i], ref)


@pytest.mark.parametrize("batch", [1, 7, LANES, LANES + 1, 300, 1000])
def test_a_robots_step_does_not_depend_on_its_batch(batch, threads):
    rng = np.random.default_rng(batch)
    x, tau = _states(batch, seed=batch), rng.uniform(-30.0, 30.0, (batch, N))
    fx, ft = rng.uniform(-30.0, 30.0, batch), rng.choice([0.0, 0.004, 0.01], batch)
    together = _step(x, tau, fx, ft, 0.01, 1, parallel=batch >= 300)
    for i in rng.choice(batch, size=min(batch, 12), replace=False):
        alone = _step(
            x[i : i + 1].copy(), tau[i : i + 1].copy(), fx[i : i + 1].copy(), ft[i : i + 1].copy(), 0.01, 1
        )
        for a, b in zip(together, alone, strict=True):
            np.testing.assert_array_equal(a[i], b[0])


def test_the_push_is_the_per_robot_push_bit_for_bit_and_stops_at_the_first_fall():
    durations = np.array([0.5, 0.3333, 0.0, 0.7, 0.5 + 1e-13, 0.25])
    forces = np.array([20.0, -35.0, 50.0, 60.0, 20.0, 150.0])  # 60 N x 0.7 s topples within the push
    out, fell = post_push(
        MODEL, {"force": 1.0, "duration": 0.1}, 0.01, 1, magnitudes=forces, durations=durations
    )
    h, zero = 0.01, np.zeros(N)
    stage, v, mats = np.empty((5, 2 * N)), np.empty((VEC_ROWS, N)), np.empty((MAT_COUNT, N, N))
    standing = np.empty(1, np.bool_)
    for i in range(len(forces)):
        x = MODEL.upright_state.astype(np.float64).copy()
        full = int(np.floor(durations[i] / h + 1e-9))
        for k in range(full + 1):
            step = h if k < full else durations[i] - full * h
            if step <= 1e-12:
                break
            rk4_one(MODEL.data, x, zero, forces[i], 0.0, step, x, stage, v, mats)
            kt.standing_batch(MODEL.data, DATA, x[None], standing)
            if not standing[0]:
                break
        np.testing.assert_array_equal(out[i], x)
        assert fell[i] == (not standing[0])
    assert fell[3] and not fell[0]


@pytest.mark.parametrize("form, on_zmp", [("exp", False), ("linear", True)])
def test_the_block_outcome_is_the_per_robot_outcome_bit_for_bit(form, on_zmp):
    """Rewards (either form), falls (a fall during the push kept; the ZMP test), the ZMP and
    the centre of mass of a step in lanes, against the per-robot functions."""
    data = task_data(MODEL, FallLimits.of(MODEL, 25.0), RewardWeights(form=form), terminate_on_zmp=on_zmp)
    B = LANES + 9
    rng = np.random.default_rng(5)
    x, tau = _states(B, seed=5), rng.uniform(-60.0, 60.0, (B, N))
    x[:4, N:] *= 40.0  # some fall: too fast
    fell_before = rng.random(B) < 0.2
    out, reward, zmp = np.empty_like(x), np.empty(B), np.empty(B)
    terminated, com = np.empty(B, np.bool_), np.empty((B, 2))
    none = np.zeros(B)
    args = (x, tau, none, none, fell_before, 0.01, 1, False, out, reward, terminated, zmp, com)
    kt.env_step_serial(MODEL.data, data, *args)
    stage, v, mats = np.empty((5, 2 * N)), np.empty((VEC_ROWS, N)), np.empty((MAT_COUNT, N, N))
    for i in range(B):
        ref = np.empty(2 * N)
        ry = pushed_step_one(MODEL.data, x[i], tau[i], 0.0, 0.0, 0.01, 1, ref, stage, v, mats)
        standing = kt.standing_one(MODEL.data, data, ref, v)
        assert (com[i, 0], com[i, 1]) == kt.com_one(MODEL.data, v)
        z = tau[i, 0] / ry
        fell = fell_before[i] or not standing or (on_zmp and not (-data.heel <= z <= data.toe))
        assert zmp[i] == z and terminated[i] == fell
        assert reward[i] == kt.reward_one(data, ref, tau[i], not fell)
    assert terminated.any() and not terminated.all()


@pytest.mark.parametrize("rows", [1, 5, LANES, 3 * LANES + 7])
def test_the_block_euler_jacobians_are_the_per_robot_ones_bit_for_bit(rows):
    """The ILQR's linearisation in blocks of lanes (:mod:`posture_gym.kernels.ilqr_blocks`)
    against the per-robot kernel, over any split of the rows into blocks and shares."""
    rng = np.random.default_rng(rows)
    x = _states(rows, seed=rows)
    x[:, N:] += rng.normal(0.0, 1.0, (rows, N))
    tau, force = rng.normal(0.0, 50.0, (rows, N)), rng.normal(0.0, 10.0, (rows, 2))
    out = [(np.empty((rows, 2 * N, 2 * N)), np.empty((rows, 2 * N, N))) for _ in range(3)]
    euler_jacobians_serial(MODEL.data, x, tau, force, 0.01, *out[0])
    ilqr_blocks.euler_jacobians_range(MODEL.data, x, tau, force, 0.01, *out[1], 0, rows)
    half = rows // 2
    for lo, hi in ((0, half), (half, rows)):
        ilqr_blocks.euler_jacobians_range(MODEL.data, x, tau, force, 0.01, *out[2], lo, hi)
    assert np.all(np.isfinite(out[0][0])) and np.any(out[0][1] != 0)
    for A, B in out[1:]:
        np.testing.assert_array_equal(A, out[0][0])
        np.testing.assert_array_equal(B, out[0][1])


@pytest.mark.parametrize("scheme", [EULER, RK4])
@pytest.mark.parametrize("closing", [False, True])
@pytest.mark.parametrize("pushed", [False, True])
def test_the_block_feedback_rollouts_are_the_per_robot_ones_bit_for_bit(scheme, closing, pushed):
    """The line search's candidates in blocks of lanes, over any split, against the per-robot
    kernel: each its own problem, step length, defects and external force, saturating controls."""
    rng = np.random.default_rng(scheme + 2 * closing + 4 * pushed)
    P, steps, C = 7, 60, LANES + 9
    X0 = _states(P, seed=4)
    X = X0[:, None] + rng.normal(0.0, 0.01, (P, steps + 1, 2 * N))
    U, kff = rng.normal(0.0, 20.0, (P, steps, N)), rng.normal(0.0, 5.0, (P, steps, N))
    K = rng.normal(0.0, 50.0, (P, steps, N, 2 * N))
    gaps = rng.normal(0.0, 1e-3, (P, steps, 2 * N)) if closing else np.zeros((0, 1, 1))
    src, alpha = rng.integers(0, P, C), 0.5 ** rng.integers(0, 4, C)
    bounds = (np.full(N, -60.0), np.full(N, 60.0))
    out = [(np.empty((C, steps + 1, 2 * N)), np.empty((C, steps, N))) for _ in range(2)]
    force = rng.normal(0.0, 40.0, (P, 2)) if pushed else np.zeros((P, 2))
    args = (MODEL.data, scheme, 0.01, X0, force, X, U, K, kff, alpha, src, gaps, *bounds)
    feedback_rollout_serial(*args, *out[0])
    for lo, hi in ((0, 5), (5, C)):
        ilqr_blocks.feedback_rollout_range(*args, *out[1], lo, hi)
    assert np.all(np.isfinite(out[0][0])) and np.any(np.abs(out[0][1]) == 60.0)
    np.testing.assert_array_equal(out[1][0], out[0][0])
    np.testing.assert_array_equal(out[1][1], out[0][1])


@pytest.mark.parametrize("on_zmp", [False, True])
def test_the_single_robot_step_is_the_block_step_bit_for_bit(on_zmp):
    """The single env's step of one robot (per-robot functions, no work arrays of a block)
    against the same robot in a batch: with and without a push acting during the step, a
    fall during the push kept, falls by speed, and the ZMP test."""
    data = task_data(MODEL, FallLimits.of(MODEL, 25.0), terminate_on_zmp=on_zmp)
    rng = np.random.default_rng(9)
    B = 40
    x, tau = _states(B, seed=9), rng.uniform(-80.0, 80.0, (B, N))
    x[:5, N:] *= 40.0
    fx, ft = rng.uniform(-60.0, 60.0, B), np.where(rng.random(B) < 0.5, rng.uniform(0.0, 0.012, B), 0.0)
    fell_before = rng.random(B) < 0.2
    batch = [np.empty_like(x), np.empty(B), np.empty(B, np.bool_), np.empty(B), np.empty((B, 2))]
    kt.env_step_serial(MODEL.data, data, x, tau, fx, ft, fell_before, 0.005, 2, False, *batch)
    fields = (tuple(MODEL.data), tuple(data))
    for i in range(B):
        one = [np.empty((1, 2 * N)), np.empty(1), np.empty(1, np.bool_), np.empty(1), np.empty((1, 2))]
        rows = (x[i : i + 1], tau[i : i + 1], fx[i : i + 1], ft[i : i + 1], fell_before[i : i + 1])
        kt.env_step_fields(*fields, *rows, 0.005, 2, False, *one)
        for a, b in zip(one, batch, strict=True):
            np.testing.assert_array_equal(a[0], b[i])
    assert batch[2].any() and not batch[2].all()


def test_the_single_robot_step_refuses_a_batch_or_a_push():
    """It compiles the per-robot path alone; a batch or a push belongs to env_step_serial."""
    data = task_data(MODEL, FallLimits.of(MODEL, 25.0))
    fields = (tuple(MODEL.data), tuple(data))
    for B, push in ((2, False), (1, True)):
        x, tau = _states(B, seed=1), np.zeros((B, N))
        out = [np.empty_like(x), np.empty(B), np.empty(B, np.bool_), np.empty(B), np.empty((B, 2))]
        with pytest.raises(ValueError, match="one robot without a push"):
            kt.env_step_fields(
                *fields, x, tau, np.zeros(B), np.zeros(B), np.zeros(B, np.bool_), 0.005, 2, push, *out
            )
