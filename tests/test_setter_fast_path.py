"""The setters' fast path (TableSlave._write_plan, input_bounds, the controllers' _Ranges) judges
values with bounds instead of calling check_input: the bounds must be exactly the inputs' rules,
and a value set after the plan exists must be refused as before (the same words, nothing
applied)."""
import math

import pytest
from fmpy.fmi1 import FMICallException

from fmu_helpers import OpenSlave, guarded, robot_fmu
from wcr.fmi.controller_slaves import AdhesionSlave, GuideSlave, MotionSlave, _Ranges
from wcr.physics.parameters import INPUT_NAMES
from wcr.solver.integrator import InputError, check_input, input_bounds


def _accepted(check, name, value):
    try:
        check(name, value)
        return True
    except (ValueError, Exception) as exc:        # Refusal is an Exception, InputError a ValueError
        assert str(exc)
        return False


@pytest.mark.parametrize("name", INPUT_NAMES)
def test_robot_input_bounds_are_exactly_where_check_input_accepts(name):
    low, high = input_bounds(name)
    for v in (low, high, 0.5 * (low + high), math.nextafter(low, math.inf), math.nextafter(high, -math.inf)):
        assert _accepted(check_input, name, v), v
    for v in (math.nextafter(low, -math.inf), math.nextafter(high, math.inf), math.nan, math.inf, -math.inf):
        assert not _accepted(check_input, name, v), v


def test_the_adhesion_forces_lower_bound_is_the_smallest_positive_float():
    assert input_bounds("F_a")[0] == 5e-324
    with pytest.raises(InputError, match="must be positive"):
        check_input("F_a", 0.0)


@pytest.mark.parametrize("cls", [MotionSlave, GuideSlave, AdhesionSlave], ids=lambda c: c.__name__)
def test_controller_input_bounds_are_exactly_their_ranges(cls):
    slave = cls.__new__(cls)                       # check_input and input_bounds use the class only
    for v in cls._INPUTS:
        low, high = slave.input_bounds(v.name)
        for value in (low, high, 0.5 * (low + high)):
            assert _accepted(slave.check_input, v.name, value), (v.name, value)
        for value in (math.nextafter(low, -math.inf), math.nextafter(high, math.inf), math.nan, math.inf):
            assert not _accepted(slave.check_input, v.name, value), (v.name, value)


class _Values:
    pass


@pytest.mark.parametrize("cls", [MotionSlave, GuideSlave, AdhesionSlave], ids=lambda c: c.__name__)
def test_the_per_step_range_check_refuses_the_first_input_outside_with_its_words(cls):
    ranges = _Ranges(cls._INPUTS)
    values = _Values()
    for v in cls._INPUTS:
        setattr(values, v.name, v.range[0])
    ranges.check(values)                           # all at their lower ends: accepted
    last = cls._INPUTS[-1]
    setattr(values, last.name, math.nextafter(last.range[1], math.inf))
    with pytest.raises(Exception, match=f"{last.name} = .* must lie within"):
        ranges.check(values)
    setattr(values, last.name, math.nan)
    with pytest.raises(Exception, match=f"{last.name} = nan.* must be finite"):
        ranges.check(values)


def test_a_refused_value_after_accepted_ones_changes_nothing_and_is_refused_at_the_call():
    if not guarded(robot_fmu()):
        pytest.skip("without the FMI 2.0 guard inputs are judged at the next doStep")
    s = OpenSlave()
    vrs = [s.vr[n] for n in ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")]    # the paper's five inputs
    good = [1.0, 2.0, 3.0, 4.0, 60.0]
    for k in range(3):                             # the same references: the write plan is used
        s.fmu.setReal(vrs, [g + k for g in good])
        s.step(0.001)                              # raises unless OK
    held = s.fmu.getReal(vrs)
    assert held == [3.0, 4.0, 5.0, 6.0, 62.0]
    for bad, words in ((50.000000001, "u_r1 = 50 N.m: drive torque on wheel 1"), (math.nan, "u_r1 = nan"),
                       (-math.inf, "u_r1 = -inf")):
        with pytest.raises(FMICallException) as refused:
            s.fmu.setReal(vrs, [bad, 0.0, 0.0, 0.0, 60.0])
        assert int(refused.value.status) == 3     # fmi2Error
        assert words in s.message() and "nothing of this call of 5 values was applied" in s.message()
        assert s.fmu.getReal(vrs) == held
    with pytest.raises(FMICallException):
        s.fmu.setReal(vrs, [0.0, 0.0, 0.0, 0.0, 0.0])      # F_a = 0: not positive
    assert "F_a = 0 N: the adhesion force must be positive" in s.message()
    s.fmu.setReal(vrs, [-50.0, 50.0, 0.0, -0.0, 5000.0])   # the ends of the ranges are accepted
    assert s.fmu.getReal(vrs) == [-50.0, 50.0, 0.0, 0.0, 5000.0]
    s.step(0.001)
    s.close()
