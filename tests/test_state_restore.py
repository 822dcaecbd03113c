"""Issue 22 items 4-6: a restored FMU state obeys what a live instance obeys. Edited outputs,
parameters and controller internals, an integrator state moved against its solver's and flipped
bits are refused (fmi2Error), the instance unchanged. Each FMU run is in a child process
(tests/restore_scenarios.py). On the FMUs before the fix (WCR_TEST_ROBOT_FMU=<main's build>)
every edit was restored with OK and read back, X jumped by 10 m at the next input change, and
202 of these 300 bit flips were accepted."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmu_helpers import robot_fmu
from wcr.fmi import state_format
from wcr.solver.state_fields import StateError

SCENARIOS = Path(__file__).resolve().parent / "restore_scenarios.py"
OK, ERROR = 0, 3


def _run(name, *args):
    robot_fmu()
    out = subprocess.run([sys.executable, str(SCENARIOS), name, *args], capture_output=True, text=True,
                         timeout=600, cwd=SCENARIOS.parent.parent, env=dict(os.environ))
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-3000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_edited_outputs_parameters_and_controller_internals_are_refused_and_nothing_applied():
    r = _run("edited_states")
    cases = {f"{fmu}: {label}": got for fmu, edits in r.items() for label, got in edits.items()}
    assert len(cases) == 8
    for label, got in cases.items():
        assert got["deserialize"] == OK and got["set"] == ERROR, label   # refused at setFMUstate
        assert got["after"] == got["before"], label                      # the instance unchanged
    robot = r["robot"]["X = 1e6 m"]["before"]
    assert 0.01 < robot[0] < 0.1 and robot[1] > 0 and 0 <= robot[2] <= 1 and robot[3] == 1e-6


def test_the_state_of_an_fmu_terminated_from_the_error_state_is_its_own_and_is_set_again():
    # found by the state machine (2,027 sequences): initialisation refused (m = 0 kg), then
    # fmi2Terminate, then its own state was refused at setFMUstate ("fields fmu.phase and
    # fmu.error disagree", then "m = 0 kg ... an initialised FMU cannot hold it")
    r = _run("terminated_from_error")
    assert r["init"] == ERROR and r["terminate"] == OK, r
    assert r["own"]["deserialize"] == OK and r["own"]["set"] == OK, r
    assert r["own"]["after"] == r["own"]["before"] == [0.0], r
    assert "m = 0" in r["message after"], r
    # a reason in a state of a stepping FMU is still refused, the instance unchanged
    planted = r["stepping with a reason"]
    assert planted["set"] == ERROR and planted["after"] == planted["before"], r


def test_an_integrator_state_moved_against_its_solvers_is_refused_and_the_robot_does_not_jump():
    r = _run("moved_integrator_state")
    assert r["set"] == ERROR and r["after"] == r["before"]
    # the continuation after the input change is the untouched instance's, to the bit
    assert r["X after the input change"] == r["reference X"]


def test_no_single_bit_flip_of_a_valid_state_is_accepted():
    r = _run("bit_flips", "300")
    assert r["accepted"] == 0, r
    assert r["good state"] == [OK, OK]                                   # the valid one still is


def test_the_state_format_names_its_checksum_and_refuses_any_changed_byte():
    data = state_format.encode({"a": 1.5, "b": np.arange(3.0), "c": "text", "d": None})
    assert data[16:23] == b"\x06sha256"                                  # header: the algorithm
    assert state_format.decode(data)["a"] == 1.5
    for at in range(len(data)):
        changed = bytearray(data)
        changed[at] ^= 0x10
        with pytest.raises(StateError):
            state_format.decode(bytes(changed))
    other = bytearray(data)
    other[17:23] = b"md5abc"
    with pytest.raises(StateError, match="names the checksum 'md5abc'"):
        state_format.decode(bytes(other))
