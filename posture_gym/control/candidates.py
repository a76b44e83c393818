"""The line search's candidates: what the ILQR asks its dynamics to roll out, closed loop.

Candidate ``c`` follows problem ``src[c]`` with step length ``alpha[c]``::

    u_k = clip(U_k + alpha kff_k + K_k (x_k - X_k)),   x_{k+1} = f(x_k, u_k) - (1 - alpha) gap_k

from ``x0[src[c]]``, along the nominal ``X`` (P, N+1, n), ``U`` (P, N, m) with gains ``K``
(P, N, m, n) and ``kff`` (P, N, m), and the nominal's defects ``gaps`` (P, N, n; None for a
feasible nominal), under each problem's constant external force ``external_force`` (P, 2) at the push
point (None: none). A dynamics object may roll them out itself, compiled
(:meth:`~posture_gym.control.discretization.ModelDynamics.feedback_rollout`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class Candidates(NamedTuple):
    """A batch of closed-loop candidate rollouts (see the module docstring)."""

    x0: Array
    X: Array
    U: Array
    K: Array
    kff: Array
    alpha: Array
    src: NDArray[np.intp]
    gaps: Array | None
    external_force: Array | None = None
