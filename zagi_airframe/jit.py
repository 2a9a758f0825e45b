"""Compiled kernels: :func:`njit` is numba's ``njit(cache=True)`` when numba is installed, else
the function itself -- one implementation, compiled where numba is there.

The hot loops of the stack (the 6-DOF derivative and RK4, the aerodynamics, the filters' small
matrix algebra) are written once, as plain Python on floats, tuples and small numpy arrays, in the
subset numba compiles. ``ZAGI_JIT=0`` (or numba's own ``NUMBA_DISABLE_JIT=1``) runs them as the
Python they are, to step through them in a debugger or to check that both give the same numbers
(``tests/test_jit.py``).

The compiled code is cached next to the sources (``__pycache__``): the first run on a machine
compiles it (a few seconds, once: ``scripts/bench_sitl.py`` reports it), every later process
loads it.
"""

from __future__ import annotations

import os

__all__ = ["ENABLED", "cached", "njit"]

ENABLED = False
if os.environ.get("ZAGI_JIT", "1") != "0" and os.environ.get("NUMBA_DISABLE_JIT", "0") != "1":
    try:
        import numba as _numba
        ENABLED = True
    except ImportError:          # numba is a dependency; without it everything still runs, slower
        _numba = None


def njit(fn):
    """``numba.njit(cache=True, fastmath=False)`` of ``fn``, or ``fn`` without numba."""
    if not ENABLED:
        return fn
    return _numba.njit(cache=True)(fn)


def cached(fn) -> bool:
    """Whether numba's cache next to ``fn``'s module holds compiled kernels (the first run on a
    machine finds none)."""
    import sys
    from pathlib import Path
    module = sys.modules.get(getattr(fn, "__module__", ""), None)
    path = Path(getattr(module, "__file__", "") or "")
    return any((path.parent / "__pycache__").glob(f"{path.stem}.*.nbi"))
