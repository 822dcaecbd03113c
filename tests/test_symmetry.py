"""Mirror symmetry of the robot: what symmetric inputs must keep exactly, what mirrored ones flip."""
import numpy as np

from wcr.physics.cases import CASES, Case, Segment
from wcr.solver.simulation import column, simulate_case


def test_symmetric_torques_at_psi_zero_keep_the_lateral_motion_exactly_zero():
    result = simulate_case(CASES[1], interval=0.01)
    for name in ("Y", "psi", "v_y", "omega", "s_y1", "s_y3", "F_y1", "F_y4", "a_y"):
        assert np.count_nonzero(column(result, name)) == 0, name
    assert np.array_equal(column(result, "omega_r1"), column(result, "omega_r2"))
    assert np.array_equal(column(result, "F_N3"), column(result, "F_N4"))


def test_swapping_left_and_right_torques_mirrors_the_motion():
    left_strong = CASES[3]
    right_strong = Case(3, "mirrored", 0.0, (Segment(0.0, (0.5, 2.0, 0.5, 2.0)),), stop_time=5.0)
    # At a tight tolerance, so that what remains is the solver's round-off, not its error.
    a = simulate_case(Case(3, "", 0.0, left_strong.segments, stop_time=5.0), interval=0.05, rtol=1e-10)
    b = simulate_case(right_strong, interval=0.05, rtol=1e-10)
    scale = np.abs(column(a, "Y")).max()
    assert scale > 0.1                              # it really turns
    for name, sign in (("X", 1), ("v_x", 1), ("Y", -1), ("psi", -1), ("omega", -1), ("v_y", -1)):
        np.testing.assert_allclose(column(b, name), sign * column(a, name), rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(column(b, "omega_r1"), column(a, "omega_r2"), rtol=0, atol=1e-7)
    np.testing.assert_allclose(column(b, "F_N1"), column(a, "F_N2"), rtol=0, atol=1e-7)
