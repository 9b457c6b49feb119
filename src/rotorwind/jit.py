"""numba's `njit` with the project's options, or the plain function where numba is missing.

The simulator's kernel (`vehicle/kernel.py`) and its loop (`flight/sim_loop.py`) are written
once as scalar Python that numba compiles; without numba the same functions run as Python
(slowly), so nothing depends on the compiler being there.
"""

from __future__ import annotations

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the fallback is the same code
    numba = None

# cache: compiled once per machine into __pycache__; error_model "numpy": IEEE division
# (inf/nan) instead of Python's ZeroDivisionError checks, which branch at every division
OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def jit(fn):
    """fn compiled by numba (cached on disk), or fn itself without numba."""
    return numba.njit(**OPTIONS)(fn) if numba is not None else fn
