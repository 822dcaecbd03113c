"""The FMI 3.0 guard in front of pythonfmu3 0.3.4's binary (fmu_src/fmi3_guard.c; the defects
P1-P14 of stack_defects.fmi3_guard and docs/reliability.md). Every scenario is a C master
(tests/fmi3_probe.c) in a child process started with no environment but PATH (the FMU loads
its Python itself), whose exit status is checked. The same scenarios on the FMU with
pythonfmu3's binary alone (the guard's inner binary put back in its place) crash (139: SIGSEGV),
abort (134), hang at exit, or answer fmi3OK to refused calls: test_pythonfmu3s_binary_alone_*
keeps those reproductions true (when one fails, pythonfmu3 fixed that defect)."""
import functools
import subprocess
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import tools

pytest.importorskip("pythonfmu3", reason="pythonfmu3 is not installed (pip install 'wcr[fmi3]')")

import fmpy  # noqa: E402

from wcr import stack_defects  # noqa: E402
from wcr.fmi import build  # noqa: E402

HERE = Path(__file__).resolve().parent
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
SIGSEGV, ABORT = -11, -6          # subprocess's return codes of a death by signal
PLATFORM = f"binaries/{stack_defects.FMI3_PLATFORM}"


@functools.lru_cache(maxsize=None)
def _probe() -> Path:
    compiler = build.c_compiler()
    headers = build.fmi2_headers()
    if not compiler or headers is None or not (headers / "fmi3Functions.h").is_file():
        pytest.skip("no C compiler or no FMI 3.0 headers (fmpy's c-code)")
    exe = Path(stack_defects.uri_safe_temporary_folder("wcr_probe3_")) / "fmi3_probe"
    subprocess.run([compiler, "-O1", f"-I{headers}", "-o", str(exe), str(HERE / "fmi3_probe.c"), "-ldl", "-lpthread"],
                   check=True, capture_output=True)
    return exe


@functools.lru_cache(maxsize=None)
def _unpacked(guarded: bool) -> tuple:
    """(folder, token, value references) of the FMI 3.0 FMU unpacked; without the guard, its
    inner binary (pythonfmu3's, as the build made it self-loading) is put back in its place."""
    fmu = build.ensure_fmi3(build.BUILD_DIR)
    folder = Path(stack_defects.uri_safe_temporary_folder("wcr_fmi3_guard_"))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    inner = folder / PLATFORM / f"WallClimbingRobot{stack_defects.GUARDED_SUFFIX}"
    if not guarded:
        inner.replace(folder / PLATFORM / "WallClimbingRobot.so")
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return folder, md.guid, tuple(str(vr[n]) for n in ("m", "u_r1", "message", "X"))


def run(scenario: str, guarded: bool = True, timeout: float = 120, argument: str | None = None,
        folder: Path | None = None) -> dict:
    """The probe's results of ``scenario`` ({key: int or float}, 'log': [texts], 'rc': exit
    status; rc 'hang' if it did not end within ``timeout``), on the FMU unpacked (or ``folder``)."""
    unpacked, token, vrs = _unpacked(guarded)
    folder = folder or unpacked
    try:
        extra = [argument] if argument is not None else []
        done = subprocess.run([str(_probe()), str(folder), token, scenario, *vrs, *extra], capture_output=True,
                              text=True, errors="replace", env=dict(tools.CLEAN_ENV), timeout=timeout)
        rc, stdout, stderr = done.returncode, done.stdout, done.stderr
    except subprocess.TimeoutExpired as exc:
        rc, stdout, stderr = "hang", (exc.stdout or b"").decode(errors="replace"), ""
    out = {"rc": rc, "log": [], "stderr": stderr, "calls": []}
    for line in stdout.splitlines():
        key, _, value = line.partition(" ")
        if key == "log":
            out["log"].append(value)
        elif key == "call":
            number, letter, status = value.split()
            out["calls"].append((letter, int(status)))
        elif key:
            try:
                out[key] = int(value)
            except ValueError:
                out[key] = float(value)
    return out


cached = functools.lru_cache(maxsize=None)(run)


def ran(scenario: str) -> dict:
    r = cached(scenario)
    assert r["rc"] == 0 and r.get("end") == 1, f"the host died or hung ({r['rc']}): {r['stderr'][-2000:]}"
    return r


def test_the_built_fmus_binary_is_the_guard_with_pythonfmu3s_behind_it():
    fmu = build.ensure_fmi3(build.BUILD_DIR)
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        guard = z.read(f"{PLATFORM}/WallClimbingRobot.so")
    assert f"{PLATFORM}/WallClimbingRobot{stack_defects.GUARDED_SUFFIX}" in names
    assert b"wcr_guard_refuse" in guard and build.FMI3_GUARD_RECORD in names


def test_a_plain_run_through_the_guard_in_a_c_host_with_no_environment():
    r = ran("run")
    assert r["instantiated"] == 1 and r["set"] == r["init"] == r["steps"] == r["terminate"] == OK
    assert -0.1 < r["x"] < -0.01                    # 1 N.m on wheel 1 for 1 s moves it (0.058 m)


def test_p6_a_refused_setter_returns_error_at_the_call_and_changes_nothing():
    r = ran("setter_refused")
    assert r["set_mass"] == ERROR and r["mass"] == 1.75
    assert r["set_torque"] == ERROR and r["torque"] == 0.0
    assert r["set_good"] == OK and r["torque_good"] == 1.0
    assert r["init"] == OK and r["step"] == OK          # nothing kept for the next step
    assert r["set_fixed_after_init"] == ERROR and r["step2"] == OK
    assert any("m = -1 kg" in t for t in r["log"]) and any("fixed parameter" in t for t in r["log"])


def test_p1_a_freed_instances_handle_is_refused_and_never_reaches_the_next_instance():
    r = ran("freed_handle")
    assert r["b_made"] == 1 and r["set_through_a"] == ERROR
    assert r["b_torque"] == 0.0                        # b untouched by the call through a
    assert r["b_after_double_free"] == OK and r["b_torque2"] == 2.0   # a second free of a: nothing


def test_p2_calls_on_a_null_instance_are_refused():
    r = ran("null_instance")
    assert r["set_null"] == ERROR and r["step_null"] == ERROR


def test_p3_functions_the_fmu_lacks_are_refused_not_thrown_through_c():
    r = ran("not_implemented")
    assert r["get_float32"] == r["get_clock"] == r["variable_dependencies"] == ERROR
    assert r["evaluate_discrete_states"] == ERROR
    assert any("no Float32 variables" in t for t in r["log"])
    s = ran("scheduled_execution")
    assert s["scheduled_instantiated"] == 0 and any("model exchange and co-simulation only" in t for t in s["log"])


def test_p4_a_type_pythonfmu3_would_raise_on_is_refused_and_the_instance_goes_on():
    r = ran("python_exception")
    assert r["get_int32"] == ERROR and r["get_after"] == OK and r["set_after"] == OK
    assert not any("Fatal py exception" in t for t in r["log"])


def test_p5_calls_out_of_fmi3s_state_machine_are_refused_naming_the_state():
    r = ran("wrong_state")
    refused = ["step_before_init", "derivatives_in_cs", "enter_init_again", "step_in_init", "exit_init_again",
               "enter_configuration", "enter_continuous_time_in_cs", "step_after_terminate",
               "set_input_after_terminate", "me_step", "me_set_time_before_init"]
    assert {k: r[k] for k in refused} == {k: ERROR for k in refused}
    assert r["enter_init"] == r["exit_init"] == r["terminate"] == OK
    assert r["step_after_configuration"] == OK         # the refused configuration changed nothing
    assert any("not allowed in Terminated" in t for t in r["log"])


def test_p7_another_fmus_instantiation_token_is_refused_naming_both():
    r = ran("token")
    assert r["other_token_instantiated"] == 0 and r["null_token_instantiated"] == 0
    assert any('"not-the-token" is not this FMU' in t for t in r["log"])


def test_p8_fmu_states_that_are_not_live_states_of_the_instance_are_refused():
    g = ran("state_garbage")
    assert g["set_null_state"] == ERROR and g["set_garbage_state"] == ERROR and g["step_after"] == OK
    f = ran("state_freed")
    assert f["free"] == OK and f["set_freed_state"] == ERROR and f["step_after"] == OK


def test_p9_bad_names_null_arguments_and_no_logger_are_refused_or_survived():
    b = ran("bad_name")
    assert b["bad_name_instantiated"] == 0 and b["null_name_instantiated"] == 0
    assert any(r"rob\xe9t" in t for t in b["log"])     # the bad byte quoted, the text valid UTF-8
    n = ran("null_arguments")
    assert n["debug_logging_null_categories"] == n["number_of_states_null"] == n["get_null_values"] == ERROR
    q = ran("no_logger")
    assert q["instantiated"] == 1 and q["set_mass"] == ERROR and q["freed"] == 1


def test_p10_a_folder_that_is_no_fmus_resources_is_refused_and_the_host_ends():
    r = ran("odd_resources")                           # pythonfmu3 alone hung at exit
    assert r["tmp_instantiated"] == 0 and r["uri_instantiated"] == 1
    assert any("/tmp/slavemodule.txt cannot be read" in t for t in r["log"])


def test_p11_p12_fmu_states_are_reused_freed_to_null_and_serialized_to_their_exact_size():
    r = ran("state_reuse")
    assert r["get"] == r["get_reuse"] == r["free"] == OK
    assert r["reused_same_handle"] == 1 and r["freed_is_null"] == 1
    s = ran("serialize_sizes")
    assert s["size_status"] == OK and s["size"] > 1000
    assert s["serialize_big"] == OK and s["bytes_written_beyond_the_state"] == 0
    assert s["serialize_small"] == ERROR and s["serialize_null"] == ERROR


def test_bad_state_bytes_are_refused_at_deserialization():
    r = ran("deserialize_bad")
    assert r["deserialize_bad"] == ERROR and r["state_made"] == 0 and r["step_after"] == OK
    assert r["deserialize_null"] == ERROR
    assert any("no WCR-FMU-STATE header" in t for t in r["log"])


def test_p13_value_counts_and_latin1_strings_are_refused_before_python():
    r = ran("values_count")
    assert r["get_more_values"] == ERROR and r["set_fewer_values"] == ERROR and r["mass_after"] == 1.75
    assert r["get_after"] == OK
    s = ran("latin1_string")
    assert s["set_latin1"] == ERROR and s["set_after"] == OK
    assert any("not valid UTF-8 (byte 0xe9 at offset 3)" in t for t in s["log"])


def test_model_exchange_through_the_guard_follows_its_modes_and_refuses_wrong_sizes():
    r = ran("model_exchange")
    assert r["n_states"] == 10 and r["n_indicators"] == 5
    assert r["set_torque"] == r["init"] == r["update"] == OK
    assert r["need_update"] == 0 and r["terminate_flag"] == 0       # written, not left as passed (1)
    assert r["set_states_in_event_mode_9"] == ERROR                  # 9 of 10 states
    assert r["continuous"] == OK and r["update_in_continuous"] == ERROR
    assert r["get_states"] == r["set_time"] == r["set_states"] == r["derivatives"] == r["indicators"] == OK
    assert r["derivatives_11"] == ERROR and r["indicators_4"] == ERROR
    assert r["set_nan_state"] == ERROR and r["states_kept"] == 1     # a NaN state: nothing applied
    assert r["f_n1"] > 0                                             # a wheel's normal force, N
    assert r["completed"] == OK and r["enter_event_flag"] == 0
    assert r["do_step_in_me"] == ERROR and r["enter_event"] == OK and r["enter_event_again"] == ERROR
    assert r["terminate"] == OK and r["derivatives_terminated"] == OK


def test_p16_an_fmu_whose_code_fails_to_import_is_refused_with_the_reason_and_the_host_ends_cleanly(tmp_path):
    # pythonfmu3 segfaulted on a failing import of the slave script; the script turns it into a
    # constructor that raises (the instantiation returns NULL with the reason), and the
    # interpreter still ends before SciPy's statics at exit (P15: it segfaulted at exit before)
    import shutil
    folder = tmp_path / "damaged"
    shutil.copytree(_unpacked(True)[0], folder)
    removed = list(folder.glob("resources/wcr_*/fmi/fmi3_slave.py"))
    assert len(removed) == 1
    removed[0].unlink()
    r = run("run", folder=folder)
    assert r["rc"] == 0 and r["end"] == 1, (r["rc"], r["stderr"][-1000:])
    assert r["instantiated"] == 0 and r["set"] == ERROR and r["steps"] == ERROR
    assert any("WallClimbingRobot cannot start" in t and "the FMU is damaged" in t for t in r["log"]), r["log"]


def test_a_host_that_unloads_and_reloads_the_fmu_gets_the_same_run_each_time():
    r = ran("reload")
    assert r["steps_0"] == r["steps_1"] == r["steps_2"] == OK
    assert r["x_0"] == r["x_1"] == r["x_2"] and r["x_0"] < -0.01      # bit for bit, and it moved


def test_each_thread_gets_the_status_of_its_own_calls_on_one_instance():
    # 200 refused mass settings on one thread, 200 valid torques on another, one instance; and
    # no refused set undoes the other thread's valid one (a race: 2 of 40 runs lost the torque
    # before the slave's sets held a lock; 0 of 60 after): four runs, about 1 s each
    for _ in range(4):
        r = run("threads")
        assert r["rc"] == 0 and r.get("end") == 1, r["stderr"][-2000:]
        assert r["valid_calls_not_ok"] == 0 and r["refused_calls_not_error"] == 0
        assert r["torque"] == 1.0 and r["mass"] == 1.75


def test_p11_getting_an_fmu_state_into_the_same_state_5000_times_keeps_memory_flat():
    # pythonfmu3 alone: 32,580 KB over these 5000 calls (6.5 KB per call, the state's size);
    # bound: 2 MB (allocator noise), about 400 bytes per call
    r = ran("state_reuse_memory")
    assert r["calls"] == 5000 and r["status"] == OK
    assert r["growth_kb"] < 2048, r


# --- generated call sequences against FMI 3.0's state machine ------------------------------

LETTERS = "ixstruUmMgGfkd"
ME_LETTERS = "ixecpazdnqtruUgGfs"


def expected_statuses(sequence: str) -> list:
    """What FMI 3.0 (and the robot's rules) make each call of ``sequence`` return on a new
    instance (tests/fmi3_probe.c's letters; co-simulation, or model exchange after '@'); None
    for a call the probe skips."""
    me = sequence.startswith("@")
    sequence = sequence[1:] if me else sequence
    running = ("event", "continuous") if me else ("step",)
    state, saved, out = "instantiated", [], []
    for letter in sequence:
        status = ERROR
        if letter == "i" and state == "instantiated":
            status, state = OK, "initialisation"
        elif letter == "x" and state == "initialisation":
            status, state = OK, running[0]
        elif letter == "s" and state == "step":
            status = OK
        elif letter == "t" and state in running:
            status, state = OK, "terminated"
        elif me and letter == "e" and state == "continuous":
            status, state = OK, "event"
        elif me and letter == "c" and state == "event":
            status, state = OK, "continuous"
        elif me and letter == "p" and state == "event":
            status = OK
        elif me and letter in "az" and state in ("event", "continuous"):
            status = OK
        elif me and letter in "dn" and state in ("initialisation", "event", "continuous", "terminated"):
            status = OK
        elif me and letter == "q" and state == "continuous":
            status = OK
        elif letter == "r":
            status, state = OK, "instantiated"
        elif letter == "u" and state != "terminated":
            status = OK
        elif letter == "m" and not me and state in ("instantiated", "initialisation"):
            status = OK                         # a fixed parameter: refused once initialised
        elif letter == "g":
            status = OK
            saved.append(state)
        elif letter == "G" and saved:
            status, state = OK, saved[-1]       # the state brings its FMI 3.0 state back
        elif letter == "f":
            status = OK if saved else None
            saved = saved[:-1]
        elif letter == "k":
            status = OK if saved and len(saved) < 64 else None
            if status is not None:
                saved.append(saved[-1])         # a deserialized copy
        out.append(status)                      # U, M: out of range; d: model exchange only
    return out


# half of the sequences start initialised ("ix"), so that the running states are reached often
def _sequences(alphabet, prefix=""):
    text = st.text(alphabet=alphabet, max_size=30)
    return st.lists(st.one_of(text, text.map(lambda s: "ix" + s)).map(lambda s: prefix + s), min_size=1, max_size=6)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_sequences(LETTERS))
def test_generated_call_sequences_get_the_statuses_fmi3s_state_machine_gives_and_the_host_lives(sequences):
    r = run("sequence", argument=",".join(sequences))
    assert r["rc"] == 0 and r.get("end") == 1, (sequences, r["rc"], r["stderr"][-2000:])
    expected = [s for sequence in sequences for s in expected_statuses(sequence)]
    letters = "".join(sequences)
    got = [(letter, status) for letter, status in r["calls"]]
    assert [g[0] for g in got] == list(letters)
    mismatches = [(k, letters[k], want, status) for k, ((_, status), want) in enumerate(zip(got, expected))
                  if want is not None and status != want]
    assert not mismatches, (sequences, mismatches[:5])


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_sequences(ME_LETTERS, "@"))
def test_generated_model_exchange_sequences_follow_its_modes_and_the_host_lives(sequences):
    r = run("sequence", argument=",".join(sequences))
    assert r["rc"] == 0 and r.get("end") == 1, (sequences, r["rc"], r["stderr"][-2000:])
    expected = [s for sequence in sequences for s in expected_statuses(sequence)]
    letters = "".join(sequence[1:] for sequence in sequences)
    assert [letter for letter, _ in r["calls"]] == list(letters)
    mismatches = [(k, letters[k], want, status) for k, ((_, status), want) in enumerate(zip(r["calls"], expected))
                  if want is not None and status != want]
    assert not mismatches, (sequences, mismatches[:5])


# --- the same scenarios on pythonfmu3's binary alone: the defects the guard answers -----------

# three in the default run; all with WCR_SLOW=1 (docs/interop.md's table has all, as
# tests/interop_table.py --fmi3 measured them)
@pytest.mark.parametrize("scenario, status", [
    ("freed_handle", SIGSEGV), ("no_logger", SIGSEGV), ("not_implemented", ABORT),
    *(pytest.param(*case, marks=pytest.mark.slow) for case in (
        ("null_instance", SIGSEGV), ("state_garbage", SIGSEGV), ("bad_name", SIGSEGV),
        ("null_arguments", SIGSEGV), ("scheduled_execution", ABORT)))])
def test_pythonfmu3s_binary_alone_crashes_the_host_where_the_guard_refuses(scenario, status):
    r = run(scenario, guarded=False)
    assert r["rc"] == status, (r["rc"], r["stderr"][-1000:])


def test_pythonfmu3s_binary_alone_answers_ok_to_refused_calls_and_copies_its_heap_out():
    r = run("setter_refused", guarded=False)
    assert r["rc"] == 0 and r["set_mass"] == OK and r["mass"] == 1.75      # refused, yet fmi3OK
    assert r["step"] == DISCARD                                             # refused one call late
    w = run("wrong_state", guarded=False)
    assert w["enter_init_again"] == OK and w["derivatives_in_cs"] == OK and w["set_input_after_terminate"] == OK
    s = run("serialize_sizes", guarded=False)
    # it copies 1 MB out of a 6.6 KB object: the heap beyond it lands in the buffer, or the read
    # runs into unmapped memory (both seen)
    assert s["rc"] == SIGSEGV or s["bytes_written_beyond_the_state"] > 1_000_000, s["rc"]


@pytest.mark.slow
def test_pythonfmu3s_binary_alone_hangs_the_host_at_exit_after_an_odd_resource_folder():
    # the scenario takes about 1.5 s; pythonfmu3 alone had not ended after 60 s in 3 of 3 runs
    h = run("odd_resources", guarded=False, timeout=20)
    assert h["rc"] == "hang" and h.get("tmp_instantiated") == 0


def test_without_the_guard_the_fmu_still_runs_as_pythonfmu3s_binary_alone():
    r = run("run", guarded=False)
    assert r["rc"] == 0 and r["steps"] == OK
    assert r["x"] == ran("run")["x"]                   # the guard changes no number
