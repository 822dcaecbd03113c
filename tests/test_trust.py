"""Issue 22 items 1-3: no file or folder the FMUs and the build did not verify is used. One trust
check (wcr.fmi.host_env.trusted_folder; fmu_src/python_home.c the same in C): the folder and
every folder above it, symlinks resolved once, owned by the user or root and not writable by
group or others. Before the fix (checked on the unmodified tree): a planted FMU in the build
folder was current, a planted compiled extension was shipped with its digest, an installed wcr
built into a world-writable WCR_CACHE_DIR, the cache kept the unresolved symlink, recorded
site-packages others can write went on sys.path, and the compiled-in Python home was used."""
import os
import subprocess
import shutil
import sys
import zipfile
from pathlib import Path

import pytest

from wcr.fmi import build, code_cache, host_env
from fmu_helpers import robot_fmu

ROOT = Path(__file__).resolve().parent.parent
needs_root = pytest.mark.skipif(os.getuid() != 0, reason="chown to another user needs root")


def _private(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    return folder


def _copy_built(fmu: Path, folder: Path) -> Path:
    """``fmu`` and its manifest entry copied into ``folder``, as a build there leaves them."""
    assert build.is_current(fmu)
    copy = folder / fmu.name
    shutil.copyfile(fmu, copy)
    build._record_built(folder, copy.name, copy)
    return copy


def test_the_trust_check_refuses_others_folders_and_writable_chains(tmp_path):
    mine = _private(tmp_path / "mine")
    assert host_env.trusted_folder(mine) == (str(mine.resolve()), None)
    open_ = _private(tmp_path / "open")
    os.chmod(open_, 0o777)
    inner = _private(open_ / "inner")                  # private itself, but under an open folder
    assert "writable by group and others (mode 777)" in host_env.trusted_folder(inner)[1]
    assert "is writable by" in host_env.trusted_folder(open_)[1]
    link = tmp_path / "link"
    link.symlink_to(mine)
    assert host_env.trusted_folder(link)[0] == str(mine.resolve())     # resolved once


@needs_root
def test_a_folder_of_another_user_is_refused(tmp_path):
    theirs = _private(tmp_path / "theirs")
    os.chown(theirs, 12345, 12345)
    assert "belongs to another user (uid 12345)" in host_env.trusted_folder(theirs)[1]


def test_a_planted_fmu_in_the_build_folder_is_not_current_and_would_be_rebuilt(tmp_path):
    fmu = robot_fmu()
    folder = _private(tmp_path / "build")
    copy = _copy_built(fmu, folder)
    assert build.is_current(copy)                                       # what this wcr built
    with zipfile.ZipFile(fmu) as z:
        members = {n: z.read(n) for n in z.namelist()}
    binary = "binaries/linux64/WallClimbingRobot_pythonfmu.so"
    members[binary] = members[binary] + b"\0planted"                    # same names, other bytes
    with zipfile.ZipFile(copy, "w", zipfile.ZIP_STORED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    assert not build.is_current(copy)


def test_fmus_in_a_build_folder_others_can_write_are_never_current_and_not_built_there(tmp_path):
    fmu = robot_fmu()
    folder = _private(tmp_path / "shared")
    copy = _copy_built(fmu, folder)
    assert build.is_current(copy)
    os.chmod(folder, 0o777)
    assert not build.is_current(copy)
    with pytest.raises(RuntimeError, match="cannot hold FMUs that wcr runs: .* writable by"):
        build.build(build.FMUS[1], folder)


def test_a_planted_compiled_extension_is_never_packed_into_an_fmu(tmp_path, monkeypatch):
    numba = pytest.importorskip("numba")
    from wcr.solver import radau
    import importlib.machinery
    monkeypatch.setattr(build, "BUILD_DIR", _private(tmp_path / "build"))
    package = tmp_path / "staging" / "wcr_0_0_0_planted_wallclimbingrobot"
    (package / "solver").mkdir(parents=True)
    (package / "solver" / "radau.py").write_text("")
    name = radau.EXTENSION + importlib.machinery.EXTENSION_SUFFIXES[0]
    kept = build.BUILD_DIR / "compiled" / f"{package.name}-numba{numba.__version__}" / name
    kept.parent.mkdir(parents=True)
    kept.write_bytes(b"\x7fELF planted by someone else")
    calls = []

    def no_compiler(*args, **kwargs):           # compiling would take 20 s: it fails here at once
        calls.append(args)
        return subprocess.CompletedProcess(args, 1, "", "no compiler in this test")
    monkeypatch.setattr(subprocess, "run", no_compiler)
    with pytest.warns(UserWarning, match="could not be compiled ahead of time"):
        assert build.compile_model(package) == {}                       # not shipped
    assert calls and not (package / "solver" / name).exists()


def test_an_installed_wcr_does_not_build_into_a_cache_folder_others_can_write(tmp_path, monkeypatch):
    shared = _private(tmp_path / "shared")
    os.chmod(shared, 0o777)
    monkeypatch.setenv("WCR_CACHE_DIR", str(shared))
    monkeypatch.setattr(code_cache, "_private", None)
    monkeypatch.setattr(code_cache, "NOTES", [])
    monkeypatch.setattr(build, "in_source_tree", lambda: False)
    where = build.default_build_dir()
    assert shared not in [where, *where.parents]
    assert any(f"the code cache {shared} cannot be used" in n for n in code_cache.NOTES)


def test_the_cache_is_used_by_its_resolved_path_so_re_pointing_a_symlink_changes_nothing(tmp_path, monkeypatch):
    mine, theirs = _private(tmp_path / "mine"), _private(tmp_path / "theirs")
    link = tmp_path / "cache"
    link.symlink_to(mine)
    monkeypatch.setenv("WCR_CACHE_DIR", str(link))
    monkeypatch.setattr(code_cache, "_private", None)
    cache = code_cache.private_cache()
    link.unlink()
    link.symlink_to(theirs)                                             # re-pointed after the check
    assert cache == mine.resolve()
    assert Path(os.path.realpath(cache / "numba")).parent == mine.resolve()


def test_recorded_site_packages_are_used_only_where_the_trust_check_passes(tmp_path, monkeypatch):
    good, writable = _private(tmp_path / "good"), _private(tmp_path / "writable")
    os.chmod(writable, 0o777)
    resources = _private(tmp_path / "resources")
    import json
    (resources / host_env.RECORD).write_text(json.dumps(
        {"home": sys.base_prefix, "site_packages": [str(writable), str(good), str(tmp_path / "gone")]}))
    monkeypatch.setattr(host_env, "python_host", lambda: False)
    monkeypatch.setattr(host_env, "promote_libpython", lambda: None)
    monkeypatch.setattr(host_env, "SKIPPED", [], raising=False)
    monkeypatch.setattr(sys, "path", list(sys.path))
    host_env.adopt_building_python(str(resources))
    assert str(good.resolve()) in sys.path
    assert str(writable) not in sys.path and str(writable.resolve()) not in sys.path
    assert host_env.SKIPPED == [f"the recorded site-packages {writable} is not used: {writable} is "
                                "writable by group and others (mode 777)"]


_STUB = r"""
#include <stdio.h>
#include <stdlib.h>
#include <wchar.h>
int Py_IsInitialized(void) { return 0; }
void Py_SetPythonHome(const wchar_t *home) { printf("home %ls\n", home); }
wchar_t *Py_DecodeLocale(const char *arg, size_t *size) {
    static wchar_t w[4096]; (void)size; mbstowcs(w, arg, 4096); return w; }
int main(void) { return 0; }
"""


@pytest.mark.skipif(build.c_compiler() is None, reason="needs a C compiler")
@pytest.mark.parametrize("mode, used", [(0o755, True), (0o777, False)])
def test_the_compiled_in_python_home_is_used_only_where_the_trust_check_passes(tmp_path, mode, used):
    # fmu_src/python_home.c's constructor, linked with stubs of libpython's three functions
    home = _private(tmp_path / "home")
    (home / "os.py").write_text("")
    os.chmod(home, mode)
    (tmp_path / "stub.c").write_text(_STUB)
    program = tmp_path / "program"
    subprocess.run([build.c_compiler(), "-o", str(program), str(tmp_path / "stub.c"),
                    str(ROOT / "fmu_src" / "python_home.c"), f'-DWCR_BUILT_HOME="{home}"',
                    f'-DWCR_BUILT_STDLIB_OS="{home}/os.py"'], check=True, capture_output=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "WCR_PYTHONHOME")}
    done = subprocess.run([str(program)], capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 0
    assert (done.stdout == f"home {home}\n") is used
    if not used:
        assert done.stderr == (f"wcr: the FMU's recorded Python home {home} is not used: {home} is "
                               "writable by group or others (mode 777) (set WCR_PYTHONHOME or PYTHONHOME "
                               "to a trusted Python, or make it yours and not writable by others)\n")


def test_where_skipped_folders_leave_a_package_missing_instantiation_fails_naming_them_and_the_fix(tmp_path, monkeypatch):
    # host_env.require is what fails fmi2Instantiate (its ImportError) in a host that is not Python
    monkeypatch.setattr(host_env, "SKIPPED", ["the recorded site-packages /x is not used: /x is writable by others (mode 757)"],
                        raising=False)
    monkeypatch.setattr(host_env, "NEEDED", {"wcr_no_such_module": "wcr-no-such-package"})
    monkeypatch.setattr(host_env, "python_host", lambda: False)
    with pytest.raises(ImportError) as failed:
        host_env.require("WallClimbingRobot", str(tmp_path))
    text = str(failed.value)
    assert "wcr-no-such-package is missing" in text
    assert ("Skipped: the recorded site-packages /x is not used: /x is writable by others (mode 757): make those "
            "folders yours (or root's) and not writable by group or others (chmod go-w), or name trusted ones "
            "in PYTHONPATH") in text
