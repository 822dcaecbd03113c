"""How an FMU imports the copy of wcr it carries, running nothing it did not verify.

The slave script hands its package to :func:`import_core` at the first instantiation in a
process. Every Python source of the package is read once (the robot's FMI 2.0 FMU: from one
archive in its resources folder, whose SHA-256 the slave script checks first,
host_env.open_sources; the FMI 3.0 FMUs: from the files below its resources folder), their
digest is checked against the one in the package's name, and the package is imported from those
bytes (a finder on ``sys.meta_path`` that answers for this package only, and refuses any module
it does not hold): no bytecode file is read or written, and nothing on disk between the check and
the import matters. The extension module the build compiled ahead of time (the model and its
solver; the slave script lists its SHA-256) is checked when it is imported and loaded from an
anonymous in-memory file made of the checked bytes.

Only where the model must be compiled by Numba instead (the extension does not fit this Python,
or is missing) is a folder of this user needed: Numba keys its cache by the source file's path,
and masters unpack an FMU into a new folder at every run. The sources are then copied to
``<cache>/fmu-code/<package>`` (the modules' code carries those file names) and Numba's cache
goes to ``<cache>/numba`` (Numba reads its index with pickle: whoever can write there can run
code as this user). ``<cache>`` is ``$WCR_CACHE_DIR``, else ``$XDG_CACHE_HOME/wcr``, else
``<home>/.cache/wcr`` (home: ``$HOME`` if it is an absolute path, else the user's entry in the
password database); it is created private (0700). A cache folder, or any folder above it, that is
not owned by the user (or root), or that is writable by group or others (other than a root-owned
sticky folder such as /tmp above it) is refused: the FMU uses a new private folder instead and
logs a warning, as it does when the cache cannot be made at all. Deleting the cache is safe.

This module uses the standard library only: the slave script loads it outside the package
(from the checked archive, or by path), before the package itself can be imported.
"""
from __future__ import annotations

import atexit
import hashlib
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

DIGEST_LENGTH = 10

#: Warnings about the cache (the FMU logs them).
NOTES: list = []


def content_digest(package_dir: Path, files=None) -> str:
    """Hex digest of a package's Python sources (relative paths and bytes; ``files``, or all of
    them), as in an FMU's private package name."""
    package_dir = Path(package_dir)
    if files is None:
        files = _python_files(package_dir)
    return _digest({Path(p).relative_to(package_dir).as_posix(): Path(p).read_bytes() for p in files})


def _python_files(package_dir: Path) -> list:
    return [p for p in Path(package_dir).rglob("*.py") if "__pycache__" not in p.parts]


def _digest(sources: dict) -> str:
    digest = hashlib.sha256()
    for name in sorted(sources):
        digest.update(name.encode())
        digest.update(sources[name])
    return digest.hexdigest()[:DIGEST_LENGTH]


def private_name(version: str, digest: str, model_name: str) -> str:
    """wcr_<version>_<digest>_<model name>: the name of the wcr copy an FMU carries."""
    return f"wcr_{version.replace('.', '_')}_{digest}_{model_name.lower()}"


def _digest_in_name(package: str) -> str:
    return package.split("_")[-2]


# --- the cache folder -----------------------------------------------------------------------

def _home() -> str | None:
    """$HOME if it is an absolute path, else the password database's home (if absolute, not /)."""
    home = os.environ.get("HOME", "")
    if os.path.isabs(home):
        return home
    try:
        import pwd
        home = pwd.getpwuid(os.getuid()).pw_dir
    except (ImportError, KeyError, AttributeError):
        return None
    return home if os.path.isabs(home) and home != "/" else None


def cache_dir() -> Path | None:
    """Where this user's cache is configured to be (None if nowhere: no absolute location)."""
    for variable, below in (("WCR_CACHE_DIR", ()), ("XDG_CACHE_HOME", ("wcr",))):
        value = os.environ.get(variable, "")
        if value:
            if os.path.isabs(value):
                return Path(value, *below)
            NOTES.append(f"{variable}={value!r} is not an absolute path: ignored")
    home = _home()
    return Path(home, ".cache", "wcr") if home else None


#: host_env, where the slave script loaded this module outside its package from checked bytes
#: (the robot's FMI 2.0 FMU: host_env.open_sources); it sets this.
HOST_ENV = None


def _host_env():
    """host_env.py, whose trusted_folder is the one trust check: imported as a sibling, the one
    the slave script loaded (HOST_ENV), or loaded by path where this module was (an FMI 3.0
    FMU's slave script loads both from the FMU's resources)."""
    if __package__:
        return importlib.import_module(f"{__package__}.host_env")
    if HOST_ENV is not None:
        return HOST_ENV
    spec = importlib.util.spec_from_file_location(f"{__name__}_host_env", Path(__file__).with_name("host_env.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def trusted_folder(folder):
    """host_env.trusted_folder: (the resolved folder, None), or (None, why it is refused)."""
    return _host_env().trusted_folder(folder)


def unsafe_reason(folder: Path) -> str | None:
    """Why the existing ``folder`` cannot hold code this process runs, or None (trusted_folder)."""
    return trusted_folder(folder)[1]


def _make_private(folder: Path) -> None:
    """Create ``folder`` and any missing folder above it with mode 0700 (whatever the umask)."""
    missing = []
    path = Path(folder)
    while not path.exists():
        missing.append(path)
        path = path.parent
    for path in reversed(missing):
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            pass


def private_cache() -> Path:
    """This user's cache folder, verified private (see the module's docstring); a new private
    temporary folder, with a note, where that cannot be had."""
    global _private
    if _private is not None:
        return _private
    configured = cache_dir()
    reason = "no absolute cache location (HOME is empty or relative)" if configured is None else None
    if configured is not None:
        try:
            _make_private(configured)
            real, reason = trusted_folder(configured)
            if reason is None:
                configured = Path(real)         # checked once, used from now on (not re-resolved)
                st = os.stat(configured)
                if stat.S_IMODE(st.st_mode) & 0o077 and st.st_uid == os.getuid():
                    os.chmod(configured, 0o700)         # ours and not writable by others: tighten
                probe = tempfile.mkstemp(dir=configured, prefix=".probe-")
                os.close(probe[0])
                os.unlink(probe[1])
        except OSError as error:
            reason = f"{error.strerror}: {error.filename}"
    if reason is None:
        _private = configured
    else:
        _private = Path(tempfile.mkdtemp(prefix="wcr-cache-"))
        # this process's alone: removed when the process ends (it held 107 leftovers in /tmp here)
        atexit.register(remove_at_exit, str(_private))
        NOTES.append(f"the code cache {configured} cannot be used ({reason}); this process uses "
                     f"the private folder {_private} instead, so a model compiled by Numba is not "
                     f"kept for the next process")
    return _private


_private = None


def remove_at_exit(folder: str) -> None:
    """shutil.rmtree(folder, ignore_errors) as an exit handler: a second Ctrl-C while it runs ends
    it without a word (as an exception in an exit handler, Python printed "Exception ignored in
    atexit callback" and a traceback; red team 13, 4 of 32 double Ctrl-Cs)."""
    try:
        shutil.rmtree(folder, True)
    except BaseException:
        pass


# --- importing from verified bytes ----------------------------------------------------------

class _VerifiedPackage(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finder and loader of one package whose sources were read and verified once, and of the
    extension modules listed with their SHA-256 (read, checked and loaded when imported)."""

    def __init__(self, package: str, sources: dict, origin: Path, resources: Path, compiled: dict,
                 carried: dict | None = None):
        self.package = package
        self.sources = sources                   # relative path -> verified bytes
        self.origin = origin                     # the folder named in the modules' __file__
        self.compiled = compiled                 # relative path -> sha256 of an extension
        # The extensions that fit this Python, as ``carried`` holds them (read from the sources
        # archive) or read now from the FMU's copy ``resources`` (checked when imported either
        # way): the model imports its extension at its first step, and by then the folder of
        # this first instance may be gone (a master that instantiated, freed and deleted the
        # folder before it ran another instance); relative path -> bytes, or the reason they
        # could not be read.
        self.extensions = {}
        for relative in compiled:
            name = relative.rpartition("/")[2]
            if name[name.find("."):] in importlib.machinery.EXTENSION_SUFFIXES:       # as _extension_spec
                if carried is not None:
                    self.extensions[relative] = carried.get(relative, f"{relative}: not in the FMU's archive")
                    continue
                try:
                    self.extensions[relative] = (Path(resources) / relative).read_bytes()
                except OSError as error:
                    self.extensions[relative] = f"{relative}: {error.strerror}"

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.package and not fullname.startswith(self.package + "."):
            return None
        parts = fullname.split(".")[1:]
        for relative, is_package in (("/".join(parts + ["__init__.py"]), True),
                                     ("/".join(parts) + ".py", False)):
            if relative in self.sources:
                spec = importlib.machinery.ModuleSpec(fullname, self, origin=str(self.origin / relative),
                                                      is_package=is_package)
                spec.has_location = True
                if is_package:
                    spec.submodule_search_locations = [str(self.origin.joinpath(*parts))]
                return spec
        stem = "/".join(parts)
        shipped = [name for name in self.compiled if name.startswith(stem + ".")]
        if shipped:
            return self._extension_spec(fullname, stem, shipped)
        raise ModuleNotFoundError(f"{fullname} is not part of the FMU's verified code", name=fullname)

    def _extension_spec(self, fullname, stem, shipped):
        fitting = [n for n in shipped if n[len(stem):] in importlib.machinery.EXTENSION_SUFFIXES]
        if not fitting:
            raise ImportError(f"{shipped[0].rpartition('/')[2]} was built for another Python or "
                              f"platform (this one loads {importlib.machinery.EXTENSION_SUFFIXES[0]})")
        relative = fitting[0]
        data = self.extensions[relative]
        if isinstance(data, str):
            raise ImportError(data)
        if hashlib.sha256(data).hexdigest() != self.compiled[relative]:
            raise ImportError(f"{relative} does not match the digest its build recorded")
        path = _anonymous_file(data, relative)
        return importlib.util.spec_from_file_location(
            fullname, path, loader=importlib.machinery.ExtensionFileLoader(fullname, path))

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        relative = Path(module.__spec__.origin).relative_to(self.origin).as_posix()
        code = compile(self.sources[relative], module.__spec__.origin, "exec", dont_inherit=True)
        exec(code, module.__dict__)

    def get_source(self, fullname):
        parts = fullname.split(".")[1:]
        for relative in ("/".join(parts + ["__init__.py"]), "/".join(parts) + ".py"):
            if relative in self.sources:
                return self.sources[relative].decode("utf-8")
        return None


def _anonymous_file(data: bytes, relative: str) -> str:
    """A path to a file holding ``data`` that nobody else can change: an in-memory file where the
    platform has them (Linux), else a file in a new private folder."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create(Path(relative).name, getattr(os, "MFD_CLOEXEC", 0))
        os.write(fd, data)
        _open_files.append(fd)                 # kept open: the path names the descriptor
        return f"/proc/self/fd/{fd}"
    folder = tempfile.mkdtemp(prefix="wcr-ext-")
    path = os.path.join(folder, Path(relative).name)
    with open(path, "wb") as f:
        f.write(data)
    return path


_open_files: list = []


def _read_verified(package: str, folder: Path) -> dict:
    return _verified(package, {p.relative_to(folder).as_posix(): p.read_bytes() for p in _python_files(folder)},
                     folder)


def _verified(package: str, sources: dict, where) -> dict:
    """``sources`` if they match the digest in the package's name, else ImportError."""
    if _digest(sources) != _digest_in_name(package):
        raise ImportError(f"the code in {where} does not match its digest: the FMU is damaged")
    return sources


def _stable_copy(package: str, sources: dict) -> Path | None:
    """<cache>/fmu-code/<package> holding exactly ``sources`` (written where it differs), or None
    if it cannot be had. Only Numba reads it (the source's path and time stamp key its cache)."""
    try:
        root = private_cache() / "fmu-code"
        target = root / package
        if target.is_dir() and _same(target, sources):
            return target
        _make_private(root)
        staging = Path(tempfile.mkdtemp(prefix=".incoming-", dir=root))
        for relative, data in sources.items():
            path = staging / package / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        if target.exists():                       # an incomplete or altered copy: replace it
            shutil.rmtree(target, ignore_errors=True)
        try:
            os.rename(staging / package, target)
        except OSError:
            pass                                  # another process was quicker: use its copy
        shutil.rmtree(staging, ignore_errors=True)
        return target if _same(target, sources) else None
    except OSError as error:
        NOTES.append(f"the code cache cannot hold the FMU's code ({error}): a model compiled by "
                     "Numba is not kept for the next process")
        return None


def _same(folder: Path, sources: dict) -> bool:
    try:
        present = {p.relative_to(folder).as_posix() for p in _python_files(folder)}
        return present == set(sources) and all((folder / r).read_bytes() == d for r, d in sources.items())
    except OSError:
        return False


def installed_pythonfmu() -> Path | None:
    """The folder of the pythonfmu package installed for this Python (found on sys.path, outside
    any pythonfmu FMU's resources folder, which pythonfmu puts first on sys.path with a loose
    copy of its package that the master deletes with the folder), whatever module is loaded as
    ``pythonfmu`` now; None where there is none."""
    paths = [p for p in sys.path if not os.path.isfile(os.path.join(p or os.curdir, "slavemodule.txt"))]
    spec = importlib.machinery.PathFinder.find_spec("pythonfmu", paths)
    locations = list(spec.submodule_search_locations or ()) if spec is not None else []
    return Path(locations[0]) if locations else None


def _provide_pythonfmu(bundled: dict, archive) -> None:
    """Make pythonfmu importable from ``bundled`` ({file name: bytes}, part of the checked
    archive ``archive``), the copy of pythonfmu's package the FMU's build packed (the version its
    binary was built with), where no pythonfmu is loaded in the process yet and the installed one
    (installed_pythonfmu) is not that copy to the byte. One already loaded (by another pythonfmu
    FMU, or the host) is used as before; an installed one with the same bytes is imported as the
    host would import it, so that the ``pythonfmu`` the host imports after this FMU ran is its
    own, whose builder finds its binaries (the bundled copy's files lie in an archive that the
    master deletes with the FMU's folder). Otherwise the FMU's own finder comes before the
    folders on sys.path, as its resources folder did."""
    if "pythonfmu" in sys.modules or any(isinstance(f, _VerifiedPackage) and f.package == "pythonfmu"
                                        for f in sys.meta_path):
        return
    installed = installed_pythonfmu()
    try:
        if installed is not None and {p.name for p in installed.glob("*.py")} == set(bundled) and \
                all((installed / name).read_bytes() == data for name, data in bundled.items()):
            return
    except OSError:
        pass
    sys.meta_path.insert(0, _VerifiedPackage("pythonfmu", bundled, Path(archive) / "pythonfmu", Path(archive), {}))


def import_core(package: str, resources: Path, module: str, compiled: dict | None = None,
                sources: dict | None = None, archive=None):
    """Import ``package.module`` of the FMU whose resources folder is ``resources``; ``compiled``
    maps the extension modules the FMU carries (paths below the package) to their SHA-256.
    ``sources``: what the archive ``archive`` holds (the robot's FMI 2.0 FMU: host_env.open_sources
    checked it): the package's sources, its extension modules and pythonfmu's package (below
    host_env.BUNDLED_PYTHONFMU; imported from there where no pythonfmu is loaded yet); else the
    sources are read from the files below ``resources/<package>``, and the extension modules from
    beside them; either way the sources are checked against the digest in the package's name."""
    if package not in sys.modules:
        folder = Path(resources) / package
        carried = None
        if sources is None:
            sources, where = _read_verified(package, folder), folder
        else:
            where = Path(archive) if archive is not None else folder
            sources = dict(sources)
            # the archive's extension modules and pythonfmu's package are no part of the digest
            carried = {r: sources.pop(r) for r in list(sources) if not r.endswith(".py")}
            prefix = _host_env().BUNDLED_PYTHONFMU
            bundled = {r[len(prefix):]: sources.pop(r) for r in list(sources) if r.startswith(prefix)}
            sources = _verified(package, sources, where)
            if bundled:
                _provide_pythonfmu(bundled, where)
        home = _stable_copy(package, sources)
        finder = _VerifiedPackage(package, sources, home or where, folder, dict(compiled or {}), carried)
        sys.meta_path.insert(0, finder)
        try:
            jit = importlib.import_module(f"{package}.physics.jit")
            jit.CACHE_DIR = str(private_cache() / "numba")
            jit.NOTES.extend(NOTES)              # the FMU logs them
        except BaseException:
            for name in [n for n in sys.modules if n == package or n.startswith(package + ".")]:
                del sys.modules[name]
            sys.meta_path.remove(finder)
            raise
    return importlib.import_module(f"{package}.{module}")
