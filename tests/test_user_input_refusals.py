"""Input a user brings (a --set of a robot no thrust holds, ...) refused by the wcr command in one
line in the user's terms with exit 2, never an unexpected Python error (exit 1). Each test runs
the command in a child process (python -m wcr.cli), as tests/test_user_mistakes.py does."""
import json
import shutil
import subprocess
import sys

import pytest

from fmu_helpers import robot_fmu
from test_user_mistakes import BATCH, _env, assert_refused


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """A folder of the four FMUs, as `wcr build --out fmus` writes it (the suite's build, copied)."""
    folder = tmp_path_factory.mktemp("fmus")
    for fmu in robot_fmu().parent.glob("*.fmu"):
        if not fmu.stem.endswith("-fmi3"):
            shutil.copy2(fmu, folder / fmu.name)
    return folder


def batch(tmp_path, cases: list) -> list:
    """[(exit status, stderr)] of the wcr command's main() over each argv of ``cases``, in one child."""
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    done = subprocess.run([sys.executable, "-c", BATCH, json.dumps([list(map(str, c)) for c in cases])], cwd=work,
                          env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return [subprocess.CompletedProcess(c, code, "", err) for c, (code, err) in zip(cases, json.loads(done.stdout))]


def test_a_robot_set_with_no_friction_or_its_mass_over_an_axle_is_refused_as_one_no_thrust_holds(tmp_path, fmus):
    # the robot FMU takes l_f = 0 and mu_r = 0 (within their ranges), but no finite thrust holds
    # such a robot as the adhesion controller must (wcr.control.holding: F_a_max would be
    # infinite); it was an OverflowError with exit 1
    runs = batch(tmp_path, [("cosim", fmus, "--set", "robot.l_f=0", "--stop-time", "0.1"),
                            ("cosim", fmus, "--set", "robot.mu_r=0", "--stop-time", "0.1")])
    assert_refused(runs[0], "--set: robot.l_f = 0 m, robot.l_r = 0.17501 m: with the centre of mass (about) over "
                            "an axle no thrust keeps a normal force on every wheel")
    assert_refused(runs[1], "--set: robot.mu_r = 0, robot.mu_s = 0.9: with a friction coefficient of (about) 0 no "
                            "thrust lets the wheels' friction hold the weight m g = 17.17 N")


def test_a_start_pose_a_hair_from_the_first_waypoint_leaves_the_path_check_seeing_a_robot_off_the_path():
    # a start 1e-170 m from the first waypoint makes that leg's squared length underflow to 0; its
    # distance was 0/0 = NaN at the first sample, and the NaN made the path's maximum NaN, so
    # `wcr cosim --check` let a robot 0.4 m off the path pass
    import numpy as np

    from wcr.cosim import mission
    t = np.linspace(0.0, 10.0, 101)
    X = np.clip(t / 5.0, 0.0, 1.0) * 0.5           # up to X = 0.5 m ...
    Y = np.where(t > 5.0, 0.4, 0.0)                 # ... then 0.4 m across, off the path up the wall
    result = {"time": t, "robot.X": X, "robot.Y": Y, "robot.F_a": np.full_like(t, 60.0),
              **{f"robot.u_r{i}": np.zeros_like(t) for i in range(1, 5)},
              **{f"robot.F_N{i}": np.full_like(t, 15.0) for i in range(1, 5)}}
    numbers = mission.measure(result, "1e-170,0,0; 0.5,0,0", start=(0.0, 0.0))
    assert numbers["path"] == pytest.approx(0.4, abs=1e-12)     # hand-derived: Y off the X axis


def test_a_sweep_of_a_billion_samples_or_a_thousand_local_workers_is_refused_before_anything_runs(tmp_path):
    # --samples 1000000000 (a typo of 1000) built a list of a billion samples for minutes, until
    # the machine ran out of memory; --workers 1000 started a thousand Python processes
    pytest.importorskip("dask.distributed")
    import os
    cores = os.cpu_count() or 1
    runs = batch(tmp_path, [("sweep", "lift-off", "--samples", "1000000000", "--out", "out"),
                            ("sweep", "lift-off", "--samples", "4", "--workers", 4 * cores + 1, "--out", "out")])
    assert_refused(runs[0], "--samples 1000000000: a study takes at most 1000000 samples")
    assert_refused(runs[1], f"--workers {4 * cores + 1}: a local cluster on this machine takes at most "
                            f"{4 * cores} worker processes")
    assert not (tmp_path / "work" / "out").exists()


def test_simulate_and_paper_refuse_a_run_too_long_to_record_and_simulate_a_start_value_of_the_wrong_type_or_one_given_twice(tmp_path):
    # --stop-time 1e308 and --output-interval 1e-300 (wcr paper --interval 1e-300) hung in fmpy (rows without end); a number for
    # the Boolean paper_signs ran as if it were true or false; a start value given twice took the last
    fmu = robot_fmu()
    runs = batch(tmp_path, [("simulate", "--fmu", fmu, "--stop-time", "1e308"),
                            ("simulate", "--fmu", fmu, "--stop-time", "1", "--output-interval", "1e-300"),
                            ("simulate", "--fmu", fmu, "--start-values", "paper_signs", "2"),
                            ("simulate", "--fmu", fmu, "--start-values", "m", "true"),
                            ("simulate", "--fmu", fmu, "--start-values", "rtol", "1e-3", "rtol", "1e-4"),
                            ("paper", "--interval", "1e-300", "--cases", "1", "--out", "out")])
    assert_refused(runs[0], "--stop-time 1e+308 s at --output-interval 0.01 s: more than 1e+308 rows of")
    assert_refused(runs[1], "--stop-time 1 s at --output-interval 1e-300 s: 1e+300 rows of")
    assert_refused(runs[2], "--start-values paper_signs 2: paper_signs is a Boolean parameter of WallClimbingRobot: "
                            "give true or false")
    assert_refused(runs[3], "--start-values m true: m is a Real parameter of WallClimbingRobot: give a number in kg")
    assert_refused(runs[4], "--start-values rtol given twice: give it once")
    assert_refused(runs[5], "case 1: its stop time 20 s at --interval 1e-300 s: 2e+301 rows of")
    assert not (tmp_path / "work" / "out").exists()
    for run in runs:                       # refused before the FMU ran
        assert "running" not in run.stderr


def test_cosim_check_refuses_before_the_run_an_ssp_without_a_robot_or_a_record_without_its_signals(tmp_path, fmus):
    # the checks read robot.X, robot.Y, ... of a component 'robot'; an SSP of the user's whose
    # robot is called 'plant', or a --record without those signals, ran the whole mission first
    # and then ended in a 'miss: the run did not record robot.X, ...' with exit 1
    import zipfile

    from wcr.cosim import mission
    ssp = mission.write(build_dir=fmus)
    plant = tmp_path / "plant.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(plant, "w") as out:
        for name in z.namelist():
            data = z.read(name)
            if name == "SystemStructure.ssd":
                data = data.replace(b'name="robot"', b'name="plant"').replace(b'Element="robot"', b'Element="plant"')
            elif name.endswith(".ssv"):
                data = data.replace(b'name="robot.', b'name="plant.')
            out.writestr(name, data)
    runs = batch(tmp_path, [("cosim", plant, "--stop-time", "0.1", "--check"),
                            ("cosim", ssp, "--stop-time", "0.1", "--record", "robot.X,robot.Y", "--check")])
    assert_refused(runs[0], "--check: the SSP has no component 'robot' (components: guide, motion, adhesion, plant)")
    assert_refused(runs[1], "--check: --record leaves out robot.psi, robot.u_r1,", "robot.F_N4, which the "
                            "mission's checks read")
    assert not any("miss:" in run.stderr for run in runs)


def test_a_hold_never_made_is_said_with_the_time_the_run_ended_also_for_a_run_that_starts_before_zero():
    # an SSP of the user's with DefaultExperiment startTime = -10 s: the miss said "the run ended
    # -9.8 s before such a hold", a time read as a duration
    import numpy as np

    from wcr.cosim import mission
    t = np.linspace(-10.0, -9.8, 3)
    result = {"time": t, "robot.X": np.zeros_like(t), "robot.Y": np.zeros_like(t), "robot.F_a": np.full_like(t, 60.0),
              **{f"robot.u_r{i}": np.zeros_like(t) for i in range(1, 5)},
              **{f"robot.F_N{i}": np.full_like(t, 15.0) for i in range(1, 5)}}
    misses = mission.check(mission.measure(result, "0.5,0,2"), "0.5,0,2", (39.49, 137.34))
    assert "waypoint 1 (0.5, 0) was never held 2 s: the run ended at t = -9.8 s, before such a hold after the " \
           "waypoints before it" in misses, misses


def test_the_example_scripts_refuse_a_mistake_in_one_line_before_anything_runs(tmp_path):
    # `python3 examples/paper_cases.py --out results` (the README's quick start): an --out that is
    # a file, an --interval of 0 ended in a Python traceback (FileExistsError, ValueError), Ctrl-C too
    from test_user_mistakes import ROOT
    (tmp_path / "afile").write_text("keep me\n")
    script = ROOT / "examples" / "paper_cases.py"
    env = _env(tmp_path)
    for args, text in ((["--out", "afile"], "paper_cases.py: error: --out afile: a file, not a folder"),
                       (["--interval", "0", "--out", "out"],
                        "paper_cases.py: error: --interval 0: the communication step must be finite and positive")):
        done = subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 2 and done.stderr.strip() == text, (done.returncode, done.stderr[-2000:])
    # examples/closed_loop.py: an --out that is a file was a traceback after both missions had run
    script = ROOT / "examples" / "closed_loop.py"
    for args, text in ((["--out", "afile", "--no-libcosim"], "closed_loop.py: error: --out afile: a file, not a folder"),
                       (["--step", "0", "--out", "out"],
                        "closed_loop.py: error: --step 0: the communication step must be finite and positive")):
        done = subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 2 and done.stderr.strip() == text, (done.returncode, done.stderr[-2000:])
    assert (tmp_path / "afile").read_text() == "keep me\n" and not (tmp_path / "out").exists()


def test_ctrl_c_in_cosim_with_fmpys_master_says_fmpy_keeps_no_rows_not_before_the_first_step(tmp_path, fmus):
    # fmpy's simulate_ssp returns nothing of a run it did not finish: the line said "before the
    # first step" of a run interrupted seconds into its stepping
    from test_user_mistakes import assert_interrupted, interrupt
    done = interrupt(tmp_path, ["cosim", fmus, "--master", "fmpy", "--stop-time", "60", "--output", "m.csv"],
                     "wcr cosim: running", after=2.0)
    line = assert_interrupted(done, "cosim")
    assert line == "wcr cosim: interrupted (Ctrl-C): fmpy's simulate_ssp keeps no rows of a run it did not finish: " \
                   "m.csv not written", line
    assert not (tmp_path / "work" / "m.csv").exists()


def test_an_input_table_separated_by_semicolons_or_tabs_is_refused_saying_so(tmp_path):
    # a spreadsheet's export (time;u_r1;F_a): it was "line 2, column 'time;u_r1;F_a': '0;0;51.5' is
    # not a number", a table of one column named by the whole header line
    work = tmp_path / "work"
    work.mkdir()
    (work / "semi.csv").write_text("time;u_r1;F_a\n0;0;51.5\n1;0;51.5\n")
    (work / "tab.csv").write_text("time\tu_r1\tF_a\n0\t0\t51.5\n")
    fmu = robot_fmu()
    runs = batch(tmp_path, [("simulate", "--fmu", fmu, "--input", "semi.csv"),
                            ("simulate", "--fmu", fmu, "--input", "tab.csv")])
    assert_refused(runs[0], "semi.csv: the header line separates its columns by ';': an input table is "
                            "comma-separated, as fmpy reads it")
    assert_refused(runs[1], "tab.csv: the header line separates its columns by tabs")


def test_an_input_table_with_a_number_python_alone_would_take_or_a_comment_line_is_refused_naming_it(tmp_path):
    # float() takes '1_5' as 15 and full-width digits as digits: F_a = 15 N ran without a word
    # (the robot slid 0.71 m in 0.5 s); a comment line was "line 2 has 3 values and the header 1 names"
    work = tmp_path / "work"
    work.mkdir()
    (work / "underscore.csv").write_text("time,F_a\n0,1_5\n")
    (work / "wide.csv").write_text("time,F_a\n0,\uff15\uff11.5\n", encoding="utf-8")
    (work / "comment.csv").write_text("# my thrust table\ntime,u_r1,F_a\n0,0,51.5\n")
    (work / "good.csv").write_text("time,F_a\n0,51.5\n0.1,+5.15E1\n")
    fmu = robot_fmu()
    runs = batch(tmp_path, [("simulate", "--fmu", fmu, "--input", name, "--stop-time", "0.2")
                            for name in ("underscore.csv", "wide.csv", "comment.csv", "good.csv")])
    assert_refused(runs[0], "underscore.csv: not an input table: line 2, column 'F_a': '1_5' is not a number")
    assert_refused(runs[1], "wide.csv: not an input table: line 2, column 'F_a': '\uff15\uff11.5' is not a number")
    assert_refused(runs[2], "comment.csv: line 1 is a comment ('# my thrust table'): an input table has "
                            "none (a header line, then a line of numbers per row): remove it")
    assert runs[3].returncode == 0, runs[3].stderr
