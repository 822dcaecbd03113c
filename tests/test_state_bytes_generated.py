"""Serialized FMU states a user brings, generated (the red team's round 11b), and state handles a
C master mixes up: each FMU run in a child process (tests/state_bytes_scenarios.py), its exit
status checked. tests/test_state_restore.py and tests/fmi_state_machine.py edit a few chosen
fields; here any field of any of the four FMUs takes a generated value (NaN, infinities, another
type, another shape, another phase), and the property is on the FMU's whole state: refused
leaves it as it was, accepted holds exactly the bytes restored.

Three defects found here sit in files this round could not change; their tests are strict
xfails that state the correct behaviour (each reason names the file; the scenario is the
reproduction)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_helpers import robot_fmu

SCENARIOS = Path(__file__).resolve().parent / "state_bytes_scenarios.py"
OK, ERROR = 0, 3
CONTROLLERS = ("AdhesionController", "MotionController", "WaypointGuide")


def _run(name, *args):
    robot_fmu()
    done = subprocess.run([sys.executable, str(SCENARIOS), name, *map(str, args)], capture_output=True, text=True,
                          timeout=900, cwd=SCENARIOS.parent.parent, env=dict(os.environ))
    assert done.returncode == 0, f"host process died ({done.returncode}): {done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_generated_edit_of_any_field_is_refused_changing_nothing_or_held_exactly():
    r = _run("generated_edits", 600)
    assert r["violations"] == [], r["violations"]
    assert r["examples"] >= 500                       # a few draws the format cannot encode are skipped
    assert r["accepted"] >= 50 and r["refused"] >= 300, r      # both outcomes reached


@pytest.fixture(scope="module")
def relabelled():
    return _run("relabelled_phases")


@pytest.mark.parametrize("model", CONTROLLERS)
def test_a_controllers_running_state_relabelled_as_one_without_a_controller_is_refused(relabelled, model):
    # before: the error state, and terminated from it (fmu.error set), took a running
    # controller's fields with OK, though only a refused initialisation leads there and none
    # has a controller then
    got = relabelled[model]
    for label, phase in (("instantiated", "'instantiated'"), ("initialisation mode", "'initialisation mode'"),
                         ("error", "'error'"), ("terminated after an error", "'terminated' (terminated from the "
                                                                              "error state)")):
        assert got[label]["accepted"] is False and got[label]["unchanged"] is True, (label, got[label])
        assert got[label]["message"] == (f"{model}: setFMUstate refused: the controller's fields do not match the "
                                         f"FMU's phase {phase}"), label


def test_every_fmus_own_state_before_initialisation_and_after_terminate_is_set_again():
    # before: the guide's Integer and Boolean outputs without a start value (waypoint, holding,
    # done, stalled) were 0.0 until initialised, so its own state in initialisation mode, in the
    # error state and terminated from it was refused: "field var.waypoint: a float where an
    # integer is expected"
    before = _run("own_states_before_initialisation")
    for model, got in before.items():
        assert got == {"accepted": True, "held exactly": True, "message": ""}, (model, got)
    terminated = _run("controllers_own_terminated_states")
    assert len(terminated) == 6
    for label, got in terminated.items():
        assert got["terminate"] == OK and got["accepted"] is True and got["held exactly"] is True, (label, got)
        assert got.get("init", ERROR) == ERROR, (label, got)   # the second of each: initialisation refused


@pytest.mark.xfail(strict=True, reason="wcr/fmi/robot_slave.py check_core_state does not compare core.running "
                                       "with fmu.phase (not editable in round 11b)")
def test_the_robots_running_state_relabelled_as_one_without_an_integrator_is_refused(relabelled):
    for label, got in relabelled["WallClimbingRobot"].items():
        assert got["accepted"] is False and got["unchanged"] is True, (label, got)


@pytest.mark.xfail(strict=True, reason="fmu_src/fmi2_guard.c passes any size to pythonfmu, whose "
                                       "PyBytes_FromStringAndSize fails: fmi2Fatal (not editable in round 11b)")
def test_a_declared_state_size_beyond_any_state_is_refused_with_error_before_a_byte_is_read():
    r = _run("declared_size", 2 ** 40)                # the array holds about 6 KB
    assert r["status"] == ERROR and r["state"] is False, r
    assert any("deSerializeFMUstate refused" in m for m in r["messages"]), r


@pytest.mark.xfail(strict=True, reason="fmu_src/guard_common.h numbers handles from the same base in every "
                                       "unpacked copy of the FMU (not editable in round 11b)")
def test_a_state_handle_of_another_instance_is_refused_and_changes_nothing():
    r = _run("state_of_another_copy")
    assert r["status"] == ERROR and r["X after"] == r["X before"], r
