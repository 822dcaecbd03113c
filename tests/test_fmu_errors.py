"""What the FMU refuses, how (FMI status) and with which message; the host always survives."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_helpers import guarded, robot_fmu

SCENARIOS = Path(__file__).resolve().parent / "fmu_scenarios.py"
DISCARD, ERROR = 2, 3
GUARDED = guarded(robot_fmu())
# The refusals below are of values set before the end of initialisation: they are judged at the
# next doStep (Discard). Refusals at other calls are returned at the call through the FMU's guard
# (tests/test_fmi2_guard.py, docs/reliability.md).


def run(name):
    robot_fmu()
    out = subprocess.run([sys.executable, str(SCENARIOS), name], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-2000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_an_invalid_parameter_is_reported_at_exit_initialization_and_refused_by_do_step():
    r = run("invalid_parameter")
    words = "initialisation refused: m = -1.0 kg: mass of the robot must be positive"
    assert r["exit_init"] == ({"refused": True, "status": ERROR} if GUARDED else {"refused": False})
    assert r["message_at_init"] == words
    assert r["step"]["refused"] and r["step"]["status"] == DISCARD     # the error state
    assert words in r["message"]


@pytest.mark.parametrize("scenario,words", [
    ("nan_adhesion", "F_a = nan: inputs must be finite"),
    ("negative_adhesion", "F_a = -3 N: the adhesion force must be positive"),
    ("infinite_torque", "u_r2 = inf: inputs must be finite"),
])
def test_a_bad_input_is_refused_and_the_last_valid_outputs_kept(scenario, words):
    # through the guard the setReal while stepping is refused (the value ignored) and the step
    # goes on; without it the doStep after it is refused (Discard)
    r = run(scenario)
    if GUARDED:
        assert r["at_set"]["refused"] and r["at_set"]["status"] == ERROR
        assert r["at_set"]["message"].startswith("setReal refused: " + words) and "the value was ignored" in r["at_set"]["message"]
        assert not r["refused"]
    else:
        assert r["refused"] and r["status"] == DISCARD
        assert words in r["message"]
        assert f"doStep at t = {r['t_before']:.9g} s refused" in r["message"]
        assert r["outputs_kept"]
    if scenario == "nan_adhesion":
        assert r["continues"]


def test_lift_off_names_the_wheels_and_the_time():
    r = run("lift_off")
    assert r["refused"] and r["status"] == DISCARD
    assert "wheel 1 (front left" in r["message"] and "wheel 2 (front right" in r["message"]
    assert "lifted off the wall at t = 1.28" in r["message"]
    assert r["X"] == 0.0


def test_the_paper_variant_fails_with_a_divergence_message_not_nan():
    r = run("paper_divergence")
    assert r["refused"] and r["status"] == DISCARD
    assert "paper-signs variant diverged" in r["message"]
    assert r["finite"] and r["t"] < 1.0


def test_bad_step_sizes_and_out_of_order_steps_are_refused():
    r = run("bad_step_sizes")
    assert r["negative"]["refused"] and "must be finite and not negative" in r["negative_message"]
    assert r["nan"]["refused"]
    assert r["out_of_order"]["refused"] and "steps must follow each other in time" in r["out_of_order_message"]


def test_an_unknown_value_reference_is_refused_at_the_getter_or_the_next_step():
    r = run("unknown_value_reference")
    assert "no variable has value reference 9999" in r["message"]
    if GUARDED:                                     # refused at the getter
        assert r["get"] == {"refused": True, "status": ERROR} and not r["step"]["refused"]
    else:
        assert r["values"] == ["0.0", "nan"]
        assert r["step"]["refused"] and r["step"]["status"] == DISCARD
    assert not r["then"]["refused"]                 # reported once; the FMU goes on


def test_a_fixed_parameter_cannot_be_changed_after_initialisation():
    r = run("fixed_parameter_after_initialisation")
    assert "m is a fixed parameter: it cannot be changed after initialisation (it stays 1.75)" in r["message"]
    assert r["m"] == 1.75
    if GUARDED:
        assert r["at_set"] == {"refused": True, "status": ERROR} and not r["step"]["refused"]
    else:
        assert r["step"]["refused"] and r["step"]["status"] == DISCARD


def test_the_host_survives_many_refusals_and_frees():
    assert run("many_refusals_then_free")["survived"]


def test_after_a_refusal_a_restored_state_and_a_new_instance_continue_correctly():
    r = run("restore_after_refusal")
    assert r["same_after_restore"] and r["fresh_instance_agrees"]
