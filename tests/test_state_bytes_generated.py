"""Serialized FMU states a user brings, generated (the red team's round 11b), and state handles a
C master mixes up: each FMU run in a child process (tests/state_bytes_scenarios.py), its exit
status checked. tests/test_state_restore.py and tests/fmi_state_machine.py edit a few chosen
fields; here any field of any of the four FMUs takes a generated value (NaN, infinities, another
type, another shape, another phase), and the property is on the FMU's whole state: refused
leaves it as it was, accepted holds exactly the bytes restored.

The scenarios are the reproductions of what they found: a declared size beyond any state
(fmi2Fatal, a segfault), state handles equal across unpacked copies of the FMU (another
instance's handle applied with OK), the robot's running state under a phase without one
(accepted)."""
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


def test_the_robots_running_state_relabelled_as_one_without_an_integrator_is_refused(relabelled):
    # a live robot has its integrator while stepping and once terminated from there only
    # (robot_slave.check_core_state); before, these were accepted with OK
    for label, got in relabelled["WallClimbingRobot"].items():
        assert got["accepted"] is False and got["unchanged"] is True, (label, got)
        phase = "terminated' (terminated from the error state)" if label == "terminated after an error" else f"{label}'"
        assert got["message"] == (f"robot: setFMUstate refused: field core.running = True: the FMU's phase "
                                  f"'{phase} has no running integrator"), (label, got)


def test_a_declared_state_size_beyond_any_state_is_refused_with_error_before_a_byte_is_read():
    # before: fmi2Fatal (pythonfmu's PyBytes_FromStringAndSize of 2^40 bytes), a segfault at 1e8
    from wcr.fmi.state_format import MAX_BYTES
    for size in (2 ** 40, 10 ** 8, MAX_BYTES + 1):
        r = _run("declared_size", size)               # the array holds about 6 KB
        assert r["status"] == ERROR and r["state"] is False, (size, r)
        assert r["messages"] == [f"fmi2DeSerializeFMUstate refused: {size} bytes, more than any state of this "
                                 f"FMU holds ({MAX_BYTES} at most): nothing was read"], (size, r)


def test_a_state_handle_of_another_instance_is_refused_and_changes_nothing():
    # two instances from two unpacked copies of the FMU (fmpy unpacks one per run): their state
    # handles were the same numbers, so B took A's handle for its own older state and applied it
    # with OK; the handles of each copy are now its own (guard_common.h, copy_tag)
    r = _run("state_of_another_copy")
    assert r["handles equal"] is False, r
    assert r["status"] == ERROR and r["X after"] == r["X before"] != r["A's X"], r
    assert r["messages"] == ["setFMUstate refused: not a live FMU state of this instance (never got from it, or freed)"], r
