"""The wcr command as users run it."""
import subprocess
import sys

from fmu_helpers import robot_fmu


def wcr(*args):
    return subprocess.run([sys.executable, "-m", "wcr.cli", *args], capture_output=True, text=True, timeout=600)


def test_simulate_prints_why_an_fmu_run_ended_early_and_exits_2():
    robot_fmu()
    done = wcr("simulate", "--case", "3", "--start-values", "paper_signs", "true")
    assert done.returncode == 2
    assert "ended at t = 0.07 s instead of 20 s" in done.stderr
    assert "paper-signs variant diverged at t = 0.078" in done.stderr


def test_simulate_runs_a_paper_case_and_writes_a_csv(tmp_path):
    robot_fmu()
    out = tmp_path / "case2.csv"
    done = wcr("simulate", "--case", "2", "--output", str(out))
    assert done.returncode == 0, done.stderr
    assert "time = 20" in done.stdout and out.stat().st_size > 100_000


def test_host_env_names_libpython_and_the_packages():
    done = wcr("host-env")
    assert done.returncode == 0
    lines = dict(l.replace("export ", "").split("=", 1) for l in done.stdout.splitlines())
    assert "libpython" in lines["LD_PRELOAD"] and lines["PYTHONPATH"] and lines["PYTHONHOME"]


def test_build_writes_every_fmu_and_leaves_the_robots_compiled_model_cached(tmp_path):
    done = wcr("build", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    from wcr.fmi.build import FMUS
    assert {p.name for p in tmp_path.glob("*.fmu")} == {f"{spec.model_name}.fmu" for spec in FMUS}
    assert "its compiled model is cached for this machine" in done.stdout
