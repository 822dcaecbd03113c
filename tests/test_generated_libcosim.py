"""Generated missions in OSP libcosim (issue 23: "libcosim within 5 mm"): the SSP that
wcr.cosim.mission.write_mission writes for a mission of the generated family runs in libcosim,
a master nobody here wrote, and ends where the project's master ends."""
import math
import sys
from pathlib import Path

import pytest

from wcr.control import generated
from wcr.cosim import master, mission

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.missions import settings as robot_settings  # noqa: E402

pytest.importorskip("libcosimpy", reason="OSP libcosim (pip install libcosimpy) is not installed")

#: A diagonal leg ending in a hold, and a traverse whose end is a corner onto a leg down to a
#: hold: missions of the generated family the guide accepts, with robots of 2.2 and 1.3 kg.
MISSIONS = [generated.Mission(((0.4, -0.4, 2.0),), (0.0, 0.0, 0.0), 2.2, 0.4),
            generated.Mission(((0.3, 0.0, 0.0), (0.3, -0.4, 1.5)), (0.0, 0.0, 0.0), 1.3, 0.8)]


def _libcosim_end(ssp, stop_time, step):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    robot = ex.slave_index_from_instance_name("robot")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(robot)}
    assert ex.simulate_until(int(round(stop_time * 1e9))), "libcosim stopped early"
    return tuple(observer.last_real_values(robot, [refs["X"], refs["Y"]]))


@pytest.mark.parametrize("m", MISSIONS, ids=["diagonal-hold", "traverse-corner-hold"])
def test_a_generated_mission_ends_in_libcosim_within_5_mm_of_the_projects_master(tmp_path, m):
    _, _, guide = robot_settings(m)
    ssp = mission.write_mission(tmp_path / "generated.ssp", m.text, m.start, m.stop_time, 0.05,
                                robot={"m": m.m, "mu_r": m.mu_r}, guide=guide)
    ours = master.simulate(ssp, m.stop_time, 0.05, "jacobi", record=["robot.X", "robot.Y"])
    X, Y = _libcosim_end(ssp, m.stop_time, 0.05)
    # both Jacobi masters with SSP's initial exchange: 1.1e-8 and 8.7e-9 m measured here
    assert math.hypot(X - ours["robot.X"][-1], Y - ours["robot.Y"][-1]) <= 0.005
    # and the mission was driven: the end is on the last waypoint (5 mm, the missions' limit;
    # 0.93 and 1.04 mm measured)
    last = m.waypoints[-1]
    assert math.hypot(X - last[0], Y - last[1]) <= 0.005
