"""Compilation of the model and its solver with Numba, where Numba is installed.

The equation functions of model.py stay ordinary Python functions (the Python path and the tests
call them as they are); :func:`jitable` only registers them so that compiled code can call them
too. :func:`kernel` compiles a function to machine code, cached on disk next to its source (so a
new process loads it instead of compiling again; see ``docs/performance.md``).

Without Numba (``WCR_NO_NUMBA=1``, or a platform without Numba wheels) everything still runs,
on SciPy's Radau and the Python right-hand side, several times slower.
"""
from __future__ import annotations

import os

try:
    if os.environ.get("WCR_NO_NUMBA"):
        raise ImportError("disabled by WCR_NO_NUMBA")
    import numba
    from numba.extending import register_jitable
except ImportError:                 # pragma: no cover - exercised with WCR_NO_NUMBA=1
    numba = None

AVAILABLE = numba is not None


def jitable(function):
    """``function`` unchanged, made callable from compiled kernels."""
    return register_jitable(function) if AVAILABLE else function


def kernel(function):
    """``function`` compiled (nopython, IEEE arithmetic: no fast-math reassociation, so the mirror
    symmetry of the equations survives bit for bit), or unchanged without Numba.

    The GIL is kept: the calls last microseconds, and threads do not make FMU calls scale anyway."""
    if not AVAILABLE:
        return function
    return numba.njit(cache=True, error_model="numpy")(function)
