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

from posture_gym.kernels.blocks import LANES, angles_block, block_work, rk4_block
from posture_gym.kernels.dynamics import COS, JIT, MAT_COUNT, SIN, VEC_ROWS, ChainData, angles, com_one
from posture_gym.kernels.integrators import PARALLEL_CHUNKS, pushed_step_one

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
def _schedule(FT, FX, start, count, h, substeps, push, n1, n_all, h1, h2, f1, f2):
    """The RK4 substeps of a block's lanes, robots ``start`` to ``start + count`` (lanes
    past ``count`` repeat the block's first robot): lane ``l`` takes ``n1[l]`` of ``h1[l]``
    under the force ``f1[l]``, then up to ``n_all[l]`` of ``h2[l]`` under ``f2[l]``.

    A control step (``push`` False; :func:`~posture_gym.kernels.integrators.pushed_step_one`'s
    split): ``substeps`` of ``h``, the first ``ft`` seconds under ``fx``, a step partly
    under it split into a pushed and a free part. A push (``push`` True): ``ft`` seconds
    under ``fx`` in steps of ``h`` and one shorter last step, so that any duration is exact.

    One call a block, not a lane: a call passes its arrays by reference counts, and a
    call a lane cost 150 ns a robot of a 310 ns env step.
    """
    dt = h * substeps
    for l in range(n1.shape[0]):
        i = start + l if l < count else start
        ft, fx = FT[i], FX[i]
        if push:
            full = int(np.floor(ft / h + 1e-9))
            rest = ft - full * h
            n1[l], h1[l], h2[l], f1[l], f2[l] = full, h, rest, fx, fx
            n_all[l] = full + 1 if rest > 1e-12 else full
            continue
        n1[l], n_all[l], h1[l], h2[l], f1[l], f2[l] = substeps, substeps, h, 0.0, 0.0, 0.0
        if not ft > 1e-12:
            continue
        f1[l] = fx
        if ft >= dt - 1e-12:
            continue
        pushed = max(1, int(np.ceil(ft / h - 1e-9)))
        rest = dt - ft
        free = max(1, int(np.ceil(rest / h - 1e-9)))
        n1[l], n_all[l], h1[l], h2[l] = pushed, pushed + free, ft / pushed, rest / free


@njit(inline="always", **JIT)
def _advance_block(ch, td, xb, taub, schedule, push, count, work, ry0):
    """Every lane of a block through its schedule (:func:`_schedule`); with ``push`` a lane
    that falls stops at its first fallen state."""
    n1, n_all, h1, h2, f1, f2 = schedule
    v, chol, acc, stage, hb, fxb, fyb, ryb, x, row = work
    for k in range(n_all.max()):
        for l in range(xb.shape[1]):
            hb[l] = 0.0 if k >= n_all[l] else (h1[l] if k < n1[l] else h2[l])  # 0: done, or fallen
            fxb[l] = f1[l] if k < n1[l] else f2[l]
        rk4_block(ch, xb, taub, fxb, fyb, hb, xb, ry0 if k == 0 else ryb, v, chol, acc, stage)
        if push:
            for l in range(count):
                if k < n_all[l]:
                    for j in range(x.shape[0]):
                        x[j] = xb[j, l]
                    if not standing_one(ch, td, x, row):
                        n_all[l] = k + 1


@njit(inline="always", **JIT)
def _outcome_block(ch, td, xb, taub, ry0, fell, v, acc, com, reward, zmp):
    """The block's outcome after its step, in lanes: the ZMP of the step's torque, the new
    states' centres of mass, falls (``fell`` holds each lane's earlier fall and receives
    its fall; :func:`standing_one`, ``terminate_on_zmp``) and rewards (:func:`reward_one`),
    operation for operation as the per-robot functions take them."""
    n, L = taub.shape[0], xb.shape[1]
    angles_block(xb, n, v)
    cx, cy = com[0], com[1]
    for l in range(L):
        zmp[l] = taub[0, l] / ry0[l]
        cx[l] = 0.0
        cy[l] = 0.0
    for j in range(n):
        b = ch.moments[j]
        for l in range(L):
            cx[l] += b * v[COS, j, l]
            cy[l] += b * v[SIN, j, l]
    for l in range(L):
        cx[l] = cx[l] / ch.total_mass
        cy[l] = cy[l] / ch.total_mass
        standing = cx[l] >= -td.heel and cx[l] <= td.toe
        for j in range(n):
            q, w = xb[j, l], xb[n + j, l]
            standing = standing and q >= td.low[j] and q <= td.high[j]
            standing = standing and w >= -td.max_velocity and w <= td.max_velocity
        z = zmp[l]
        off_foot = td.terminate_on_zmp and not (z >= -td.heel and z <= td.toe)
        fell[l] = fell[l] or not standing or off_foot
    angle, second, third, effort = acc[0], acc[1], acc[2], acc[3]
    for l in range(L):
        angle[l] = 0.0
        second[l] = 0.0  # linear: the torque term; exp: the speed term
        third[l] = 1.0 if not fell[l] else 0.0  # linear: recovered so far; exp: unused
        effort[l] = 0.0  # exp: the squared torque term
    for j in range(n):
        target, limit = td.target_q[j], td.torque_limits[j]
        for l in range(L):
            e = xb[j, l] - target
            angle[l] += e * e
            if td.linear:
                if not abs(e) <= td.tolerance:
                    third[l] = 0.0
                second[l] += abs(taub[j, l] / limit)
            else:
                f = taub[j, l] / limit
                second[l] += xb[n + j, l] * xb[n + j, l]
                effort[l] += f * f
    for l in range(L):
        if td.linear:
            reward[l] = td.w_angle * -angle[l] + td.w_torque * -second[l] + td.w_recovery * third[l]
        else:
            shaping = exp(-(td.w_angle * angle[l] + td.w_velocity * second[l] + td.w_torque * effort[l]))
            reward[l] = td.w_alive * (0.0 if fell[l] else 1.0) + (1.0 - td.w_alive) * shaping


@njit(**JIT)
def env_step_serial(
    ch, td, X, TAU, FX, FT, fell_before, h, substeps, push, out, reward, terminated, zmp, com
):
    """One env step of every robot: ``substeps`` RK4 steps of ``h`` under torques TAU (B, n),
    with a push force FX (B,) (N) at the push point for the step's first FT (B,) seconds
    (0 outside a push the controller acts in).

    Writes the new states ``out`` (B, 2n), ``reward`` (B,), ``terminated`` (B,) (a fall,
    a fall during the push in ``fell_before``, or with ``terminate_on_zmp`` the ZMP off
    the foot), ``zmp`` (B,) of the step's torque at its start state and ``com`` (B, 2).

    With ``push`` True it simulates each robot's push instead (the same kernel, so a reset
    compiles nothing a step does not): the force FX held for FT seconds, in RK4 steps of
    ``h`` and one shorter last step, a robot that falls stopping at its first fallen state
    (``terminated``: fell; ``substeps`` and ``fell_before`` unused).

    The robots go through in blocks of at most :data:`~posture_gym.kernels.blocks.LANES`
    lanes, in this function itself, and its two block helpers (``_advance_block``,
    ``_outcome_block``) are inlined (``inline="always"``), because numba re-optimises
    every compiled callee inside each caller: a level of ordinary calls cost its whole
    tree again (a thin wrapper around this loop cost 3 s of a 19 s build; see
    :mod:`posture_gym.kernels.options`).
    """
    n, hi = TAU.shape[1], X.shape[0]
    blocks = max(1, (hi + LANES - 1) // LANES)
    width = max(1, (hi + blocks - 1) // blocks)  # equal blocks: a batch of one is a block of one
    v, chol, acc, stage = block_work(n, width)
    xb, taub = np.empty((2 * n, width)), np.empty((n, width))
    row = np.empty((VEC_ROWS, n))
    work = (
        v,
        chol,
        acc,
        stage,
        np.empty(width),
        np.empty(width),
        np.zeros(width),
        np.empty(width),
        np.empty(2 * n),
        row,
    )
    n1, n_all = np.empty(width, np.int64), np.empty(width, np.int64)
    schedule = (n1, n_all, np.empty(width), np.empty(width), np.empty(width), np.empty(width))
    ry0 = np.empty(width)
    fb, acc4, comb = np.empty(width, np.bool_), np.empty((4, width)), np.empty((2, width))
    rb, zb = np.empty(width), np.empty(width)
    for start in range(0, hi, width):
        count = min(width, hi - start)
        for l in range(width):  # lanes past the batch's end repeat the block's first robot
            i = start + l if l < count else start
            for j in range(2 * n):
                xb[j, l] = X[i, j]
            for j in range(n):
                taub[j, l] = TAU[i, j]
        _schedule(FT, FX, start, count, h, substeps, push, *schedule)
        _advance_block(ch, td, xb, taub, schedule, push, count, work, ry0)
        for l in range(width):
            fb[l] = fell_before[start + l] and not push if l < count else False
        _outcome_block(ch, td, xb, taub, ry0, fb, v, acc4, comb, rb, zb)
        for l in range(count):
            i = start + l
            for j in range(2 * n):
                out[i, j] = xb[j, l]
            zmp[i], com[i, 0], com[i, 1] = zb[l], comb[0, l], comb[1, l]
            terminated[i], reward[i] = fb[l], rb[l]


@njit(**JIT)
def env_step_fields(
    ch, td, X, TAU, FX, FT, fell_before, h, substeps, push, out, reward, terminated, zmp, com
):
    """:func:`env_step_serial` of one robot (not a push), for the single env, with the
    chain's and the task's data as plain tuples (``tuple(chain_data)``,
    ``tuple(task_data)``): numba unboxes a tuple in a third of the time of a namedtuple (a
    call 6.8 against 8.0 us).

    It runs the per-robot functions, which the block's lanes equal operation for operation
    (``tests/test_batch_major.py``): a block of one paid two dozen work arrays and loops of
    one lane (5.2 against 3.4 us a step). A batch or a push is
    :func:`env_step_serial`'s (the single env pushes through it): here it would compile
    that kernel's tree a second time."""
    if X.shape[0] != 1 or push:
        raise ValueError("env_step_fields steps one robot without a push; use env_step_serial")
    chain, task = ChainData(*ch), TaskData(*td)
    x, tau, n = X[0], TAU[0], TAU.shape[1]
    stage, v, mats = np.empty((5, 2 * n)), np.empty((VEC_ROWS, n)), np.empty((MAT_COUNT, n, n))
    ry = pushed_step_one(chain, x, tau, FX[0], FT[0], h, substeps, out[0], stage, v, mats)
    standing = standing_one(chain, task, out[0], v)
    com[0, 0], com[0, 1] = com_one(chain, v)
    z = tau[0] / ry
    off_foot = task.terminate_on_zmp and not (z >= -task.heel and z <= task.toe)
    fell = fell_before[0] or not standing or off_foot
    zmp[0], terminated[0] = z, fell
    reward[0] = reward_one(task, out[0], tau, not fell)


@njit(parallel=True, **JIT)
def env_step_parallel(
    ch, td, X, TAU, FX, FT, fell_before, h, substeps, push, out, reward, terminated, zmp, com
):
    """:func:`env_step_serial` split over threads."""
    B = X.shape[0]
    blocks = (B + LANES - 1) // LANES
    chunks = min(blocks, PARALLEL_CHUNKS)
    for c in prange(chunks):  # whole blocks of lanes per chunk
        lo, hi = c * blocks // chunks * LANES, min(B, (c + 1) * blocks // chunks * LANES)
        env_step_serial(
            ch, td, X[lo:hi], TAU[lo:hi], FX[lo:hi], FT[lo:hi], fell_before[lo:hi], h, substeps, push,
            out[lo:hi], reward[lo:hi], terminated[lo:hi], zmp[lo:hi], com[lo:hi],
        )  # fmt: skip


@njit(**JIT)
def standing_batch(ch, td, X, out):
    """:func:`standing_one` of every state X (B, 2n) into ``out`` (B,)."""
    n = X.shape[1] // 2
    v = np.empty((VEC_ROWS, n))
    for i in range(X.shape[0]):
        out[i] = standing_one(ch, td, X[i], v)
