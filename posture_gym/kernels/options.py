"""The compile options every kernel shares."""

JIT = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every kernel: cached on disk, IEEE semantics (x / 0 is inf, not an
exception), and the GIL released so threads can share the work."""
