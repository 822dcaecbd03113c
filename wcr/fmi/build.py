"""Building the project's FMUs: pythonfmu packs the slave, then modelDescription.xml is completed
with what pythonfmu does not write (units and ranges, ModelStructure with InitialUnknowns, DefaultExperiment)."""
from __future__ import annotations

import ast
import contextlib
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree as ET

from .. import stack_defects
from . import variables as variables_module
from .._version import __version__
from .code_cache import content_digest, private_name

PACKAGE_DIR = Path(__file__).resolve().parent.parent        # wcr/
PROJECT_DIR = PACKAGE_DIR.parent


def in_source_tree() -> bool:
    """True if this wcr is a source tree's (a clone, or an editable install), not an installed copy."""
    return (PROJECT_DIR / "pyproject.toml").is_file() and (PROJECT_DIR / "fmu_src").is_dir()


def slave_scripts_dir() -> Path:
    """The folder of the pythonfmu slave scripts: fmu_src/ of the source tree, which an installed
    wcr carries as wcr/fmi/fmu_src (pyproject.toml maps it there)."""
    installed = Path(__file__).resolve().parent / "fmu_src"
    return installed if installed.is_dir() else PROJECT_DIR / "fmu_src"


def default_build_dir() -> Path:
    """Where the FMUs go unless told otherwise: build/ of the source tree; for an installed wcr
    ``<cache>/build`` of the verified private code cache (code_cache.private_cache: ``$WCR_CACHE_DIR``,
    else ``$XDG_CACHE_HOME/wcr``, else ``~/.cache/wcr``, refused where another user could write it)."""
    from .code_cache import private_cache
    return PROJECT_DIR / "build" if in_source_tree() else private_cache() / "build"


# --- what was built here: FMUs and extensions are used only if this wcr built them ------------

#: In a build folder: the SHA-256 of each FMU and compiled extension this wcr built there. The
#: folder itself must pass host_env.trusted_folder, so only this user (or root) can write it.
MANIFEST = ".wcr-built.json"


def _sha256(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def trusted_build_dir(folder: Path) -> tuple:
    """(the resolved ``folder``, None) if FMUs may be taken from it, else (None, reason)."""
    from .host_env import trusted_folder
    real, reason = trusted_folder(folder)
    return (Path(real) if real else None), reason


def _manifest(folder: Path) -> dict:
    import json
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _record_built(folder: Path, name: str, path: Path) -> None:
    """Note in the folder's manifest that this wcr built ``path`` (``name`` below ``folder``)."""
    import json
    entries = _manifest(folder)
    entries[name] = _sha256(path)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".manifest-")
    with os.fdopen(fd, "w") as f:
        json.dump(entries, f, indent=1, sort_keys=True)
    os.replace(tmp, Path(folder) / MANIFEST)


def child_env(temporary: Path) -> dict:
    """The environment of a build's child process (pythonfmu's builder, the ahead-of-time
    compiler): this one with TMPDIR ``temporary`` (made here), a folder of the build's own that it
    removes, so that a child ended by Ctrl-C leaves nothing in the user's temporary folder."""
    Path(temporary).mkdir(parents=True, exist_ok=True)
    return {**os.environ, "TMPDIR": str(temporary)}


#: The lock file of a build folder (:func:`build_lock`).
BUILD_LOCK = ".wcr-build.lock"
_held_locks: dict = {}        # folder -> how many times this process holds its lock


@contextlib.contextmanager
def build_lock(folder: Path):
    """Hold the build folder's lock (an exclusive ``flock`` on its BUILD_LOCK file): concurrent
    wcr processes (two sweeps, a test suite on two cores) check and build each FMU in a folder
    one at a time, so an FMU is built once and no manifest entry is lost to a concurrent write.
    Re-entrant within a process. Where no lock file can be made (a folder that is not ours or is
    read-only), the build itself says why it cannot write there."""
    import fcntl
    import threading
    key = (os.path.realpath(folder), threading.get_ident())
    if _held_locks.get(key):
        _held_locks[key] += 1
        try:
            yield
        finally:
            _held_locks[key] -= 1
        return
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        fd = os.open(Path(folder) / BUILD_LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        _held_locks[key] = 1
        try:
            yield
        finally:
            del _held_locks[key]
    finally:
        os.close(fd)            # releases the lock


def built_here(folder: Path, name: str, path: Path) -> bool:
    """True if ``folder`` is trusted and ``path`` holds exactly the bytes this wcr built as
    ``name`` there (its manifest's SHA-256)."""
    real, reason = trusted_build_dir(folder)
    if reason is not None:
        return False
    try:
        return _manifest(real).get(name) == _sha256(path)
    except OSError:
        return False


BUILD_DIR = default_build_dir()


@dataclass(frozen=True)
class FmuSpec:
    """One FMU of the project: its slave script, model name and variable table."""
    model_name: str
    script: str                  # file name in slave_scripts_dir()
    variables: tuple
    modules: tuple               # the wcr modules the script imports, dotted below wcr (the FMU
                                 # carries their closure)
    stop_time: float = 20.0
    step_size: float = 0.01
    packed: bool = False         # the closure's sources as one archive (pack_sources), not files


FMUS = (
    FmuSpec("WallClimbingRobot", "wcr_robot_slave.py", variables_module.ROBOT_VARIABLES,
            ("fmi.robot_slave", "fmi.code_cache", "fmi.host_env"), packed=True),
    FmuSpec("MotionController", "wcr_motion_slave.py", variables_module.MOTION_VARIABLES,
            ("fmi.controller_slaves", "fmi.host_env"), 90.0),
    FmuSpec("WaypointGuide", "wcr_guide_slave.py", variables_module.GUIDE_VARIABLES,
            ("fmi.controller_slaves", "fmi.host_env"), 90.0),
    FmuSpec("AdhesionController", "wcr_adhesion_slave.py", variables_module.ADHESION_VARIABLES,
            ("fmi.controller_slaves", "fmi.host_env"), 90.0),
)
#: Built by the benchmarks, not shipped: the robot's interface with no physics.
NULL_FMU = FmuSpec("WallClimbingRobotNull", "wcr_null_slave.py", variables_module.ROBOT_VARIABLES,
                   ("fmi.slave", "fmi.variables"))


def module_closure(roots) -> list:
    """The files of wcr that the modules ``roots`` (dotted below wcr) import, directly or not
    (relative imports, including those inside functions), with the __init__ of every package on
    the way: what an FMU must carry. Fewer files make every run faster: masters unpack the FMU at
    each run (measured with fmpy: 10.1 ms for the whole package compressed, 2.9 ms for the
    closure stored).

    Kept per process while no source file changes: parsing costs about 35 ms, and
    ensure_robot_fmu asks before every run."""
    key = (tuple(roots), tuple((str(p), st.st_mtime_ns, st.st_size)
                               for p in sorted(PACKAGE_DIR.rglob("*.py")) for st in (p.stat(),)))
    if key not in _closures:
        _closures[key] = _parse_closure(roots)
    return _closures[key]


_closures: dict = {}


def _module_file(parts: tuple) -> Path | None:
    """The file of module ``parts`` (below wcr): a module or a package's __init__, None if neither."""
    module = PACKAGE_DIR.joinpath(*parts).with_suffix(".py") if parts else None
    if module is not None and module.is_file():
        return module
    package = PACKAGE_DIR.joinpath(*parts, "__init__.py")
    return package if package.is_file() else None


def _parse_closure(roots) -> list:
    todo, seen = [(), *(tuple(r.split(".")) for r in roots)], set()
    while todo:
        parts = todo.pop()
        if parts in seen:
            continue
        seen.add(parts)
        todo.extend(parts[:i] for i in range(len(parts)))         # the packages on the way
        path = _module_file(parts)
        if path is None:
            raise RuntimeError(f"wcr.{'.'.join(parts)} does not exist")
        package = parts if path.name == "__init__.py" else parts[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.level >= 1):
                continue
            base = package[:len(package) - (node.level - 1)]
            target = base + tuple(node.module.split(".")) if node.module else base
            if node.module:
                todo.append(target)
            for alias in node.names:                               # submodules named in the import
                if _module_file(target + (alias.name,)) is not None:
                    todo.append(target + (alias.name,))
    return sorted(_module_file(parts) for parts in seen)


def _spec_named(model_name: str) -> FmuSpec:
    for spec in (*FMUS, NULL_FMU):
        if spec.model_name == model_name:
            return spec
    raise KeyError(f"no FMU of this project is called {model_name!r}")


def private_package_name(spec: FmuSpec = FMUS[0]) -> str:
    """The name under which an FMU carries its copy of wcr: unique to the FMU and to the content
    of the code it carries, so nothing else (an installed wcr, another version, another FMU whose
    unpacked folder a master has already deleted) can be confused with it in sys.modules."""
    return private_name(__version__, content_digest(PACKAGE_DIR, module_closure(spec.modules)),
                        spec.model_name)


def script_module_name(spec: FmuSpec, script_text: str) -> str:
    """The module name of an FMU's slave script: its private package's name, ``_slave`` and a
    digest of the script, so two different builds of one FMU (other wcr code, or only another
    script) never share a script module in one process: pythonfmu imports the script by this
    name, and Python keeps the first module of a name (issue 13, C14)."""
    import hashlib
    return f"{private_package_name(spec)}_slave_{hashlib.sha256(script_text.encode()).hexdigest()[:8]}"


def staged_script_text(spec: FmuSpec, source_dir: Path | None = None) -> str:
    """The slave script as the FMU carries it: CORE names the private package."""
    script = (Path(source_dir or slave_scripts_dir()) / spec.script).read_text()
    if 'CORE = "wcr"' not in script:
        raise RuntimeError(f"{spec.script} must contain the line CORE = \"wcr\"")
    return script.replace('CORE = "wcr"', f'CORE = "{private_package_name(spec)}"')


def is_current(fmu: Path) -> bool:
    """True if ``fmu`` exists, was built by this wcr in its (trusted) folder, byte for byte as its
    manifest says (built_here), and carries exactly the wcr code of this source tree (every
    source compared by content, the slave script too)."""
    fmu = Path(fmu)
    if not fmu.is_file() or not built_here(fmu.parent, fmu.name, fmu):
        return False
    try:
        with zipfile.ZipFile(fmu) as z:
            spec = _spec_named(fmu.stem)
            names = set(z.namelist())
            digest = guard_digest()
            if digest is not None and (GUARD_RECORD not in names or
                                       z.read(GUARD_RECORD).decode().strip() != digest):
                return False            # built without the guard, or with another version of it
            private = private_package_name(spec)
            sources = {p.relative_to(PACKAGE_DIR).as_posix(): p.read_bytes() for p in module_closure(spec.modules)}
            loose = {n[len(f"resources/{private}/"):]: n for n in names
                     if n.startswith(f"resources/{private}/") and n.endswith(".py")}
            if spec.packed:
                archive = sources_archive_name(private)
                if loose or archive not in names or packed_sources(z.read(archive)) != sources:
                    return False
            elif set(loose) != set(sources) or any(z.read(loose[n]) != data for n, data in sources.items()):
                return False
            script = staged_script_text(spec)
            member = f"resources/{script_module_name(spec, script)}.py"
            if member not in names:
                return False
            import re
            carried = re.sub(r"\nCOMPILED = \{[^\n]*\}\n", "\nCOMPILED = {}\n", z.read(member).decode())
            return re.sub(r'\nSOURCES = "[0-9a-f]*"\n', '\nSOURCES = ""\n', carried) == script
    except (zipfile.BadZipFile, KeyError, OSError, UnicodeDecodeError):
        return False


def build(spec: FmuSpec, dest_dir: Path, source_dir: Path | None = None) -> Path:
    """Build the FMI 2.0 FMU of ``spec`` into ``dest_dir``, holding the folder's build lock."""
    with build_lock(dest_dir):
        return _build(spec, dest_dir, source_dir)


def _build(spec: FmuSpec, dest_dir: Path, source_dir: Path | None = None) -> Path:
    source_dir = slave_scripts_dir() if source_dir is None else Path(source_dir)
    dest_dir = _trusted_dest(dest_dir)
    private = private_package_name(spec)
    fmu = dest_dir / f"{spec.model_name}.fmu"
    with tempfile.TemporaryDirectory(prefix="wcr_fmu_") as tmp:
        staging = Path(tmp)
        staged_script = _stage(spec, source_dir, staging, private)
        made = staging / "out" / fmu.name
        made.parent.mkdir()
        project = staging / private                     # gone where pack_sources packed all of it
        stack_defects.build_in_child_process(staged_script, made, project if project.is_dir() else None,
                                             child_env(staging / "tmp"))
        if spec.packed:
            add_sources_archive(made, staging, private)
        complete_model_description(made, spec)
        make_self_loading(made, spec, source_dir)
        add_fmi2_guard(made, spec, source_dir)
        _install(made, fmu)
    return fmu


def _trusted_dest(dest_dir: Path) -> Path:
    """``dest_dir``, made if missing, as trusted_build_dir resolves it; RuntimeError if it cannot
    hold FMUs that wcr runs. Shared by the FMI 2.0 and FMI 3.0 builds."""
    Path(dest_dir).mkdir(parents=True, exist_ok=True)
    trusted, reason = trusted_build_dir(dest_dir)
    if reason is not None:
        raise RuntimeError(f"the build folder {dest_dir} cannot hold FMUs that wcr runs: {reason}; "
                           "build into a folder that is yours and not writable by group or others")
    return trusted


def _install(made: Path, fmu: Path) -> None:
    """Move ``made``, an FMU finished in a staging folder, to ``fmu`` in one step and record it in
    the folder's manifest: an interrupted or failed build leaves the FMU that was there (or none),
    never one half made (say, without its guard). Shared by the FMI 2.0 and FMI 3.0 builds."""
    fd, incoming = tempfile.mkstemp(dir=fmu.parent, prefix=f".{fmu.name}.", suffix=".incoming")
    try:
        with os.fdopen(fd, "wb") as out, open(made, "rb") as src:
            shutil.copyfileobj(src, out)
        os.chmod(incoming, 0o644)
        os.replace(incoming, fmu)
    finally:
        if os.path.exists(incoming):
            os.unlink(incoming)
    _record_built(fmu.parent, fmu.name, fmu)


def _stage(spec, source_dir, staging: Path, private: str) -> Path:
    """Stage one FMU's sources in ``staging``: its slave script (with the digests of the model
    compiled ahead of time filled in, where there is one) and its private copy of wcr; returns the
    script's path. Shared by the FMI 2.0 and FMI 3.0 builds."""
    script = staged_script_text(spec, source_dir)
    staged_script = staging / f"{script_module_name(spec, script)}.py"
    (staging / private).mkdir()
    for path in module_closure(spec.modules):
        target = staging / private / path.relative_to(PACKAGE_DIR)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
    compiled = compile_model(staging / private)
    if compiled:
        if "\nCOMPILED = {}\n" not in script:
            raise RuntimeError(f"{spec.script} must contain the line COMPILED = {{}}")
        script = script.replace("\nCOMPILED = {}\n", f"\nCOMPILED = {compiled!r}\n")
    if spec.packed:
        script = pack_sources(staging, private, script, spec.script, compiled)
    staged_script.write_text(script)
    return staged_script


def sources_archive_name(private: str) -> str:
    """The member of an FMU that holds the Python sources of its copy ``private`` of wcr when its
    spec is ``packed`` (pack_sources)."""
    return f"resources/{private}.zip"


def packed_members(archive: bytes) -> dict:
    """{path: bytes} of everything a sources archive holds (pack_sources)."""
    import io
    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        return {name: z.read(name) for name in z.namelist()}


def packed_sources(archive: bytes) -> dict:
    """{path below the package: bytes} of the package's Python sources in a sources archive
    (pack_sources), without pythonfmu's package and the extension modules beside them."""
    from .host_env import BUNDLED_PYTHONFMU
    return {name: data for name, data in packed_members(archive).items()
            if name.endswith(".py") and not name.startswith(BUNDLED_PYTHONFMU)}


#: The member of a sources archive read before zlib may be loaded (the slave script reads it with
#: zipimport): stored uncompressed; every other member is deflated.
STORED_MEMBER = "fmi/host_env.py"


def pythonfmu_sources() -> dict:
    """{file name: bytes} of pythonfmu's package as its builder copies it into an FMU's resources
    (the Python files beside its builder.py): of the installed package, also in a process where
    a robot FMU that ran before loaded its own copy as ``pythonfmu``."""
    from .code_cache import installed_pythonfmu
    folder = installed_pythonfmu()
    if folder is None:
        raise RuntimeError("pythonfmu is not installed for this Python (pip install pythonfmu)")
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.py"))}


def pack_sources(staging: Path, private: str, script: str, script_name: str, compiled: dict = ()) -> str:
    """Move the Python sources of the wcr copy staged in ``staging/<private>`` and the extension
    modules ``compiled`` names (paths below the package: the model compiled there already) into
    one zip archive beside it, ``staging/<private>.zip``, with pythonfmu's package below
    host_env.BUNDLED_PYTHONFMU (add_sources_archive then drops pythonfmu's loose copy), which
    becomes the FMU's ``resources/<private>.zip`` (add_sources_archive), and return the slave
    script ``script`` with its SHA-256 filled in (``SOURCES``): the script checks it before any
    of it runs (host_env.open_sources). Masters unpack an FMU into a new folder at every run and
    delete it afterwards, paying per file and per byte (fmpy: about 0.1 ms a file, 1.3 ms a MB
    with the CRC it checks): the robot's 47 files in 10 folders were 23 in 6 with the sources
    alone in a stored archive, and are 10 in 3 with everything of the copy and of pythonfmu
    in one deflated archive (1.39 MB -> 0.8 MB)."""
    import hashlib
    from .host_env import BUNDLED_PYTHONFMU
    folder = staging / private
    sources = sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)
    extensions = [folder / relative for relative in compiled]
    members = [(path.relative_to(folder).as_posix(), path.read_bytes()) for path in sources + extensions]
    members += [(BUNDLED_PYTHONFMU + name, data) for name, data in pythonfmu_sources().items()]
    archive = staging / f"{private}.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for name, data in members:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_STORED if name == STORED_MEMBER else zipfile.ZIP_DEFLATED
            z.writestr(info, data, compresslevel=9)
    for path in sources + extensions:
        path.unlink()
    for path in sorted((p for p in folder.rglob("*") if p.is_dir()), reverse=True):
        if path.name == "__pycache__" or not any(path.iterdir()):
            shutil.rmtree(path)                          # left empty, or the compiler's bytecode
    if not any(folder.iterdir()):
        folder.rmdir()                                   # nothing of the copy is a file of its own
    if '\nSOURCES = ""\n' not in script:
        raise RuntimeError(f"{script_name} must contain the line SOURCES = \"\"")
    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    return script.replace('\nSOURCES = ""\n', f'\nSOURCES = "{digest}"\n')


def add_sources_archive(fmu: Path, staging: Path, private: str) -> None:
    """Put the archive pack_sources made in ``staging`` into ``fmu`` as resources/<private>.zip,
    in place of pythonfmu's loose copy of its package (the same bytes, checked)."""
    from .host_env import BUNDLED_PYTHONFMU
    with zipfile.ZipFile(fmu) as z:
        members = {name: z.read(name) for name in z.namelist()}
    if any(n.startswith(f"resources/{private}/") for n in members):
        raise RuntimeError(f"{fmu.name}: files of {private} outside its archive")
    archive = (staging / f"{private}.zip").read_bytes()
    loose = {n[len("resources/pythonfmu/"):]: n for n in members if n.startswith("resources/pythonfmu/")}
    bundled = {n[len(BUNDLED_PYTHONFMU):]: data for n, data in packed_members(archive).items()
               if n.startswith(BUNDLED_PYTHONFMU)}
    if set(loose) != set(bundled) or any(members[loose[n]] != data for n, data in bundled.items()):
        raise RuntimeError(f"{fmu.name}: pythonfmu's builder packed another pythonfmu than the "
                           f"archive holds ({sorted(loose)} against {sorted(bundled)})")
    for name in loose.values():
        del members[name]
    members[sources_archive_name(private)] = archive
    _write_members(fmu, members)


#: Platforms whose binaries pythonfmu packs but that nobody has run these FMUs on: dropped from
#: the FMU, so that it does not claim them (win64: pythonfmu's DLL; the host settings, the code
#: cache and the tests are Linux-only so far).
UNTESTED_PLATFORMS = ("win64",)


#: The module the compiled model is made from (with all it imports).
COMPILED_FROM = ("solver.radau",)


def compiled_model_key() -> str:
    """A digest of the sources the compiled model is made from (solver/radau.py and what it
    imports: the model, its parameters), the same in every FMU that carries it: the FMI 2.0 and
    FMI 3.0 robots' private packages differ (their slaves), their compiled models do not (the
    extension names no package: it is loaded by file, under whatever package carries it)."""
    return content_digest(PACKAGE_DIR, module_closure(COMPILED_FROM))[:16]


def kept_compiled_model() -> Path:
    """Where :func:`compile_model` keeps the compiled model of this wcr code (needs Numba):
    present when the build will not compile it again."""
    import importlib.machinery

    import numba

    from ..solver import radau
    name = radau.EXTENSION + importlib.machinery.EXTENSION_SUFFIXES[0]
    return BUILD_DIR / "compiled" / f"radau-{compiled_model_key()}-numba{numba.__version__}" / name


def compile_model(package: Path) -> dict:
    """Compile the solver and model of the wcr copy ``package`` (a folder) ahead of time into the
    extension module it will carry (radau.EXTENSION, next to radau.py), if it holds the solver;
    returns {path below the package: SHA-256} for the slave script ({} if there is nothing to
    compile, or no Numba or C compiler: the FMU then compiles at its first run, with a warning).

    Compiling takes about 20 s, so the result is kept in BUILD_DIR/compiled per version of the code
    it is made from (compiled_model_key: one for the FMI 2.0 and the FMI 3.0 robot), Python ABI
    and Numba version."""
    import hashlib
    import subprocess
    import sys
    import warnings
    package = Path(package)
    if not (package / "solver" / "radau.py").is_file():
        return {}
    import importlib.util
    if importlib.util.find_spec("numba") is None:
        return {}
    kept = kept_compiled_model()
    name = kept.name
    relative = kept.relative_to(BUILD_DIR).as_posix()
    # only an extension this wcr compiled into the (trusted) build folder is shipped; compiled
    # under that folder's lock, so that processes building at once compile it once and no entry
    # of its manifest is lost
    with build_lock(BUILD_DIR):
        if not (kept.is_file() and built_here(BUILD_DIR, relative, kept)):
            code = ("import importlib, sys; sys.path.insert(0, sys.argv[1]); "
                    "jit = importlib.import_module(sys.argv[2] + '.physics.jit'); "
                    "radau = importlib.import_module(sys.argv[2] + '.solver.radau'); "
                    "jit.compile_ahead_of_time({n: getattr(radau, n) for n in radau.ENTRY_POINTS}, "
                    "radau.EXTENSION, sys.argv[3])")
            out = Path(tempfile.mkdtemp(prefix="wcr_aot_"))
            try:
                # the compiler's own temporary files in ``out`` too: removed below also when a
                # Ctrl-C ends the child
                done = subprocess.run([sys.executable, "-c", code, str(package.parent), package.name, str(out)],
                                      capture_output=True, text=True, env=child_env(out))
                if done.returncode != 0 or not (out / name).is_file():
                    warnings.warn(f"the model could not be compiled ahead of time (the FMU will compile "
                                  f"it at its first run on each machine):\n{done.stderr[-2000:]}")
                    return {}
                if shutil.which("strip"):       # its debugging symbols: half of its 0.9 MB, which
                    subprocess.run(["strip", "--strip-unneeded", str(out / name)])  # masters unpack at every run
                kept.parent.mkdir(parents=True, exist_ok=True)
                fd, incoming = tempfile.mkstemp(dir=kept.parent, prefix=f".{kept.name}.", suffix=".incoming")
                with os.fdopen(fd, "wb") as dst, open(out / name, "rb") as src:
                    shutil.copyfileobj(src, dst)
                os.chmod(incoming, 0o644)
                os.replace(incoming, kept)
                trusted, reason = trusted_build_dir(BUILD_DIR)
                if reason is not None:
                    raise RuntimeError(f"the build folder {BUILD_DIR} cannot hold compiled models: {reason}")
                _record_built(trusted, relative, kept)
            finally:
                shutil.rmtree(out, ignore_errors=True)
    target = package / "solver" / name
    shutil.copyfile(kept, target)
    digest = hashlib.sha256(target.read_bytes()).hexdigest()
    if not built_here(BUILD_DIR, relative, target):     # changed between the check and the copy
        raise RuntimeError(f"{kept} changed while it was copied into the FMU: build again")
    return {f"solver/{name}": digest}


def complete_model_description(fmu: Path, spec: FmuSpec) -> None:
    """Rewrite modelDescription.xml inside ``fmu`` with units, ModelStructure and DefaultExperiment,
    and drop the binaries of UNTESTED_PLATFORMS."""
    with zipfile.ZipFile(fmu) as z:
        members = {name: z.read(name) for name in z.namelist()
                   if not name.startswith(tuple(f"binaries/{p}/" for p in UNTESTED_PLATFORMS))}
    root = ET.fromstring(members["modelDescription.xml"])
    table = {v.name: v for v in spec.variables}
    scalars = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(scalars)}
    if set(index) != set(table):
        raise RuntimeError(f"{spec.model_name}: the slave's variables differ from the table: "
                           f"{sorted(set(index) ^ set(table))}")

    used_units = []
    for sv in scalars:
        v = table[sv.get("name")]
        real = sv.find("Real")
        if real is not None:
            real.set("unit", v.unit)
            if v.range is not None:         # the range the FMU accepts (it refuses a value outside)
                real.set("min", repr(float(v.range[0])))
                real.set("max", repr(float(v.range[1])))
            if v.unit not in used_units:
                used_units.append(v.unit)

    # UnitDefinitions right after the CoSimulation element (the FMI 2.0 schema's order).
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    units = ET.Element("UnitDefinitions")
    for name in used_units:
        unit = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in variables_module.UNITS[name].items()})
    children = list(root)
    root.insert(children.index(root.find("CoSimulation")) + 1, units)

    for old in root.findall("DefaultExperiment"):
        root.remove(old)
    experiment = ET.Element("DefaultExperiment", startTime="0", stopTime=f"{spec.stop_time:g}",
                            stepSize=f"{spec.step_size:g}")
    children = list(root)
    root.insert(children.index(root.find("ModelVariables")), experiment)

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.Element("InitialUnknowns")
    for sv in scalars:
        v = table[sv.get("name")]
        if v.causality != "output":
            continue
        # Outputs are those at the end of the last step: no direct feedthrough from the inputs.
        ET.SubElement(outputs, "Unknown", index=str(index[v.name]), dependencies="")
        if v.initial == "calculated":
            deps = " ".join(str(i) for i in sorted(index[d] for d in v.depends_on))
            ET.SubElement(initial, "Unknown", index=str(index[v.name]), dependencies=deps)
    if len(initial):
        structure.append(initial)

    xml = minidom.parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    xml = b"\n".join(line for line in xml.splitlines() if line.strip()) + b"\n"
    members["modelDescription.xml"] = xml
    _write_members(fmu, members)


def _write_members(fmu: Path, members: dict) -> None:
    """Rewrite the zip file ``fmu`` with ``members`` (name: bytes, in this order). Stored, not
    deflated: masters unpack the FMU at every run, and inflating its binaries costs more than
    reading the larger file (measured: about 5 ms of a 30 ms run with fmpy)."""
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_STORED) as z:
        for name, data in members.items():
            z.writestr(name, data)


def carries_compiled_model(fmu: Path) -> bool:
    """True if ``fmu`` carries its model compiled ahead of time (compile_model); False if there is
    no such file yet (``wcr build`` asks before building)."""
    from ..solver import radau
    if not Path(fmu).is_file():
        return False
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        if any(f"/solver/{radau.EXTENSION}." in name for name in names):
            return True
        return any(f"solver/{radau.EXTENSION}." in name for archive in names if archive.endswith(".zip")
                   and archive.startswith("resources/") for name in packed_members(z.read(archive)))


HOME_LIBRARY = "libwcr_python_home.so"


def make_self_loading(fmu: Path, spec: FmuSpec, source_dir: Path | None = None,
                      platform: str = "linux64") -> None:
    """Let ``fmu`` bring up the Python that built it in a host that is not Python (issue 14):

    * resources/wcr_python.json records that Python (version, home, libpython, site-packages) and
      resources/requirements.txt the versions of the packages the model was built and tested
      with (``pythonfmu deploy -f <fmu>`` installs them);
    * the binary declares libpython as a dependency, found through an rpath to its folder;
    * a tiny library (fmu_src/python_home.c, compiled here, next to the binary) sets the
      interpreter's home before pythonfmu starts it (only where Python is not running yet).

    ``platform``: the binaries' folder (``linux64`` in FMI 2.0, ``x86_64-linux`` in FMI 3.0).
    The slave script does the rest (host_env.adopt_building_python). patchelf comes from PyPI;
    without it, a C compiler or a shared libpython the FMU is left as pythonfmu made it (hosts
    then need the settings of ``wcr host-env``), with a warning."""
    import json
    import subprocess
    import sys
    import warnings
    from . import host_env

    with zipfile.ZipFile(fmu) as z:
        members = {name: z.read(name) for name in z.namelist()}
    members[f"resources/{host_env.REQUIREMENTS}"] = ("\n".join(host_env.requirement_lines()) + "\n").encode()
    binary_name = f"binaries/{platform}/{spec.model_name}.so"
    try:
        record = host_env.building_python()
        patchelf = shutil.which("patchelf") or shutil.which("patchelf", path=str(Path(sys.executable).parent))
        compiler = c_compiler()
        if binary_name not in members or not patchelf or not compiler:
            raise RuntimeError("patchelf or a C compiler is missing")
        for what, folder in (("the folder of libpython", str(Path(record["libpython"]).parent)),
                             ("the Python home", record["home"])):
            # the loader follows the rpath before any code of the FMU runs: only a trusted one
            if host_env.trusted_folder(folder)[1] is not None:
                raise RuntimeError(f"{what} {folder} is not trusted ({host_env.trusted_folder(folder)[1]}): "
                                   "no rpath or home is recorded to it")
        members[f"resources/{host_env.RECORD}"] = (json.dumps(record, indent=2) + "\n").encode()
        with tempfile.TemporaryDirectory(prefix="wcr_elf_") as tmp:
            binary, home_library = Path(tmp) / "model.so", Path(tmp) / HOME_LIBRARY
            binary.write_bytes(members[binary_name])
            if shutil.which("strip"):   # pythonfmu's symbol tables: 104 of its 440 KB, which
                # masters unpack at every run (before patchelf, which strip may not preserve)
                subprocess.run(["strip", "--strip-unneeded", str(binary)], check=True, capture_output=True)
            subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-s", "-o", str(home_library),
                            f"-DWCR_BUILT_HOME={json.dumps(record['home'])}",
                            f"-DWCR_BUILT_STDLIB_OS={json.dumps(record['stdlib'] + '/os.py')}",
                            str(Path(source_dir or slave_scripts_dir()) / "python_home.c")],
                           check=True, capture_output=True)
            libdir = str(Path(record["libpython"]).parent)
            subprocess.run([patchelf, "--add-needed", Path(record["libpython"]).name,
                            "--add-needed", HOME_LIBRARY, "--set-rpath", f"$ORIGIN:{libdir}",
                            str(binary)], check=True, capture_output=True)
            members[binary_name] = binary.read_bytes()
            members[f"binaries/{platform}/{HOME_LIBRARY}"] = home_library.read_bytes()
    except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
        warnings.warn(f"{fmu.name} will need `wcr host-env` settings in hosts that are not Python: {exc}")
    _write_members(fmu, members)


def c_compiler() -> str | None:
    """The system's C compiler (cc or gcc) the build compiles its small libraries with, or None."""
    return shutil.which("cc") or shutil.which("gcc")


def fmi2_headers() -> Path | None:
    """The folder of the FMI 2.0 headers that fmpy ships, or None."""
    try:
        import fmpy
    except ImportError:
        return None
    folder = Path(fmpy.__file__).parent / "c-code"
    return folder if (folder / "fmi2Functions.h").is_file() else None


#: Written by add_fmi2_guard: the SHA-256 of the guard's source the FMU's binary was built from.
GUARD_RECORD = "resources/fmi2_guard.sha256"


def guard_digest(source_dir: Path | None = None) -> str | None:
    """SHA-256 of fmu_src/fmi2_guard.c and the header it includes, or None where the guard cannot
    be built here (no C compiler or FMI headers, or no source)."""
    source = Path(source_dir or slave_scripts_dir()) / stack_defects.GUARD_SOURCE
    if not source.is_file() or not c_compiler() or fmi2_headers() is None:
        return None
    return _guard_sources_digest(source)


def guard_defines() -> list:
    """What both guards take from the Python side when they are compiled (one source for each
    fact): the largest serialized FMU state the slaves read (state_format.MAX_BYTES), beyond
    which the guard refuses fmi2DeSerializeFMUstate before a byte is read."""
    from .state_format import MAX_BYTES
    return [f"-DWCR_MAX_STATE_BYTES={MAX_BYTES}"]


def _guard_sources_digest(source: Path) -> str | None:
    """SHA-256 of a guard's C source followed by the header both guards include
    (stack_defects.GUARD_COMMON, beside it) and the definitions it is compiled with
    (:func:`guard_defines`): a change to any rebuilds the guard. None where the header is
    missing."""
    import hashlib
    common = source.parent / stack_defects.GUARD_COMMON
    if not common.is_file():
        return None
    return hashlib.sha256(source.read_bytes() + common.read_bytes()
                          + " ".join(guard_defines()).encode()).hexdigest()


def add_fmi2_guard(fmu: Path, spec: FmuSpec, source_dir: Path | None = None) -> bool:
    """Put the FMI 2.0 guard (fmu_src/fmi2_guard.c, compiled here with the system's C compiler
    against fmpy's FMI 2.0 headers) in front of pythonfmu's binary: the guard becomes
    ``binaries/linux64/<model>.so`` and pythonfmu's binary ``<model>_pythonfmu.so`` next to it
    (stack_defects.fmi2_guard says what it fixes). Without a C compiler or the headers the FMU
    keeps pythonfmu's binary alone, with a warning, and works as before. True if added."""
    import subprocess

    def compile_guard(members: dict, guard: Path) -> str:
        compiler, headers = c_compiler(), fmi2_headers()
        if not compiler or headers is None:
            raise RuntimeError("no C compiler (cc or gcc) or no FMI 2.0 headers (fmpy's c-code)")
        subprocess.run([compiler, "-shared", "-fPIC", "-O2", f"-I{headers}", *guard_defines(), "-o", str(guard),
                        str(Path(source_dir or slave_scripts_dir()) / stack_defects.GUARD_SOURCE),
                        "-ldl", "-lpthread"], check=True, capture_output=True, text=True)
        return guard_digest(source_dir)
    return _put_guard(fmu, f"binaries/linux64/{spec.model_name}", compile_guard, GUARD_RECORD,
                      "FMI 2.0 guard (pythonfmu's binary alone: see wcr/stack_defects.py, fmi2_guard)")


def _put_guard(fmu: Path, binary: str, compile_guard, record: str, what: str) -> bool:
    """What add_fmi2_guard and add_fmi3_guard share: ``compile_guard(members, guard)`` compiles
    the guard for the FMU of these members into the file ``guard`` and returns the digest of its
    source; the guard takes the place of the binary ``<binary>.so``, which becomes
    ``<binary>_pythonfmu.so`` beside it, the digest is written to the member ``record``, and the
    FMU is rewritten. If that fails (the binary missing or guarded already, no compiler, a
    compile error) the FMU stays as it was, with a warning that it is built without its
    ``what``. True if added."""
    import subprocess
    import warnings
    with zipfile.ZipFile(fmu) as z:
        members = {name: z.read(name) for name in z.namelist()}
    binary_name, inner_name = f"{binary}.so", f"{binary}{stack_defects.GUARDED_SUFFIX}"
    try:
        if binary_name not in members or inner_name in members:
            raise RuntimeError(f"{binary_name} is missing or guarded already")
        with tempfile.TemporaryDirectory(prefix="wcr_guard_") as tmp:
            guard = Path(tmp) / "guard.so"
            digest = compile_guard(members, guard)
            if shutil.which("strip"):
                subprocess.run(["strip", "--strip-unneeded", str(guard)], capture_output=True)
            guarded = {}
            for name, data in members.items():          # the guard where the binary was
                guarded[name] = guard.read_bytes() if name == binary_name else data
                if name == binary_name:
                    guarded[inner_name] = data
            guarded[record] = (digest + "\n").encode()
    except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or ""
        warnings.warn(f"{fmu.name} is built without its {what}: {exc} {detail[-2000:]}")
        return False
    _write_members(fmu, guarded)
    return True


def compile_ahead(fmu: Path) -> float:
    """Run ``fmu`` briefly in a child process so that, where it does not carry its model compiled
    ahead of time, Numba's compiled model lands in the per-user code cache (code_cache.py) now,
    not in a user's first simulation; returns the seconds it took."""
    import subprocess
    import sys
    import time
    code = "import sys, fmpy; fmpy.simulate_fmu(sys.argv[1], stop_time=0.01, output_interval=0.01)"
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, str(fmu)], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{Path(fmu).name} did not run after its build:\n{done.stderr[-3000:]}")
    return time.perf_counter() - t0


def build_all(dest_dir: Path = BUILD_DIR, log=print) -> list:
    """Build every FMU of the project into ``dest_dir``. ``log`` receives a line per FMU."""
    import time
    out = []
    for spec in FMUS:
        t0 = time.perf_counter()
        fmu = build(spec, Path(dest_dir))
        log(f"built {fmu} ({fmu.stat().st_size / 1024:.0f} KiB, {time.perf_counter() - t0:.1f} s)")
        if "fmi.code_cache" in spec.modules:
            if carries_compiled_model(fmu):
                log("  it carries its model compiled ahead of time: no machine compiles it")
            else:
                log(f"  its model could not be compiled ahead of time; compiled for this machine "
                    f"instead ({compile_ahead(fmu):.1f} s)")
        out.append(fmu)
    return out


def ensure_all(build_dir: Path = BUILD_DIR) -> list:
    """Every FMU of the project in ``build_dir``, (re)built where missing or stale."""
    out = []
    with build_lock(build_dir):
        for spec in FMUS:
            fmu = Path(build_dir) / f"{spec.model_name}.fmu"
            out.append(fmu if is_current(fmu) else build(spec, Path(build_dir)))
    return out


# --- FMI 3.0 (`wcr build --fmi 3`): co-simulation and model exchange with pythonfmu3 ----------

#: The FMI 3.0 robot: its own slave script over the same variable table; its file is
#: FMI3_FILE (the class, hence modelIdentifier, stays WallClimbingRobot).
FMI3_FMU = FmuSpec("WallClimbingRobot", "wcr_robot_fmi3_slave.py", variables_module.ROBOT_VARIABLES,
                   ("fmi.fmi3_slave", "fmi.code_cache", "fmi.host_env"))
FMI3_FILE = "WallClimbingRobot-fmi3.fmu"
#: The FMI 3.0 waypoint guide (co-simulation): the FMI 2.0 guide's variables from the same table
#: plus its waypoints as a Float64 array (wcr/fmi/fmi3_guide.py); written beside the robot's.
FMI3_GUIDE = FmuSpec("WaypointGuide", "wcr_guide_fmi3_slave.py", variables_module.GUIDE_VARIABLES,
                     ("fmi.fmi3_guide", "fmi.code_cache", "fmi.host_env"), 90.0)
FMI3_SPECS = (FMI3_FMU, FMI3_GUIDE)
#: The FMU states each FMI 3.0 FMU supports (the guide has none).
_FMI3_STATES = {"WallClimbingRobot": True, "WaypointGuide": False}


def fmi3_file(spec: FmuSpec = FMI3_FMU) -> str:
    """The file name of an FMI 3.0 FMU: ``<model>-fmi3.fmu`` (beside the FMI 2.0 ``<model>.fmu``)."""
    return f"{spec.model_name}-fmi3.fmu"


def _fmi3_spec_of(fmu: Path) -> FmuSpec:
    for spec in FMI3_SPECS:
        if Path(fmu).name == fmi3_file(spec):
            return spec
    raise KeyError(f"{Path(fmu).name}: no FMI 3.0 FMU of this project has this name")


def build_fmi3(dest_dir: Path = BUILD_DIR, source_dir: Path | None = None, guard: bool = True,
               spec: FmuSpec = FMI3_FMU) -> Path:
    """:func:`_build_fmi3` holding the build folder's lock."""
    with build_lock(dest_dir):
        return _build_fmi3(dest_dir, source_dir, guard, spec)


def _build_fmi3(dest_dir: Path = BUILD_DIR, source_dir: Path | None = None, guard: bool = True,
                spec: FmuSpec = FMI3_FMU) -> Path:
    """Build the FMI 3.0 FMU of ``spec`` (``WallClimbingRobot-fmi3.fmu``, co-simulation and model
    exchange; FMI3_GUIDE: ``WaypointGuide-fmi3.fmu``, co-simulation) into
    ``dest_dir`` with pythonfmu3, complete its modelDescription.xml (fmi3_model_description), let
    C hosts load it with no environment (make_self_loading) and put the FMI 3.0 guard in front
    of pythonfmu3's binary (add_fmi3_guard; ``guard=False``: pythonfmu3's binary alone, for the
    tests that measure its defects)."""
    import subprocess
    import sys
    dest_dir = _trusted_dest(dest_dir)
    private = private_package_name(spec)
    fmu = dest_dir / fmi3_file(spec)
    with tempfile.TemporaryDirectory(prefix="wcr_fmu3_") as tmp:
        staging = Path(tmp) / "stage"
        staging.mkdir()
        staged_script = _stage(spec, source_dir, staging, private)
        out = Path(tmp) / "out"
        states = _FMI3_STATES[spec.model_name]
        code = ("import sys; from pythonfmu3.builder import FmuBuilder; "
                "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=[sys.argv[3]], "
                f"canGetAndSetFMUState={states}, canSerializeFMUState={states})")
        done = subprocess.run([sys.executable, "-c", code, str(staged_script), str(out), str(staging / private)],
                              capture_output=True, text=True, env=child_env(Path(tmp) / "tmp"))
        if done.returncode != 0:
            raise RuntimeError(f"pythonfmu3 could not build {fmu.name}:\n{done.stderr[-3000:]}")
        made = out / fmu.name               # pythonfmu3 names it <model>.fmu
        os.replace(out / f"{spec.model_name}.fmu", made)
        fmi3_model_description(made, spec)
        make_self_loading(made, spec, source_dir, platform=stack_defects.FMI3_PLATFORM)
        if guard:
            add_fmi3_guard(made, source_dir, spec)
        _install(made, fmu)
    return fmu


#: Written by add_fmi3_guard: the SHA-256 of the guard's source the FMU's binary was built from.
FMI3_GUARD_RECORD = "resources/fmi3_guard.sha256"


def fmi3_guard_digest(source_dir: Path | None = None) -> str | None:
    """SHA-256 of fmu_src/fmi3_guard.c and the header it includes, or None where the guard cannot
    be built here."""
    source = Path(source_dir or slave_scripts_dir()) / stack_defects.FMI3_GUARD_SOURCE
    headers = fmi2_headers()
    if not source.is_file() or not c_compiler() or headers is None or not (headers / "fmi3Functions.h").is_file():
        return None
    return _guard_sources_digest(source)


def _fmi3_guard_options(root) -> list:
    """The guard's compile options for the FMU of modelDescription ``root``: its one Float64
    array (WCR_ARRAY_VR, WCR_ARRAY_SIZE: the number of its elements) and whether it has Int32
    variables (WCR_INT32); none for the robot, whose variables are Float64, Boolean and String
    scalars."""
    options = []
    variables = root.find("ModelVariables")
    if variables.find("Int32") is not None:
        options.append("-DWCR_INT32")
    arrays = [v for v in variables if v.find("Dimension") is not None]
    if len(arrays) > 1 or any(v.tag != "Float64" for v in arrays):
        raise RuntimeError("the FMI 3.0 guard handles one Float64 array per FMU")
    for v in arrays:
        size = 1
        for d in v.findall("Dimension"):
            size *= int(d.get("start"))
        options += [f"-DWCR_ARRAY_VR={int(v.get('valueReference'))}u", f"-DWCR_ARRAY_SIZE={size}"]
    return options


def add_fmi3_guard(fmu: Path, source_dir: Path | None = None, spec: FmuSpec = FMI3_FMU) -> bool:
    """Put the FMI 3.0 guard (fmu_src/fmi3_guard.c, compiled with the system's C compiler against
    fmpy's FMI 3.0 headers) in front of pythonfmu3's binary: the guard becomes
    ``binaries/x86_64-linux/<model>.so``, pythonfmu3's binary ``<model>_pythonfmu.so`` next to it
    (stack_defects.fmi3_guard says what it fixes). Without a compiler or the headers the FMU keeps
    pythonfmu3's binary alone, with a warning. True if added."""
    import subprocess

    def compile_guard(members: dict, guard: Path) -> str:
        compiler, headers, digest = c_compiler(), fmi2_headers(), fmi3_guard_digest(source_dir)
        if digest is None:
            raise RuntimeError("no C compiler (cc or gcc) or no FMI 3.0 headers (fmpy's c-code)")
        options = _fmi3_guard_options(ET.fromstring(members["modelDescription.xml"]))
        subprocess.run([compiler, "-shared", "-fPIC", "-O2", f"-I{headers}", *guard_defines(), *options,
                        "-o", str(guard),
                        str(Path(source_dir or slave_scripts_dir()) / stack_defects.FMI3_GUARD_SOURCE),
                        "-ldl", "-lpthread", "-lm"], check=True, capture_output=True, text=True)
        return digest
    return _put_guard(fmu, f"binaries/{stack_defects.FMI3_PLATFORM}/{spec.model_name}", compile_guard,
                      FMI3_GUARD_RECORD,
                      "FMI 3.0 guard (pythonfmu3's binary alone: see wcr/stack_defects.py, fmi3_guard)")


def fmi3_model_description(fmu: Path, spec: FmuSpec = FMI3_FMU) -> None:
    """Complete the FMI 3.0 modelDescription.xml of ``fmu`` from the variable table: min/max
    (the ranges the FMU accepts), nominal values of the states, UnitDefinitions, DefaultExperiment,
    and the capability flags pythonfmu3 0.3.4 writes wrongly (stack_defects.pythonfmu3_flags);
    drop the binaries of UNTESTED_PLATFORMS."""
    from . import fmi3_slave
    with zipfile.ZipFile(fmu) as z:
        members = {name: z.read(name) for name in z.namelist()
                   if not name.startswith("binaries/x86_64-windows/")}
    root = ET.fromstring(members["modelDescription.xml"])
    stack_defects.pythonfmu3_flags(root)
    table = {v.name: v for v in spec.variables}
    units = dict(variables_module.UNITS, **fmi3_slave.EXTRA_UNITS)
    used = []
    for var in root.find("ModelVariables"):
        v = table.get(var.get("name"))
        unit = var.get("unit")
        if unit and unit not in used:
            used.append(unit)
        if v is not None and v.range is not None:
            var.set("min", repr(float(v.range[0])))
            var.set("max", repr(float(v.range[1])))
        if var.get("name") in fmi3_slave.NOMINALS:
            var.set("nominal", repr(fmi3_slave.NOMINALS[var.get("name")]))
    for old in root.findall("UnitDefinitions") + root.findall("DefaultExperiment"):
        root.remove(old)
    unit_defs = ET.Element("UnitDefinitions")
    for name in used:
        unit = ET.SubElement(unit_defs, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in units[name].items()})
    children = list(root)
    root.insert(children.index(root.find("CoSimulation")) + 1, unit_defs)
    experiment = ET.Element("DefaultExperiment", startTime="0", stopTime=f"{spec.stop_time:g}",
                            stepSize=f"{spec.step_size:g}")
    children = list(root)
    root.insert(children.index(root.find("ModelVariables")), experiment)
    xml = minidom.parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    members["modelDescription.xml"] = b"\n".join(line for line in xml.splitlines() if line.strip()) + b"\n"
    _write_members(fmu, members)


def is_current_fmi3(fmu: Path) -> bool:
    """True if ``fmu`` (an FMI 3.0 FMU of FMI3_SPECS, by its file name) exists, was built by this wcr in its (trusted)
    folder, byte for byte as its manifest says (built_here), and carries the wcr code of this
    tree and the guard of this source."""
    fmu = Path(fmu)
    if not fmu.is_file() or not built_here(fmu.parent, fmu.name, fmu):
        return False
    try:
        spec = _fmi3_spec_of(fmu)
    except KeyError:
        return False
    try:
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            digest = fmi3_guard_digest()
            if digest is not None and (FMI3_GUARD_RECORD not in names or
                                       z.read(FMI3_GUARD_RECORD).decode().strip() != digest):
                return False            # built without the guard, or with another version of it
        return (f"resources/{private_package_name(spec)}/__init__.py" in names and
                f"resources/{script_module_name(spec, staged_script_text(spec))}.py" in names)
    except (OSError, zipfile.BadZipFile):
        return False


def ensure_fmi3(build_dir: Path = BUILD_DIR, spec: FmuSpec = FMI3_FMU) -> Path:
    """The FMI 3.0 FMU of ``spec`` (``WallClimbingRobot-fmi3.fmu``) in ``build_dir``, (re)built
    where missing or stale."""
    fmu = Path(build_dir) / fmi3_file(spec)
    with build_lock(build_dir):
        return fmu if is_current_fmi3(fmu) else build_fmi3(build_dir, spec=spec)
