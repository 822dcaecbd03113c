"""The waypoint mission passes through the project's master and through OSP libcosim."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_mission_passes_in_both_masters_and_they_agree_within_1_cm(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "closed_loop.py"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]
    assert "mission passed" in done.stdout
    line = next(l for l in done.stdout.splitlines() if l.startswith("libcosim:"))
    assert float(line.split("difference")[1].split("mm")[0]) < 10.0
    assert (tmp_path / "mission.png").stat().st_size > 20_000
    assert (tmp_path / "mission.csv").exists()
