"""How an FMU imports the copy of wcr it carries: from a per-user folder that outlives the FMU.

Masters unpack an FMU into a new temporary folder for every run (fmpy does, at each
simulate_fmu), and Numba keys its on-disk cache of compiled code by the source file's path. Imported
from the unpacked folder, the model would be compiled again in every new process (about 15 s).
So the FMU's slave script hands its package to :func:`import_core`, which copies it once to
``<cache>/fmu-code/<package>`` and imports it from there; the package's name carries a digest of
its content, so a folder of that name holds exactly that code (checked on every load). The cache is
``$WCR_CACHE_DIR``, else ``$XDG_CACHE_HOME/wcr``, else ``~/.cache/wcr``; deleting it is safe.
Where it cannot be written, the package is imported from the FMU's folder as it is.

This module uses the standard library only: the slave script loads it by path, before the
package itself can be imported.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

DIGEST_LENGTH = 10


def content_digest(package_dir: Path, files=None) -> str:
    """Hex digest of a package's Python sources (relative paths and bytes; ``files``, or all of
    them), as in an FMU's private package name."""
    package_dir = Path(package_dir)
    if files is None:
        files = [p for p in package_dir.rglob("*.py") if "__pycache__" not in p.parts]
    digest = hashlib.sha256()
    for name, path in sorted((Path(p).relative_to(package_dir).as_posix(), p) for p in files):
        digest.update(name.encode())
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()[:DIGEST_LENGTH]


def cache_dir() -> Path:
    if os.environ.get("WCR_CACHE_DIR"):
        return Path(os.environ["WCR_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "wcr"


def private_name(version: str, digest: str, model_name: str) -> str:
    """wcr_<version>_<digest>_<model name>: the name of the wcr copy an FMU carries."""
    return f"wcr_{version.replace('.', '_')}_{digest}_{model_name.lower()}"


def _digest_in_name(package: str) -> str:
    return package.split("_")[-2]


def _stable_copy(package: str, source: Path) -> Path | None:
    """The folder of the persistent copy of ``source`` (made if missing), or None if impossible."""
    try:
        root = cache_dir() / "fmu-code"
        target = root / package
        if target.is_dir() and content_digest(target) == _digest_in_name(package):
            return target
        root.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".incoming-", dir=root))
        shutil.copytree(source, staging / package, ignore=shutil.ignore_patterns("__pycache__"))
        if target.exists():                       # an incomplete or altered copy: replace it
            shutil.rmtree(target, ignore_errors=True)
        try:
            os.rename(staging / package, target)
        except OSError:
            pass                                  # another process was quicker: use its copy
        shutil.rmtree(staging, ignore_errors=True)
        return target if content_digest(target) == _digest_in_name(package) else None
    except OSError:
        return None


def import_core(package: str, resources: Path, module: str):
    """Import ``package.module`` of the FMU whose resources folder is ``resources``."""
    if package not in sys.modules:
        home = _stable_copy(package, Path(resources) / package)
        if home is not None:
            spec = importlib.util.spec_from_file_location(
                package, home / "__init__.py", submodule_search_locations=[str(home)])
            loaded = importlib.util.module_from_spec(spec)
            sys.modules[package] = loaded
            try:
                spec.loader.exec_module(loaded)
            except BaseException:
                del sys.modules[package]
                raise
    return importlib.import_module(f"{package}.{module}")
