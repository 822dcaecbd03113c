"""The consistent model damps lateral sliding; the printed signs amplify it and must fail cleanly."""
import pytest

from wcr import Divergence, Integrator, Model

U_CLIMB = (0.5, 0.5, 0.5, 0.5, 51.5)


def lateral_after(paper_signs, t_end):
    x0 = [0.0] * 10
    x0[4] = 1e-9                                   # 1 nm/s of sideways velocity
    it = Integrator(Model(paper_signs=paper_signs), x0)
    it.advance(t_end, U_CLIMB)
    return it


def test_a_lateral_perturbation_decays_in_the_consistent_model():
    it = lateral_after(False, 0.5)
    assert abs(it.x[4]) < 1e-12
    assert abs(it.x[5]) < 1e-11


def test_a_lateral_perturbation_grows_in_the_paper_variant_and_ends_in_divergence():
    it = lateral_after(True, 0.02)
    assert abs(it.x[4]) > 1e-7                     # grown by more than 100x in 20 ms
    with pytest.raises(Divergence) as info:
        it.advance(5.0, U_CLIMB)
    exc = info.value
    assert 0.02 < exc.time < 0.5
    assert "paper-signs variant diverged" in str(exc)
    assert all(abs(v) < 1e3 for v in exc.state)     # the last valid state, not NaN or garbage
    assert it.t == 0.02                             # nothing was lost
