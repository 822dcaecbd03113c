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


def test_build_writes_every_fmu_and_the_robot_carries_its_compiled_model(tmp_path):
    done = wcr("build", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    from wcr.fmi.build import FMUS
    assert {p.name for p in tmp_path.glob("*.fmu")} == {f"{spec.model_name}.fmu" for spec in FMUS}
    from wcr.fmi.build import carries_compiled_model
    from wcr.physics import jit
    if jit.available():
        assert carries_compiled_model(tmp_path / "WallClimbingRobot.fmu")
        assert "it carries its model compiled ahead of time" in done.stdout
    # a build that compiles says it compiles ahead of time into the FMU, not "for this machine"
    # (which it then contradicted: "no machine compiles it")
    assert "for this machine" not in done.stdout
    assert all("ahead of time" in line for line in done.stdout.splitlines() if "compiling" in line)


def test_simulate_refuses_a_start_value_for_an_input_the_case_table_sets_and_names_the_option():
    done = wcr("simulate", "--case", "1", "--start-values", "F_a", "5")
    assert done.returncode == 2 and done.stdout == ""
    assert "F_a is an input, and case 1's input table sets it" in done.stderr
    assert "--F-a" in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_simulate_with_too_little_adhesion_warns_that_the_robot_is_not_holding():
    # F_a = 5 N against m g = 17.2 N: every wheel slides at full friction from the start (the
    # issue's case: about 42 m/s down the wall after 5 s); the nominal case does not warn.
    robot_fmu()
    weak = wcr("simulate", "--case", "1", "--F-a", "5", "--stop-time", "5")
    assert weak.returncode == 0, weak.stderr
    assert "warning: the robot is not holding" in weak.stderr
    X = float(weak.stdout.split("X = ")[1].split()[0])
    assert X < -90.0                           # 104.8 m down the wall (measured)
    nominal = wcr("simulate", "--case", "1", "--stop-time", "5")
    assert nominal.returncode == 0 and "warning" not in nominal.stderr


def test_cosim_of_a_missing_ssp_file_is_a_one_line_error():
    done = wcr("cosim", "nothing.ssp")
    assert done.returncode == 2
    assert done.stderr.strip() == "wcr cosim: error: nothing.ssp: no such SSP file"


def test_sweep_without_dask_says_which_extra_to_install():
    code = ("import sys; sys.modules['dask'] = None; from wcr.cli import main; "
            "sys.exit(main(['sweep', 'holding-envelope', '--samples', '2']))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip() == "wcr sweep: error: wcr sweep needs Dask: pip install 'wcr[sweep]'"


def test_version_prints_the_package_version():
    from wcr import __version__
    done = wcr("--version")
    assert done.returncode == 0 and done.stdout.strip() == f"wcr {__version__}"


def test_help_states_the_default_of_every_option():
    import argparse

    from wcr.cli import build_parser
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sub in subparsers.choices.items():
        for action in sub._actions:
            if action.option_strings and action.dest != "help":
                helptext = (sub._get_formatter()._get_help_string(action) or "") if action.help else ""
                if "default" not in helptext:
                    missing.append(f"{name} {action.option_strings[0]}")
    assert missing == []
    assert "(default: 0.01)" in subparsers.choices["simulate"].format_help()


def test_an_unknown_WCR_SOLVER_is_refused_naming_the_solvers(monkeypatch):
    import pytest

    from wcr.solver import solvers
    monkeypatch.setenv("WCR_SOLVER", "rk45")
    with pytest.raises(ValueError, match="WCR_SOLVER='rk45' is not a solver: choose one of radau, scipy-radau, lsoda"):
        solvers.default_solver()
    monkeypatch.setenv("WCR_SOLVER", "lsoda")
    assert solvers.default_solver() == "lsoda"


def test_cosim_without_a_file_builds_and_runs_the_mission(tmp_path):
    # The mission's SSP is written next to the FMUs on demand (here build/ of the source tree).
    done = wcr("cosim", "--stop-time", "0.5", "--output", str(tmp_path / "mission.csv"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("t = 0.5 s; robot.X = ")
    from wcr.cosim import mission
    assert mission.SSP_PATH.is_file() and (tmp_path / "mission.csv").stat().st_size > 1000


def test_cosim_with_fmpys_simulate_ssp_runs_the_mission_and_refuses_gauss_seidel(tmp_path):
    import numpy as np
    done = wcr("cosim", "--master", "fmpy", "--stop-time", "0.5", "--output", str(tmp_path / "fmpy.csv"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("t = 0.5 s; robot.X = ")
    result = np.genfromtxt(tmp_path / "fmpy.csv", delimiter=",", names=True)
    assert len(result) == 50 and result["time"][0] == 0.01            # fmpy records no row at t = 0
    assert (result["robotF_a"] > 50).all()                            # the first step got the thrust
    done = wcr("cosim", "--master", "fmpy", "--algorithm", "gauss-seidel")
    assert done.returncode == 2
    assert done.stderr.strip() == ("wcr cosim: error: --master fmpy: fmpy's simulate_ssp has one algorithm, Jacobi "
                                   "(each component gets the outputs of the step before); --algorithm gauss-seidel "
                                   "needs --master wcr")


def test_cosim_of_a_missing_mission_ssp_in_examples_writes_it_first(tmp_path):
    from wcr.cosim import mission
    sweep = mission.default_path(sweep=True)
    assert sweep.parent.name == "examples"          # issue 15's interface, in a source tree
    sweep.unlink(missing_ok=True)
    done = wcr("cosim", str(sweep), "--stop-time", "0.2", "--output", str(tmp_path / "sweep.csv"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert sweep.is_file() and done.stdout.startswith("t = 0.2 s; robot.X = ")


def test_simulate_with_a_missing_input_file_is_a_one_line_error():
    done = wcr("simulate", "--input", "nothing.csv")
    assert done.returncode == 2
    assert done.stderr.strip() == "wcr simulate: error: nothing.csv: no such input file"


def test_no_compile_notice_for_an_fmu_that_carries_its_compiled_model(tmp_path, monkeypatch):
    import importlib.util

    import pytest

    from wcr.fmi.build import carries_compiled_model
    from wcr.fmi.runner import compile_notice
    if importlib.util.find_spec("numba") is None:
        pytest.skip("without Numba nothing is compiled")
    fmu = robot_fmu()
    assert carries_compiled_model(fmu)
    monkeypatch.setenv("WCR_CACHE_DIR", str(tmp_path))               # a machine that has not run it
    assert compile_notice(fmu) is None
    done = wcr("simulate", "--case", "1", "--stop-time", "0.1")
    assert done.returncode == 0 and "compiling" not in done.stdout + done.stderr


def test_simulate_refuses_a_run_fmpy_would_loop_on_or_ignore_in_one_line(tmp_path):
    # fmpy.simulate_fmu loops without end (memory growing) on an output interval of 0, returns an
    # empty run for a negative stop time, and raises a traceback for an output's start value.
    robot_fmu()                           # built before: a build says so on stderr
    not_a_table = tmp_path / "notes.csv"
    not_a_table.write_text("just some text\n\nmore\n")
    cases = {("--case", "1", "--output-interval", "0"): "output interval 0 s: the communication step must be finite and positive",
             ("--case", "1", "--output-interval", "nan"): "output interval nan s",
             ("--case", "1", "--stop-time", "-5"): "stop time -5 s: it must be finite and after the start time (0 s)",
             ("--start-values", "psi", "1.57"): "psi is an output of WallClimbingRobot: only parameters and inputs take start values (did you mean psi_start?)",
             ("--start-values", "psi_strat", "1"): "WallClimbingRobot has no variable 'psi_strat' (did you mean psi_start?)",
             ("--input", str(not_a_table)): "not an input table"}
    for args, text in cases.items():
        done = subprocess.run([sys.executable, "-m", "wcr.cli", "simulate", *args], capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 2, (args, done.stderr[-1000:])
        assert text in done.stderr and "Traceback" not in done.stderr, (args, done.stderr[-1000:])
        assert len(done.stderr.strip().splitlines()) == 1, (args, done.stderr)


def test_paper_says_where_it_wrote(tmp_path):
    done = wcr("paper", "--out", str(tmp_path / "paper"), "--cases", "1")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == f"figures and CSVs in {(tmp_path / 'paper').resolve()}"
    assert (tmp_path / "paper" / "case1.csv").is_file()
