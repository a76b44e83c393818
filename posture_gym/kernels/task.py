"""The balance task, compiled: one env step and the push, for a batch of robots.

The single env (a batch of one) and the native vector env call these same kernels,
so they step, reward, terminate and push identically.

``TaskData`` holds the task's constants: the fall limits (joint ranges widened by the
fall margin, the foot ``[-heel, toe]`` for the centre of mass, the speed limit), the
target posture, the torque limits, the reward weights, the recovery tolerance (rad)
and which reward form is used (``linear``: the weighted sum of :func:`reward_terms`).
"""

from __future__ import annotations

from collections import namedtuple
from math import exp

import numpy as np
from numba import njit, prange

from posture_gym.kernels.dynamics import (
    JIT,
    MAT_COUNT,
    VEC_ROWS,
    angles,
    com_one,
    impulse_one,
)
from posture_gym.kernels.integrators import PARALLEL_CHUNKS, pushed_step_one, rk4_one

TaskData = namedtuple(
    "TaskData",
    [
        "low",
        "high",
        "heel",
        "toe",
        "max_velocity",
        "target_q",
        "torque_limits",
        "w_angle",
        "w_velocity",
        "w_torque",
        "w_alive",
        "w_recovery",
        "tolerance",
        "linear",
        "terminate_on_zmp",
    ],
)

PUSH_NONE, PUSH_FORCE, PUSH_IMPULSE = 0, 1, 2
"""Push kinds as the kernels take them."""


@njit(**JIT)
def standing_one(ch, td, x, v):
    """True while standing: joints in range, centre of mass over the foot, speeds below
    the limit (False for any NaN). Leaves the state's angles in ``v``."""
    n = td.low.shape[0]
    angles(x[:n], x[n:], v)
    com_x = com_one(ch, v)[0]
    if not (com_x >= -td.heel and com_x <= td.toe):
        return False
    for j in range(n):
        if not (x[j] >= td.low[j] and x[j] <= td.high[j]):
            return False
        if not (x[n + j] >= -td.max_velocity and x[n + j] <= td.max_velocity):
            return False
    return True


@njit(**JIT)
def reward_terms(td, x, tau, standing):
    """The per-step terms behind f1-f3, each larger is better:
    ``(-|q - q*|^2, -sum |tau / limit|, 1 if standing with every joint within the
    tolerance of q* else 0)``: posture error (rad^2), torque (fractions of the limits,
    f2's L1 norm) and recovered (the complement of f3's not-yet-recovered)."""
    n = td.low.shape[0]
    angle, effort = 0.0, 0.0
    recovered = standing
    for j in range(n):
        e = x[j] - td.target_q[j]
        angle += e * e
        if not abs(e) <= td.tolerance:
            recovered = False
        effort += abs(tau[j] / td.torque_limits[j])
    return -angle, -effort, 1.0 if recovered else 0.0


@njit(**JIT)
def reward_one(td, x, tau, standing):
    """The exp form ``alive * standing + (1 - alive) exp(-(a |q - q*|^2 + v |dq|^2 +
    t |tau / limit|^2))``, or with ``td.linear`` the weighted sum of :func:`reward_terms`
    ``angle * posture + torque * torque_term + recovery * recovered``."""
    n = td.low.shape[0]
    if td.linear:
        posture, torque, recovered = reward_terms(td, x, tau, standing)
        return td.w_angle * posture + td.w_torque * torque + td.w_recovery * recovered
    angle, speed, effort = 0.0, 0.0, 0.0
    for j in range(n):
        e = x[j] - td.target_q[j]
        angle += e * e
        speed += x[n + j] * x[n + j]
        f = tau[j] / td.torque_limits[j]
        effort += f * f
    shaping = exp(-(td.w_angle * angle + td.w_velocity * speed + td.w_torque * effort))
    return td.w_alive * (1.0 if standing else 0.0) + (1.0 - td.w_alive) * shaping


@njit(**JIT)
def reward_terms_batch(td, X, TAU, standing, out):
    """:func:`reward_terms` of B states (B, 2n) after torques (B, n) into ``out`` (B, 3)."""
    for i in range(X.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = reward_terms(td, X[i], TAU[i], standing[i])


@njit(**JIT)
def reward_batch(td, X, TAU, standing, out):
    """:func:`reward_one` of B states (B, 2n) after torques (B, n): the rewards (B,)."""
    for i in range(X.shape[0]):
        out[i] = reward_one(td, X[i], TAU[i], standing[i])


@njit(**JIT)
def _step_range(ch, td, X, TAU, FX, FT, fell_before, h, substeps, out, reward, terminated, zmp, com, lo, hi):
    n = TAU.shape[1]
    stage = np.empty((5, 2 * n))
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for i in range(lo, hi):
        ry = pushed_step_one(ch, X[i], TAU[i], FX[i], FT[i], h, substeps, out[i], stage, v, mats)
        z = TAU[i, 0] / ry
        zmp[i] = z
        standing = standing_one(ch, td, out[i], v)  # leaves the new state's angles in v
        com[i, 0], com[i, 1] = com_one(ch, v)
        fell = fell_before[i] or not standing
        if td.terminate_on_zmp and not (z >= -td.heel and z <= td.toe):
            fell = True
        terminated[i] = fell
        reward[i] = reward_one(td, out[i], TAU[i], not fell)


@njit(**JIT)
def env_step_serial(ch, td, X, TAU, FX, FT, fell_before, h, substeps, out, reward, terminated, zmp, com):
    """One env step of every robot: ``substeps`` RK4 steps of ``h`` under torques TAU (B, n),
    with a push force FX (B,) (N) at the push point for the step's first FT (B,) seconds
    (0 outside a push the controller acts in).

    Writes the new states ``out`` (B, 2n), ``reward`` (B,), ``terminated`` (B,) (a fall,
    a fall during the push in ``fell_before``, or with ``terminate_on_zmp`` the ZMP off
    the foot), ``zmp`` (B,) of the step's torque at its start state and ``com`` (B, 2).
    """
    B = X.shape[0]
    _step_range(ch, td, X, TAU, FX, FT, fell_before, h, substeps, out, reward, terminated, zmp, com, 0, B)


@njit(parallel=True, **JIT)
def env_step_parallel(ch, td, X, TAU, FX, FT, fell_before, h, substeps, out, reward, terminated, zmp, com):
    """:func:`env_step_serial` split over threads."""
    B = X.shape[0]
    chunks = min(B, PARALLEL_CHUNKS)
    for c in prange(chunks):
        lo, hi = c * B // chunks, (c + 1) * B // chunks
        args = (X, TAU, FX, FT, fell_before, h, substeps, out, reward, terminated, zmp, com)
        _step_range(ch, td, *args, lo, hi)


@njit(**JIT)
def _push_range(ch, td, X0, kind, magnitude, duration, h, stop_at_fall, out, fell, lo, hi):
    n = X0.shape[1] // 2
    zero = np.zeros(n)
    stage = np.empty((5, 2 * n))
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for i in range(lo, hi):
        x = out[i]
        x[:] = X0[i]
        if kind == PUSH_IMPULSE:
            impulse_one(ch, x[:n], X0[i, n:], magnitude[i], 0.0, x[n:], v, mats)
        elif kind == PUSH_FORCE:
            full = int(np.floor(duration[i] / h + 1e-9))
            rest = duration[i] - full * h
            for k in range(full + 1):
                step = h if k < full else rest
                if step <= 1e-12:
                    break
                rk4_one(ch, x, zero, magnitude[i], 0.0, step, x, stage, v, mats)
                if stop_at_fall and not standing_one(ch, td, x, v):
                    break
        fell[i] = not standing_one(ch, td, x, v)


@njit(**JIT)
def push_serial(ch, td, X0, kind, magnitude, duration, h, stop_at_fall, out, fell):
    """The state after each robot's push (B, 2n) into ``out`` and whether it fell (B,).

    ``kind`` 1 (a force): a horizontal force ``magnitude`` (B,) at the push point held
    for ``duration`` (B,) s under zero torque, integrated with RK4 in steps of ``h``
    and one shorter last step, so that any duration is exact; with ``stop_at_fall``
    a robot that falls stops at its first fallen state. ``kind`` 2 (an impulse):
    ``dq+ = dq- + M^-1 J' p`` with ``p = (magnitude, 0)``. ``kind`` 0: no push.
    """
    _push_range(ch, td, X0, kind, magnitude, duration, h, stop_at_fall, out, fell, 0, X0.shape[0])


@njit(parallel=True, **JIT)
def push_parallel(ch, td, X0, kind, magnitude, duration, h, stop_at_fall, out, fell):
    """:func:`push_serial` split over threads (the vector env simulates pushes in pools)."""
    B = X0.shape[0]
    chunks = min(B, PARALLEL_CHUNKS)
    for c in prange(chunks):
        lo, hi = c * B // chunks, (c + 1) * B // chunks
        _push_range(ch, td, X0, kind, magnitude, duration, h, stop_at_fall, out, fell, lo, hi)


@njit(**JIT)
def standing_batch(ch, td, X, out):
    """:func:`standing_one` of every state X (B, 2n) into ``out`` (B,)."""
    n = X.shape[1] // 2
    v = np.empty((VEC_ROWS, n))
    for i in range(X.shape[0]):
        out[i] = standing_one(ch, td, X[i], v)
