"""Every mistake a user makes with the wcr command ends in one clear line, never a traceback;
Ctrl-C ends in one line and exit 130 and keeps finished work; nothing is left behind.

Each test runs the command in a child process (python -m wcr.cli, in a folder of its own, with
its own TMPDIR) and checks the exit status, that the message is at most three lines without a
traceback, and what is left in the folder and in TMPDIR. Input tables are also generated
(hypothesis): misspelt columns, shuffled times, NaNs, empty files, bytes that are no CSV; each is
refused in one line or read as a valid table, and a few of the valid ones are run.
"""
import functools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fmu_helpers import robot_fmu

ROOT = Path(__file__).resolve().parent.parent
INPUTS = ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")


def _env(tmp: Path) -> dict:
    (tmp / "tmpdir").mkdir(exist_ok=True)
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
            "TMPDIR": str(tmp / "tmpdir")}


def wcr(tmp: Path, *args, timeout=300):
    """The wcr command in a child process, in ``tmp/work`` with TMPDIR ``tmp/tmpdir``."""
    work = tmp / "work"
    work.mkdir(exist_ok=True)
    return subprocess.run([sys.executable, "-m", "wcr.cli", *map(str, args)], cwd=work, env=_env(tmp),
                          capture_output=True, text=True, timeout=timeout)


def assert_refused(done, *texts, code=2):
    """Exit ``code``, at most three lines on stderr, the last one ``wcr ...: error: ...`` with
    each of ``texts``, no traceback."""
    lines = done.stderr.strip().splitlines()
    assert done.returncode == code, (done.returncode, done.stderr[-2000:])
    assert "Traceback" not in done.stderr and 1 <= len(lines) <= 3, done.stderr[-2000:]
    assert lines[-1].startswith("wcr ") and ": error: " in lines[-1], lines
    for text in texts:
        assert text in lines[-1], (text, lines[-1])


def left_behind(tmp: Path) -> list:
    """What the command left in TMPDIR."""
    return sorted(str(p.relative_to(tmp / "tmpdir")) for p in (tmp / "tmpdir").rglob("*"))


# --- refusals before anything runs (one child for many: the command's main() in one interpreter) ---

BATCH = """
import contextlib, io, json, sys
from wcr.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    out.append([code, err.getvalue()])
print(json.dumps(out))
"""


def test_each_mistake_on_the_command_line_is_refused_in_one_line_before_anything_runs(tmp_path):
    robot_fmu()
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("not an FMU\n")
    (work / "afile").write_text("keep me\n")
    (work / "Fa.csv").write_text("time,u_r1,u_r2,u_r3,u_r4,Fa\n0,0,0,0,0,40\n1,0,0,0,0,40\n")
    (work / "spaced.csv").write_text("time, F_a\n0,40\n")
    (work / "back.csv").write_text("time,F_a\n0,40\n2,40\n1,40\n3,40\n")
    (work / "output.csv").write_text("time,X\n0,1\n")
    (work / "empty.csv").write_text("")
    (work / "binary.csv").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff")
    (work / "folder").mkdir()
    import shutil
    shutil.copy(ROOT / "examples" / "closed_loop.ssp", work / "my.ssp")
    ssp_bytes = (work / "my.ssp").read_bytes()
    shutil.copy(robot_fmu(), work / "robot.fmu")
    (work / "in.csv").write_text("time,F_a\n0,40\n1,40\n")
    long = "a" * 300
    cases = {
        ("simulate", "--case", "2", "--input", "nosuch.csv"):
            ["--case 2 and --input nosuch.csv: a run takes one input table"],
        ("simulate", "--input", "Fa.csv"): ["column 'Fa' is no input of WallClimbingRobot (did you mean F_a?)"],
        ("simulate", "--input", "spaced.csv"): ["column ' F_a' is no input", "did you mean F_a?"],
        ("simulate", "--input", "back.csv"): ["the time goes backwards at row 3 (line 4): t = 1 s after t = 2 s"],
        ("simulate", "--input", "output.csv"): ["column 'X': X is an output of WallClimbingRobot, not an input"],
        ("simulate", "--input", "empty.csv"): ["empty.csv: empty"],
        ("simulate", "--input", "binary.csv"): ["not an input table", "is not UTF-8 text"],
        ("simulate", "--fmu", "notes.txt"): ["notes.txt: not an FMU"],
        ("simulate", "--fmu", "folder"): ["folder: a folder without WallClimbingRobot.fmu"],
        ("simulate", "--case", "1", "--output", "folder"): ["--output folder: a folder, not a file"],
        ("simulate", "--case", "1", "--output", "afile/case1.csv"): ["afile is a file, not a folder"],
        ("paper", "--out", "afile"): ["--out afile: a file, not a folder"],
        ("build", "--out", "afile"): ["--out afile: a file, not a folder"],
        ("cosim", "--stop-time", "-5"): ["stop time -5 s: it must be finite and after the start time (0 s)"],
        ("cosim", "--step", "0"): ["--step 0: the communication step must be finite and positive"],
        ("cosim", "folder"): ["folder: a folder without closed_loop.ssp or the FMUs to write it from"],
        ("cosim", "--output", "folder"): ["--output folder: a folder, not a file"],
        ("sweep", "lift-off", "--workers", "0"): ["--workers 0: a local cluster needs at least 1 worker"],
        ("sweep", "lift-off", "--out", "afile"): ["--out afile: a file, not a folder"],
        ("sweep", "lift-off", "--samples", "0"): ["--samples 0: a study needs at least 1 sample"],
        # float() alone takes '5_1.5' (51.5) and digits of other scripts (the red team's round 12)
        ("simulate", "--case", "1", "--F-a", "5_1.5"): ["argument --F-a: invalid number value: '5_1.5'"],
        ("simulate", "--case", "1", "--start-values", "m", "1_0"): ["--start-values m 1_0: not a number"],
        ("simulate", "--case", "1", "--stop-time", "\uff12"): ["argument --stop-time: invalid number value"],
        # a robot the controllers cannot hold, said in the values given (red team 12: in numbers
        # the tool derived, 'F_a_max = 6867 N: upper thrust limit must lie within [0.01, 5000] N')
        ("cosim", "--set", "robot.mu_r=0.01"): ["--set: robot.mu_r = 0.01: holding this robot takes the adhesion "
                                                "controller's F_a_max = 6867 N, beyond its range [0.01, 5000] N"],
        ("cosim", "--set", "robot.m=12"): ["--set: robot.m = 12: holding this robot against gravity takes r m g / 4 = "
                                           "1.03 N.m per wheel, more than the motion controller's u_max - turn_max = 1 N.m"],
        ("cosim", "--waypoints", "0.3,0,1", "--waypoints", "0.5,0,1"): ["--waypoints given twice: give it once"],
        # argparse's own refusals, one line too (it printed its usage first, up to 12 lines)
        ("simulate", "--case", "4"): ["argument --case: invalid choice: 4 (choose from 1, 2, 3)"],
        ("cosim", "--step"): ["argument --step: expected one argument"],
        # 100,000 digits and an 'x': the number rule backtracked quadratically (26 s for 30,000)
        ("cosim", "--waypoints", "1" * 100000 + "x,0,0"): ["--waypoints: waypoint 1", "is not a number"],
        # red team 13: the run's own files as its output (each was replaced by the result), names the
        # file system does not take, folders nothing can be made in, empty values (an unset shell
        # variable ran the default), numbers in exponent form after a '-', values outside the range
        ("cosim", "my.ssp", "--output", "my.ssp"): ["--output my.ssp: it is the SSP of this run"],
        ("simulate", "--input", "in.csv", "--output", "in.csv"): ["--output in.csv: it is the input table of this run"],
        ("simulate", "--fmu", "robot.fmu", "--output", "./robot.fmu"): ["--output ./robot.fmu: it is the FMU of this run"],
        ("simulate", "--case", "1", "--output", f"{long}.csv"): [f"--output {long}.csv: cannot be written (a name of 304 bytes"],
        ("cosim", "--output", f"sub/{long}/x.csv"): ["cannot be written (a name of 300 bytes"],
        ("paper", "--out", long): [f"--out {long}: cannot be made (a name of 300 bytes"],
        ("build", "--out", "/proc/wcr-out"): ["--out /proc/wcr-out: cannot be made"],
        ("cosim", "--output", "/proc/wcr.csv"): ["--output /proc/wcr.csv: cannot be written"],
        ("simulate", "--input", ""): ["--input '': an empty value"],
        ("cosim", "--record", ""): ["--record '': an empty value"],
        ("simulate", "--fmu="): ["--fmu '': an empty value"],
        ("cosim", "--stop-time", "-1e1"): ["stop time -10 s: it must be finite and after the start time"],
        ("simulate", "--case", "1", "--F-a", "nan"): ["--F-a nan: it must be a finite number"],
        ("simulate", "--case", "1", "--F-a", "-1e3"): ["--F-a -1000: outside the range of F_a, [0, 5000] N"],
        ("simulate", "--start-values", "u_r1", "100"): ["start value u_r1 = 100.0: outside the range of u_r1, [-50, 50] N.m"],
        ("cosim", "--step", "0", "--master", "fmpy", "--algorithm", "gauss-seidel", "--output", "x.csv"):
            ["--master fmpy: fmpy's simulate_ssp has one algorithm"],
    }
    before = sorted(p.name for p in work.iterdir())
    done = subprocess.run([sys.executable, "-c", BATCH, json.dumps([list(c) for c in cases])], cwd=work,
                          env=_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    for (argv, texts), (code, err) in zip(cases.items(), json.loads(done.stdout)):
        if argv[0] == "sweep" and "needs Dask" in err:
            continue                      # without the sweep extra the command says so first
        assert_refused(subprocess.CompletedProcess(argv, code, "", err), *texts)
    assert sorted(p.name for p in work.iterdir()) == before          # nothing written
    assert (work / "afile").read_text() == "keep me\n"
    assert (work / "in.csv").read_text() == "time,F_a\n0,40\n1,40\n"
    assert (work / "my.ssp").read_bytes() == ssp_bytes
    assert (work / "robot.fmu").read_bytes() == robot_fmu().read_bytes()
    assert left_behind(tmp_path) == []


def test_the_command_itself_refuses_a_misspelt_column_with_exit_2_and_one_line(tmp_path):
    # the same refusal through the real entry point (python -m wcr.cli), not main() in a loop
    robot_fmu()
    (tmp_path / "work").mkdir()
    (tmp_path / "work" / "in.csv").write_text("time,ur1,F_a\n0,0.1,40\n1,0.1,40\n")
    done = wcr(tmp_path, "simulate", "--input", "in.csv", "--output", "out.csv")
    assert_refused(done, "in.csv: column 'ur1' is no input of WallClimbingRobot (did you mean u_r1?)")
    assert len(done.stderr.strip().splitlines()) == 1 and done.stdout == ""
    assert not (tmp_path / "work" / "out.csv").exists() and left_behind(tmp_path) == []


def test_an_unreachable_scheduler_is_refused_in_one_line_after_a_short_timeout(tmp_path):
    pytest.importorskip("dask.distributed")
    robot_fmu()
    t0 = time.perf_counter()
    done = wcr(tmp_path, "sweep", "lift-off", "--samples", "4", "--scheduler", "tcp://127.0.0.1:1", "--out", "sw")
    assert_refused(done, "--scheduler tcp://127.0.0.1:1: no Dask scheduler answered within 5 s")
    assert time.perf_counter() - t0 < 60                   # 5 s timeout plus start-up on busy cores
    assert not (tmp_path / "work" / "sw").exists() and left_behind(tmp_path) == []


def test_every_subcommands_help_says_what_it_does():
    import argparse

    from wcr.cli import build_parser
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subparsers.choices.items():
        assert sub.description and len(sub.description) > 60, name
    assert "holding-envelope" in subparsers.choices["sweep"].description
    assert "Ctrl-C writes the samples that finished" in subparsers.choices["sweep"].description
    assert "LD_PRELOAD" in subparsers.choices["host-env"].description


# --- runs the FMU refuses, and what they write --------------------------------------------------

def test_a_refused_run_says_what_it_wrote_and_the_refusal_names_an_accepted_value_short(tmp_path):
    robot_fmu()
    work = tmp_path / "work"
    work.mkdir()
    # F_a ramps from 51.5 N to 0 N at t = 0.5 s: in its range (0 to 5000 N) but not positive, so
    # the FMU refuses it at the setter and keeps the last value it accepted (interpolated)
    (work / "ramp.csv").write_text("time,F_a\n0,51.5\n0.5,0\n1,0\n")
    done = wcr(tmp_path, "simulate", "--input", "ramp.csv", "--stop-time", "1", "--output", "res/ramp.csv")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) <= 3, lines
    error = next(l for l in lines if l.startswith("error: "))
    assert "refused SetReal" in error and "F_a = 0 N: the adhesion force must be positive" in error, error
    kept = error.split("(the value was ignored: F_a stays ")[1].split(")")[0]
    assert 0 < float(kept) < 51.5 and len(kept) <= 8, kept     # 6 significant digits, not repr
    wrote = lines[-1]
    assert wrote.startswith("wrote the result up to t = ") and "(cut short) to res/ramp.csv" in wrote, lines
    assert (work / "res" / "ramp.csv").is_file()
    # F_a = 0 from the start: the FMU has no accepted value to keep, so the message names none
    (work / "zero.csv").write_text("time,F_a\n0,0\n1,0\n")
    done = wcr(tmp_path, "simulate", "--input", "zero.csv", "--stop-time", "1", "--output", "zero_out.csv")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert "stays" not in done.stderr and "(the value was ignored)" in done.stderr, done.stderr
    assert done.stderr.strip().splitlines()[-1].endswith(" (nothing written to zero_out.csv)")
    assert not (work / "zero_out.csv").exists()
    # refused at its start, a run leaves a file of the user's as it was (red team 13: replaced by
    # a header and the row at t = 0)
    (work / "prev.csv").write_text("keep me\n")
    done = wcr(tmp_path, "simulate", "--input", "zero.csv", "--stop-time", "1", "--output", "prev.csv")
    assert done.returncode == 2 and done.stderr.strip().splitlines()[-1].endswith(" (nothing written to prev.csv)")
    assert (work / "prev.csv").read_text() == "keep me\n"
    assert left_behind(tmp_path) == []


def test_simulate_and_cosim_run_the_fmus_of_a_folder_and_say_which(tmp_path):
    # after `wcr build --out fmus` the user points both commands at fmus/ (the build is the
    # test suite's own build/ folder here, copied: building again takes minutes on busy cores)
    import shutil

    from wcr.cosim import mission
    fmus = tmp_path / "work" / "fmus"
    fmus.mkdir(parents=True)
    for fmu in robot_fmu().parent.glob("*.fmu"):
        shutil.copy2(fmu, fmus / fmu.name)
    done = wcr(tmp_path, "simulate", "--fmu", "fmus", "--case", "1", "--stop-time", "0.2")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr.strip().splitlines()[0] == f"wcr simulate: running {fmus.resolve() / 'WallClimbingRobot.fmu'}"
    done = wcr(tmp_path, "cosim", "fmus", "--stop-time", "0.1")
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"wcr cosim: running {fmus.resolve() / mission.SSP_NAME}" in done.stderr
    assert (fmus / mission.SSP_NAME).is_file() and done.stdout.startswith("t = 0.1 s; robot.X = ")


# --- Ctrl-C -----------------------------------------------------------------------------------

def interrupt(tmp: Path, args, started: str, after: float = 0.5, timeout=240, on="stderr"):
    """Run the wcr command in its own process group, wait until ``started`` appears on its
    stderr (``on``: or stdout), then send SIGINT to the group (as a terminal's Ctrl-C does);
    its CompletedProcess."""
    work = tmp / "work"
    work.mkdir(exist_ok=True)
    child = subprocess.Popen([sys.executable, "-m", "wcr.cli", *map(str, args)], cwd=work, env=_env(tmp),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    got = {"stdout": [], "stderr": []}

    def read(name):
        stream = getattr(child, name)
        for chunk in iter(lambda: stream.read1(4096), b""):
            got[name].append(chunk)
    readers = [threading.Thread(target=read, args=(name,), daemon=True) for name in got]
    for reader in readers:
        reader.start()
    deadline = time.monotonic() + timeout
    while started.encode() not in b"".join(got[on]):
        assert child.poll() is None, b"".join(got["stderr"]).decode()[-2000:]
        assert time.monotonic() < deadline, b"".join(got["stderr"]).decode()[-2000:]
        time.sleep(0.05)
    time.sleep(after)
    os.killpg(child.pid, signal.SIGINT)
    child.wait(timeout=120)
    for reader in readers:
        reader.join(timeout=10)
    return subprocess.CompletedProcess(args, child.returncode, b"".join(got["stdout"]).decode(),
                                       b"".join(got["stderr"]).decode())


def terminal_lines(text: str) -> list:
    """The lines a terminal shows (a progress bar redrawn with carriage returns is one)."""
    return [line for line in text.split("\n") if line.strip()]


def assert_interrupted(done, who):
    lines = terminal_lines(done.stderr)
    assert done.returncode == 130, (done.returncode, done.stderr[-3000:])
    assert "Traceback" not in done.stderr and len(lines) <= 3, done.stderr[-3000:]
    assert lines[-1].startswith(f"wcr {who}: interrupted (Ctrl-C)"), lines
    return lines[-1]


def test_ctrl_c_in_simulate_ends_in_one_line_with_exit_130_and_writes_nothing(tmp_path):
    robot_fmu()
    done = interrupt(tmp_path, ["simulate", "--case", "1", "--stop-time", "5000", "--output-interval", "0.01",
                                "--output", "long.csv"], "wcr simulate: running")
    assert assert_interrupted(done, "simulate") == "wcr simulate: interrupted (Ctrl-C)"
    assert not (tmp_path / "work" / "long.csv").exists() and left_behind(tmp_path) == []


def test_ctrl_c_in_cosim_ends_in_one_line_with_exit_130(tmp_path):
    robot_fmu()
    from wcr.cosim import mission
    mission.write()                       # written before: the command would say it builds
    # interrupted once stepping shows on the progress line (a busy machine may take seconds to
    # load the four FMUs: Ctrl-C then comes before the first step, and nothing is written)
    done = interrupt(tmp_path, ["cosim", "--stop-time", "5000", "--progress", "--output", "mission.csv"],
                     "wcr cosim: t = ", after=1.0)
    line = assert_interrupted(done, "cosim")
    # the rows finished before Ctrl-C are kept, and the one line says where
    assert line.startswith("wcr cosim: interrupted (Ctrl-C): the result up to t = ") and line.endswith(
        " s written to mission.csv"), line
    kept = (tmp_path / "work" / "mission.csv").read_text().splitlines()
    assert kept[0].startswith("time,robot.X,") and len(kept) >= 2
    assert float(kept[-1].split(",")[0]) == pytest.approx(float(line.split("t = ")[1].split(" s")[0]), rel=1e-5)
    assert left_behind(tmp_path) == []


def held_port(port: int):
    """A socket listening on ``port`` (as another program's server would), or None if the port
    is already taken."""
    import socket
    sock = socket.socket()
    try:
        sock.bind(("", port))
        sock.listen()
        return sock
    except OSError:
        sock.close()
        return None


def test_ctrl_c_in_a_sweep_writes_the_finished_samples_says_how_many_and_leaves_nothing(tmp_path):
    pytest.importorskip("dask.distributed")
    import csv
    robot_fmu()
    # Dask's default HTTP port held by someone else (a user's cluster): the sweep says nothing
    # about it (it printed four lines of Dask's port warning: stack_defects.DASK_HTTP_PORT)
    port = held_port(8787)
    try:
        done = interrupt(tmp_path, ["sweep", "holding-envelope", "--samples", "40", "--workers", "1", "--batch",
                                    "1", "--out", "sw"], " samples, ", after=0.2)
    finally:
        if port is not None:
            port.close()
    assert "8787" not in done.stderr, done.stderr
    last = assert_interrupted(done, "sweep")
    # wcr sweep: interrupted (Ctrl-C): N of 40 samples finished: written to sw/results.csv
    finished = int(last.split("(Ctrl-C): ")[1].split(" of 40 samples finished")[0])
    assert 1 <= finished < 40 and last.endswith("written to sw/results.csv"), last
    with open(tmp_path / "work" / "sw" / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == finished and all(r["outcome"] == "ok" for r in rows)
    assert sorted(int(r["index"]) for r in rows) == sorted(set(int(r["index"]) for r in rows))
    assert left_behind(tmp_path) == []          # no wcr_worker_*/model.fmu, unpacked FMU, dask scratch


def test_a_finished_sweep_leaves_nothing_in_the_temporary_folder(tmp_path):
    pytest.importorskip("dask.distributed")
    robot_fmu()
    done = wcr(tmp_path, "sweep", "lift-off", "--samples", "4", "--workers", "1", "--out", "sw")
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "work" / "sw" / "results.csv").is_file()
    assert left_behind(tmp_path) == []


# --- generated input tables ---------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _md():
    from wcr.fmi.runner import unpack
    return unpack(robot_fmu())[1]


def _typo(name: str, kind: int) -> str:
    """A user's misspelling of ``name`` that leaves it recognisable."""
    return [name.lower() if name != name.lower() else name.upper(), f" {name}", f"{name} ",
            name.replace("_", ""), name.replace("_", " ")][kind]


finite = st.floats(-40, 40, allow_nan=False).map(lambda v: round(v, 3))


@st.composite
def tables(draw):
    """(CSV text, what is wrong with it or None): a valid table, then one mistake or none."""
    columns = draw(st.lists(st.sampled_from(INPUTS), min_size=1, max_size=5, unique=True))
    n = draw(st.integers(1, 6))
    times = sorted(draw(st.lists(st.floats(0, 5, allow_nan=False).map(lambda v: round(v, 2)), min_size=n, max_size=n)))
    values = [[draw(finite) if c != "F_a" else draw(st.floats(1, 200).map(lambda v: round(v, 2)))
               for c in columns] for _ in range(n)]
    header = ["time", *columns]
    mistake = draw(st.sampled_from(["none", "typo", "shuffle", "nan", "ragged"]))
    wrong = None
    if mistake == "typo":
        k = draw(st.integers(0, len(columns) - 1))
        header[k + 1] = _typo(columns[k], draw(st.integers(0, 4)))
        # a space at the end of the header line is no part of the last name (fmpy strips it too)
        wrong = ("typo", header[k + 1], columns[k]) if header[k + 1] != f"{columns[-1]} " else None
    elif mistake == "shuffle" and len(set(times)) > 1:
        shuffled = draw(st.permutations(times))
        back = next((i for i in range(1, n) if shuffled[i] < shuffled[i - 1]), None)
        times = list(shuffled)
        wrong = ("back", back) if back is not None else None
    elif mistake == "nan":
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, len(columns) - 1))
        values[i][j] = float("nan")
        wrong = ("nan", i, columns[j])
    elif mistake == "ragged":
        i = draw(st.integers(0, n - 1))
        values[i] = values[i][:-1] if len(values[i]) > 1 else values[i] + [1.0]
        wrong = ("ragged", i)
    lines = [",".join(header)] + [",".join(map(str, [t, *v])) for t, v in zip(times, values)]
    return "\n".join(lines) + "\n", wrong


ACCEPTED: list = []


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tables())
def test_a_generated_input_table_is_read_or_refused_in_one_line_naming_the_mistake(tmp_path, generated):
    from wcr.fmi.runner import read_input_table
    text, wrong = generated
    path = tmp_path / "in.csv"
    path.write_text(text)
    try:
        table = read_input_table(path, _md())
    except ValueError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith(f"{path}: "), message
        assert wrong is not None, (text, message)
        if wrong[0] == "typo":
            assert f"column {wrong[1]!r} is no input of WallClimbingRobot (did you mean {wrong[2]}?)" in message
        elif wrong[0] == "back":
            assert f"the time goes backwards at row {wrong[1] + 1} (line {wrong[1] + 2})" in message, message
        elif wrong[0] == "nan":
            assert f"{wrong[2]} = nan at row {wrong[1] + 1} (line {wrong[1] + 2})" in message, message
        else:
            assert f"line {wrong[1] + 2} has" in message, message
        return
    assert wrong is None, (text, wrong)
    assert table.dtype.names[0] == "time" and set(table.dtype.names[1:]) <= set(INPUTS)
    if len(ACCEPTED) < 4:
        ACCEPTED.append(text)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200),
                 st.lists(st.text(st.characters(blacklist_categories=["Cs"]), max_size=8), max_size=6).map(",".join)))
def test_bytes_that_are_no_table_are_refused_in_one_line(tmp_path, data):
    from wcr.fmi.runner import read_input_table
    path = tmp_path / "junk.csv"
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))
    try:
        table = read_input_table(path, _md())
    except ValueError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(f"{path}: "), str(exc)
        return
    assert table.dtype.names[0] == "time" and set(table.dtype.names[1:]) <= set(INPUTS)


def test_an_input_table_over_64_MiB_or_not_a_file_is_refused_in_one_line_without_reading_it(tmp_path):
    """A sparse file of 64 MiB + 1 byte (its size is read, not its bytes) and a FIFO nobody writes
    through the command: exit 2 and one line each, within the timeout; the FIFO (opened without
    waiting for a writer) and a folder through the Python API: one line each, no descriptor left."""
    from wcr.fmi.runner import MAX_INPUT_TABLE_BYTES
    work = tmp_path / "work"
    work.mkdir()
    with open(work / "huge.csv", "wb") as f:
        f.write(b"time,F_a\n0,40\n")
        f.truncate(MAX_INPUT_TABLE_BYTES + 1)
    assert_refused(wcr(tmp_path, "simulate", "--input", "huge.csv", "--stop-time", "0.1", timeout=120),
                   f"huge.csv: {MAX_INPUT_TABLE_BYTES + 1} bytes, more than an input table may take "
                   f"({MAX_INPUT_TABLE_BYTES}): resample it to fewer rows")
    os.mkfifo(work / "fifo.csv")
    assert_refused(wcr(tmp_path, "simulate", "--input", "fifo.csv", "--stop-time", "0.1", timeout=120),
                   "fifo.csv: not a file")
    # the Python API: the FIFO and a folder refused from the one open descriptor, which is closed
    code = ("import os, sys\nfrom wcr.fmi.runner import read_input_table\n"
            "said, before = [], len(os.listdir('/proc/self/fd'))\n"
            "for path in sys.argv[1:] * 3:\n"
            "    try:\n        read_input_table(path, None)\n    except ValueError as exc:\n        said.append(str(exc))\n"
            "print(len(os.listdir('/proc/self/fd')) - before)\nprint('\\n'.join(sorted(set(said))))\n")
    (work / "folder.csv").mkdir()
    done = subprocess.run([sys.executable, "-c", code, str(work / "fifo.csv"), str(work / "folder.csv")],
                          env=_env(tmp_path), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert done.stdout.splitlines() == ["0", f"{work / 'fifo.csv'}: not a regular file (an input table is a CSV file)",
                                        f"{work / 'folder.csv'}: not a regular file (an input table is a CSV file)"]


def test_generated_tables_that_are_accepted_run_through_the_command(tmp_path):
    # the valid tables the generated test accepted (or, run alone, one of its kind) run to the end
    texts = ACCEPTED or ["time,u_r1,F_a\n0,0.1,40\n0.5,-0.2,60\n"]
    robot_fmu()
    work = tmp_path / "work"
    work.mkdir()
    argvs = []
    for k, text in enumerate(texts[:4]):
        (work / f"t{k}.csv").write_text(text)
        argvs.append(["simulate", "--input", f"t{k}.csv", "--stop-time", "0.2", "--output-interval", "0.05"])
    done = subprocess.run([sys.executable, "-c", BATCH, json.dumps(argvs)], cwd=work, env=_env(tmp_path),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    for argv, (code, err) in zip(argvs, json.loads(done.stdout)):
        assert code in (0, 2) and "Traceback" not in err, (argv, err)   # 2: the FMU refused (says why)
        assert code == 0 or "error: WallClimbingRobot.fmu" in err, (argv, err)


def test_cosim_progress_shows_the_simulated_time_on_one_redrawn_line(tmp_path):
    robot_fmu()
    from wcr.cosim import mission
    mission.write()
    done = wcr(tmp_path, "cosim", "--stop-time", "0.5", "--progress")
    assert done.returncode == 0, done.stderr[-2000:]
    lines = terminal_lines(done.stderr)
    # one line for 'running', one progress line (redrawn with carriage returns), nothing else
    assert len(lines) == 2 and lines[0].startswith("wcr cosim: running "), lines
    shown = [float(p.split("t = ")[1].split(" s of")[0]) for p in lines[1].split("\r") if p]
    assert shown[0] == 0.0 and all(0.0 <= t <= 0.5 for t in shown) and shown == sorted(shown), lines[1]
    assert lines[1].endswith(" s of 0.5 s"), lines[1]


def test_ctrl_c_before_the_first_step_says_the_output_was_not_written(tmp_path):
    from wcr import cli
    with pytest.raises(KeyboardInterrupt, match=r"^before the first step: out\.csv not written$"):
        cli._interrupted_with(None, "out.csv")
    assert not (tmp_path / "out.csv").exists()


def test_ctrl_c_in_build_leaves_only_finished_fmus_each_recorded_with_its_digest(tmp_path):
    import hashlib
    import json
    # interrupted while the second FMU is being made (the first one's 'built' line has come)
    done = interrupt(tmp_path, ["build", "--out", "b"], "built ", after=0.3, on="stdout")
    assert_interrupted(done, "build")
    folder = tmp_path / "work" / "b"
    recorded = json.loads((folder / ".wcr-built.json").read_text())
    fmus = sorted(p.name for p in folder.glob("*.fmu"))
    assert 1 <= len(fmus) < 4, fmus
    # every FMU there is complete: the manifest records it, byte for byte (none half made, say
    # without its guard), and no part-written file is left beside them
    assert {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in fmus} == {n: recorded[n] for n in fmus}
    assert sorted(p.name for p in folder.iterdir()) == sorted([*fmus, ".wcr-built.json", ".wcr-build.lock"])
    assert left_behind(tmp_path) == []


def test_a_build_interrupted_after_pythonfmu_leaves_the_fmu_that_was_there(tmp_path, monkeypatch):
    # Ctrl-C lands in the steps after pythonfmu's (the C guard's compilation): the FMU in the
    # folder is still the complete one of the build before, byte for byte, and still current
    from wcr.fmi import build
    spec = next(s for s in build.FMUS if s.model_name == "MotionController")
    first = build.build(spec, tmp_path)
    before = first.read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(build, "add_fmi2_guard", interrupted)
    with pytest.raises(KeyboardInterrupt):
        build.build(spec, tmp_path)
    assert first.read_bytes() == before and build.is_current(first)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".wcr-build.lock", ".wcr-built.json", first.name]


def test_a_build_folder_is_checked_and_built_in_by_one_process_at_a_time(tmp_path):
    # two wcr processes (two sweeps, a suite on two cores) ensuring the FMUs of one folder: the
    # second waits for the first's build instead of building the same FMUs again beside it
    from wcr.fmi.build import build_lock
    code = ("import sys, time\nfrom pathlib import Path\nfrom wcr.fmi.build import build_lock\n"
            "with build_lock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(1.0)\n"
            "    (Path(sys.argv[1]) / 'finished').write_text('')\n")
    child = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, env=_env(tmp_path))
    try:
        assert child.stdout.readline() == b"held\n"
        with build_lock(tmp_path):
            # the other process's build was finished when this one got the folder
            assert (tmp_path / "finished").exists()
            with build_lock(tmp_path):          # re-entrant within a process
                pass
    finally:
        assert child.wait(timeout=60) == 0


def test_an_ssp_archive_interrupted_while_written_leaves_the_one_that_was_there(tmp_path, monkeypatch):
    import zipfile
    robot_fmu()
    from wcr.cosim import mission
    first = mission.write(tmp_path / "m.ssp")
    before = first.read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(zipfile.ZipFile, "write", interrupted)   # while the FMUs are packed
    with pytest.raises(KeyboardInterrupt):
        mission.write(tmp_path / "m.ssp")
    assert first.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["m.ssp"]


def test_an_fmi3_build_interrupted_before_its_guard_leaves_no_fmu_half_made(tmp_path, monkeypatch):
    # Ctrl-C lands in the FMI 3.0 build's last step (the C guard's compilation), after pythonfmu3
    # made the FMU and its modelDescription was completed: nothing reaches the build folder but
    # its lock file (no FMU without its guard, no manifest entry) and the staging folder is gone
    import tempfile
    from wcr.fmi import build
    folder, scratch = tmp_path / "b", tmp_path / "tmp"
    folder.mkdir(mode=0o700)
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(build, "add_fmi3_guard", interrupted)
    with pytest.raises(KeyboardInterrupt):
        build.build_fmi3(folder)
    assert [p.name for p in folder.iterdir()] == [build.BUILD_LOCK] and list(scratch.iterdir()) == []


def test_ctrl_c_in_paper_keeps_the_finished_cases_and_removes_the_interrupted_ones_files(tmp_path, monkeypatch):
    from wcr.studies import reproduction
    drawn = reproduction.case_figure

    def figure(result, title, path, **kwargs):
        if "Case 2" in title:           # Ctrl-C while Case 2's figure is drawn (its CSV is written)
            Path(path).write_bytes(b"\x89PNG half")
            raise KeyboardInterrupt
        return drawn(result, title, path, **kwargs)
    monkeypatch.setattr(reproduction, "case_figure", figure)
    with pytest.raises(KeyboardInterrupt, match=r"^Case 1 written to "):
        reproduction.run_paper_cases(tmp_path, 0.05, echo=lambda line: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case1.csv", "case1.png"]
    rows = (tmp_path / "case1.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(20.0, abs=1e-9)      # Case 1 complete


def test_a_failed_run_with_fmpys_master_leaves_nothing_in_the_temporary_folder(tmp_path):
    # red team 12: fmpy's simulate_ssp removes its unpacked SSP and FMUs only after a run that
    # succeeded: every failed --master fmpy run left five folders (about 7 MB) in $TMPDIR
    robot_fmu()
    done = wcr(tmp_path, "cosim", "--master", "fmpy", "--set", "robot.psi_start=2", "--stop-time", "0.2")
    assert done.returncode != 0 and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert "simulate_ssp stopped" in done.stderr.strip().splitlines()[-1]
    assert left_behind(tmp_path) == []


def test_a_table_without_the_optional_force_columns_runs_as_with_them_at_zero_and_says_nothing_of_them(tmp_path):
    # red team 12: fmpy printed "Warning: missing input for variable "F_dX"" (and F_dY) on stdout
    # for a table of time, the four torques and F_a, which the --input help calls complete
    work = tmp_path / "work"
    work.mkdir()
    rows = ["0,0.1,0.1,0.1,0.1,51.5", "1,0.1,0.1,0.1,0.1,51.5"]
    (work / "six.csv").write_text("time,u_r1,u_r2,u_r3,u_r4,F_a\n" + "\n".join(rows) + "\n")
    (work / "all.csv").write_text("time,u_r1,u_r2,u_r3,u_r4,F_a,F_dX,F_dY\n" + "\n".join(r + ",0,0" for r in rows) + "\n")
    six = wcr(tmp_path, "simulate", "--input", "six.csv", "--stop-time", "0.5")
    full = wcr(tmp_path, "simulate", "--input", "all.csv", "--stop-time", "0.5")
    assert six.returncode == 0 and full.returncode == 0, six.stderr + full.stderr
    assert "Warning" not in six.stdout + six.stderr and six.stdout == full.stdout
    assert six.stdout.startswith("time = 0.5  X = ")


def _counter_model():
    """A model description of another maker's FMU: Integer, Boolean and Real inputs, an Integer
    parameter (fmpy's own classes, as read_model_description makes them)."""
    from fmpy.model_description import ModelDescription, ScalarVariable
    md = ModelDescription()
    md.modelName = "Counter"
    for name, kind, causality in (("n", "Integer", "input"), ("on", "Boolean", "input"), ("x", "Real", "input"),
                                  ("k", "Integer", "parameter")):
        v = ScalarVariable(name=name, valueReference=len(md.modelVariables) + 1)
        v.type, v.causality = kind, causality
        md.modelVariables.append(v)
    return md


def test_the_python_api_refuses_what_fmpy_would_round_for_integer_and_boolean_variables():
    # red team 12: runner.simulate_fmu passed 2.7 for an Int32 input or start value (fmpy
    # truncates it to 2) and 2 for a Boolean (true), without a word
    import numpy as np
    from wcr.fmi import runner
    md = _counter_model()
    table = np.array([(0.0, 2.0, 1.0, 0.5), (1.0, 2.7, 0.0, 0.5)],
                     dtype=[("time", float), ("n", float), ("on", float), ("x", float)])
    with pytest.raises(ValueError, match=r"^the input table: n = 2.7 at row 2: n is an Integer input of Counter: "
                                         r"give a whole number$"):
        runner.check_input_table(md, table)
    table["n"][1], table["on"][0] = 3.0, 2.0
    with pytest.raises(ValueError, match=r"on = 2 at row 1: on is a Boolean input of Counter: give 0 or 1$"):
        runner.check_input_table(md, table)
    with pytest.raises(ValueError, match=r"^start value k = 2.7: k is an Integer parameter of Counter: give a whole number$"):
        runner.check_request(md, 1.0, 0.1, {"k": 2.7})
    with pytest.raises(ValueError, match=r"^start value on = 2.0: on is a Boolean input of Counter: give true or false$"):
        runner.check_request(md, 1.0, 0.1, {"on": 2.0})
    runner.check_request(md, 1.0, 0.1, {"k": 3.0, "on": True, "x": 0.2})       # whole, Boolean, Real: taken


def test_a_result_file_is_whole_or_the_old_one_a_header_with_commas_stays_one_column(tmp_path):
    # red team 13: Ctrl-C while the CSV was written left a truncated file that looked complete
    # (653 of 90,000 lines); a component named "mo,tion" gave a header of 84 fields over rows of 75
    import csv
    import numpy as np
    from wcr.cli import _write_csv, _write_result
    path = tmp_path / "out.csv"
    path.write_text("the old result\n")

    def interrupted(part):
        part.write_text("time,X\n0,")
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt, match="it was left as it was"):
        _write_csv(path, interrupted)
    assert path.read_text() == "the old result\n" and sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
    result = np.zeros(3, dtype=[("time", float), ("mo,tion.u_r1", float), ('say "hi".y', float)])
    result["time"] = [0.0, 0.1, 0.2]
    result["mo,tion.u_r1"] = [1.0, 2.0, 3.0]
    _write_result(result, path)
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0] == ["time", "mo,tion.u_r1", 'say "hi".y']
    assert all(len(row) == 3 for row in rows) and [float(r[1]) for r in rows[1:]] == [1.0, 2.0, 3.0]
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
