"""Issue 13's findings, each proved in a child process whose exit status is checked (the attacks
live in hardening_scenarios.py). Numbers as in the issue (A1, B4, ...); docs/reliability.md has
the table finding -> behaviour -> test."""
import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_helpers import guarded, robot_fmu

SCENARIOS = Path(__file__).resolve().parent / "hardening_scenarios.py"
OK, DISCARD, ERROR, FATAL = 0, 2, 3, 4


def at_the_call():
    """(status of a refused call other than doStep, status of the next doStep): through the guard
    the call itself returns fmi2Error and nothing is kept; with pythonfmu's binary alone the call
    returns OK and the next doStep Discard (docs/reliability.md)."""
    return (ERROR, OK) if guarded(robot_fmu()) else (OK, DISCARD)


@functools.lru_cache(maxsize=None)
def _run(name, *args):
    robot_fmu()
    out = subprocess.run([sys.executable, str(SCENARIOS), name, *args], capture_output=True, text=True,
                         timeout=600, cwd=SCENARIOS.parent.parent)
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-3000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stdout


def run(name, *args):
    return _run(name, *args)[0]


# --- A. code execution -------------------------------------------------------------------------

def test_a1_state_bytes_are_data_checked_before_anything_is_applied():
    r = run("state_bytes_refused")
    assert not r["marker"], "the pickled payload ran a command"
    call, step = at_the_call()
    for name, case in r["cases"].items():
        assert case["status"] == call and "FMUstate refused" in case["message"], (name, case)
        assert case["step"] == step, name                # without the guard: the next doStep
    words = {"pickle": "not a serialized FMU state", "half": "checksum does not match", "foreign": "it is a state of",
             "pivots out of range": "pivots must lie in [j, 10)", "time nan": "fmu.time = nan: it must be finite",
             "other constants": "model constants differ", "unknown field": "unexpected field fmu.extra"}
    for name, text in words.items():
        assert text in r["cases"][name]["message"], (name, r["cases"][name]["message"])
    assert "waypointguide" in r["cases"]["foreign"]["message"]
    # nothing was applied: the instance goes on exactly as an untouched one
    assert r["time"] == pytest.approx(1.0, abs=1e-12)
    assert r["continuation"] == r["reference"]
    assert r["good_roundtrip"] == OK and r["after_roundtrip"] == r["reference"]


def test_a3_log_text_reaches_a_printf_logger_verbatim():
    r, stdout = _run("percent_in_the_instance_name")
    assert r["status"] == DISCARD
    assert "[ERROR] robot%s%s%s%s%s%s%s%s: doStep at t = 0 s refused: F_a = -3 N" in stdout
    assert "[ERROR] guide%d%n: initialisation refused:" in stdout and "'%s%s%s%n%d'" in stdout
    assert "'%s%s%s%n%d'" in r["guide_message"]


# --- B. silent wrong results --------------------------------------------------------------------

def test_b4_a_zero_length_step_applies_the_new_inputs_to_the_running_solver():
    r = run("zero_length_step_applies_new_inputs")
    assert r["with"] == r["without"]
    assert r["with"] > 0.4                       # the robot climbs (+0.51 m); it slid to -0.18 m before


def test_b5_another_fmus_state_is_refused_and_nothing_applied():
    r = run("state_bytes_refused")
    if guarded(robot_fmu()):       # the guard knows the pointer is none of this instance's states
        assert r["foreign_in_memory"] == ERROR and r["foreign_step"] == OK
    else:
        assert "it is one of wcr_" in r["foreign_in_memory_message"] and r["foreign_step"] == DISCARD
    assert r["continuation"] == r["reference"]


def test_b6_b7_calls_out_of_order_are_refused_by_name_and_change_nothing():
    r = run("call_order")
    call, step = at_the_call()
    assert r["second_exit"].startswith("exitInitializationMode refused: the FMU is in stepping")
    assert r["second_exit_status"] == r["setup_after_init_status"] == r["enter_after_init_status"] == call
    assert r["second_exit_step"] == step
    assert r["setup_after_init"].startswith("setupExperiment refused: the FMU is in stepping")
    assert r["enter_after_init"].startswith("enterInitializationMode refused")
    assert r["continuation"] == r["reference"]            # not reset, the clock not moved


def test_b8_outputs_cannot_be_set_by_the_master():
    r = run("call_order")
    assert r["set_output"] == "setReal refused: X is an output: only the FMU sets it (the value was ignored)"
    assert r["set_output_status"] == r["set_message_status"] == at_the_call()[0]
    assert r["X_alone"] == r["X_in_all"] == r["X_before"]
    assert r["set_message"].startswith("setString refused: message is an output")


def test_b9_controllers_restore_their_outputs_with_the_fmu_state():
    r = run("controllers_restore_outputs")
    before, after = r["motion"]
    assert after == before
    before, after = r["guide"]
    assert after == before and before[0] == 2


def test_b10_outputs_in_initialisation_mode_are_those_of_the_start_values():
    r = run("outputs_in_initialisation_mode")
    assert r["psi"] == pytest.approx(math.pi / 2, abs=1e-15)
    assert sum(r["F_N"]) == pytest.approx(40.0, rel=1e-12)     # the normal forces carry F_a
    assert r["after_init"] == [r["psi"], *r["F_N"]]


def test_b11_terminate_and_initialisation_are_enforced():
    r = run("call_order")
    assert r["step_after_terminate"] == DISCARD
    assert "the FMU was terminated" in r["step_after_terminate_message"]
    assert r["step_in_init_mode"] == DISCARD and "initialisation mode" in r["step_in_init_mode_message"]
    call, step = at_the_call()
    for label in ("nan", "inf"):
        assert r[f"start_{label}"] == f"setupExperiment refused: startTime = {label}: it must be finite (it stays 0.0 s)"
        assert r[f"start_{label}_status"] == call
        assert r[f"start_{label}_step"] == step and r[f"start_{label}_then"] == OK


def test_b11_start_values_with_wheels_off_the_wall_are_refused_at_initialisation():
    r = run("wheels_off_the_wall_at_the_start")
    assert min(r["F_N"]) == pytest.approx(-5.45, abs=0.01)
    assert r["message"].startswith("initialisation refused: at the start values wheel 1 (front left, "
                                   "F_N1 = -5.45 N) and wheel 2")
    assert r["init"] == at_the_call()[0]      # fmi2ExitInitializationMode itself, through the guard
    assert r["step"] == DISCARD               # the error state: every doStep refused


def test_b11_steps_that_cannot_move_time_or_miss_the_fmus_time_are_refused():
    r = run("times_at_large_t")
    assert r["no_move"] == DISCARD and "below the resolution of time at t = 1e+17 s" in r["no_move_message"]
    assert r["off"] == DISCARD and "steps must follow each other in time" in r["off_message"]
    assert r["on"] == OK and r["next"] == OK


def test_b11_after_a_refused_step_a_corrected_one_continues_exactly():
    r = run("recovery_after_a_refused_step")
    assert r["refused"] == DISCARD
    assert r["continuation"] == r["reference"]
    # pythonfmu's C flag stayed true for good (H3); the guard answers from the FMU's state
    assert r["terminated_flag"] == (0 if guarded(robot_fmu()) else 1)


# --- C. host crashes ----------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["keyboard_interrupt", "system_exit"])
def test_c12_an_interrupt_inside_do_step_is_a_refused_step_not_fatal(kind):
    r = run("interrupted_step")[kind]
    assert r["status"] == DISCARD
    assert "interrupted (" in r["message"] and "nothing of it was applied" in r["message"]
    assert r["kept"] and r["then"] == OK


def test_c12_an_interrupt_before_do_steps_first_line_is_a_refused_step_not_fatal():
    # where pythonfmu alone gives fmi2Fatal (the exception leaves do_step before its try)
    r = run("interrupted_as_do_step_begins")
    assert r["hits"] == 1, r
    if not guarded(robot_fmu()):
        pytest.skip("without the guard pythonfmu makes it fmi2Fatal (stack_defects.fmi2_guard, C12)")
    assert r["status"] == DISCARD, r
    assert "interrupted (" in r["message"] and "nothing of it was applied" in r["message"], r["message"]
    assert r["kept"] and r["then"] == OK


def test_c12_an_interrupt_as_the_guard_tells_the_slave_its_own_steps_refuses_that_doStep_and_changes_nothing():
    # the doStep that tells the slave the time of the steps the guard made in C (the master's
    # next forwarded doStep, the time handed over in window[0]) interrupted at its first
    # instruction: pythonfmu's fmi2Fatal there is told again and the master's doStep refused as
    # interrupted (Discard), the outputs kept; retried, the run ends where a run never
    # interrupted ends, to the bit
    if not guarded(robot_fmu()):
        pytest.skip("without the guard no step is made in C")
    r = run("interrupted_catch_up")
    assert r["seen"] == 1 and r["clean refused"] == [], r
    assert len(r["refused"]) == 1, r
    k, status, message, kept = r["refused"][0]
    assert status == DISCARD and kept, r
    assert "interrupted (" in message and "nothing of it was applied" in message, message
    assert r["same"], r
    before, after = r["references"]                # C14: what pythonfmu released was taken back
    assert after == before, r


def test_c12_an_interrupt_twice_as_the_guard_hands_its_time_and_kept_inputs_to_a_doStep_loses_neither():
    # the interrupt arrives at the doStep to which the guard hands the time of its own steps and
    # an input set within the integrator's rounding noise that it kept, and again at its second
    # forwarding: refused as interrupted (Discard), nothing applied; both stay with the guard and
    # reach the slave at the master's retry: the run ends where a run never interrupted ends, to
    # the bit, the input reads back as the master last set it, and the host survives the
    # references pythonfmu released at each fmi2Fatal (C14; a segfault at exit 1 in 5 before)
    if not guarded(robot_fmu()):
        pytest.skip("without the guard no step is made in C")
    r = run("interrupted_twice_with_kept_inputs")
    assert r["seen"] == 2 and r["clean refused"] == [], r
    assert len(r["refused"]) == 1, r
    k, status, message, kept = r["refused"][0]
    assert status == DISCARD and kept, r           # (the guard logs why: the slave never ran)
    assert r["same"], r
    import math
    assert r["u_r1"] == [math.nextafter(1.0, 2.0)] * 2, r     # step 799 set the next double
    before, after = r["references"]                # C14: two fmi2Fatal, each taken back
    assert after == before, r


def test_c14_a_slave_interrupted_into_fmi2fatal_once_or_twice_is_freed_with_its_instance_and_not_before():
    # pythonfmu releases its references to the slave at each fmi2Fatal; the guard holds one of
    # its own from construction to fmi2FreeInstance and takes back what pythonfmu released: the
    # slave lives through its interrupts (all 200 steps made, the interrupted ones retried) and
    # is gone once freed (no reference kept for ever either)
    if not guarded(robot_fmu()):
        pytest.skip("the guard holds the references")
    r = run("slaves_freed_after_fatal")
    for fatals in ("0", "1", "2"):
        assert r[fatals] == {"gone": True, "steps": 200 - int(fatals), "seen": int(fatals)}, r


def test_c13_wrong_type_access_is_refused_without_a_python_error():
    r = run("wrong_type_access")
    call, step = at_the_call()
    for key in ("int_of_message", "real_of_message_and_unknown", "real_of_message", "int_of_huge_real",
                "bool_of_real", "string_of_real", "unknown_vr", "set_int_on_real", "set_string_on_real"):
        assert r[key] == [call], key
    assert r["pending_step"] == step
    if call == OK:                                # values of the declared kind, as FMI's are undefined
        assert r["v1"] == [0] and r["v2"] == ["nan", "nan"] and r["v3"] == ["nan"] and r["v4"] == [0]
    assert r["message1"] == (f"getInteger refused: message (value reference {r['vr_message']}) is a String, "
                             "not Integer (returned 0)")
    assert r["message4"].startswith("getInteger refused: F_a (value reference 4) is a Real")
    assert r["F_a"] == (51.5 if call == ERROR else 1e300)      # the mistyped sets changed nothing
    assert r["set_huge"] == call
    assert r["then"] == OK


def test_e_value_reference_0xffffffff_is_printed_unsigned():
    assert "value reference 4294967295" in run("wrong_type_access")["message7"]


# --- D. hangs -------------------------------------------------------------------------------------

def test_d19_messages_neither_nest_nor_grow_after_a_failed_initialisation():
    r = run("messages_do_not_grow")
    assert len(r["sizes"]) == 1 and r["sizes"][0] < 300
    assert r["message"].count("initialisation refused") == 1
    assert r["seconds"] < 20                     # hang guard (was 20 s and 540 KB); not a benchmark


@pytest.mark.parametrize("label,words", [
    ("k_s", "initialisation refused: k_s = 1e+09 s/m: steepness of the friction curve"),
    ("omega_r1_start", "initialisation refused: omega_r1_start = 1e+06 rad/s: the initial spin rate of wheel 1"),
    ("torque", "refused: u_r1 = 1e+09 N.m: drive torque on wheel 1 (front left) must lie within [-50, 50] N.m"),
    ("b", "initialisation refused: b = 4.94066e-324 m: distance between the left and right wheels must lie within"),
    ("r", "initialisation refused: r = 1e+308 m: wheel radius must lie within [0.001, 1] m"),
])
def test_d18_e_values_outside_the_physical_ranges_are_refused_quickly_in_the_users_terms(label, words):
    r = run("out_of_range_values_are_refused_quickly")[label]
    assert r["status"] == DISCARD and words in r["message"], r["message"]
    assert "division" not in r["message"]
    assert r["seconds"] < 5                      # a hang guard, not a benchmark


def test_d18_the_solvers_work_per_step_is_bounded_and_the_refusal_says_why():
    from wcr import Integrator, Model
    from wcr.solver.integrator import TooStiff
    it = Integrator(Model(), [0.0] * 10)
    it.max_steps, it.max_step_rate = 20, 1000.0          # 20 + 1000/s: the bound of a stiff model
    with pytest.raises(TooStiff, match=r"the model became too stiff to follow: the solver took 21 internal "
                                       r"steps from t = 0 s"):
        it.advance(0.001, (2.0, 2.0, 2.0, 2.0, 51.5))
    assert it.t == 0.0 and it.x == (0.0,) * 10           # left at the last valid point
    it.max_steps = 10_000
    it.advance(0.001, (2.0, 2.0, 2.0, 2.0, 51.5))        # and it goes on once the bound allows
    assert it.t == 0.001


def test_c17_a_state_got_into_an_existing_one_costs_at_most_its_serialized_size():
    # pythonfmu 0.7.0 overwrites the state pointer a master passes in for re-use without releasing
    # the old state, and the slave cannot see that pointer (docs/reliability.md): what the FMU can
    # do is keep each state small. Measured: 14 KB per call with the states as Python fields,
    # 6.4 KB as one serialized bytes object (8.6 KB with the former pickled dictionaries).
    r = run("state_reuse_memory", "20000")
    assert r["growth_mb"] * 2 ** 20 / r["calls"] < 7.5 * 1024


def test_random_fmi_call_sequences_never_kill_the_host_and_every_ok_step_matches_a_replay():
    """The rule-based state machine of fmi_state_machine.py, in a child process: 120 sequences of up
    to 60 calls in CI (about 14 s on a quiet machine: 343 OK steps, 3,081 refusals), derandomized;
    WCR_FMI_MACHINE_EXAMPLES sets more (WCR_SLOW=1: 2,000)."""
    import os
    examples = os.environ.get("WCR_FMI_MACHINE_EXAMPLES", "2000" if os.environ.get("WCR_SLOW") == "1" else "120")
    robot_fmu()
    out = subprocess.run([sys.executable, str(SCENARIOS.parent / "fmi_state_machine.py"), examples],
                         capture_output=True, text=True, timeout=1800, cwd=SCENARIOS.parent.parent)
    assert out.returncode == 0, f"exit status {out.returncode}: {out.stdout[-3000:]} {out.stderr[-3000:]}"
    totals = json.loads(out.stdout.strip().splitlines()[-1])
    assert totals["sequences"] >= int(examples) and totals["ok_steps"] > 100 and totals["refusals"] > 1000


def test_kept_reset_is_a_fresh_instance_threads_equal_sequential_runs_and_1e5_s_steps_work():
    r = run("kept_behaviour")
    assert r["reset_equals_fresh"]
    assert r["threads_equal_sequential"] and r["distinct"] > 100     # 200 runs, 8 threads, bit for bit
    assert r["long_step"] == OK
    assert r["long_X"] == pytest.approx(0.10298 * 1e5, rel=1e-3)     # climbing at 0.103 m/s


_HUGE_STEPS = """
import ctypes, json, sys
from fmpy.fmi2 import FMU2Slave
from wcr.fmi.runner import unpack
folder, md = unpack(sys.argv[1])
vr = {v.name: v.valueReference for v in md.modelVariables}
def made():
    f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="a")
    f.instantiate(loggingOn=False)
    f.setupExperiment(startTime=0); f.enterInitializationMode()
    # the robot spinning on the spot: about 6 solver steps per simulated second, for ever
    f.setReal([vr[n] for n in ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")], [0.3, -0.3, 0.3, -0.3, 51.5])
    f.exitInitializationMode()
    step = f.dll.fmi2DoStep
    step.argtypes, step.restype = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int], ctypes.c_int
    return f, lambda t, h: step(f.component, t, h, 1)
pose = [vr[n] for n in ("X", "Y", "psi", "v_x", "omega", "omega_r1")]
f, step = made()
out = {"from_0": step(0.0, 1e308), "then": step(0.0, 0.01), "after_a_step": step(0.01, 5e306),
       "beyond_max_time": step(0.01, 2e12), "day": step(0.01, 1e6)}
out["message"] = f.getString([vr["message"]])[0].decode()
out["next"] = step(0.01, 0.01)
out["pose"] = f.getReal(pose)
g, replay = made()
replay(0.0, 0.01); replay(0.01, 0.01)
out["replayed"] = g.getReal(pose)
print(json.dumps(out))
"""


def test_huge_communication_steps_are_refused_in_bounded_work_and_change_nothing():
    # red team 13: doStep(0, 1e308) never returned (the solver's step grew until time overflowed,
    # then halved inf for ever), and the work of one doStep grew with its size (1e6 s: 69 s of
    # CPU). Now a step beyond 1e12 s is refused at once, one needing more than MAX_CALL_STEPS
    # solver steps (a million seconds of spinning: about 6 million) is refused after that many,
    # and either leaves the FMU as it was: the next step equals, bit for bit, that of an instance
    # that never saw them.
    from wcr.solver.integrator import MAX_CALL_STEPS
    done = subprocess.run([sys.executable, "-c", _HUGE_STEPS, str(robot_fmu())], capture_output=True,
                          text=True, timeout=300, cwd=SCENARIOS.parent.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert [out[k] for k in ("from_0", "then", "after_a_step", "beyond_max_time", "day", "next")] == \
        [DISCARD, OK, DISCARD, DISCARD, DISCARD, OK]
    assert out["message"] == (f"doStep at t = 0.01 s refused: the advance from t = 0.01 s to t = 1000000.01 s "
                              f"needs more than {MAX_CALL_STEPS} internal steps (the work of one call is "
                              "bounded): nothing of it was applied; take shorter steps")
    assert out["pose"] == out["replayed"]
    assert abs(out["pose"][5]) > 0.5                    # the wheels do spin (rad/s), so the steps count


def test_one_advance_takes_at_most_the_call_bound_of_solver_steps_and_is_refused_unapplied():
    from wcr import Integrator, Model
    from wcr.solver.integrator import InputError, TooStiff
    u = (0.3, -0.3, 0.3, -0.3, 51.5)                     # spinning: about 6 steps per second
    it, twin = Integrator(Model(), [0.0] * 10), Integrator(Model(), [0.0] * 10)
    for i in (it, twin):
        i.advance(0.01, u)
    it.max_call_steps = 50
    steps = it.steps
    with pytest.raises(TooStiff, match=r"^the advance from t = 0.01 s to t = 1000.01 s needs more than 50 "
                                       r"internal steps \(the work of one call is bounded\): nothing of it "
                                       r"was applied; take shorter steps$"):
        it.advance(1000.01, u)
    assert (it.t, it.x, it.steps) == (0.01, twin.x, steps)
    assert it.advance(0.02, u) == twin.advance(0.02, u)  # the solver as it was: the same numbers
    with pytest.raises(InputError, match=r"the model's time is kept at or below 1e\+12 s"):
        it.advance(1e13, u)
