"""What a non-Python FMI host (a C or C++ master) needs so the FMU's embedded interpreter starts.

pythonfmu's binary does not link libpython: a Python host has it loaded already, a C host must
preload it, and the interpreter must find the standard library and numpy/scipy.
"""
from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path


def libpython() -> Path:
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    names = [sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")]
    for name in names:
        if name and (libdir / name).exists() and not name.endswith(".a"):
            return libdir / name
    raise FileNotFoundError(
        f"no shared libpython next to {sys.executable}: this interpreter was built without "
        "--enable-shared, so a C host cannot load it; use a Python built with a shared library")


def host_environment() -> dict:
    paths = []
    for key in ("purelib", "platlib"):
        p = sysconfig.get_paths()[key]
        if p not in paths:
            paths.append(p)
    return {"LD_PRELOAD": str(libpython()), "PYTHONHOME": sys.base_prefix,
            "PYTHONPATH": os.pathsep.join(paths)}


def shell_lines() -> str:
    return "\n".join(f"export {k}={v}" for k, v in host_environment().items())
