"""examples/paper_cases.py writes what it promises, and its numbers are the core's."""
import subprocess
import sys
from pathlib import Path

import numpy as np

from wcr.physics.cases import CASES
from wcr.physics.model import OUTPUT_NAMES
from wcr.physics.parameters import STATE_NAMES
from wcr.solver import simulation

from fmu_helpers import robot_fmu

ROOT = Path(__file__).resolve().parent.parent


def test_paper_cases_script_writes_csvs_equal_to_the_core_and_figures(tmp_path):
    robot_fmu()
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "paper_cases.py"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    for n in (1, 2, 3):
        assert f"Case {n}: t_end = 20.00 s" in done.stdout
        png = tmp_path / f"case{n}.png"
        assert png.stat().st_size > 20_000
        with open(tmp_path / f"case{n}.csv") as f:
            header = f.readline().strip().split(",")
        data = np.loadtxt(tmp_path / f"case{n}.csv", delimiter=",", skiprows=1)
        assert header[0] == "time" and set(STATE_NAMES + OUTPUT_NAMES) <= set(header)
        core = simulation.simulate_case(CASES[n], 0.01)
        for name in STATE_NAMES + OUTPUT_NAMES:
            err = np.abs(data[:, header.index(name)] - simulation.column(core, name)).max()
            assert err <= 1e-9, (n, name, err)


def test_paper_variant_reports_where_and_why_it_fails(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "paper_cases.py"), "--out", str(tmp_path),
                           "--variant", "paper", "--cases", "3"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ended early" in done.stdout and "paper-signs variant diverged at t = 0.078" in done.stdout
    assert (tmp_path / "case3_paper_signs.png").exists()
