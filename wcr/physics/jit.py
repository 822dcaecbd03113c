"""Compilation of the model and its solver: ahead of time into an extension module (by the FMU's
build), or by Numba in the process (cached on disk), where Numba is installed.

The equation functions of model.py stay ordinary Python functions (the Python path and the tests
call them as they are); :func:`jitable` only marks them so that compiled code can call them too.
The solver's inner functions are marked the same way (:func:`helper`), and its entry points
(:func:`kernel`, with the signature they are compiled to) are what :func:`compiled` hands out:

* from an extension module compiled ahead of time (``numba.pycc``, for a generic CPU of the
  build's architecture, the build's Python ABI): the FMU carries it, so a machine that never ran
  this build does not compile anything, and Numba is not even imported (it costs 0.3-0.6 s and
  about 50 MB);
* else compiled by Numba now, cached on disk (13-20 s once per machine and source, then about
  0.5 s to load), with a note in :data:`NOTES` when an extension was shipped but does not fit;
* else None: without Numba (``WCR_NO_NUMBA=1``, or a platform without Numba wheels) everything
  still runs, on SciPy's Radau and the Python right-hand side, several times slower.

Both compiled forms are the same machine code up to the CPU it is tuned for, with IEEE arithmetic
(no fast-math reassociation, no contraction into fused multiply-adds), so they give the same
numbers bit for bit (a test checks it on the paper's cases).
"""
from __future__ import annotations

import hashlib
import importlib
import os
import sys
import types
import warnings
from pathlib import Path

#: Options of every compiled function of the solver: division by zero gives inf or nan, as in
#: NumPy, instead of raising (the solver checks finiteness itself).
OPTIONS = {"error_model": "numpy"}

#: What loading the compiled code had to say (an extension that does not fit, no Numba): the FMU
#: logs these.
NOTES: list = []

#: Where Numba caches what it compiles (None: Numba's own choice). The FMU's code cache sets it to
#: a folder it verified as private (wcr/fmi/code_cache.py).
CACHE_DIR = None

_marked: list = []             # (function, options) marked jitable, registered when Numba loads
_numba = None                  # the numba module once loaded, False if it cannot be
_compiled: dict = {}           # module name -> namespace of its compiled entry points (or None)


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
        except ImportError:
            _numba = False
        else:
            for function, options in _marked:
                _register(function, options)
            _numba = numba
    return _numba or None


def jitable(function, **options):
    """``function`` unchanged, marked so that compiled code can call it."""
    _marked.append((function, options))
    if _numba:                 # Numba is loaded already: register now
        _register(function, options)
    return function


def _register(function, options):
    from numba.extending import register_jitable
    if options:
        register_jitable(**options)(function)
    else:
        register_jitable(function)


def helper(function):
    """An inner function of compiled code (jitable with :data:`OPTIONS`)."""
    return jitable(function, **OPTIONS)


def kernel(signature: str):
    """Marks an entry point of compiled code; ``signature`` (Numba's notation, arrays C-contiguous)
    is the one it is compiled to ahead of time. The function itself stays plain Python: use the
    compiled form from :func:`compiled`."""
    def mark(function):
        function.signature = signature
        return function
    return mark


def compiled(module: str, functions: dict, extension: str):
    """The entry points ``functions`` (name -> function marked by :func:`kernel`) of ``module``
    compiled, as a namespace whose ``origin`` says how: from the extension module ``extension``
    (a sibling of ``module``) if it can be imported, else by Numba, else None."""
    if module not in _compiled:
        _compiled[module] = _compile(module, functions, extension)
    return _compiled[module]


def _compile(module, functions, extension):
    if os.environ.get("WCR_NO_NUMBA"):
        return None
    name = f"{module.rpartition('.')[0]}.{extension}"
    problem = None
    try:
        loaded = importlib.import_module(name)
        return types.SimpleNamespace(origin=f"compiled ahead of time ({loaded.__name__})",
                                     **{n: getattr(loaded, n) for n in functions})
    except ModuleNotFoundError as error:
        if error.name != name:            # the extension exists but needs what is missing
            problem = f"the model compiled ahead of time cannot be loaded ({error})"
    except (ImportError, OSError, AttributeError) as error:
        problem = f"the model compiled ahead of time cannot be used here ({error})"
    numba = _load()
    if problem:
        NOTES.append(problem + (": compiling it for this machine instead (13-20 s, once; then "
                                "cached)" if numba else ": Numba is not installed, so it runs on "
                                "SciPy's Radau, several times slower"))
    if numba is None:
        return None
    from numba.core import config
    previous = config.CACHE_DIR
    config.CACHE_DIR = str(CACHE_DIR or _cache_for_sources(module))
    try:
        kernels = {n: numba.njit(cache=True, **OPTIONS)(f) for n, f in functions.items()}
    finally:
        config.CACHE_DIR = previous
    return types.SimpleNamespace(origin="compiled by Numba", **kernels)


def _cache_for_sources(module: str) -> str:
    """A cache folder for the package of ``module`` named by a digest of all its sources: Numba
    checks only the time stamp of the file that defines a compiled entry point, not of the
    functions it calls in other files (an edit of model.py would load stale machine code)."""
    root = Path(sys.modules[module.split(".")[0]].__file__).parent
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return str(root / "__pycache__" / f"numba-{digest.hexdigest()[:12]}")


def compile_ahead_of_time(functions: dict, module_name: str, out_dir) -> str:
    """Compile ``functions`` (marked by :func:`kernel`) into the extension module ``module_name``
    in ``out_dir`` with numba.pycc, for a generic CPU of this architecture and this Python's ABI;
    returns the file's path. Needs Numba and a C compiler."""
    if _load() is None:
        raise RuntimeError("compiling ahead of time needs Numba")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")             # numba.pycc is pending deprecation
        import numba.pycc.compiler as pycc_compiler
        from numba.pycc import CC

        class Flags(pycc_compiler.Flags):           # pycc compiles with Python's error model
            def __init__(self, *args, **kwargs):
                super().__init__(*args, **kwargs)
                for key, value in OPTIONS.items():
                    setattr(self, key, value)

        pycc_compiler.Flags = Flags
        cc = CC(module_name)
        cc.output_dir = str(out_dir)
        cc.verbose = False
        for name, function in functions.items():
            cc.export(name, function.signature)(function)
        cc.compile()
    found = sorted(Path(out_dir).glob(f"{module_name}.*"))
    if not found:
        raise RuntimeError(f"numba.pycc wrote no {module_name} into {out_dir}")
    return str(found[0])
