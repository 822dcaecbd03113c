"""An installed wheel (not an editable install) builds and runs the FMUs from any folder.

Builds the wheel from a copy of the tracked files (setuptools would otherwise write build/lib into
the project's build/ folder and could pack stale files left there), installs it into a fresh venv
and runs the wcr command from a folder outside the repository. The venv is made with
--system-site-packages so that numpy, scipy, numba, fmpy and pythonfmu are not downloaded again
(the wheel itself is installed with --no-deps); inside a venv a .pth file makes the new venv
see that venv's packages, not only the base Python's (see _venv_seeing_this_environment). The
test checks that wcr is imported from the venv, not from the source tree or the editable install. The per-user code cache is a fresh folder
(WCR_CACHE_DIR) whose fmu-code/ is the user's, so that the robot's compiled model is not compiled
again when this source's model is already cached (if it is not, the run compiles it once: ~20 s).
Takes about 30-50 s on 2 cores; runs in CI (marked ``wheel``, not ``slow``).
"""
import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.wheel


def _run(cmd, cwd, env, timeout=300):
    done = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{cmd}:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done


def _tracked_copy(dest: Path) -> Path:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split("\0")
    for name in filter(None, files):
        source = ROOT / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    return dest


def _venv_seeing_this_environment(folder: Path) -> Path:
    """A fresh venv (its bin folder) that sees the packages of the Python running the tests.

    ``--system-site-packages`` alone is not that when the tests run inside a venv: the new venv
    is made from the base interpreter (sys._base_executable) and sees the base Python's
    packages, which may lack pythonfmu, fmpy or numba. A .pth file in the new venv's
    site-packages therefore lists this environment's site folders: plain paths, appended after
    the venv's own site-packages, so the installed wheel comes first and this environment's .pth
    files (the editable install of wcr among them) are not run."""
    from wcr.fmi.host_env import site_packages
    venv.create(folder, system_site_packages=True, with_pip=True)
    bin_dir = folder / "bin"
    inner = subprocess.run([bin_dir / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                           capture_output=True, text=True, check=True).stdout.strip()
    (Path(inner) / "_wcr_test_outer_environment.pth").write_text("".join(f"{p}\n" for p in site_packages()))
    return bin_dir


def test_the_installed_wheel_builds_the_fmus_simulates_and_cosimulates_outside_the_repository(tmp_path):
    from wcr.fmi.build import FMUS
    from wcr.fmi.code_cache import cache_dir

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "WCR_CACHE_DIR")}
    source = _tracked_copy(tmp_path / "source")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          "-w", tmp_path / "dist", source], tmp_path, env)
    (wheel,) = (tmp_path / "dist").glob("wcr-*.whl")

    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {p.relative_to(ROOT).as_posix() for p in (ROOT / "wcr").rglob("*.py")
                if "__pycache__" not in p.parts}
    expected |= {f"wcr/fmi/fmu_src/{p.name}" for p in (ROOT / "fmu_src").glob("*.py")}
    assert expected <= names, sorted(expected - names)

    bin_dir = _venv_seeing_this_environment(tmp_path / "venv")
    _run([bin_dir / "python", "-m", "pip", "install", "-q", "--no-deps", "--no-index",
          "--force-reinstall", wheel], tmp_path, env)

    user = tmp_path / "user"                    # a folder of the user's, outside the repository
    user.mkdir()
    env["WCR_CACHE_DIR"] = str(tmp_path / "cache")
    (tmp_path / "cache").mkdir()
    shared = cache_dir() / "fmu-code"
    shared.mkdir(parents=True, exist_ok=True)
    os.symlink(shared, tmp_path / "cache" / "fmu-code")

    where = _run([bin_dir / "python", "-c", "import wcr; print(wcr.__file__)"], user, env).stdout
    assert Path(where.strip()).is_relative_to(tmp_path / "venv"), where

    out = user / "fmus"
    _run([bin_dir / "wcr", "build", "--out", out], user, env)
    assert {p.name for p in out.glob("*.fmu")} == {f"{spec.model_name}.fmu" for spec in FMUS}
    assert (out / "closed_loop.ssp").is_file()
    for fmu in out.glob("*.fmu"):
        platforms = {n.split("/")[1] for n in zipfile.ZipFile(fmu).namelist() if n.startswith("binaries/")}
        assert platforms == {"linux64"}, (fmu.name, platforms)

    case3 = _run([bin_dir / "wcr", "simulate", "--case", "3"], user, env)
    final = dict(item.split(" = ") for item in case3.stdout.strip().split("  "))
    assert float(final["time"]) == 20.0
    assert abs(float(final["X"]) - -6.31269) < 1e-4 and abs(float(final["psi"]) - 5.02778) < 1e-4
    assert (tmp_path / "cache" / "build" / "WallClimbingRobot.fmu").is_file()   # the default folder

    mission = _run([bin_dir / "wcr", "cosim", out / "closed_loop.ssp", "--stop-time", "2"], user, env)
    assert mission.stdout.startswith("t = 2 s; robot.X = ")
    assert not any(p.name not in ("fmus",) for p in user.iterdir())            # nothing else written
