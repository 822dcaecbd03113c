"""The FMI 2.0 guard in front of pythonfmu 0.7.0's binary (fmu_src/fmi2_guard.c; the defects H1-H4
and E of docs/reliability.md, stack_defects.fmi2_guard). Every attack runs in a child process
(tests/guard_scenarios.py) whose exit status is checked. On main's FMU before the guard (run with
WCR_TEST_ROBOT_FMU) H1 grew by 6.4 KB per call, H2 returned fmi2Fatal, H3's flag stayed 1, H4
and the odd folder segfaulted and the state-pointer checks crashed the host."""
import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


from fmu_helpers import guarded, robot_fmu, unguarded_copy

SCENARIOS = Path(__file__).resolve().parent / "guard_scenarios.py"
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
ODD_FOLDER = "Düsseldorf #1 %x =a,b@c"


def _run(name, *args, env=None, script=SCENARIOS):
    robot_fmu()
    out = subprocess.run([sys.executable, str(script), name, *args], capture_output=True, text=True,
                         timeout=600, cwd=SCENARIOS.parent.parent, env={**os.environ, **(env or {})})
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-3000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


run = functools.lru_cache(maxsize=None)(_run)


def test_the_built_fmus_binary_is_the_guard():
    assert guarded(robot_fmu())


def test_h1_state_reuse_memory_is_bounded_over_20000_getfmustate_calls():
    # Before: 6.4 KB per call (115 MB over these 18,000 calls). Tolerance: 2 MB in all (allocator
    # noise), i.e. about 110 bytes per call.
    r = _run("state_reuse_memory", "20000", script=SCENARIOS.parent / "hardening_scenarios.py")
    assert r["calls"] == 17999
    assert r["growth_mb"] < 2.0, r


def test_h2_latin1_or_null_in_set_string_is_refused_and_nothing_applied():
    r = run("h2_latin1_set_string")
    assert r["latin1"] == ERROR and r["second_bad"] == ERROR and r["null"] == ERROR
    assert r["after_latin1"] == r["after_second_bad"] == r["before"]       # unchanged
    assert any("value reference" in t and "not valid UTF-8 (byte 0xe9 at offset 3)" in t for t in r["logged"])
    assert any("is NULL" in t for t in r["logged"])                         # logged with logging off
    assert r["valid"] == OK and r["after_valid"] == "0,0;1,1"


def test_h3_terminated_is_true_only_where_the_fmu_wants_to_stop():
    r = run("h3_terminated_flag")
    assert r["fresh"] == 0
    assert r["refused"] == DISCARD and r["after_refused"] == 1       # the same step would be refused
    assert r["corrected"] == OK and r["after_corrected"] == 0        # was 1 for good
    assert r["after_terminate"] == 1 and r["after_reset"] == 0
    assert r["after_failed_init"] == 1


def test_h4_a_non_utf8_instance_name_is_refused_and_the_host_lives():
    r = run("h4_non_utf8_instance_name")
    assert r["component"] is None
    assert r["logged"] == ['fmi2Instantiate refused: the instance name "rob\\xe9t" is not valid UTF-8 '
                           '(byte 0xe9 at offset 3)']
    assert r["X"] > 0.02                                             # the other instance climbs on


def test_an_instantiation_with_another_fmus_guid_is_refused_naming_both():
    # Before: accepted with any GUID, so a master that read another FMU's modelDescription.xml
    # drove this one with that one's value references.
    r = run("guid_mismatch")
    assert (r["other"], r["empty"], r["NULL"], r["right"]) == (False, False, False, True)
    tail = f'is not this FMU\'s GUID "{r["guid"]}" (its modelDescription.xml): the master read another FMU\'s model description'
    assert r["logged"] == [f'fmi2Instantiate refused: fmuGUID "{{8c4e810f-3df3-4a00-8276-176fa3c9f000}}" {tail}',
                           f'fmi2Instantiate refused: fmuGUID "" {tail}', f"fmi2Instantiate refused: fmuGUID NULL {tail}"]
    assert r["X"] > 0.02                                             # the master's own instance goes on


def test_e_every_form_of_a_file_uri_is_read_and_a_literal_percent20_refused():
    r = run("uri_forms")
    assert r["file:///"] and r["file:/"] and r["localhost"] and r["plain"]
    assert not r["literal %20"]
    assert any('contains "%20"' in t for t in r["logged"])


def test_e_fmpy_simulate_fmu_runs_under_a_folder_a_uri_percent_encodes(tmp_path):
    odd = tmp_path / ODD_FOLDER
    odd.mkdir()
    r = _run("simulate_under_an_odd_folder", env={"TMPDIR": str(odd)})
    assert r["tmp"] == str(odd)
    plain = run("simulate_under_an_odd_folder")
    assert r["X"] == plain["X"] and r["time"] == plain["time"]       # bit for bit
    assert len(r["time"]) == 11


def test_refusals_are_returned_at_the_call_and_logged_with_logging_off_and_the_next_step_proceeds():
    r = run("immediate_statuses")
    assert r["F_a"] == ERROR
    assert r["F_a_logged"] == ["robot: setReal refused: F_a = -3 N: the adhesion force must be positive (it "
                               "presses the robot to the wall) (the value was ignored: F_a stays 51.5)"]
    assert r["output"] == r["setup"] == r["exit_again"] == ERROR
    assert len(r["logged"]) == 4 and "setupExperiment refused" in r["logged"][2]
    assert r["next_step"] == OK                 # nothing kept for the next doStep
    assert r["after"] == r["fresh"]             # bit for bit a fresh instance's 11 steps


def test_fmu_state_and_component_pointers_that_are_not_live_are_refused_without_a_crash():
    r = run("state_pointer_checks")
    for label in ("small integer", "a buffer of junk"):
        assert r[label] == [ERROR] * 4, label        # set, size, free, get-into: all refused
    assert r["another instance's"] == [ERROR, ERROR]
    assert r["freed"] == [ERROR, ERROR]
    assert r["null component"] == ERROR and r["unknown component"] == ERROR
    assert r["still works"] > 0.005


def test_without_the_guard_the_fmu_works_as_pythonfmus_binary_alone(tmp_path):
    # What a build without a C compiler makes (and what is left when pythonfmu is fixed and the
    # guard deleted): pythonfmu's binary under the FMU's name.
    copy = unguarded_copy(robot_fmu(), tmp_path / "WallClimbingRobot.fmu")
    assert not guarded(copy)
    r = _run("h3_terminated_flag", env={"WCR_TEST_ROBOT_FMU": str(copy)})
    assert r["refused"] == DISCARD and r["corrected"] == OK
    assert r["after_corrected"] == 1                                  # pythonfmu's flag (H3)
    plain = run("simulate_under_an_odd_folder")
    assert _run("simulate_under_an_odd_folder", env={"WCR_TEST_ROBOT_FMU": str(copy)})["X"] == plain["X"]


def test_each_thread_gets_the_refusals_of_its_own_calls():
    # pythonfmu runs the slave's Python on the caller's thread, where the guard keeps its current
    # call: 8 threads, each 20 refused setReal (fmi2Error) and 20 accepted steps
    r = run("refusals_in_threads")
    assert r["statuses"] == [[ERROR, OK] * 20] * 8
    assert len(set(r["X"])) == 1 and r["X"][0] > 0.09


def test_null_arrays_and_a_buffer_smaller_than_the_state_are_refused():
    r = run("null_arrays_and_small_buffers")
    assert r["get_null_vr"] == r["get_null_values"] == r["set_null_values"] == ERROR
    assert r["size"] > 1000 and r["small_buffer"] == ERROR
    assert any(f"the state needs {r['size']} bytes, the array has 16" in t for t in r["logged"])
    assert r["still works"] > 0.005


def test_a_c_host_gets_a_refused_set_real_at_the_call(tmp_path):
    # the C host of tests/fmi2_host.c, in which pythonfmu started the interpreter in its worker
    # thread: the refusal still comes back at the host's own call (it exits 2 at the first
    # call that is not fmi2OK), with the message in its log
    import host_runs
    from fmpy import extract
    if host_runs.c_compiler() is None:
        pytest.skip("no C compiler")
    exe = host_runs.compile_c_host(tmp_path)
    unpacked = extract(str(robot_fmu()), str(tmp_path / "unpacked"))
    vr = host_runs.value_references(robot_fmu())
    steps = tmp_path / "steps.csv"
    steps.write_text("t,h,u_r1,u_r2,u_r3,u_r4,F_a\n" + "".join(
        f"{k * 0.1!r},0.1,0.5,0.5,0.5,0.5,{-3.0 if k == 2 else 51.5}\n" for k in range(4)))
    done = subprocess.run([str(exe), unpacked, "WallClimbingRobot", str(steps), str(tmp_path / "out.csv"),
                           ",".join(str(vr[n]) for n in host_runs.INPUTS), str(vr["X"])],
                          env={**host_runs.CLEAN_ENV}, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr[-2000:]
    assert "SetReal(c[i], in_vrs, n_in, row + 2) returned 3" in done.stderr
    assert "setReal refused: F_a = -3 N: the adhesion force must be positive" in done.stderr
    assert len((tmp_path / "out.csv").read_text().splitlines()) == 2      # the two steps before


def test_a_resource_location_that_is_no_fmus_resources_folder_is_refused_and_the_host_lives():
    # Before: pythonfmu 0.7.0 segfaulted the host on each of these (exit status -11)
    r = run("hostile_resource_locations")
    for label in ("relative", "empty", "no FMU there", "plain folder"):
        assert r[label] is None, label
        assert len(r["logged"][label]) == 1 and "is not this FMU's resources folder" in r["logged"][label][0]
    assert r["logged"]["no FMU there"] == ["fmi2Instantiate refused: the resource location file:///tmp is not "
                                           "this FMU's resources folder (/tmp/slavemodule.txt cannot be read)"]
    assert r["no module"] is None
    assert r["logged"]["no module"][0].endswith("is not this FMU's (its slavemodule.txt names the slave module "
                                                "\"wcr_no_such_slave_module\", whose .py file is not in it)")
    assert r["still works"] > 0.005


def test_every_logged_text_is_utf8_with_the_masters_bad_bytes_escaped_and_no_character_cut():
    # Before: the Latin-1 byte of the location was passed on raw, and a long location's message
    # was cut inside an "é" (neither decoded as UTF-8)
    r = run("odd_text_in_resource_locations")
    assert r["latin1"] is None and r["long"] is None
    assert r["logged"]["latin1"] == ["fmi2Instantiate refused: the resource folder's path (from "
                                     "file:///tmp/caf\\xe9) is not valid UTF-8"]
    (long,) = r["logged"]["long"]
    assert long.startswith("fmi2Instantiate refused: the resource location file://otherhost/xéé")
    assert 4000 < len(long.encode()) < 4700 and long.endswith("é")     # cut at the buffer, whole characters


def test_gets_and_sets_of_no_values_with_null_arrays_are_ok():
    # FMI 2.0 allows nvr = 0 with NULL arrays. Before: every getter returned fmi2Error
    # ("attrgetter expected 1 argument, got 0")
    r = run("empty_calls")
    assert r == {**r, **{f"{op}{kind}": OK for op in ("Get", "Set")
                         for kind in ("Real", "Integer", "Boolean", "String")}}
    assert r["logged"] == []
    assert r["still works"] > 0.005


def test_calls_through_a_freed_instances_handle_are_refused_and_never_reach_the_next_instance():
    # Issue 22 item 7. Before: the guard re-used the freed slot for the next instance, so
    # setReal and doStep through the stale handle returned OK and acted on it (u_r1 became
    # 0.25), and a second fmi2FreeInstance of it freed the new instance (its doStep: Error).
    r = run("stale_handles")
    assert (r["through a: setReal"], r["through a: doStep"]) == (ERROR, ERROR)
    assert r["b's u_r1"] == 0.5                                      # untouched (CLIMB's value)
    assert r["b after a's second free: doStep"] == OK                # b still alive


def test_a_freed_fmu_states_handle_is_refused_after_new_states_were_got():
    # Issue 22 item 7 for states: handles are never re-used, so a freed state's handle names
    # nothing, whatever address malloc gives the next one.
    r = run("stale_states")
    assert r["steps"] == [OK, OK]
    assert (r["stale: setFMUstate"], r["stale: freeFMUstate"]) == (ERROR, ERROR)
    assert r["doStep from 0.2 (the stale call changed nothing)"] == OK
    assert r["second: setFMUstate"] == OK and r["doStep from 0.1 (the second state's time)"] == OK


def test_a_refusal_stays_a_refusal_while_another_thread_calls_the_same_instance():
    # Issue 22 item 8. Before: the status was kept per instance, and the other thread's getReal
    # (run while the refusal was being logged) reset it: the refused setReal returned OK.
    r = run("refusal_while_another_thread_calls")
    assert r["interleaved"]
    assert r["refused setReal"] == ERROR and r["other thread: getReal"] == OK
    assert r["F_a after"] == 51.5                                    # the value was ignored
    assert any("setReal refused: F_a = -3 N" in t for t in r["logged"])


def test_steps_that_only_move_time_are_made_by_the_guard_with_the_same_results_to_the_bit():
    # fmi2DoStep's window: a master that only steps (Ecos without connections) pays no Python for
    # steps within the solver's last step; reads, a saved state, an input set and
    # fmi2LastSuccessfulTime then find the FMU exactly where every-step Python would have left it.
    # A master that reads the pose after every step neither: the read moves the slave to the
    # guard's time itself (fmi2GetReal), the window stays open (each step in Python before)
    r = run("time_only_steps")
    assert r["same"] == {"middle": True, "state": True, "end": True, "last_successful": True}, r
    assert r["python_steps"][0] < 1500 / 4, r     # reading after every step: 94 measured (solver steps)
    assert r["python_steps"][1] < 1500 / 4, r     # only stepping: 131 measured (solver steps, catch-ups)
    assert r["last_status"] == [OK, OK] and r["last_successful"] == r["time"], r


def test_a_set_real_of_the_values_the_slave_holds_is_answered_by_the_guard_and_forgotten_when_it_may_not_hold():
    # fmpy sets every input before every step, from its table: 300 steps set 5 unchanged inputs
    # each, and only the first set reached the slave's Python; the outputs and the FMU state at
    # the end are those of a master that set them once, to the bit
    r = run("unchanged_sets")
    assert r["same"], r
    assert r["python_sets"] == [1, 1], r
    # after a restored state, a refused call, a reset and fmi2Terminate the value goes to the
    # slave again (a value the slave no longer holds, or a call it must refuse)
    assert r["after setFMUstate"] == [OK, 0.4], r
    assert r["refused"] == ERROR and r["after refused"] == [OK, 0.4, OK, 0.6], r
    assert r["negative zero"] == [OK, "-0.0"], r            # bit for bit: -0.0 is not 0.0
    assert r["after reset"] == [OK, "-0.0"], r
    assert r["after terminate"] == ERROR, r
    assert any("setReal refused: F_a = -3 N" in t for t in r["logged"]), r["logged"]
    assert any("setReal refused" in t and "terminated" in t for t in r["logged"]), r["logged"]


def test_a_get_real_that_cannot_move_to_the_guards_time_is_refused_and_the_time_told_later():
    # after steps the guard made, fmi2GetReal hands their time to the slave's getReal; a move that
    # fails (made to raise once) refuses the read (fmi2Error, logged), the next call's catching-up
    # doStep moves the FMU and keeps the refusal's message, and the outputs are then those of a
    # master that never failed, to the bit
    r = run("read_that_cannot_move")
    assert r["steps by the guard"] == [True, True], r
    assert r["refused read"] == ERROR, r
    assert r["logged"] == ["move-failing: getReal refused: made to fail"] and r["clean logged"] == [], r
    assert r["message"] == "getReal refused: made to fail", r
    assert r["same"], r


def test_reads_the_guard_answers_from_values_computed_ahead_are_those_of_the_slave_to_the_bit():
    # fmi2GetReal of published outputs at the times of the guard's own steps is answered in C from
    # rows the slave computed at the step that opened the window (issue 26: fmpy's loop reads all
    # outputs after every step). Generated call sequences (steps of 1, 3.7, 10 and 50 ms by masters
    # that count or add their steps, reads of any outputs, inputs set to the same, new or
    # last-bit-different values, FMU states got and set, getString) against the same calls whose
    # reads each also ask an input, which only the slave answers: every read the same to the bit.
    # (With the guard's row index off by one, hypothesis finds a 6-step sequence that differs.)
    r = run("reads_ahead")
    assert r["examples"] >= 60 and r["differences"] == [], r
    # fmpy's loop (2000 steps of 10 ms, 36 outputs read after each): 15 reads reached Python
    # measured (the first, before any read was seen, then one each time the master went past the
    # 256 rows computed ahead: the solver's steps are seconds long here), 2000 before
    assert r["python reads, grid 0.01 s"][0] < 2000 / 20, r
    assert r["python reads, add 0.001 s"][0] < 2000 / 20, r


def test_fmpy_runs_of_the_cases_through_the_guards_shortcuts_equal_pythonfmus_binary_alone_to_the_bit():
    # The paper's cases through fmpy.simulate_fmu at 1, 10 and 100 ms, all outputs recorded:
    # through the guard (steps, unchanged sets and reads answered in C; the window opened again
    # after a set within the integrator's rounding noise: fmpy's interpolation between two equal
    # table values flips a last bit, 142-192 of 2000 sets at 10 ms) and through pythonfmu's binary
    # alone, where every call is Python's: every recorded value the same to the bit.
    r = run("shortcuts_against_pythonfmu_alone")
    assert r["differences"] == [], r
    for case, calls in r["python calls at 10 ms"].items():
        # 2000 steps, 2000 reads, 2000 sets each: measured 204-381 doSteps (solver steps and the
        # times told before a set), 1-5 reads, the 142-192 sets that changed a bit
        assert calls.get("get_real", 0) < 2000 / 20 and calls.get("do_step", 0) < 2000 / 4, (case, calls)


def test_a_change_to_the_header_both_guards_include_changes_both_guards_digests(tmp_path):
    # The FMUs are rebuilt where the recorded digest differs (build.guard_digest, fmi3_guard_digest):
    # the shared header (fmu_src/guard_common.h) must count for both, or an edit to it would
    # leave every built FMU on the old guard.
    import shutil
    from wcr import stack_defects
    from wcr.fmi import build
    for name in (stack_defects.GUARD_SOURCE, stack_defects.FMI3_GUARD_SOURCE, stack_defects.GUARD_COMMON):
        shutil.copy(build.slave_scripts_dir() / name, tmp_path / name)
    before = build.guard_digest(tmp_path), build.fmi3_guard_digest(tmp_path)
    if None in before:
        pytest.skip("no C compiler or no FMI headers here: the guards are not built")
    assert before == (build.guard_digest(), build.fmi3_guard_digest())
    with open(tmp_path / stack_defects.GUARD_COMMON, "a") as f:
        f.write("\n")
    after = build.guard_digest(tmp_path), build.fmi3_guard_digest(tmp_path)
    assert after[0] != before[0] and after[1] != before[1]
    (tmp_path / stack_defects.GUARD_COMMON).unlink()
    assert build.guard_digest(tmp_path) is None and build.fmi3_guard_digest(tmp_path) is None


def test_the_steps_the_solver_takes_ahead_change_no_status_value_or_fmu_state_of_any_call_sequence():
    # The robot FMU takes its solver's next steps ahead while the inputs stay held, and the guard's
    # window reaches over them (CompiledRadauSolver.look_ahead, RobotSlave.do_step). Generated call
    # sequences through fmpy's FMU2Slave (steps of 0.1 ms to 0.2 s, reads, sets of the same, new
    # or last-bit-different inputs, FMU states got, set, serialized and restored, reset,
    # terminate, steps not from the FMU's time; climbing, lifting off, diverging) with them and
    # with none (AHEAD_STEPS = 0 in the FMU's copy of wcr): every status, value read and
    # serialized FMU state the same, bit for bit; and fewer doSteps reached Python with them.
    r = run("steps_taken_ahead_against_none")
    assert r["AHEAD_STEPS"] > 0 and r["examples"] >= 60 and r["differences"] == [], r
    assert r["python doSteps with"] < 0.8 * r["python doSteps without"], r


def test_a_read_interrupted_while_moving_through_the_steps_taken_ahead_leaves_the_run_as_if_never_interrupted():
    # A getReal after steps the guard made over the solver's steps taken ahead moves the slave
    # through them (RobotSlave._catch_up); a KeyboardInterrupt just after the solver took them
    # refuses the read, the time told later. Before: the solver had moved, the integrator had not
    # counted its steps: the run ended with one step fewer in its FMU state than a run never
    # interrupted (its outputs the same). Now the move goes back where it began.
    r = run("read_interrupted_in_steps_taken_ahead")
    assert r["interrupts"] == 1 and r["refused reads"] == [1, 0], r
    assert r["same end"], r


_LAST_TIME = """
import ctypes, json, sys
from fmpy.fmi2 import FMU2Slave
from wcr.fmi.runner import logging_callbacks, unpack
folder, md = unpack(sys.argv[1])
f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="a")
f.instantiate(callbacks=logging_callbacks(), loggingOn=False)
status = f.dll.fmi2GetRealStatus
status.argtypes, status.restype = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_double)], ctypes.c_int
real = f.dll.fmi2GetReal
real.argtypes, real.restype = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                               ctypes.POINTER(ctypes.c_double)], ctypes.c_int
def last():
    v = ctypes.c_double(-1.0)
    return [status(f.component, 2, ctypes.byref(v)), v.value]        # 2: fmi2LastSuccessfulTime
out = {}
f.setupExperiment(startTime=0); f.enterInitializationMode(); f.exitInitializationMode()
s0, t = f.getFMUstate(), 0.0
for k in range(20):
    f.doStep(t, 1e-3); t += 1e-3
out["stepped"] = last()
f.setFMUstate(s0); out["restored"] = last()
f.doStep(0.0, 1e-3); out["stepped_again"] = last()
step = f.dll.fmi2DoStep
step.argtypes, step.restype = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int], ctypes.c_int
out["out_of_order"] = [step(f.component, 7.5, 0.01, 1)] + last()
out["nan_point"] = [step(f.component, float("nan"), 0.01, 1)] + last()
out["next"] = [step(f.component, 0.001, 0.002, 1)] + last()
f.reset(); out["reset"] = last()
refs = (ctypes.c_uint * 2)(0, 4294967295)
values = (ctypes.c_double * 2)(123.0, 123.0)
out["refused_get"] = [real(f.component, refs, 2, values), [repr(v) for v in values]]
print(json.dumps(out))
"""


def test_the_last_successful_time_is_never_a_stale_ok_after_a_restore_a_reset_or_a_refused_step():
    # red team 12: pythonfmu keeps the end of its last doStep through fmi2SetFMUstate and
    # fmi2Reset: fmi2LastSuccessfulTime answered OK with 0.02 s for an FMU restored to t = 0, and
    # 0.001 s after a reset. Now: Discard (not known) until the next step, then its end
    done = subprocess.run([sys.executable, "-c", _LAST_TIME, str(robot_fmu())], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["stepped"][0] == 0 and abs(out["stepped"][1] - 0.02) < 1e-12
    assert out["restored"][0] == 2                                   # fmi2Discard
    assert out["stepped_again"] == [0, 0.001]
    # red team 13: a refused doStep (from 7.5 s, or NaN, of an FMU at 0.001 s) left pythonfmu's
    # answer at that refused step's start, with OK; it is the end of the last step answered OK
    assert out["out_of_order"] == [2, 0, 0.001] and out["nan_point"] == [2, 0, 0.001]
    assert out["next"] == [0, 0, 0.003]
    assert out["reset"][0] == 2
    # a refused getter leaves the declared kind's value, never the master's memory
    assert out["refused_get"][0] == 3 and out["refused_get"][1][1] == "nan"
