"""The Python an FMU runs on: recorded when it is built, brought up by itself in a host that is
not Python, and checked before the model is imported.

pythonfmu 0.7.0's binary does not link libpython: a Python host has it loaded already, a C or C++
host does not. The build (build.py, make_self_loading) therefore records the building Python in
the FMU (``resources/wcr_python.json``), makes the binary declare libpython with an rpath, and
adds a tiny library whose constructor sets the interpreter's home before pythonfmu starts it
(fmu_src/python_home.c). The slave script then calls :func:`adopt_building_python` and
:func:`require` before it imports anything else (an FMI 3.0 one calls :func:`start_fmi3`, which
does that and imports the model). A Python host is left exactly as it is.

This module uses the standard library only (and imports nothing but os and sys at import time):
the slave script loads it before any extension module can be loaded, by path or (the robot's
FMI 2.0 FMU) from the archive of the FMU's sources with zipimport, and then checks that archive
with :func:`open_sources`.
"""
from __future__ import annotations

import os
import sys

RECORD = "wcr_python.json"          # in the FMU's resources
REQUIREMENTS = "requirements.txt"   # in the FMU's resources, for `pythonfmu deploy`
#: Set to the home (sys.prefix) of another interpreter of the same version to run the FMU on it
#: in a host that is not Python (another machine); PYTHONHOME, if set, is honoured as well.
HOME_VARIABLE = "WCR_PYTHONHOME"

#: Imported at instantiation: what the model needs (module -> the package that provides it).
NEEDED = {"numpy": "numpy", "scipy.integrate": "scipy"}
#: Optional: without it (and without a compiled model that fits this Python) the model runs on
#: SciPy's Radau (slower), and says so.
OPTIONAL = {"numba": "numba"}


# --- which folders may hold code this process runs ---------------------------------------------

def trusted_folder(folder):
    """``(resolved folder, None)`` if the existing ``folder`` may hold code or data this process
    runs or reads back, else ``(None, reason)``: the one trust check of the FMUs and the build
    (the code cache, the build folder, the recorded site-packages; fmu_src/python_home.c does
    the same in C). The folder is resolved once (symlinks followed) and every folder of the
    resolved chain must be a folder owned by this user or root and not writable by group or
    others (a root-owned sticky folder above it, such as /tmp, is fine). Callers use the
    resolved path: nobody else can re-point any part of it afterwards."""
    import stat
    uid = os.getuid() if hasattr(os, "getuid") else None
    real = os.path.realpath(folder)
    path, first = real, True
    while True:
        try:
            st = os.stat(path)
        except OSError as error:
            return None, f"{path}: {error.strerror}"
        if not stat.S_ISDIR(st.st_mode):
            return None, f"{path} is not a folder"
        if uid is not None:
            if st.st_uid not in (uid, 0):
                return None, f"{path} belongs to another user (uid {st.st_uid})"
            writable = st.st_mode & 0o022
            if writable and not (not first and st.st_uid == 0 and st.st_mode & stat.S_ISVTX):
                who = "group and others" if writable == 0o022 else "group" if writable & 0o020 else "others"
                return None, f"{path} is writable by {who} (mode {stat.S_IMODE(st.st_mode):o})"
        parent = os.path.dirname(path)
        if parent == path:
            return real, None
        path, first = parent, False


# --- at build time -----------------------------------------------------------------------------

def libpython() -> str:
    """The shared libpython of this interpreter."""
    import sysconfig
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and not name.endswith(".a") and os.path.exists(os.path.join(libdir, name)):
            return os.path.join(libdir, name)
    raise FileNotFoundError(
        f"no shared libpython next to {sys.executable}: this interpreter was built without "
        "--enable-shared, so a C host cannot load it; use a Python built with a shared library "
        "(Debian: apt-get install libpython3.X; pyenv: PYTHON_CONFIGURE_OPTS=--enable-shared)")


def site_packages() -> list:
    """The folders of installed packages of this environment (a venv's included)."""
    import sysconfig
    paths = []
    for key in ("purelib", "platlib"):
        p = sysconfig.get_paths()[key]
        if p not in paths:
            paths.append(p)
    return paths


def building_python() -> dict:
    """What an FMU records about the Python that built it (resources/wcr_python.json)."""
    import sysconfig
    return {"version": "%d.%d.%d" % sys.version_info[:3], "executable": sys.executable,
            "home": sys.base_prefix, "stdlib": sysconfig.get_paths()["stdlib"],
            "libpython": libpython(), "site_packages": site_packages()}


def requirement_lines() -> list:
    """``name==version`` of every package the model needs (and of the optional ones installed),
    as installed in this environment: the versions an FMU is built and tested with."""
    from importlib import metadata
    lines = []
    for package in (*NEEDED.values(), *OPTIONAL.values()):
        try:
            lines.append(f"{package}=={metadata.version(package)}")
        except metadata.PackageNotFoundError:
            if package not in OPTIONAL.values():
                raise
    return lines


def host_environment() -> dict:
    """The settings that make any C host run this interpreter without the FMU's own bring-up."""
    return {"LD_PRELOAD": libpython(), "PYTHONHOME": sys.base_prefix,
            "PYTHONPATH": os.pathsep.join(site_packages())}


def shell_lines() -> str:
    return "\n".join(f"export {k}={v}" for k, v in host_environment().items())


# --- in the FMU, before the model is imported --------------------------------------------------

def python_host() -> bool:
    """True if the process is a Python program. An interpreter that pythonfmu's binary started
    (Py_Initialize in a C host) has no command line."""
    return bool(getattr(sys, "orig_argv", ()))


def _loaded_libpython() -> str | None:
    with open("/proc/self/maps") as maps:
        for line in maps:
            path = line.rstrip("\n").split(" ")[-1]
            if os.path.basename(path).startswith("libpython"):
                return path
    return None


def promote_libpython() -> None:
    """Make the loaded libpython's symbols global, so that extension modules (which do not link
    libpython) can be loaded: in a C host it came in as a dependency of the FMU's binary, which
    the host loaded with RTLD_LOCAL. ctypes is an extension module itself, so the import
    system's own loader opens libpython once more with RTLD_GLOBAL (it then finds no module
    init function in it, which is expected)."""
    path = _loaded_libpython()
    if path is None:
        return
    from importlib.machinery import ExtensionFileLoader
    from importlib.util import spec_from_file_location
    flags = sys.getdlopenflags()
    sys.setdlopenflags(os.RTLD_GLOBAL | os.RTLD_NOW)
    try:
        loader = ExtensionFileLoader("_wcr_libpython", path)
        loader.create_module(spec_from_file_location("_wcr_libpython", path, loader=loader))
    except ImportError:
        pass                               # "does not define module export function": expected
    finally:
        sys.setdlopenflags(flags)


#: Why recorded folders were not used (require() names them where something is then missing).
SKIPPED: list = []


def usable_site_packages(paths) -> list:
    """The resolved folders of ``paths`` that pass :func:`trusted_folder`; each one skipped is
    noted in SKIPPED with its reason (a missing one quietly: nothing can be planted there)."""
    usable = []
    for path in paths:
        if not isinstance(path, str) or not os.path.isdir(path):
            continue
        real, reason = trusted_folder(path)
        if reason is not None:
            SKIPPED.append(f"the recorded site-packages {path} is not used: {reason}")
        elif real not in sys.path and real not in usable:
            usable.append(real)
    return usable


def adopt_building_python(resources) -> None:
    """In a host that is not Python: libpython's symbols made global, and the building
    environment's site-packages put on sys.path if this is the interpreter that built the FMU
    and they pass :func:`trusted_folder` (else skipped, with the reason in SKIPPED). Nothing in
    a Python host."""
    if python_host() or not sys.platform.startswith("linux"):
        return
    promote_libpython()
    import json
    try:
        with open(os.path.join(resources, RECORD)) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return
    if os.path.realpath(sys.base_prefix) == os.path.realpath(record.get("home", "")):
        sys.path.extend(usable_site_packages(record.get("site_packages", [])))


def require(model_name: str, resources, compiled_model: str | None = None, carried=None) -> list:
    """Import what the model needs; raise ImportError naming what is missing and how to install
    it (fmi2Instantiate then returns NULL). Returns the notes about missing optional packages.
    ``compiled_model``: the path (below ``resources``, no suffix) of the model compiled ahead of
    time that the FMU may carry, as a file there or, where ``carried`` is given (the paths below
    ``resources`` its sources archive holds), in its archive; one that fits this Python makes
    Numba unnecessary."""
    import importlib
    import importlib.util
    missing, notes = [], []
    for module, package in NEEDED.items():
        try:
            # numpy is imported with the model anyway; SciPy only where its solvers run, so
            # in a Python host it is only looked for. In a host that is not Python it is
            # imported now, so that its extensions are loaded before the FMU registers its exit
            # handler (stack_defects.end_interpreter_before_extensions).
            if module == "numpy" or not python_host():
                importlib.import_module(module)
            elif importlib.util.find_spec(module.split(".")[0]) is None:
                raise ModuleNotFoundError(f"No module named {module.split('.')[0]!r}")
        except Exception as exc:               # ImportError, or a broken install (an interrupt is
            # no missing package: it leaves like the ImportError below, failing fmi2Instantiate)
            missing.append(f"{package} is missing ({exc})")
    if missing:
        requirements = os.path.join(resources, REQUIREMENTS)
        text = (f"{model_name} cannot start: {'; '.join(missing)} in the Python at "
                f"{sys.prefix} (Python {sys.version.split()[0]}). Install what the FMU was built "
                f"with: pythonfmu deploy -f {model_name}.fmu, or python -m pip install -r "
                f"{requirements}")
        if SKIPPED:
            text += (f". Skipped: {'; '.join(SKIPPED)}: make those folders yours (or root's) and "
                     "not writable by group or others (chmod go-w), or name trusted ones in PYTHONPATH")
        # pythonfmu forwards this message only when the master turned logging on: say it on
        # stderr too, the one channel left.
        print(text, file=sys.stderr, flush=True)
        raise ImportError(text)
    if compiled_model:
        from importlib.machinery import EXTENSION_SUFFIXES
        if carried is not None:
            if any(compiled_model + suffix in carried for suffix in EXTENSION_SUFFIXES):
                return notes
        elif any(os.path.isfile(os.path.join(resources, compiled_model + suffix)) for suffix in EXTENSION_SUFFIXES):
            return notes
    for module, package in OPTIONAL.items():  # only looked for: imported when first used
        if importlib.util.find_spec(module) is None:
            notes.append(f"{package} is not installed: the model runs on SciPy's Radau, several "
                         f"times slower (python -m pip install {package} to compile it)")
    return notes


# --- the start of the robot's FMI 2.0 copy of wcr, packed as one archive (build.pack_sources) ---

#: The folder of a sources archive (build.pack_sources) that holds pythonfmu's own Python package,
#: which pythonfmu's builder would otherwise leave as 12 loose files in the FMU's resources.
BUNDLED_PYTHONFMU = "pythonfmu/"


def open_sources(archive, sha256: str, ran: dict, compiled=()) -> dict:
    """The Python sources of an FMU's copy of wcr that its build packed into the zip file
    ``archive`` (build.pack_sources): {path below the package: bytes}, read once and checked
    against ``sha256``, the SHA-256 the build wrote into the slave script, before any of it runs
    (the package is then imported from these bytes: code_cache.import_core). The archive also
    holds the extension modules ``compiled`` names (paths below the package: the model compiled
    ahead of time) and pythonfmu's package below BUNDLED_PYTHONFMU. ``ran``: what the slave
    script ran of the archive before it could check it (this module, read with zipimport: see
    the script), {path: bytes}, which must be those bytes. ImportError, with the reason, if
    anything does not match or the archive holds anything else. Call it after
    :func:`adopt_building_python` (it loads extension modules: hashlib, zipfile, zlib)."""
    import hashlib
    import io
    import zipfile
    name = os.path.basename(archive)
    try:
        with open(archive, "rb") as f:
            data = f.read()
    except OSError as error:
        raise ImportError(f"{name}: {error.strerror}: the FMU is incomplete") from None
    if hashlib.sha256(data).hexdigest() != sha256:
        raise ImportError(f"{name} does not match the digest its build recorded: the FMU is damaged")
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        infos = z.infolist()
        sources = {info.filename: z.read(info) for info in infos}
    if len(sources) != len(infos) or any(not (n.endswith(".py") or n in compiled) or n.startswith("/")
                                         or ".." in n.split("/") for n in sources):
        raise ImportError(f"{name} holds something else than the Python sources of one package")
    if any(sources.get(path) != source for path, source in ran.items()):
        raise ImportError(f"{name} changed while the FMU was loading it")
    return sources


def standalone(name: str, source: bytes, origin: str):
    """The standard-library-only module ``name`` made of ``source`` (bytes that
    :func:`open_sources` checked; ``origin``: its path, for tracebacks), outside its package:
    what the slave script needs before the package can be imported (stack_defects, code_cache)."""
    import types
    module = types.ModuleType(name)
    module.__file__ = origin
    exec(compile(source, origin, "exec", dont_inherit=True), module.__dict__)
    return module


def start_fmi2(this, package: str, resources, model_name: str, module: str, sources_sha256: str,
               ran: dict, compiled: dict):
    """``package.module`` of the robot's FMI 2.0 FMU, imported at its first instantiation in a
    process, and the notes to log about optional packages: the rest of its slave script, which
    loaded this module (``this``) from the stored member fmi/host_env.py of
    ``resources/<package>.zip`` with zipimport (no extension module may load before
    :func:`adopt_building_python` in a host that is not Python) and ran it; ``ran`` holds those
    bytes. Here, in order: the interpreter that
    built the FMU is adopted (a host that is not Python); the archive is read once and checked
    against ``sources_sha256`` with what was ran of it (:func:`open_sources`); that interpreter
    is ended cleanly at exit, also if this instantiation fails below
    (stack_defects.end_interpreter_before_extensions); what the model needs is checked
    (:func:`require`: a missing package fails fmi2Instantiate with its name); the package is
    imported from the checked bytes through its code_cache (compiled code cached across runs;
    ``compiled``: the SHA-256 of its extension modules by path below the package).

    pythonfmu 0.7.0 compiles the whole slave script again at every instantiation (findClass), so
    the script keeps only what a later instantiation runs; this is its first one's work."""
    archive = os.path.join(resources, package + ".zip")
    adopt_building_python(resources)
    sources = open_sources(archive, sources_sha256, ran, compiled)

    def part(relative):
        """A standard-library-only module of the copy, from the checked sources."""
        return standalone(f"{package}_{os.path.basename(relative)[:-3]}", sources[relative],
                          os.path.join(archive, relative))

    part("stack_defects.py").end_interpreter_before_extensions(resources, model_name)
    notes = require(model_name, resources, f"{package}/solver/_radau_aot",
                    {f"{package}/{relative}" for relative in sources})
    code_cache = part("fmi/code_cache.py")
    code_cache.HOST_ENV = this
    return code_cache.import_core(package, resources, module, compiled, sources, archive), notes


# --- the start of an FMI 3.0 FMU's copy of wcr (its slave script's one call) -------------------

def _load(package: str, resources, relative: str):
    """A standard-library-only module of the FMU's copy ``package`` of wcr, loaded from its file
    ``resources/<package>/<relative>.py`` (this module is loaded so too, outside any package)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"{package}_{os.path.basename(relative)}",
                                                  os.path.join(resources, package, f"{relative}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def start_fmi3(package: str, resources, model_name: str, module: str, compiled: dict,
               compiled_model: str | None = None):
    """``package.module`` of an FMI 3.0 FMU, imported at its first instantiation in a process (its
    slave script loads this module by path and calls this; later instantiations import the module).
    In a host that is not Python the packages of the interpreter that built the FMU are adopted
    first (its home and libpython come from the binary: build.make_self_loading), and that
    interpreter is ended cleanly at exit, also if the instantiation fails below
    (stack_defects.fmi3_end_interpreter_before_extensions, P15: registered again after each
    import). ``compiled_model`` (the robot: its model compiled ahead of time, below
    ``resources``): what the model needs is checked first (:func:`require`: a missing package
    fails the instantiation with its name). The package is imported verified
    (code_cache.import_core, with the digests ``compiled`` of its compiled extensions)."""
    adopt_building_python(resources)
    defects = _load(package, resources, "stack_defects")
    defects.fmi3_end_interpreter_before_extensions(resources, model_name)
    if compiled_model is not None:
        require(model_name, resources, compiled_model)
        defects.fmi3_end_interpreter_before_extensions(resources, model_name)
    slave = _load(package, resources, "fmi/code_cache").import_core(package, resources, module, compiled)
    slave.stack_defects.fmi3_end_interpreter_before_extensions(resources, model_name)
    return slave
