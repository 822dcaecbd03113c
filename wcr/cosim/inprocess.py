"""The closed loop in one process: the robot's core (wcr.solver) and the Python controllers,
exchanged at a fixed communication step exactly as the project's master exchanges the FMUs'
signals (wcr/cosim/master.py: Jacobi, or Gauss-Seidel in the SSD's order guide, motion,
adhesion, robot; each controller sees the robot's outputs at the end of its last step).

It computes what the mission's SSP computes through the FMUs, some ten times faster, so that
many generated missions can be run (tests/test_guidance.py, benchmarks/missions.py); the tests
also run some of them through the FMUs and the master and compare.
"""
from __future__ import annotations


import numpy as np

from ..physics.model import Model, OUTPUT_NAMES
from ..physics.parameters import Parameters, STATE_NAMES
from ..solver.integrator import Integrator
from ..control.controllers import AdhesionController, MotionController, WaypointGuide
from ..control.holding import adhesion_settings

_PUBLISHED = {name: i for i, name in enumerate(STATE_NAMES + OUTPUT_NAMES)}
#: The signals recorded, named as the master names them (wcr.cosim.mission.RECORD).
SIGNALS = (["robot." + n for n in ("X", "Y", "psi", "v_x", "v_y", "omega")]
           + [f"robot.u_r{i}" for i in range(1, 5)] + ["robot.F_a"]
           + [f"robot.F_N{i}" for i in range(1, 5)] + [f"robot.S_f{i}" for i in range(1, 5)]
           + ["guide.v_cmd", "guide.psi_cmd", "guide.manoeuvre", "guide.waypoint", "guide.holding", "guide.done",
              "guide.stalled"])


def run(waypoints, stop_time: float, step: float, algorithm: str = "jacobi", start=(0.0, 0.0, 0.0),
        parameters: Parameters | None = None, guide: dict | None = None, motion: dict | None = None,
        adhesion: dict | None = None, rtol: float = 1e-6, stop_when_done: float | None = None,
        stop_when_stalled: bool = False):
    """Run the loop from rest at ``start`` (X, Y, psi) through ``waypoints`` ((X, Y, hold)
    tuples); return a dict of arrays (``time`` and SIGNALS). ``guide``, ``motion``, ``adhesion``:
    keyword arguments of the controllers (the missions' values by default, as
    wcr/cosim/mission.py binds them). ``stop_when_done``: end this many seconds after the guide
    reports done (None: run to ``stop_time``); ``stop_when_stalled``: end when it reports stalled. A lift-off ends the run early (the rows so far)."""
    if algorithm not in ("jacobi", "gauss-seidel"):
        raise ValueError(f"algorithm {algorithm!r}: choose 'jacobi' or 'gauss-seidel'")
    p = parameters or Parameters()
    g = WaypointGuide(list(waypoints), **(guide or {}))
    m = MotionController(**{"u_max": 2.0, "mass": p.m, "r": p.r, "c_r": p.c_r, "g": p.g, **(motion or {})})
    # the adhesion controller's settings as a mission binds them for this robot: the holding
    # criterion's thrusts (wcr.cosim.mission.follow_robot) and the mission's lags
    limits = adhesion_settings(p)
    settings = {**{"F_a" if k == "F_a_start" else k: v for k, v in limits.items()}, "tau": 0.3, "tau_down": 2.0,
                **(adhesion or {})}
    a = AdhesionController(**settings)
    x0 = [start[0], start[1], start[2]] + [0.0] * (len(STATE_NAMES) - 3)
    robot = Integrator(Model(p), x0, 0.0, rtol)
    # SSP's initial exchange, as the master makes it (wcr/cosim/master.py): in initialisation
    # mode the controllers publish what they were made with (the guide's and the motion
    # controller's calculated outputs 0, the adhesion controller's F_a_start) and the robot the
    # outputs of its start state at the inputs set; the rounds stop at the fixed point that one
    # round reaches (the controllers' outputs do not change in initialisation mode)
    guide_init, torques_init = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)
    held = (*torques_init, a.F_a)
    y = [*x0, *robot.model.evaluate(x0, held).outputs()]

    def get(name):
        return y[_PUBLISHED[name]]

    # leaving initialisation mode each controller starts from the inputs it was given then:
    # the guide publishes (0, psi, 0), the motion controller its law at the guide's
    # initialisation outputs, the adhesion controller F_a_start; the robot keeps its outputs
    gout = (0.0, get("psi"), 0.0)
    u = m.step(0.0, guide_init[0], guide_init[1], get("v_x"), get("psi"), get("omega"))
    F_a = a.F_a
    rows = []
    n = int(round(stop_time / step))
    done_at = None

    def record(t, u_in, F_in):
        rows.append((t, *(get(s) for s in ("X", "Y", "psi", "v_x", "v_y", "omega")), *u_in, F_in,
                     *(get(f"F_N{i}") for i in range(1, 5)), *(get(f"S_f{i}") for i in range(1, 5)),
                     *gout, g.index + 1 if g.tasks else 1, float(g.holding if g.tasks else 0), float(g.done),
                     float(g.stalled)))

    record(0.0, torques_init, held[4])       # the robot's inputs as set in initialisation mode
    for k in range(n):
        X, Y, psi, v_x, v_y, omega = (get(s) for s in ("X", "Y", "psi", "v_x", "v_y", "omega"))
        F_N = [get(f"F_N{i}") for i in range(1, 5)]
        S_f = [get(f"S_f{i}") for i in range(1, 5)]
        g_prev = gout
        gout = g.step(step, X, Y, psi, v_x, v_y)
        cmd = gout if algorithm == "gauss-seidel" else g_prev
        u_new = m.step(step, cmd[0], cmd[1], v_x, psi, omega)
        F_new = a.step(step, F_N, S_f, cmd[2])
        if algorithm == "gauss-seidel":
            u, F_a = u_new, F_new
        u_in, F_in = u, F_a
        try:
            robot.advance((k + 1) * step, (*u_in, F_in))
        except Exception:           # lift-off or divergence: the rows so far
            break
        y = robot.published()
        if algorithm == "jacobi":
            u, F_a = u_new, F_new
        record((k + 1) * step, u_in, F_in)
        if g.done and done_at is None:
            done_at = (k + 1) * step
        if stop_when_done is not None and done_at is not None and (k + 1) * step >= done_at + stop_when_done:
            break
        if g.stalled and stop_when_stalled:
            break
    columns = np.array(rows, dtype=float).T
    return {name: col for name, col in zip(("time", *SIGNALS), columns)}
