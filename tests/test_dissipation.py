"""Without drive torque or gravity, friction and wheel damping can only remove kinetic energy."""
import numpy as np

from wcr import Integrator, Model, Parameters


def kinetic_energy(p, x):
    X, Y, psi, v_x, v_y, omega, *w = x
    return 0.5 * p.m * (v_x ** 2 + v_y ** 2) + 0.5 * p.I_z * omega ** 2 + 0.5 * p.J_r * sum(v * v for v in w)


def test_kinetic_energy_never_increases_without_torque_and_gravity():
    p = Parameters(g=0.0)
    for x0 in ([0, 0, 0.3, 0.4, -0.1, 1.5, 20, -5, 0, 12],
               [0, 0, 2.0, -0.3, 0.2, -3.0, 0, 0, 0, 0]):
        it = Integrator(Model(p), x0)
        energies = [kinetic_energy(p, it.x)]
        for t in np.linspace(0.0005, 2.0, 4000):
            it.advance(t, (0, 0, 0, 0, 51.5))
            energies.append(kinetic_energy(p, it.x))
        energies = np.array(energies)
        assert energies[0] > 0.05
        assert np.all(np.diff(energies) <= 1e-9 * energies[0])
        assert energies[-1] < 1e-3 * energies[0]      # and it does dissipate
