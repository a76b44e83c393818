"""The planar chain's dynamics, kinematics and their exact derivatives, compiled.

A chain of ``n`` massless links with point masses, on a pinned ankle at the origin.
``q1`` is the first link's absolute angle from +x (counter-clockwise), ``q2..qn`` are
relative joint angles, so link ``j``'s absolute angle is ``phi_j = q1 + ... + qj``
(``phi = S q`` with ``S`` the lower-triangular ones, ``q = T phi`` with ``T = S^-1``).
Point mass ``i`` sits at ``sum_j levers[i, j] e(phi_j)``, ``e(a) = (cos a, sin a)``.

In absolute angles the equations of motion are short; with ``C = levers' diag(m) levers``
and ``b = levers' m``::

    M_abs[j, k] = C[j, k] cos(phi_j - phi_k)
    h_abs[j]    = sum_k C[j, k] sin(phi_j - phi_k) phi'_k^2 + g b_j cos(phi_j)
    M_abs phi'' + h_abs = T' tau + Q,   Q_j = s_j (-sin(phi_j) F_x + cos(phi_j) F_y)

where ``s_j`` is link ``j``'s lever to the push point (its length up to the pushed
link, 0 beyond) and ``F`` the external force there. Joint space follows with
``M = S' M_abs S`` and ``bias = S' h_abs`` (MuJoCo's ``qfrc_bias`` sign:
``M ddq + bias = tau + J' F``). The ground's vertical reaction on the (massless) foot
is ``R_y = g m_total + sum_j b_j (cos(phi_j) phi''_j - sin(phi_j) phi'_j^2) - F_y``
and the zero-moment point is ``x_zmp = tau_1 / R_y`` (the foot's moment balance
about the ankle).

Every ``*_batch`` kernel takes arrays with a leading batch axis and writes into the
output arrays it is given; the ``_one`` functions are the per-robot bodies, reused
by the integrators and the task kernels.
"""

from __future__ import annotations

from collections import namedtuple
from math import sqrt

import numpy as np
from numba import njit

from posture_gym.kernels import kernel_array
from posture_gym.kernels.elementary import sincos
from posture_gym.kernels.options import JIT

ChainData = namedtuple(
    "ChainData",
    ["inertia", "levers", "moments", "push_levers", "lengths", "gravity", "total_mass"],
)
"""The constants of a chain the kernels read: ``inertia`` ``C`` (n, n), ``levers`` (n, n),
``moments`` ``b`` (n,), ``push_levers`` ``s`` (n,), ``lengths`` (n,), ``gravity`` and
``total_mass``. Built by :func:`chain_data`."""

# rows of the per-robot vector work array (VEC_ROWS, n)
PHI, DPHI, COS, SIN, W2, RHS, DDPHI, TMP, INVD = range(9)
VEC_ROWS = 9
# matrices of the per-robot matrix work array (MAT_COUNT, n, n)
CHOL, MABS, DABS, INV, Y, G = range(6)
MAT_COUNT = 6


def chain_data(
    masses: np.ndarray,
    lengths: np.ndarray,
    com_fractions: np.ndarray,
    push_link: int,
    gravity: float,
) -> ChainData:
    """The kernels' constants of a chain (validated inputs assumed)."""
    n = len(masses)
    levers = np.tril(np.broadcast_to(lengths, (n, n)), k=-1).copy()
    levers[np.diag_indices(n)] = com_fractions * lengths
    push_levers = np.where(np.arange(n) <= push_link, lengths, 0.0)
    return ChainData(
        kernel_array(levers.T @ (masses[:, None] * levers)),
        kernel_array(levers),
        kernel_array(levers.T @ masses),
        kernel_array(push_levers),
        np.array(lengths, dtype=np.float64),  # a copy: the model freezes its own
        float(gravity),
        float(masses.sum()),
    )


# ----------------------------------------------------------------- building blocks
@njit(inline="always", **JIT)
def angles(q, dq, v):
    """Absolute angles and rates, their cosines, sines and squared rates into ``v``."""
    a = 0.0
    w = 0.0
    for j in range(q.shape[0]):
        a += q[j]
        w += dq[j]
        v[PHI, j] = a
        v[DPHI, j] = w
        v[SIN, j], v[COS, j] = sincos(a)
        v[W2, j] = w * w


@njit(inline="always", **JIT)
def mass_matrix_abs(ch, v, out):
    """``M_abs[j, k] = C[j, k] cos(phi_j - phi_k)`` from the angles in ``v``."""
    n = v.shape[1]
    c, s = v[COS], v[SIN]
    for j in range(n):
        for k in range(n):
            out[j, k] = ch.inertia[j, k] * (c[j] * c[k] + s[j] * s[k])


@njit(inline="always", **JIT)
def coupling_abs(ch, v, out):
    """``D[j, k] = C[j, k] sin(phi_j - phi_k)`` (antisymmetric) from the angles in ``v``."""
    n = v.shape[1]
    c, s = v[COS], v[SIN]
    for j in range(n):
        for k in range(n):
            out[j, k] = ch.inertia[j, k] * (s[j] * c[k] - c[j] * s[k])


@njit(inline="always", **JIT)
def bias_abs(ch, v, j):
    """``h_abs[j]``: centrifugal and gravity terms of link ``j``."""
    n = v.shape[1]
    c, s, w2 = v[COS], v[SIN], v[W2]
    h = 0.0
    for k in range(n):
        if k != j:
            h += ch.inertia[j, k] * (s[j] * c[k] - c[j] * s[k]) * w2[k]
    return h + ch.gravity * ch.moments[j] * c[j]


@njit(inline="always", **JIT)
def generalized_force_abs(ch, v, j, fx, fy):
    """``Q_j``: the push force's generalised force on absolute angle ``j``."""
    return ch.push_levers[j] * (-v[SIN, j] * fx + v[COS, j] * fy)


@njit(inline="always", **JIT)
def cholesky(a, inv_diag):
    """In-place Cholesky factor (lower triangle) of a symmetric positive definite matrix
    (only its lower triangle is read); the reciprocals of the factor's diagonal go to
    ``inv_diag``, so that solves multiply instead of divide."""
    n = a.shape[0]
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        d = sqrt(d)
        a[j, j] = d
        r = 1.0 / d
        inv_diag[j] = r
        for i in range(j + 1, n):
            x = a[i, j]
            for k in range(j):
                x -= a[i, k] * a[j, k]
            a[i, j] = x * r


@njit(inline="always", **JIT)
def cholesky_solve(chol, inv_diag, b):
    """Solve ``L L' x = b`` in place, ``L`` the lower triangle of ``chol``."""
    n = b.shape[0]
    for i in range(n):
        x = b[i]
        for k in range(i):
            x -= chol[i, k] * b[k]
        b[i] = x * inv_diag[i]
    for i in range(n - 1, -1, -1):
        x = b[i]
        for k in range(i + 1, n):
            x -= chol[k, i] * b[k]
        b[i] = x * inv_diag[i]


@njit(inline="always", **JIT)
def vertical_reaction(ch, v, fy):
    """``R_y``: the ground's vertical force on the foot, from ``phi''`` in ``v[DDPHI]``."""
    r = ch.gravity * ch.total_mass - fy
    for j in range(v.shape[1]):
        r += ch.moments[j] * (v[COS, j] * v[DDPHI, j] - v[SIN, j] * v[W2, j])
    return r


@njit(inline="always", **JIT)
def horizontal_reaction(ch, v, fx):
    """``R_x``: the ground's horizontal force on the foot (``sum_i m_i x_i'' - F_x``), from
    ``phi''`` in ``v[DDPHI]``."""
    r = -fx
    for j in range(v.shape[1]):
        r -= ch.moments[j] * (v[SIN, j] * v[DDPHI, j] + v[COS, j] * v[W2, j])
    return r


# ----------------------------------------------------------------- per-robot bodies
@njit(inline="always", **JIT)
def mass_and_rhs_abs(ch, v, tau, fx, fy, m_abs, rhs):
    """The lower triangle of ``M_abs`` and ``rhs = T' tau + Q - h_abs``.

    Row by row, with the row's sums in locals: the work rows share one buffer, so a
    store into it inside the inner loop would force every operand to be reloaded.
    """
    n = v.shape[1]
    c, s, w2 = v[COS], v[SIN], v[W2]
    for j in range(n):
        cj, sj = c[j], s[j]
        for k in range(j):
            m_abs[j, k] = ch.inertia[j, k] * (cj * c[k] + sj * s[k])
        m_abs[j, j] = ch.inertia[j, j]
    for j in range(n):
        cj, sj = c[j], s[j]
        h = 0.0
        for k in range(n):
            h += ch.inertia[j, k] * (sj * c[k] - cj * s[k]) * w2[k]  # zero for k == j
        t = tau[j] - tau[j + 1] if j + 1 < n else tau[j]
        rhs[j] = t - h - ch.gravity * ch.moments[j] * cj + ch.push_levers[j] * (-sj * fx + cj * fy)


@njit(inline="always", **JIT)
def accelerations_one(ch, q, dq, tau, fx, fy, ddq, v, mats):
    """Joint accelerations into ``ddq``; returns the vertical ground reaction ``R_y``.

    Leaves the angles in ``v``, ``phi''`` in ``v[DDPHI]`` and the Cholesky factor of
    ``M_abs`` in ``mats[CHOL]`` (reciprocal diagonal in ``v[INVD]``).
    """
    n = q.shape[0]
    angles(q, dq, v)
    chol = mats[CHOL]
    rhs = v[DDPHI]
    mass_and_rhs_abs(ch, v, tau, fx, fy, chol, rhs)
    cholesky(chol, v[INVD])
    cholesky_solve(chol, v[INVD], rhs)
    prev = 0.0
    for j in range(n):
        ddq[j] = rhs[j] - prev
        prev = rhs[j]
    return vertical_reaction(ch, v, fy)


@njit(inline="always", **JIT)
def reverse_cumsum_columns(a, out):
    """``out = a S``: ``out[:, c] = sum_{k >= c} a[:, k]``."""
    n = a.shape[1]
    for i in range(a.shape[0]):
        acc = 0.0
        for c in range(n - 1, -1, -1):
            acc += a[i, c]
            out[i, c] = acc


@njit(inline="always", **JIT)
def difference_rows(a, out, sign):
    """``out = sign * T a``: ``out[i] = sign * (a[i] - a[i - 1])``."""
    for i in range(a.shape[0] - 1, -1, -1):
        for c in range(a.shape[1]):
            out[i, c] = sign * (a[i, c] - a[i - 1, c] if i > 0 else a[i, c])


@njit(inline="always", **JIT)
def derivatives_one(ch, q, dq, tau, fx, fy, ddq, d_q, d_dq, d_tau, v, mats):
    """Accelerations and their exact Jacobians in ``q``, ``dq`` and ``tau``.

    Differentiating ``M_abs phi'' = rhs`` at fixed ``phi''`` gives
    ``d phi''/d phi = -(Y diag(phi'') + M_abs^-1 diag(d) - diag(w))`` and
    ``d phi''/d phi' = -2 Y diag(phi')`` with ``Y = M_abs^-1 D``, ``w = phi'^2`` and
    ``d = M_abs w - D phi'' - g b sin(phi) + s (cos(phi) F_x + sin(phi) F_y)``; joint
    space is ``T (.) S``, and ``d ddq / d tau = T M_abs^-1 T'``.
    """
    n = q.shape[0]
    ry = accelerations_one(ch, q, dq, tau, fx, fy, ddq, v, mats)
    m_abs, d_abs, inv, y, g = mats[MABS], mats[DABS], mats[INV], mats[Y], mats[G]
    mass_matrix_abs(ch, v, m_abs)
    coupling_abs(ch, v, d_abs)
    col = v[TMP]
    for c in range(n):  # M_abs^-1, column by column
        for i in range(n):
            col[i] = 1.0 if i == c else 0.0
        cholesky_solve(mats[CHOL], v[INVD], col)
        for i in range(n):
            inv[i, c] = col[i]
    for i in range(n):
        for c in range(n):
            acc = 0.0
            for k in range(n):
                acc += inv[i, k] * d_abs[k, c]
            y[i, c] = acc
    ddphi, w2, dphi = v[DDPHI], v[W2], v[DPHI]
    diag = v[RHS]
    for j in range(n):
        acc = -ch.gravity * ch.moments[j] * v[SIN, j]
        acc += ch.push_levers[j] * (v[COS, j] * fx + v[SIN, j] * fy)
        for k in range(n):
            acc += m_abs[j, k] * w2[k] - d_abs[j, k] * ddphi[k]
        diag[j] = acc
    # d ddq / d q = -T g_phi S
    for i in range(n):
        for j in range(n):
            g[i, j] = y[i, j] * ddphi[j] + inv[i, j] * diag[j] - (w2[i] if i == j else 0.0)
    reverse_cumsum_columns(g, m_abs)
    difference_rows(m_abs, d_q, -1.0)
    # d ddq / d dq = -T g_dphi S
    for i in range(n):
        for j in range(n):
            g[i, j] = 2.0 * y[i, j] * dphi[j]
    reverse_cumsum_columns(g, m_abs)
    difference_rows(m_abs, d_dq, -1.0)
    # d ddq / d tau = T M_abs^-1 T'
    difference_rows(inv, g, 1.0)
    for i in range(n):
        for c in range(n - 1, -1, -1):
            d_tau[i, c] = g[i, c] - g[i, c - 1] if c > 0 else g[i, c]
    return ry


@njit(**JIT)
def inverse_dynamics_one(ch, q, dq, ddq, fx, fy, tau, v, mats):
    """``tau = M ddq + bias - J' F`` into ``tau``; returns the vertical reaction ``R_y``."""
    n = q.shape[0]
    angles(q, dq, v)
    m_abs = mats[MABS]
    mass_matrix_abs(ch, v, m_abs)
    ddphi = v[DDPHI]
    acc = 0.0
    for j in range(n):
        acc += ddq[j]
        ddphi[j] = acc
    total = 0.0
    for j in range(n - 1, -1, -1):
        r = bias_abs(ch, v, j) - generalized_force_abs(ch, v, j, fx, fy)
        for k in range(n):
            r += m_abs[j, k] * ddphi[k]
        total += r
        tau[j] = total
    return vertical_reaction(ch, v, fy)


@njit(**JIT)
def impulse_one(ch, q, dq, px, py, out, v, mats):
    """``dq+ = dq + M^-1 J' p`` for an impulse ``p`` at the push point into ``out``."""
    n = q.shape[0]
    angles(q, dq, v)
    chol = mats[CHOL]
    mass_matrix_abs(ch, v, chol)
    cholesky(chol, v[INVD])
    jump = v[TMP]
    for j in range(n):
        jump[j] = generalized_force_abs(ch, v, j, px, py)
    cholesky_solve(chol, v[INVD], jump)
    prev = 0.0
    for j in range(n):
        out[j] = dq[j] + jump[j] - prev
        prev = jump[j]


@njit(inline="always", **JIT)
def com_one(ch, v):
    """The centre of mass ``sum_j b_j e(phi_j) / m_total`` from the angles in ``v``."""
    x, y = 0.0, 0.0
    for j in range(v.shape[1]):
        x += ch.moments[j] * v[COS, j]
        y += ch.moments[j] * v[SIN, j]
    return x / ch.total_mass, y / ch.total_mass


# ----------------------------------------------------------------- batched kernels
@njit(**JIT)
def _forward_dynamics_range(ch, q, dq, tau, force, ddq, ry, lo, hi):
    v = np.empty((VEC_ROWS, q.shape[1]))
    mats = np.empty((MAT_COUNT, q.shape[1], q.shape[1]))
    for i in range(lo, hi):
        ry[i] = accelerations_one(ch, q[i], dq[i], tau[i], force[i, 0], force[i, 1], ddq[i], v, mats)


@njit(**JIT)
def forward_dynamics_batch(ch, q, dq, tau, force, ddq, ry):
    """``ddq`` (B, n) and the vertical reaction ``ry`` (B,) of states, torques and forces."""
    _forward_dynamics_range(ch, q, dq, tau, force, ddq, ry, 0, q.shape[0])


@njit(**JIT)
def ground_reaction_range(ch, q, dq, tau, force, out, lo, hi):
    """The ground reaction ``(R_x, R_y)`` into ``out`` (B, 2) while ``tau`` acts at
    ``(q, dq)``, for rows ``lo:hi`` (a thread's share)."""
    v = np.empty((VEC_ROWS, q.shape[1]))
    mats = np.empty((MAT_COUNT, q.shape[1], q.shape[1]))
    ddq = np.empty(q.shape[1])
    for i in range(lo, hi):
        out[i, 1] = accelerations_one(ch, q[i], dq[i], tau[i], force[i, 0], force[i, 1], ddq, v, mats)
        out[i, 0] = horizontal_reaction(ch, v, force[i, 0])


@njit(**JIT)
def _derivatives_range(ch, q, dq, tau, force, ddq, d_q, d_dq, d_tau, lo, hi):
    v = np.empty((VEC_ROWS, q.shape[1]))
    mats = np.empty((MAT_COUNT, q.shape[1], q.shape[1]))
    for i in range(lo, hi):
        derivatives_one(
            ch, q[i], dq[i], tau[i], force[i, 0], force[i, 1], ddq[i], d_q[i], d_dq[i], d_tau[i], v, mats
        )


@njit(**JIT)
def derivatives_batch(ch, q, dq, tau, force, ddq, d_q, d_dq, d_tau):
    """Accelerations (B, n) and their Jacobians (B, n, n) in ``q``, ``dq`` and ``tau``."""
    _derivatives_range(ch, q, dq, tau, force, ddq, d_q, d_dq, d_tau, 0, q.shape[0])


@njit(**JIT)
def inverse_dynamics_batch(ch, q, dq, ddq, force, tau, ry):
    """``tau = M ddq + bias - J' F`` (B, n) and the vertical reaction ``ry`` (B,)."""
    v = np.empty((VEC_ROWS, q.shape[1]))
    mats = np.empty((MAT_COUNT, q.shape[1], q.shape[1]))
    for i in range(q.shape[0]):
        ry[i] = inverse_dynamics_one(ch, q[i], dq[i], ddq[i], force[i, 0], force[i, 1], tau[i], v, mats)


@njit(**JIT)
def mass_matrix_batch(ch, q, out):
    """Joint-space mass matrices ``M = S' M_abs S`` (B, n, n)."""
    n = q.shape[1]
    v = np.empty((VEC_ROWS, n))
    m_abs = np.empty((n, n))
    for i in range(q.shape[0]):
        angles(q[i], q[i], v)  # only the angles matter here
        mass_matrix_abs(ch, v, m_abs)
        for a in range(n - 1, -1, -1):  # out[a, b] = sum_{j >= a, k >= b} M_abs[j, k]
            for b in range(n - 1, -1, -1):
                x = m_abs[a, b]
                if a + 1 < n:
                    x += out[i, a + 1, b]
                if b + 1 < n:
                    x += out[i, a, b + 1]
                if a + 1 < n and b + 1 < n:
                    x -= out[i, a + 1, b + 1]
                out[i, a, b] = x


@njit(**JIT)
def bias_batch(ch, q, dq, out):
    """Coriolis, centrifugal and gravity torques ``bias = S' h_abs`` (B, n)."""
    n = q.shape[1]
    v = np.empty((VEC_ROWS, n))
    for i in range(q.shape[0]):
        angles(q[i], dq[i], v)
        total = 0.0
        for j in range(n - 1, -1, -1):
            total += bias_abs(ch, v, j)
            out[i, j] = total


@njit(**JIT)
def impulse_batch(ch, q, dq, impulse, out):
    """Velocities (B, n) just after impulses ``impulse`` (B, 2) at the push point."""
    v = np.empty((VEC_ROWS, q.shape[1]))
    mats = np.empty((MAT_COUNT, q.shape[1], q.shape[1]))
    for i in range(q.shape[0]):
        impulse_one(ch, q[i], dq[i], impulse[i, 0], impulse[i, 1], out[i], v, mats)


@njit(**JIT)
def energy_batch(ch, q, dq, out):
    """Kinetic plus potential energy (B,), the ankle at height 0."""
    n = q.shape[1]
    v = np.empty((VEC_ROWS, n))
    m_abs = np.empty((n, n))
    for i in range(q.shape[0]):
        angles(q[i], dq[i], v)
        mass_matrix_abs(ch, v, m_abs)
        e = 0.0
        for j in range(n):
            e += ch.gravity * ch.moments[j] * v[SIN, j]
            for k in range(n):
                e += 0.5 * v[DPHI, j] * m_abs[j, k] * v[DPHI, k]
        out[i] = e


@njit(**JIT)
def kinematics_batch(ch, q, joints, masses, com, push_point, push_jacobian):
    """Joint positions (B, n+1, 2), point masses (B, n, 2), centre of mass (B, 2), the
    push point (B, 2) and its Jacobian ``d p / d q`` (B, 2, n)."""
    n = q.shape[1]
    v = np.empty((VEC_ROWS, n))
    for i in range(q.shape[0]):
        angles(q[i], q[i], v)  # only the angles matter here
        joints[i, 0, 0] = 0.0
        joints[i, 0, 1] = 0.0
        push_point[i, 0] = 0.0
        push_point[i, 1] = 0.0
        for r in range(n):
            masses[i, r, 0] = 0.0
            masses[i, r, 1] = 0.0
        for j in range(n):
            c, s = v[COS, j], v[SIN, j]
            joints[i, j + 1, 0] = joints[i, j, 0] + ch.lengths[j] * c
            joints[i, j + 1, 1] = joints[i, j, 1] + ch.lengths[j] * s
            for r in range(n):
                masses[i, r, 0] += ch.levers[r, j] * c
                masses[i, r, 1] += ch.levers[r, j] * s
            push_point[i, 0] += ch.push_levers[j] * c
            push_point[i, 1] += ch.push_levers[j] * s
            push_jacobian[i, 0, j] = -ch.push_levers[j] * s
            push_jacobian[i, 1, j] = ch.push_levers[j] * c
        com[i, 0], com[i, 1] = com_one(ch, v)
        for j in range(n - 2, -1, -1):  # J S: absolute-angle columns summed from the tip
            push_jacobian[i, 0, j] += push_jacobian[i, 0, j + 1]
            push_jacobian[i, 1, j] += push_jacobian[i, 1, j + 1]
