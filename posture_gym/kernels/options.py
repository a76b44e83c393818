"""The compile options every kernel shares, and how a kernel's helpers are chosen to be
inlined or called.

numba compiles a compiled function that another calls on its own (typing, lowering, LLVM's
optimisation and code generation), then links its LLVM module into each caller's and
optimises it there again: every level of ordinary calls pays for the whole tree below it
once more. ``inline="always"`` skips that second pass, but types and lowers the helper's
body afresh inside the caller, and numba's typing of a function grows faster than its
size. Neither is cheaper in general, and a call costs time at run time where the work
between calls is small, so each choice below was measured, compile time and speed:

- Inlined for speed, although calls would compile faster: the per-robot dynamics
  (:func:`~posture_gym.kernels.dynamics.accelerations_one`,
  :func:`~posture_gym.kernels.dynamics.derivatives_one` and their pieces), called once per
  robot and substep. As calls the solver's parts compiled in 10.9 against 22.3 s, but a
  population's objectives took 1.2x (1.5x with 4 substeps) and a 200-robot RK4 step 1.9x
  the time. Likewise the block Cholesky factor and solve, which run in every step of every
  sweep: as calls (with the block angles and mass matrix) 5 s of a 57 s build saved, the
  ILQR of 50 problems 1.12x slower.
- Inlined because it compiles faster: the env step's two block helpers, with the block
  loop itself moved into :func:`~posture_gym.kernels.task.env_step_serial` (a thin wrapper
  level around it cost 3 s of a 19 s build): the env path 16.5 against 22.7 s.
- Ordinary calls because inlined they compiled slower: the block sweep's steps
  (:mod:`posture_gym.kernels.riccati_blocks`; the sweep 15.5 against 11.7-13.0 s) and the
  block linearisation's two helpers (8.4 against 6.0 s), and the block steps that several
  kernels call (:func:`~posture_gym.kernels.blocks.rk4_block` and its kin).

Measured with ``posture-gym compile --verbose --jobs 1`` on empty caches against commits
30f86a2 and f8aaa6b, the speed with ``benchmarks/batch_major.py`` and per-robot timings
(``benchmarks/compile_times.py`` times the whole first use). Other thin wrappers remain
(``forward_dynamics_batch`` around its range kernel, for one), not measured yet.
"""

JIT = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every kernel: cached on disk, IEEE semantics (x / 0 is inf, not an
exception), and the GIL released so threads can share the work."""
