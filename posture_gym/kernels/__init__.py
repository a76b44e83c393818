"""Compiled (numba) kernels: the one implementation of every formula of the robot.

* :mod:`posture_gym.kernels.dynamics`: the planar chain's mass matrix, bias forces,
  forward and inverse dynamics with exact derivatives, impulse map, kinematics,
  centre of mass, zero-moment point and energy, for any number of links;
* :mod:`posture_gym.kernels.integrators`: semi-implicit Euler and RK4 steps with
  their exact Jacobians;
* :mod:`posture_gym.kernels.task`: the balance task's env step (integration, fall
  test, reward, ZMP) and the push simulation, shared by the single and the vector env.

Every public kernel works on a batch ``(B, ...)`` of robots and writes into output
arrays the caller allocates; :class:`posture_gym.model.PlanarChain` is the friendly,
validated, shape-flexible front end. Kernels are compiled with ``cache=True``, so a
fresh install pays the compilation once (see docs/benchmarks.md); ``NUMBA_CACHE_DIR`` moves the
cache when the package directory is read-only. A change to any kernel source drops the
cached kernels at the next import (:mod:`posture_gym.kernels.cache_guard`: numba checks a
kernel against its own file only, not the helpers it inlines from others). The first
compilation of a process prints one line that says so
(:mod:`posture_gym.kernels.compile_log`); ``posture-gym compile`` compiles every kernel
ahead of use. They compile without LLVM's Loop Strength Reduction, which cost a fifth of
their compile time for no speed (:mod:`posture_gym.kernels.codegen`).
"""

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from posture_gym.kernels import cache_guard, codegen, compile_log  # noqa: F401 (listen from the first import)

cache_guard.guard()  # before any kernel loads from the disk cache: none built from other sources


def kernel_array(a: ArrayLike, dtype: DTypeLike = np.float64) -> np.ndarray:
    """``a`` as every kernel takes its arrays: C-contiguous, of ``dtype`` and writable.

    Numba compiles a kernel once per argument type, and read-only is part of an array's
    type, so a read-only view (``np.broadcast_to``, a frozen model attribute) passed
    where a writable array was passed before compiles the whole kernel again, and caches
    that copy too. A read-only ``a`` is copied (small arrays: the constants, the inputs);
    a writable contiguous one is returned as it is, so output arrays stay the caller's.
    """
    out = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()
