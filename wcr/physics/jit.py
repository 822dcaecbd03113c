"""Compilation of the model and its solver with Numba, where Numba is installed.

The equation functions of model.py stay ordinary Python functions (the Python path and the tests
call them as they are); :func:`jitable` only marks them so that compiled code can call them too.
:func:`kernel` compiles a function to machine code, cached on disk next to its source (so a new
process loads it instead of compiling again; see ``docs/performance.md``).

Numba is imported only when something is compiled (radau.py is imported by the compiled solver
when it is first made), so code that never integrates (the controller FMUs, the command line's
help) does not pay its import (0.3-0.6 s, about 50 MB).

Without Numba (``WCR_NO_NUMBA=1``, or a platform without Numba wheels) everything still runs,
on SciPy's Radau and the Python right-hand side, several times slower.
"""
from __future__ import annotations

import os

_marked: list = []             # functions marked jitable, registered with Numba when it is loaded
_numba = None                  # the numba module once loaded, False if it cannot be


def available() -> bool:
    """True if Numba can be used (importing it on the first call)."""
    return _load() is not None


def _load():
    global _numba
    if _numba is None:
        try:
            if os.environ.get("WCR_NO_NUMBA"):
                raise ImportError("disabled by WCR_NO_NUMBA")
            import numba
            from numba.extending import register_jitable
        except ImportError:
            _numba = False
        else:
            for function in _marked:
                register_jitable(function)
            _numba = numba
    return _numba or None


def jitable(function):
    """``function`` unchanged, marked so that compiled kernels can call it."""
    _marked.append(function)
    if _numba:                 # Numba is loaded already: register now
        from numba.extending import register_jitable
        register_jitable(function)
    return function


def kernel(function):
    """``function`` compiled (nopython, IEEE arithmetic: no fast-math reassociation, so the mirror
    symmetry of the equations survives bit for bit), or unchanged without Numba.

    The GIL is kept: the calls last microseconds, and threads do not make FMU calls scale anyway."""
    numba = _load()
    if numba is None:
        return function
    return numba.njit(cache=True, error_model="numpy")(function)
