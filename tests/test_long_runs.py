"""Long runs and many instances stay finite and do not leak (each in a child process).

CI runs 2 minutes of simulated time; WCR_SLOW=1 runs the full hour (45 s here).
"""
import json
import os
import subprocess
import sys
from pathlib import Path

from fmu_helpers import robot_fmu

SCENARIOS = Path(__file__).resolve().parent / "fmu_scenarios.py"
SLOW = os.environ.get("WCR_SLOW") == "1"


def run(*args, timeout):
    robot_fmu()
    out = subprocess.run([sys.executable, str(SCENARIOS), *args], capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-2000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_long_closed_loop_like_run_stays_finite_and_its_memory_flat():
    duration = 3600.0 if SLOW else 120.0
    r = run("long_run", str(duration), timeout=3 * 3600)
    assert r["finite"] and abs(r["t"] - duration) < 1e-6
    rss = r["rss"]
    # after the first sample (imports, first solver set-up), memory must stay within 10 MB
    assert max(rss[1:]) - rss[1] < 10.0, rss


def test_a_thousand_instantiate_free_cycles_do_not_leak():
    r = run("cycles", "1000", timeout=900)
    rss = r["rss"]
    # measured growth is about 0.3 MB per 100 cycles (pythonfmu keeps a few objects); bound: 15 MB
    assert rss[-1] - rss[1] < 15.0, rss
