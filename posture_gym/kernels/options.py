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
  compile, the block sweep's steps 15.5 against 11.7-13.0 s and the block linearisation's
  helpers 8.4 against 6.0 s.

A small helper that runs in a hot loop stays inlined even where a call would compile
faster: as calls, the block steps' four small helpers saved 5 s of a 57 s build and cost
the ILQR of 50 problems 12 % of its time (the Cholesky factor and solve run in every step
of every sweep).

Measured with ``posture-gym compile --verbose --jobs 1`` on empty caches, against commit
30f86a2 (the tries not kept against f8aaa6b); ``benchmarks/compile_times.py`` times the
whole first use, ``benchmarks/batch_major.py`` the kernels' speed.
"""

JIT = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every kernel: cached on disk, IEEE semantics (x / 0 is inf, not an
exception), and the GIL released so threads can share the work."""
