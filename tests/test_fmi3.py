"""The robot as an FMI 3.0 FMU (issue 27): both interfaces from the same variable table, model
exchange integrated by the host's own solver (fmpy's CVODE, fmusim's CVODE) agreeing with the
FMI 2.0 co-simulation FMU, refusals, FMU state, a wheel lifting off as a state event."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tools

pytest.importorskip("pythonfmu3", reason="pythonfmu3 is not installed (pip install 'wcr[fmi3]')")

import fmpy  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_helpers import robot_fmu  # noqa: E402

from wcr.fmi import build  # noqa: E402
from wcr.fmi.variables import ROBOT_VARIABLES  # noqa: E402
from wcr.physics.cases import CASES  # noqa: E402
from wcr.physics.parameters import STATE_NAMES  # noqa: E402

INPUTS = ("u_r1", "u_r2", "u_r3", "u_r4", "F_a", "F_dX", "F_dY")
TIGHT = 1e-10       # relative tolerance of both solvers in the comparisons


@pytest.fixture(scope="module")
def fmu3():
    return build.ensure_fmi3(build.BUILD_DIR)


def case_input(case):
    """The case's piecewise-constant inputs as an fmpy input table (a repeated time at a switch)."""
    rows, t = [], [s.start for s in case.segments] + [case.stop_time]
    for i, seg in enumerate(case.segments):
        values = case.inputs_at(seg.start)
        rows.append((seg.start, *values))
        rows.append((t[i + 1], *values))
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in INPUTS])


def test_fmi3_fmu_passes_fmpy_validation_with_both_interfaces_and_the_tables_variables(fmu3):
    assert validate_fmu(str(fmu3)) == []
    md = fmpy.read_model_description(str(fmu3))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is not None
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    by_name = {v.name: v for v in md.modelVariables}
    for row in ROBOT_VARIABLES:                        # the same table as the FMI 2.0 FMU
        v = by_name[row.name]
        assert v.type == {"Real": "Float64", "Boolean": "Boolean", "String": "String"}[row.type]
        assert v.causality == row.causality and v.description == row.description
        if row.type == "Real":
            assert v.unit == row.unit
        if row.range is not None:
            assert (float(v.min), float(v.max)) == (float(row.range[0]), float(row.range[1]))
    assert [v.valueReference for v in md.modelVariables[:len(ROBOT_VARIABLES)]] == list(range(len(ROBOT_VARIABLES)))
    fmi2 = fmpy.read_model_description(str(robot_fmu()))
    assert [v.name for v in fmi2.modelVariables] == [v.name for v in md.modelVariables[:len(ROBOT_VARIABLES)]]
    # model exchange: the 10 states with nominals, their derivatives, 5 event indicators
    assert [d.variable.derivative.name for d in md.derivatives] == list(STATE_NAMES)
    assert all(d.variable.derivative.nominal is not None for d in md.derivatives)
    assert [e.variable.name for e in md.eventIndicators] == ["F_N1", "F_N2", "F_N3", "F_N4", "sliding_margin"]


@pytest.mark.parametrize("number", [1, 2, 3])
def test_model_exchange_on_fmpys_cvode_agrees_with_the_fmi2_cosimulation_fmu_within_1e_6_m(fmu3, number):
    case = CASES[number]
    start = {"psi_start": case.psi0}
    inputs = case_input(case)
    out = ["X", "Y", "psi"]
    cs = fmpy.simulate_fmu(str(robot_fmu()), stop_time=case.stop_time, output_interval=0.01, input=inputs,
                           output=out, start_values=dict(start, rtol=TIGHT))
    me = fmpy.simulate_fmu(str(fmu3), fmi_type="ModelExchange", stop_time=case.stop_time, output_interval=0.01,
                           input=inputs, output=out, start_values=start, relative_tolerance=TIGHT)
    # fmpy's ME result has a second row at each input event; compare at the FMI 2.0 output times
    for name in ("X", "Y"):
        at = np.interp(cs["time"], me["time"], me[name])
        assert np.max(np.abs(at - cs[name])) < 1e-6, name
    assert abs(me["X"][-1] - cs["X"][-1]) < 1e-6 and abs(me["Y"][-1] - cs["Y"][-1]) < 1e-6
    assert me["time"][-1] == pytest.approx(case.stop_time)
    assert abs(cs["X"]).max() > 0.1                    # the robot moved: not a trivial agreement


def test_fmi3_cosimulation_steps_like_the_fmi2_fmu(fmu3):
    inputs = case_input(CASES[3])
    a = fmpy.simulate_fmu(str(robot_fmu()), stop_time=5.0, output_interval=0.01, input=inputs, output=["X", "Y", "F_N1"])
    b = fmpy.simulate_fmu(str(fmu3), fmi_type="CoSimulation", stop_time=5.0, output_interval=0.01, input=inputs,
                          output=["X", "Y", "F_N1"])
    for name in ("X", "Y", "F_N1"):                  # the same integrator and model: the same numbers
        assert np.max(np.abs(a[name] - b[name])) <= 1e-12 * max(1.0, np.max(np.abs(a[name]))), name


def _slave(fmu3, tmp_path, interface="CoSimulation"):
    from fmpy.fmi3 import FMU3Model, FMU3Slave
    md = fmpy.read_model_description(str(fmu3))
    unzipped = fmpy.extract(str(fmu3), str(tmp_path / "unzipped"))
    cls = FMU3Slave if interface == "CoSimulation" else FMU3Model
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="robot")
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def test_out_of_range_parameter_and_input_are_refused_at_the_call_and_change_nothing(fmu3, tmp_path):
    # the guard (fmu_src/fmi3_guard.c) returns the slave's refusal at the call: fmi3Error
    # (pythonfmu3's binary alone returned fmi3OK: stack_defects.fmi3_guard, P6)
    from fmpy.fmi1 import FMICallException
    fmu, vr = _slave(fmu3, tmp_path)

    def refused(call, *args):
        with pytest.raises(FMICallException) as raised:
            call(*args)
        return raised.value.status

    try:
        assert refused(fmu.setFloat64, [vr["m"]], [-1.0]) == 3     # a negative mass
        assert fmu.getFloat64([vr["m"]]) == [1.75]
        assert "m = -1 kg" in fmu.getString([vr["message"]])[0]
        assert refused(fmu.setFloat64, [vr["F_a"], vr["u_r1"]], [30.0, 1e9]) == 3   # one bad: none applied
        assert fmu.getFloat64([vr["F_a"], vr["u_r1"]]) == [51.5, 0.0]
        assert "u_r1 = 1e+09 N.m" in fmu.getString([vr["message"]])[0]
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.01)                                      # nothing was kept for the step
        assert refused(fmu.setFloat64, [vr["m"]], [2.0]) == 3      # fixed after initialisation
        assert fmu.getFloat64([vr["m"]]) == [1.75]
        assert "fixed parameter" in fmu.getString([vr["message"]])[0]
        fmu.doStep(0.01, 0.01)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_a_serialized_fmu_state_restored_repeats_the_run_bit_for_bit(fmu3, tmp_path):
    fmu, vr = _slave(fmu3, tmp_path)
    try:
        fmu.setFloat64([vr[n] for n in INPUTS], list(CASES[3].inputs_at(0.0)))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(50):
            fmu.doStep(0.01 * k, 0.01)
        data = fmu.serializeFMUState(fmu.getFMUState())
        for k in range(50, 100):
            fmu.doStep(0.01 * k, 0.01)
        first = fmu.getFloat64([vr["X"], vr["Y"], vr["psi"]])
        fmu.setFMUState(fmu.deserializeFMUState(data))
        assert fmu.getFloat64([vr["X"]]) != first[:1]
        for k in range(50, 100):
            fmu.doStep(0.01 * k, 0.01)
        assert fmu.getFloat64([vr["X"], vr["Y"], vr["psi"]]) == first
        assert first[0] > 0.01
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_a_lifting_wheel_is_a_state_event_that_ends_model_exchange_with_the_reason(fmu3):
    # A tall robot (H = 0.5 m) lifts its front wheels within microseconds of 2 N.m per wheel
    # (tests/test_lift_off.py); the host's solver finds F_N1 crossing 0 and is told to stop.
    inputs = dict(zip(INPUTS, (2.0, 2.0, 2.0, 2.0, 51.5, 0.0, 0.0)))
    lines = []
    me = fmpy.simulate_fmu(str(fmu3), fmi_type="ModelExchange", stop_time=1.0, output_interval=0.01,
                           start_values=dict(inputs, H=0.5), output=["F_N1", "F_N2"],
                           logger=lambda *args: lines.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1])))
    assert me["time"][-1] < 1e-3                       # stopped at the event, not at 1 s
    assert me["F_N1"][0] > 0 and abs(me["F_N1"][-1]) < 1e-3 * 51.5
    assert any("wheel(s) [1, 2] lift off" in line for line in lines), lines


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_fmusim_of_the_reference_fmus_runs_case_1_like_the_fmi2_fmu(fmu3, tmp_path, interface):
    exe = tools.find_tool("fmusim")
    if not exe:
        pytest.skip(tools.why_missing("fmusim"))
    case_csv = Path(__file__).resolve().parent.parent / "examples" / "case1_input.csv"
    out = tmp_path / "out.csv"
    # no environment but PATH (`env -i`): the FMU brings up the Python that built it itself
    env = dict(tools.CLEAN_ENV)
    done = subprocess.run([exe, "--interface-type", interface, "--solver", "cvode", "--tolerance", str(TIGHT),
                           "--stop-time", "20", "--output-interval", "0.01", "--input-file", str(case_csv),
                           "--output-variable", "X", "--output-variable", "Y", "--output-file", str(out), str(fmu3)],
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    run = np.genfromtxt(out, delimiter=",", names=True)
    cs = fmpy.simulate_fmu(str(robot_fmu()), stop_time=20.0, output_interval=0.01, input=case_input(CASES[1]),
                           output=["X", "Y"], start_values={"rtol": TIGHT})
    assert run["time"][-1] == pytest.approx(20.0)
    assert abs(run["X"][-1] - cs["X"][-1]) < 1e-6 and abs(run["Y"][-1] - cs["Y"][-1]) < 1e-6


def test_the_paper_signs_divergence_is_a_state_event_that_ends_model_exchange(fmu3):
    # Case 3 with the printed signs diverges at t = 0.078 s (the FMI 2.0 FMU refuses its step
    # there: README); the ME FMU's sliding_margin reaches 0 and the host is told to stop.
    lines = []
    case = CASES[3]
    me = fmpy.simulate_fmu(str(fmu3), fmi_type="ModelExchange", stop_time=1.0, output_interval=0.001,
                           start_values=dict(zip(INPUTS, case.inputs_at(0.0)), paper_signs=True),
                           output=["sliding_margin"], relative_tolerance=1e-8,
                           logger=lambda *args: lines.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1])))
    assert 0.07 < me["time"][-1] < 0.09
    assert abs(me["sliding_margin"][-1]) < 1e-3 and me["sliding_margin"][0] == pytest.approx(1.0)
    assert any("paper-signs variant diverged" in line for line in lines), lines


from hypothesis import given, settings, strategies as st  # noqa: E402

_RANGED = [v for v in ROBOT_VARIABLES if v.range is not None]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(_RANGED),
                          st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-200.0, 200.0))),
                min_size=1, max_size=4))
def test_a_set_applies_all_values_or_none_and_refuses_exactly_the_out_of_range_ones(writes):
    # in-process, on the slave class (no FMU): generated calls of setFloat64 with 1-4 values
    from wcr.fmi.fmi3_slave import Robot3Slave
    from wcr.fmi.variables import range_refusal
    slave = Robot3Slave(instance_name="robot")
    before = dict(slave._values)
    slave.set_float64([slave._vr[v.name] for v, _ in writes], [value for _, value in writes])
    state = dict(before)
    ok = True
    for v, value in writes:          # what the table says of each value, in order
        if range_refusal(v, value) is not None:
            ok = False
            break
        state[v.name] = value
    unchanged = all(slave._values[v.name] == before[v.name] for v, _ in writes)
    if ok:
        # parameters within their own ranges may still break a rule between them (m, I_z, ...):
        # then the whole call is refused, as any refusal
        applied = all(slave._values[v.name] == state[v.name] for v, _ in writes)
        assert applied or (unchanged and slave._values["message"].startswith("set refused"))
    else:
        assert unchanged and slave._values["message"].startswith("set refused")


def test_model_exchange_fmu_state_restores_the_states_and_their_derivatives(fmu3, tmp_path):
    import ctypes
    n = len(STATE_NAMES)
    buffer = (ctypes.c_double * n)

    def call(method, values=None):
        out = buffer(*values) if values is not None else buffer()
        method(out, n)
        return list(out)

    fmu, vr = _slave(fmu3, tmp_path, "ModelExchange")
    try:
        fmu.setFloat64([vr[name] for name in INPUTS], list(CASES[3].inputs_at(0.0)))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        x1 = [0.1, -0.2, 0.3, 0.05, -0.01, 0.02, 1.0, 2.0, 3.0, 4.0]
        fmu.setTime(0.5)
        call(fmu.setContinuousStates, x1)
        d1 = call(fmu.getContinuousStateDerivatives)
        assert call(fmu.getNominalsOfContinuousStates) == [1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 10.0, 10.0, 10.0, 10.0]
        state = fmu.deserializeFMUState(fmu.serializeFMUState(fmu.getFMUState()))
        call(fmu.setContinuousStates, [0.0] * n)
        assert call(fmu.getContinuousStateDerivatives) != d1
        fmu.setFMUState(state)
        assert call(fmu.getContinuousStates) == x1
        assert call(fmu.getContinuousStateDerivatives) == d1
        # dX/dt, dY/dt: the body velocity (0.05, -0.01) m/s turned by psi = 0.3 rad (Eq. 5)
        assert math.hypot(d1[0], d1[1]) == pytest.approx(math.hypot(0.05, -0.01), rel=1e-12)
    finally:
        fmu.terminate()
        fmu.freeInstance()


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_generated_state_bytes_are_refused_or_applied_whole_never_half(data):
    # in-process, on the slave class: a valid state's bytes cut, flipped or replaced
    from wcr.fmi.fmi3_slave import Robot3Slave
    slave = Robot3Slave(instance_name="robot")
    slave.set_float64([slave._vr["u_r1"]], [1.0])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 0.01).status == 0
    good = slave._get_fmu_state()
    kind = data.draw(st.sampled_from(["cut", "flip", "random"]))
    if kind == "cut":
        bad = good[:data.draw(st.integers(0, len(good) - 1))]
    elif kind == "flip":
        i = data.draw(st.integers(0, len(good) - 1))
        bad = good[:i] + bytes([good[i] ^ data.draw(st.integers(1, 255))]) + good[i + 1:]
    else:
        bad = data.draw(st.binary(max_size=400))
    slave.do_step(0.01, 0.01)
    before = dict(slave._values)
    slave._set_fmu_state(Robot3Slave._fmu_state_from_bytes(bad))
    if slave._pending is not None:                       # refused: nothing changed but the message
        assert {k: v for k, v in slave._values.items() if k != "message"} == \
               {k: v for k, v in before.items() if k != "message"}
        assert slave._values["message"].startswith("setFMUState refused")
    else:                                                # applied: a consistent state that steps on
        for name in ("m", "u_r1", "X"):
            assert type(slave._values[name]) is float and math.isfinite(slave._values[name])
        result = slave.do_step(slave.time, 0.01)
        assert result.status in (0, 2)                   # OK, or Discard with a reason
        if result.status == 2:
            assert slave._values["message"]


def test_an_fmi3_fmu_changed_after_its_build_is_not_taken_and_is_built_again(tmp_path):
    import zipfile
    folder = tmp_path / "build"
    folder.mkdir(mode=0o700)
    fmu = build.build_fmi3(folder)
    assert build.is_current_fmi3(fmu)
    with zipfile.ZipFile(fmu, "a") as z:               # a member added after the build
        z.writestr("resources/extra.py", "print('not built here')\n")
    assert not build.is_current_fmi3(fmu)
    again = build.ensure_fmi3(folder)
    assert build.is_current_fmi3(again)
    with zipfile.ZipFile(again) as z:
        assert "resources/extra.py" not in z.namelist()
