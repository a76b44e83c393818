"""The compile options every kernel shares, and when a kernel's helper is inlined.

numba compiles a compiled function that another calls on its own (typing, lowering, LLVM's
optimisation and code generation), then links its LLVM module into each caller's and
optimises it there again: every level of ordinary calls pays for the whole tree below it
once more. ``inline="always"`` skips that second pass, but types and lowers the helper's
body afresh inside the caller, and numba's typing of a function grows faster than its
size. Hence the rule the kernels follow:

- a small helper (a few loops: the angles, a Cholesky factor, a 4x4 product) is inlined;
- a wrapper whose body is a call or a loop of calls goes: its body moves into its caller
  (a thin wrapper around the env's block loop cost 3 s of a 19 s build);
- a large helper, or one that many kernels call (:func:`~posture_gym.kernels.dynamics.accelerations_one`,
  :func:`~posture_gym.kernels.blocks.rk4_block`, the block sweep's steps), is an ordinary
  call. Inlined, the per-robot dynamics cost the solver's parts 22.3 against 10.9 s to
  compile, and the block sweep's steps 15.5 against 11.7-13.0 s.

Measured with ``posture-gym compile --verbose --jobs 1`` on empty caches, against
reference commit 30f86a2 (``benchmarks/compile_times.py`` times the whole first use).
"""

JIT = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every kernel: cached on disk, IEEE semantics (x / 0 is inf, not an
exception), and the GIL released so threads can share the work."""
