"""The default tolerance is accurate: rtol 1e-6 against rtol 1e-10 on the paper's cases."""
import pytest

from wcr.physics.cases import CASES
from wcr.solver.simulation import column, simulate_case


@pytest.mark.parametrize("number", [1, 2, 3])
def test_default_tolerance_pose_within_1e5_of_a_tight_solution(number):
    default = simulate_case(CASES[number], interval=0.1, rtol=1e-6)
    tight = simulate_case(CASES[number], interval=0.1, rtol=1e-10)
    for name in ("X", "Y", "psi"):
        err = abs(column(default, name) - column(tight, name)).max()
        assert err < 1e-5, (name, err)
