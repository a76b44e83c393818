"""Q-bit populations as arrays (Han & Kim's quantum-inspired representation).

A Q-bit is ``(alpha, beta)`` with ``alpha^2 + beta^2 = 1``; observing it gives 1 with
probability ``beta^2``. A population of Q-bit individuals is one array of shape
``(..., m, 2)`` (``[..., 0]`` alpha, ``[..., 1]`` beta); every operation here works on
the whole array at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

QBits = NDArray[np.float64]
Bits = NDArray[np.bool_]


def init_qbits(shape: tuple[int, ...]) -> QBits:
    """Q-bits of the given leading shape ``(..., m)``, all at ``(1/sqrt2, 1/sqrt2)``."""
    return np.full((*shape, 2), 1.0 / np.sqrt(2.0))


def observe(qbits: QBits, k: int, rng: np.random.Generator) -> Bits:
    """Observe every Q-bit individual ``k`` times: bits of shape ``(..., k, m)``.

    ``bit = 1`` where ``U[0, 1) < beta^2``.
    """
    lead, m = qbits.shape[:-2], qbits.shape[-2]
    prob_one = qbits[..., 1] ** 2
    u = rng.random((*lead, k, m))
    return u < prob_one[..., None, :]


def rotation_angles(observed: Bits, reference: Bits, dtheta: float) -> NDArray[np.float64]:
    """Han & Kim's lookup, simplified: ``+dtheta`` where x=0, b=1; ``-dtheta`` where x=1, b=0.

    Apply only where the observation is worse than the reference (mask it yourself).
    """
    x, b = np.asarray(observed, dtype=bool), np.asarray(reference, dtype=bool)
    return dtheta * ((b & ~x).astype(np.float64) - (x & ~b).astype(np.float64))


ISOLATION_TABLE = (
    # x, b, f(x) not worse than f(b)  ->  rotation (in units of dtheta, before the quadrant sign)
    (0, 0, False, 0),
    (0, 0, True, 0),
    (0, 1, False, +1),
    (0, 1, True, 0),
    (1, 0, False, -1),
    (1, 0, True, 0),
    (1, 1, False, 0),
    (1, 1, True, 0),
)
"""The lookup of ``MQEA(variant="isolation")``, Han & Kim's 2002 table as their knapsack
experiments used it: only ``x=0, b=1`` and ``x=1, b=0`` with ``f(x)`` worse than
``f(b)`` rotate, by ``+dtheta`` and ``-dtheta``. ``b`` is the individual's own personal
best and ``f`` its own scalarisation (:mod:`optimizers.isolation`); the isolation lies in
the reference, not in the table."""


def table_angles(
    observed: Bits, reference: Bits, better: ArrayLike, dtheta: float, table: tuple = ISOLATION_TABLE
) -> NDArray[np.float64]:
    """Rotation angles from a lookup table of ``(x, b, x_not_worse, units)`` rows, for
    observations ``(..., m)``, references ``(..., m)`` and ``better`` (x not worse than
    b) broadcast to ``(...)``."""
    units = np.zeros(8)
    for x, b, up, u in table:
        units[4 * x + 2 * b + int(up)] = u
    x, b = np.asarray(observed, dtype=bool), np.asarray(reference, dtype=bool)
    up = np.broadcast_to(np.asarray(better, dtype=bool)[..., None], x.shape)
    return dtheta * units[4 * x + 2 * b + up]


def rotate(qbits: QBits, theta: ArrayLike) -> QBits:
    """Rotation gate by ``d = sign(alpha * beta) * theta`` (``sign(0) = +1``).

    The sign makes a positive ``theta`` move probability toward 1 in any quadrant; a
    rotation that would pass certainty (alpha or beta through 0) overshoots into the next
    quadrant, where the next rotation's sign turns it back. Small angles (the sources use
    0.001-0.05 pi) keep that to one step's worth.
    """
    alpha, beta = qbits[..., 0], qbits[..., 1]
    d = np.where(alpha * beta < 0, -1.0, 1.0) * np.asarray(theta)
    c, s = np.cos(d), np.sin(d)
    return np.stack([alpha * c - beta * s, alpha * s + beta * c], axis=-1)


def h_epsilon(qbits: QBits, epsilon: float = 0.01) -> QBits:
    """H-epsilon gate: keep every probability within ``[epsilon, 1 - epsilon]``.

    A Q-bit with ``alpha^2 <= eps`` (and so ``beta^2 >= 1 - eps``) is set to
    ``(sqrt eps, sqrt(1 - eps))``; one with ``beta^2 <= eps`` to ``(sqrt(1 - eps), sqrt eps)``.
    """
    if not 0.0 < epsilon < 0.5:
        raise ValueError(f"epsilon must lie in (0, 0.5), got {epsilon}")
    out = qbits.copy()
    a2, b2 = qbits[..., 0] ** 2, qbits[..., 1] ** 2
    lo, hi = np.sqrt(epsilon), np.sqrt(1.0 - epsilon)
    near_one = (a2 <= epsilon) & (b2 >= 1.0 - epsilon)
    near_zero = (a2 >= 1.0 - epsilon) & (b2 <= epsilon)
    out[near_one] = (lo, hi)
    out[near_zero] = (hi, lo)
    return out


def gray_to_binary(bits: Bits) -> Bits:
    """Gray code to plain binary along the last axis (most significant bit first)."""
    return np.bitwise_xor.accumulate(np.asarray(bits, dtype=bool), axis=-1)


def decode(
    bits: Bits, lower: ArrayLike, upper: ArrayLike, n_bits: int, gray: bool = False
) -> NDArray[np.float64]:
    """Real variables from bit strings ``(..., n_var * n_bits)``, MSB first.

    ``v = L + k (U - L) / (2^n_bits - 1)`` with ``k`` the unsigned integer of each
    variable's ``n_bits`` bits (Gray-decoded first with ``gray=True``).
    """
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    n_var = lower.size
    if bits.shape[-1] != n_var * n_bits:
        raise ValueError(f"expected {n_var} x {n_bits} = {n_var * n_bits} bits, got {bits.shape[-1]}")
    per_var = np.asarray(bits, dtype=bool).reshape(*bits.shape[:-1], n_var, n_bits)
    if gray:
        per_var = gray_to_binary(per_var)
    place = 2.0 ** np.arange(n_bits - 1, -1, -1)
    k = per_var @ place
    return lower + k * (upper - lower) / (2.0**n_bits - 1.0)
