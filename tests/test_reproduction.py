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


def _numbers_and_words(text):
    import re
    parts = re.split(r"([-+]?\d+\.\d+(?:e[-+]\d+)?)", text)
    return parts[0::2], [float(x) for x in parts[1::2]], [x for x in parts[1::2]]


def test_the_summary_in_the_reproduction_doc_is_that_of_a_fresh_run():
    # The block is written by `python examples/paper_cases.py --write-docs`; a fresh run (no
    # figures) must print the same text, numbers equal within one unit of their last printed digit
    # (compiled code on another machine may round the other way).
    from wcr.studies import reproduction
    fresh = reproduction.docs_summary(
        reproduction.run_paper_cases(None, echo=lambda line: None),
        reproduction.run_paper_cases(None, paper_signs=True, numbers=(3,), echo=lambda line: None))
    committed = reproduction.committed_summary()
    words_c, values_c, texts_c = _numbers_and_words(committed)
    words_f, values_f, _ = _numbers_and_words(fresh)
    assert words_c == words_f, "refresh with: python examples/paper_cases.py --write-docs"
    for text, a, b in zip(texts_c, values_c, values_f):
        mantissa = text.split("e")[0]
        unit = 10.0 ** -len(mantissa.split(".")[1]) * (10.0 ** int(text.split("e")[1]) if "e" in text else 1.0)
        assert abs(a - b) <= 1.0001 * unit, (text, b)


def test_the_path_plot_joins_coinciding_poses_and_keeps_outlines_apart():
    # Case 2 comes back to within 3.4 mm across and 0.03 m down of its 16 s pose at 20 s: one
    # label "16, 20 s"; outlines are a robot length (0.35 m) apart or not drawn.
    import math

    from wcr.physics.parameters import Parameters
    from wcr.studies.plotting import _time_label, snapshots
    core = simulation.simulate_case(CASES[2], 0.1)
    t, X, Y, psi = (simulation.column(core, n) for n in ("time", "X", "Y", "psi"))
    p = Parameters()
    kept = snapshots(t, X, Y, psi, p)
    assert [_time_label(times) for _, times, _ in kept] == ["0 s", "4 s", "8 s", "12 s", "16, 20 s"]
    drawn = [k for k, _, outline in kept if outline]
    for i, a in enumerate(drawn):
        for b in drawn[i + 1:]:
            assert math.hypot(X[a] - X[b], Y[a] - Y[b]) >= p.l_f + p.l_r
