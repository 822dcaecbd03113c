"""Property-based fuzzing of the FMU through fmpy's FMU2Slave: random parameter sets and random
sequences of inputs and steps, including extreme but finite values. Every outcome must be either a
success with finite outputs whose normal forces sum to F_a, or a refusal with a message.

Examples: 60 in CI; WCR_FUZZ_EXAMPLES sets more (slow mode: WCR_SLOW=1 uses 600)."""
import math
import os

from hypothesis import HealthCheck, given, settings, strategies as st
from fmpy.fmi1 import FMICallException

from fmu_helpers import OpenSlave

EXAMPLES = int(os.environ.get("WCR_FUZZ_EXAMPLES", 600 if os.environ.get("WCR_SLOW") == "1" else 60))

finite_torque = st.floats(-60.0, 60.0, allow_nan=False)     # the range is +/-50 N m: some refused
adhesion = st.floats(0.0, 1000.0, allow_nan=False)
step = st.floats(1e-6, 1.0, allow_nan=False)
parameters = st.fixed_dictionaries({}, optional={
    "m": st.floats(0.2, 10.0), "I_z": st.floats(0.01, 1.0), "H": st.floats(0.005, 0.2),
    "mu_r": st.floats(0.0, 1.5), "mu_s": st.floats(0.0, 1.5), "c_r": st.floats(0.0, 1.0),
    "J_r": st.floats(1e-6, 1e-3), "r": st.floats(0.01, 0.1), "b": st.floats(0.1, 1.0),
    "psi_start": st.floats(-7.0, 7.0), "v_x_start": st.floats(-1.0, 1.0),
    "omega_start": st.floats(-2.0, 2.0),
    # sometimes a parameter that must be refused
    "l_f": st.sampled_from([0.17501, 0.1, -0.05, math.nan]),
})
sequence = st.lists(st.tuples(finite_torque, finite_torque, finite_torque, finite_torque, adhesion, step),
                    min_size=1, max_size=6)


def check_outputs(s):
    values = s.get("X", "Y", "psi", "v_x", "v_y", "omega", "F_N1", "F_N2", "F_N3", "F_N4", "a_x", "s_x1", "s_y4")
    assert all(math.isfinite(v) for v in values), values
    F_a = s.get("F_a")
    assert abs(sum(values[6:10]) - F_a) <= 1e-9 * max(1.0, F_a)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(parameters, sequence)
def test_every_outcome_is_a_finite_success_or_a_refusal_with_a_message(params, steps):
    s = OpenSlave(start_values=params, initialize=False)
    try:
        try:        # refused at the call through the FMI 2.0 guard, else at the next doStep
            s.fmu.exitInitializationMode()
            for u1, u2, u3, u4, F_a, h in steps:
                for name, value in zip(("u_r1", "u_r2", "u_r3", "u_r4", "F_a"), (u1, u2, u3, u4, F_a)):
                    s.set(name, value)
                s.fmu.doStep(s.time, h)
                s.time += h
                assert s.message() == ""
                check_outputs(s)
        except FMICallException:
            assert "refused" in s.message() and len(s.message()) > 30, s.message()
    finally:
        s.close()
