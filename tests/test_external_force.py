"""The external force F_dX, F_dY (world frame, at the centre of mass; docs/model.md, E1-E4):
hand-derived responses and physical invariants, on the model, every solver and the FMU."""
import dataclasses
import math
import random

import numpy as np
import pytest

from wcr import CASES, Model, Parameters
from wcr.fmi import runner
from wcr.physics.parameters import INPUT_NAMES
from wcr.solver import simulation
from wcr.solver.integrator import InputError, Integrator, check_inputs

P = Parameters()
F_A = 51.5
WEIGHT = P.m * P.g                      # N: F_dX = +m g cancels gravity (which acts along -X)


def run(u, psi0=0.0, t_end=5.0, interval=0.1, parameters=None, rtol=1e-6):
    """The core's result (simulation.RESULT_COLUMNS) with the inputs ``u`` held from rest."""
    x0 = [0.0] * 10
    x0[2] = psi0
    times = simulation.output_grid(t_end, interval)
    return simulation.simulate(lambda t: u, x0, times, parameters, rtol=rtol)


def col(result, name):
    return simulation.column(result, name)


def rotate(theta, X, Y):
    """A world vector turned by theta clockwise seen from outside the wall (as psi turns the
    body: (cos psi, -sin psi) is R(psi) (1, 0))."""
    c, s = math.cos(theta), math.sin(theta)
    return c * X + s * Y, -s * X + c * Y


# --- the model at one instant ---------------------------------------------------------------

def test_at_rest_before_friction_builds_the_centre_of_mass_accelerates_at_gravity_plus_force_over_m():
    # At rest with the wheels still every slip is 0, so no friction: the world acceleration is
    # (F_dX/m - g, F_dY/m) at any heading. Rotating the body accelerations (E1, Eq. 6) back to the
    # world (X_ddot = a_x cos psi + a_y sin psi, Y_ddot = -a_x sin psi + a_y cos psi) must give it.
    model = Model()
    rng = random.Random(4)
    for _ in range(50):
        psi = rng.uniform(-7, 7)
        F_dX, F_dY = rng.uniform(-100, 100), rng.uniform(-100, 100)
        x = [0.0, 0.0, psi] + [0.0] * 7
        e = model.evaluate(x, (0, 0, 0, 0, F_A, F_dX, F_dY))
        X_dd = e.a_x * math.cos(psi) + e.a_y * math.sin(psi)
        Y_dd = -e.a_x * math.sin(psi) + e.a_y * math.cos(psi)
        assert X_dd == pytest.approx(F_dX / P.m - P.g, abs=1e-12)
        assert Y_dd == pytest.approx(F_dY / P.m, abs=1e-12)


def test_a_lateral_force_on_a_robot_facing_up_accelerates_it_leftward_at_F_over_m():
    # psi = 0: world +Y is body +y (the robot's left); facing -Y (psi = pi/2) it pushes backwards.
    model = Model()
    up = model.evaluate([0.0] * 10, (0, 0, 0, 0, F_A, 0.0, 7.0)).derivatives
    assert up[4] == pytest.approx(7.0 / P.m, abs=1e-15)          # v_y_dot = F/m
    assert up[3] == -P.g                                         # v_x_dot: gravity only
    side = model.evaluate([0.0, 0.0, math.pi / 2] + [0.0] * 7, (0, 0, 0, 0, F_A, 0.0, 7.0)).derivatives
    assert side[3] == pytest.approx(-7.0 / P.m, abs=1e-12)       # backwards
    assert side[4] == pytest.approx(-P.g, abs=1e-12)             # gravity is -g sin psi


def random_states(n, seed):
    rng = random.Random(seed)
    for _ in range(n):
        x = [rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-7, 7),
             rng.uniform(-0.5, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-2, 2)]
        x += [rng.uniform(-30, 30) for _ in range(4)]
        u = [rng.uniform(-2, 2) for _ in range(4)] + [rng.uniform(20, 200)]
        u += [rng.uniform(-50, 50), rng.uniform(-50, 50)]
        yield x, u


def test_with_an_external_force_friction_carries_mass_times_acceleration_plus_gravity_minus_the_force():
    # E3: S_x = m (a_x + g cos psi) - F_dx, S_y = m (a_y + g sin psi) - F_dy.
    model = Model()
    for x, u in random_states(200, seed=5):
        e = model.evaluate(x, u)
        c, s = math.cos(x[2]), math.sin(x[2])
        F_dx, F_dy = u[5] * c - u[6] * s, u[5] * s + u[6] * c
        assert sum(e.F_x) == pytest.approx(P.m * (e.a_x + P.g * c) - F_dx, abs=1e-9)
        assert sum(e.F_y) == pytest.approx(P.m * (e.a_y + P.g * s) - F_dy, abs=1e-9)


def test_a_force_through_the_centre_of_mass_leaves_the_moment_balance_of_the_normal_forces_as_it_is():
    # E4: the force acts at the centre of mass, so about it only the friction (at the wall, H
    # below) has a pitch or roll moment: sum x_i F_Ni = -H S_x, sum y_i F_Ni = -H S_y, sum F_Ni = F_a.
    p = Parameters().replace(H=0.06, l_f=0.2, l_r=0.12)
    model = Model(p)
    for x, u in random_states(200, seed=6):
        e = model.evaluate(x, u)
        F1, F2, F3, F4 = e.F_N
        S_x, S_y = sum(e.F_x), sum(e.F_y)
        assert sum(e.F_N) == pytest.approx(u[4], rel=1e-12)
        assert p.l_f * (F1 + F2) - p.l_r * (F3 + F4) == pytest.approx(-p.H * S_x, abs=1e-10)
        assert 0.5 * p.b * (F1 - F2 + F3 - F4) == pytest.approx(-p.H * S_y, abs=1e-10)


def test_with_the_printed_signs_the_force_enters_the_load_term_as_gravity_does():
    # E4 with the printed Eqs. 1-4: the load term m (a_c + g) - F_d. At rest (no friction yet)
    # F_dX = m g cancels gravity's load term at any heading: the normal forces are the shares
    # F_a l_r / (2L) front and F_a l_f / (2L) rear; without the force they are not.
    p = Parameters().replace(l_f=0.12, l_r=0.23)
    L = p.l_f + p.l_r
    shares = (F_A * p.l_r / (2 * L),) * 2 + (F_A * p.l_f / (2 * L),) * 2
    model = Model(p, paper_signs=True)
    for psi in (0.0, 0.4, math.pi / 2, 2.5, -1.0):
        x = [0.0, 0.0, psi] + [0.0] * 7
        held = model.evaluate(x, (0, 0, 0, 0, F_A, p.m * p.g, 0.0)).F_N
        assert held == pytest.approx(shares, abs=1e-12)
        loaded = model.evaluate(x, (0, 0, 0, 0, F_A, 0.0, 0.0)).F_N
        assert max(abs(a - b) for a, b in zip(loaded, shares)) > 0.1


# --- motion -----------------------------------------------------------------------------

@pytest.mark.parametrize("psi0", [0.0, 0.7, math.pi / 2, 2.5])
def test_a_force_of_m_g_up_the_wall_holds_a_robot_at_rest_with_no_load_transfer(psi0):
    # Net in-plane force 0, torques 0: the state is an exact equilibrium, so the robot stays put
    # (it would slide down and shift its load without the force). The friction sums are then 0 and
    # Eqs. 1-4 leave the adhesion shares: F_a l_r/(2L) on each front wheel, F_a l_f/(2L) rear.
    p = Parameters().replace(l_f=0.12, l_r=0.23)
    L = p.l_f + p.l_r
    shares = (F_A * p.l_r / (2 * L),) * 2 + (F_A * p.l_f / (2 * L),) * 2
    held = run((0, 0, 0, 0, F_A, p.m * p.g, 0.0), psi0, parameters=p)
    for name in ("X", "Y"):
        assert np.abs(col(held, name)).max() < 1e-9, name
    assert np.abs(col(held, "psi") - psi0).max() < 1e-12
    for i in range(4):
        assert np.abs(col(held, f"F_N{i + 1}") - shares[i]).max() < 1e-9
    free = run((0, 0, 0, 0, F_A, 0.0, 0.0), psi0, parameters=p)
    assert col(free, "X")[-1] < -1e-4                            # gravity alone: it slides down
    assert max(abs(col(free, f"F_N{i + 1}")[-1] - shares[i]) for i in range(4)) > 0.1


def test_a_lateral_force_on_a_robot_facing_up_makes_it_creep_sideways_at_the_friction_law_s_speed():
    # Gravity cancelled (F_dX = m g), F_dY = F < mu_s F_a to the robot's left: with l_f = l_r
    # the friction has no yaw moment and the wheels nothing to drive them, so the robot slides
    # leftward until the lateral friction -mu_s F_a S_f(v_y) balances F:
    #     v_y = tan(pi F / (2 mu_s F_a)) / k_s,  X, psi, v_x unchanged.
    F = 20.0
    v_y = math.tan(math.pi * F / (2 * P.mu_s * F_A)) / P.k_s
    r = run((0, 0, 0, 0, F_A, WEIGHT, F), t_end=2.0)
    assert col(r, "v_y")[-1] == pytest.approx(v_y, rel=1e-6)
    assert (col(r, "Y")[-1] - col(r, "Y")[-11]) / 1.0 == pytest.approx(v_y, rel=1e-6)
    for name in ("X", "v_x", "psi"):
        assert np.abs(col(r, name)).max() < 1e-9, name
    assert sum(col(r, f"F_y{i}")[-1] for i in range(1, 5)) == pytest.approx(-F, rel=1e-6)


def test_the_same_world_force_on_a_robot_turned_by_a_quarter_turn_gives_the_motion_turned_likewise():
    # With gravity cancelled (F_dX = m g) nothing else is fixed in the world, so turning the start
    # heading by theta and the remaining force F' by R(theta) turns the whole path by R(theta);
    # the body-frame motion is the same. Case 3's torques make the robot turn while F' acts, so
    # the force's projection (E1) is checked along a turning path. The two runs differ by
    # round-off (gravity and m g cancel to 1e-16), which the solver's error control turns into
    # differences of its tolerance's size: at rtol = 1e-9 the paths agree to 5e-10 m (measured;
    # 3e-7 m at rtol = 1e-6), hence the tolerances.
    theta, F_X, F_Y = math.pi / 2, 3.0, -4.0
    torques = CASES[3].inputs_at(0.0)[:4]
    a = run((*torques, F_A, WEIGHT + F_X, F_Y), 0.3, t_end=2.0, rtol=1e-9)
    F_X2, F_Y2 = rotate(theta, F_X, F_Y)
    b = run((*torques, F_A, WEIGHT + F_X2, F_Y2), 0.3 + theta, t_end=2.0, rtol=1e-9)
    X, Y = rotate(theta, col(a, "X"), col(a, "Y"))
    assert np.abs(col(b, "X") - X).max() < 5e-9
    assert np.abs(col(b, "Y") - Y).max() < 5e-9
    assert np.abs(col(b, "psi") - col(a, "psi") - theta).max() < 1e-9
    for name, tolerance in (("v_x", 5e-9), ("v_y", 5e-9), ("omega", 5e-9), ("F_N1", 1e-7), ("F_y3", 2e-7)):
        assert np.abs(col(b, name) - col(a, name)).max() < tolerance, name
    # and the force did something: without F' the path is another one
    c = run((*torques, F_A, WEIGHT, 0.0), 0.3, t_end=2.0)
    assert np.hypot(col(a, "X")[-1] - col(c, "X")[-1], col(a, "Y")[-1] - col(c, "Y")[-1]) > 0.01


@pytest.mark.parametrize("solver", ["scipy-radau", "lsoda"])
def test_every_solver_takes_the_external_force(solver):
    # The compiled Radau (default) against SciPy's Radau (the same method; their first step sizes
    # differ in the last bit, as their norms sum in another order, and the error control grows
    # that to 1e-7 over 2 s: measured 1.0e-7 rad in psi, 3.4e-7 N in F_N1) and LSODA (its own
    # method and error control: 7.3e-7 rad, 3.2e-6 N). Without the force the other solvers
    # would be 0.01 m and more away.
    case = dataclasses.replace(CASES[3], stop_time=2.0, F_dX=6.0, F_dY=-9.0)
    compiled = simulation.simulate_case(case, 0.1)
    other = simulation.simulate_case(case, 0.1, solver=solver)
    for name, tolerance in (("X", 5e-6), ("Y", 5e-6), ("psi", 5e-6), ("F_N1", 2e-5)):
        assert np.abs(col(other, name) - col(compiled, name)).max() < tolerance, name
    plain = simulation.simulate_case(dataclasses.replace(case, F_dX=0.0, F_dY=0.0), 0.1)
    assert abs(col(compiled, "Y")[-1] - col(plain, "Y")[-1]) > 0.01


def test_the_compiled_model_takes_the_external_force_as_the_python_model_does():
    # State and outputs published by the compiled kernel (radau.observe) against Model.evaluate.
    it = Integrator(Model(), CASES[3].initial_state(), solver="radau")
    it.advance(0.37, (2.0, 0.5, 2.0, 0.5, F_A, 6.0, -9.0))
    compiled = it.published()
    python = [*it.x, *it.model.evaluate(it.x, it.u).outputs()]
    np.testing.assert_allclose(compiled, python, rtol=1e-13, atol=1e-13)
    without = Model().evaluate(it.x, (2.0, 0.5, 2.0, 0.5, F_A)).outputs()
    assert max(abs(a - b) for a, b in zip(python[10:], without)) > 0.1


# --- inputs ---------------------------------------------------------------------------------

def test_the_paper_s_five_inputs_alone_mean_no_external_force():
    assert check_inputs((1, 2, 3, 4, F_A)) == (1.0, 2.0, 3.0, 4.0, F_A, 0.0, 0.0)
    a = Integrator(Model(), [0.0] * 10)
    b = Integrator(Model(), [0.0] * 10)
    for k in range(1, 6):
        assert a.advance(0.2 * k, (2.0, 0.5, 2.0, 0.5, F_A)) == b.advance(0.2 * k, (2.0, 0.5, 2.0, 0.5, F_A, 0.0, 0.0))
    assert a.u == b.u == (2.0, 0.5, 2.0, 0.5, F_A, 0.0, 0.0)
    assert INPUT_NAMES[5:] == ("F_dX", "F_dY")


@pytest.mark.parametrize("u, words", [
    ((0, 0, 0, 0, F_A, math.nan, 0), "F_dX = nan: inputs must be finite"),
    ((0, 0, 0, 0, F_A, 0, 6000), "F_dY = 6000 N: external force on the centre of mass along world Y"),
    ((0, 0, 0, 0, F_A, 1.0), "expected 7 inputs"),
])
def test_an_external_force_out_of_range_is_refused_naming_it(u, words):
    with pytest.raises(InputError, match=words.replace("(", r"\(")):
        check_inputs(u)


# --- through the FMU ------------------------------------------------------------------------

def test_a_gust_from_an_fmpy_input_table_moves_the_fmu_as_it_moves_the_core():
    # A 20 N gust to the robot's left (world +Y) from 0.5 s to 1 s and a 5 N pull up the wall from
    # 1 s, on Case 3's torques; the table's repeated times are steps (the later row applies).
    torques = CASES[3].inputs_at(0.0)[:4]

    def inputs(t):
        return (*torques, F_A, 5.0 if t >= 1.0 else 0.0, 20.0 if 0.5 <= t < 1.0 else 0.0)

    times = [0.0, 0.5, 0.5, 1.0, 1.0, 2.0]
    rows = [inputs(0.0), inputs(0.49), inputs(0.5), inputs(0.99), inputs(1.0), inputs(2.0)]
    table = np.array([(t, *u) for t, u in zip(times, rows)],
                     dtype=[("time", float)] + [(n, float) for n in INPUT_NAMES])
    fmu = runner.simulate_fmu(runner.ensure_robot_fmu(), 2.0, 0.01, input=table)
    core = simulation.simulate(inputs, CASES[3].initial_state(), simulation.output_grid(2.0, 0.01))
    assert len(fmu) == len(core) == 201
    for name in ("X", "Y", "psi", "v_y", "F_N1", "F_y2", "a_y"):
        assert np.abs(fmu[name] - col(core, name)).max() <= 1e-9, name
    still = simulation.simulate_case(dataclasses.replace(CASES[3], stop_time=2.0), 0.01)
    assert abs(fmu["Y"][-1] - col(still, "Y")[-1]) > 0.005     # the gust pushed it


def test_the_fmu_declares_the_external_force_as_inputs_in_newtons_starting_at_0():
    from fmpy import read_model_description
    md = read_model_description(str(runner.ensure_robot_fmu()))
    by_name = {v.name: v for v in md.modelVariables}
    for name in ("F_dX", "F_dY"):
        v = by_name[name]
        assert (v.causality, v.variability, v.unit, float(v.start)) == ("input", "continuous", "N", 0.0)
        assert (float(v.min), float(v.max)) == (-5000.0, 5000.0)


def test_a_restored_fmu_state_keeps_the_external_force_it_ran_with():
    from fmu_helpers import OpenSlave
    s = OpenSlave(start_values={"u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})
    try:
        s.set("F_dY", 15.0)
        for _ in range(20):
            s.step(0.02)
        serialized = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
        t_saved = s.time

        def continuation():
            out = []
            for _ in range(10):
                s.step(0.05)
                out.append(s.get("X", "Y", "psi", "F_dY"))
            return out

        first = continuation()
        s.set("F_dY", 0.0)                      # changed after the save: restored with the state
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(serialized))
        s.time = t_saved
        assert continuation() == first
        assert first[-1][3] == 15.0
    finally:
        s.close()


def test_fmpy_s_simulate_ssp_leaves_the_unconnected_external_force_at_0():
    # The mission connects every robot input but F_dX, F_dY. fmpy's own get_connections wires
    # them to the adhesion controller's F_a (stack_defects.fmpy_ssp_unconnected_inputs); through
    # the workaround they stay at their start value, 0 N, and the robot moves as with the
    # project's master (the same Jacobi algorithm; 1.4e-12 m apart over the 90 s mission).
    from fmpy.ssp.ssd import get_connections, read_ssd
    import wcr
    from wcr.cosim import fmpy_ssp, mission
    ssp = mission.write()
    sinks = {(b.parent.name, b.name): (a.parent.name, a.name) for a, b in get_connections(read_ssd(str(ssp)).system)}
    assert sinks[("robot", "F_dX")] == ("adhesion", "F_a")          # fmpy 0.3's defect, still there
    result = fmpy_ssp.simulate(ssp, 1.0, mission.STEP, record=["robot.F_dX", "robot.F_dY", "robot.X", "robot.Y"])
    assert np.all(result["robot.F_dX"] == 0.0) and np.all(result["robot.F_dY"] == 0.0)
    # the master's loop with fmpy's one exchange after initialisation (the master itself repeats
    # SSP's initial exchange, which moves the adhesion controller's start: 9e-7 m at 1 s)
    import reference_master
    master = reference_master.simulate(ssp, 1.0, mission.STEP, "jacobi", ["robot.X", "robot.Y"],
                                       initial_exchange=False)
    for name in ("robot.X", "robot.Y"):
        assert abs(result[name][-1] - master[name][-1]) < 1e-9, name


# --- a mission against a constant force the robot cannot hold: refused before the run ---------

def test_a_constant_pull_beyond_the_wheels_friction_at_the_largest_thrust_is_refused_before_the_run():
    # Holding takes the lengthways friction facing along the load: |(F_dX - m g, F_dY)| <= mu_r F_a_max.
    # The paper robot: m g = 17.1675 N, mu_r F_a_max = 0.5 x 137.34 N = 68.67 N, so a pull of 51.5 N
    # down the wall is the most it can hold (68.67 - 17.1675 = 51.5025 N).
    import subprocess
    import sys
    from wcr.cosim import mission
    ssp = mission.write()
    assert mission.held_against_external_force(ssp, {"robot.F_dX": "-51.5"}) is None
    why = mission.held_against_external_force(ssp, {"robot.F_dX": "-51.6"})
    assert why is not None and "68.67 N" in why and "68.77 N" in why, why        # 51.6 + 17.1675
    # sideways, with a 1 kg robot (its thrust settings follow it: F_a_max = 78.48 N): 39.24 N of
    # friction holds hypot(9.81, F_dY) up to F_dY = 37.99 N
    light = mission.follow_robot_in(ssp, {"robot.m": "1"})
    assert mission.held_against_external_force(ssp, {**light, "robot.F_dY": "37.9"}) is None
    assert mission.held_against_external_force(ssp, {**light, "robot.F_dY": "38.1"}) is not None
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", str(ssp), "--set", "robot.F_dX=-60",
                           "--stop-time", "1", "--step", "0.05"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and "robot.F_dX = -60 N" in errors[0] and "77.17 N" in errors[0], done.stderr
    assert "Traceback" not in done.stderr


def test_a_pull_across_the_wall_that_makes_a_hold_drift_more_than_its_radius_is_refused_before_the_run():
    # The guide holds facing up or down, so F_dY lies across the robot: the wheels' sideways
    # friction carries it only while they slide, at least tan(pi |F_dY| / (2 mu_s F_a_max)) / k_s.
    # Paper robot: mu_s = 0.9, k_s = 90 s/m, F_a_max = 137.34 N. 20 N: 2.887 mm/s, 14.4 mm over a
    # 5 s hold, more than the 10 mm a hold within 5 mm may drift (red team 13: it ran into "no
    # progress" at 34 s); 5 N: 0.70 mm/s, 3.5 mm: not refused.
    import math
    from wcr.cosim import master, mission
    ssp = mission.write()
    one = {"guide.waypoints": "0.3,0,5"}
    creep = math.tan(math.pi * 20 / (2 * 0.9 * 137.34)) / 90
    assert creep == pytest.approx(2.887e-3, rel=1e-3)
    for F_dY, refused in ((20, True), (-20, True), (5, False), (0, False)):
        given = {**one, "robot.F_dY": str(F_dY)}
        why = mission.creeps_at_holds(ssp, given, master.load(ssp, given))
        assert (why is not None) == refused, (F_dY, why)
    why = mission.creeps_at_holds(ssp, {**one, "robot.F_dY": "20"}, master.load(ssp, {**one, "robot.F_dY": "20"}))
    assert "at least 2.9 mm/s" in why and "14 mm over the 5 s hold at waypoint 1 (0.3, 0) m" in why, why
    # without holds nothing is held in place: not judged; nor without the plan (whose guide it is)
    assert mission.creeps_at_holds(ssp, {"guide.waypoints": "0.3,0,0", "robot.F_dY": "20"},
                                   master.load(ssp, {"guide.waypoints": "0.3,0,0", "robot.F_dY": "20"})) is None
    assert mission.creeps_at_holds(ssp, {**one, "robot.F_dY": "20"}) is None


def test_a_pull_down_the_wall_beyond_the_friction_of_the_starting_thrust_is_refused_before_the_run():
    # Before the first step the robot gets the adhesion controller's F_a_start (92.92 N in the
    # mission): mu_r F_a_start = 46.46 N must carry |F_dX - m g| from the first step. F_dX = -29 N:
    # 46.17 N, held; -30 N: 47.17 N, slides (red team 13: 5.7 cm off the path).
    from wcr.cosim import master, mission
    ssp = mission.write()
    for F_dX, refused in ((-29, False), (-30, True), (10, False)):
        given = {"robot.F_dX": str(F_dX)}
        why = mission.slides_at_the_start(ssp, given, master.load(ssp, given))
        assert (why is not None) == refused, (F_dX, why)
    given = {"robot.F_dX": "-30"}
    why = mission.slides_at_the_start(ssp, given, master.load(ssp, given))
    assert "47.17 N" in why and "mu_r F_a_start = 46.46 N" in why and "at least 94.34 N" in why, why
