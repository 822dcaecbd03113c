"""Sweeps on Dask: rows independent of the number of workers, the batching and the cluster;
failures are outcomes; the studies' numbers agree with hand-derived limits."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wcr.physics.parameters import F_A_PAPER, Parameters
from wcr.studies.sweep import (F_A_RANGE, CLIMB_SPEED, Sample, feed_forward_torques, holding_facts,
                               holding_facts_markdown, judge, run_batch, run_study, write_results)

from fmu_helpers import robot_fmu

ROOT = Path(__file__).resolve().parent.parent
ENVELOPE = dict(study="holding-envelope", samples=8, iterations=6)


def csv_bytes(rows, folder: Path) -> bytes:
    return write_results(rows, folder).read_bytes()


@pytest.fixture(scope="module")
def one_worker_envelope():
    """The 8-sample holding envelope on a LocalCluster of one worker, all samples in one task."""
    robot_fmu()
    return run_study(**ENVELOPE, workers=1, batch=8, progress=None)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A scheduler and two worker processes started with Dask's own command line on 127.0.0.1;
    the workers import wcr from this tree, never see the FMU file (they run in an empty folder)."""
    folder = tmp_path_factory.mktemp("dask-cluster")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    started = []

    def start(*args):
        log = open(folder / f"{args[0]}.log", "w")
        started.append(subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=folder, env=env,
                                        stdout=log, stderr=subprocess.STDOUT, start_new_session=True))

    try:
        scheduler_file = folder / "scheduler.json"
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(scheduler_file))
        deadline, address = time.monotonic() + 60, None
        while address is None and time.monotonic() < deadline:
            try:     # the file may exist before its content is complete
                address = json.loads(scheduler_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        assert address is not None, (folder / "scheduler.log").read_text()
        assert address.startswith("tcp://127.0.0.1:")
        start("worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "2",
              "--no-dashboard", "--death-timeout", "60")
        from dask.distributed import Client
        with Client(address, timeout=60) as client:
            try:
                client.wait_for_workers(2, timeout=90)
            except TimeoutError:
                pytest.fail("the workers did not start:\n" + (folder / "worker.log").read_text())
        yield address
    finally:
        for process in reversed(started):
            try:
                os.killpg(process.pid, signal.SIGTERM)
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
            except ProcessLookupError:
                pass


def test_rows_are_byte_identical_for_one_and_two_workers_and_any_batch_size(one_worker_envelope, dask_cluster,
                                                                             tmp_path):
    one = csv_bytes(one_worker_envelope, tmp_path / "one")
    for batch in (1, 3):
        two = run_study(**ENVELOPE, scheduler=dask_cluster, batch=batch, progress=None)
        assert csv_bytes(two, tmp_path / f"two-{batch}") == one
    assert len(one_worker_envelope) == 8 and all(r["outcome"] == "ok" for r in one_worker_envelope)


def test_a_separately_started_scheduler_and_workers_give_the_same_rows_as_a_local_cluster(
        one_worker_envelope, dask_cluster, tmp_path):
    out = tmp_path / "cli"
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "sweep", "holding-envelope", "--samples", "8",
                           "--iterations", "6", "--scheduler", dask_cluster, "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (out / "results.csv").read_bytes() == csv_bytes(one_worker_envelope, tmp_path / "local")
    assert (out / "holding-envelope.png").stat().st_size > 10_000
    # the progress bar shows the rate and the time left
    assert "samples/s" in done.stderr and "s left" in done.stderr


def test_holding_sideways_is_limited_by_the_closed_form_lateral_creep(one_worker_envelope):
    p = Parameters()
    sideways = next(r for r in one_worker_envelope if abs(r["psi"] - math.pi / 2) < 1e-12 and r["payload"] == 0.0)
    creep_limit = math.pi * p.m * p.g / (2 * p.mu_s * math.atan(p.k_s * 0.005))
    assert sideways["limit_hold"] == "slides"
    assert creep_limit <= sideways["F_a_hold"] <= creep_limit + (F_A_RANGE[1] - F_A_RANGE[0]) / 2 ** 6


def test_climbing_at_5_cm_s_needs_the_adhesion_of_holding_to_one_bisection_step(one_worker_envelope):
    # friction depends on the contacts' slip, not on the robot's speed, and the feed-forward
    # pays the wheels' damping: the steady forces of climbing equal those of holding
    step = (F_A_RANGE[1] - F_A_RANGE[0]) / 2 ** ENVELOPE["iterations"]
    assert all(abs(r["F_a_climb"] - r["F_a_hold"]) <= step for r in one_worker_envelope)
    assert sum(r["F_a_climb"] == r["F_a_hold"] for r in one_worker_envelope) >= 7


def test_hold_and_climb_are_judged_by_the_same_velocity_tolerance():
    still = {"ok": True, "message": "", "v_x": 0.0, "v_y": 0.0, **{k: 0.0 for k in
             ("s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y3")}}
    for task, v_asked in (("hold", 0.0), ("climb", CLIMB_SPEED)):
        assert judge({**still, "v_x": v_asked + 0.004}, task) == "ok"
        assert judge({**still, "v_x": v_asked + 0.006}, task) == "too fast"
        assert judge({**still, "v_x": v_asked - 0.006}, task) == "too slow"
        assert judge({**still, "v_x": v_asked + 0.003, "v_y": 0.0045}, task) == "slides"   # |e| = 5.4 mm/s
        assert judge({**still, "v_x": v_asked, "s_x1": 0.06}, task) == "slips"


def test_no_wheel_lifts_below_l_r_over_mu_r_and_every_torque_lifts_one_above_F_a_l_r_over_m_g():
    """Equal torques, facing up: S_y = 0 and |S_x| <= mu_r F_a, so F_N1 = (F_a l_r - H S_x)/(2L) stays
    above F_a (l_r - mu_r H)/(2L) > 0 for H < l_r/mu_r; once friction carries gravity (S_x = m g),
    the front wheels lift for H > F_a l_r/(m g)."""
    p = Parameters()
    L = p.l_f + p.l_r
    low, high = p.l_r / p.mu_r, F_A_PAPER * p.l_r / (p.m * p.g)
    samples = [Sample(i, {"H": H, "u_r": u}) for i, (H, u) in
               enumerate((H, u) for H in (0.05, 0.2, 0.34, 0.6) for u in (0.0, 0.2, 0.6))]
    rows = run_batch("lift-off", samples, robot_fmu().read_bytes(), 0, {})["rows"]
    for r in rows:
        if r["H"] < low:
            assert r["outcome"] == "ok"
            assert r["F_N_min"] >= F_A_PAPER * (p.l_r - p.mu_r * r["H"]) / (2 * L) - 1e-6
        if r["H"] > high:
            assert r["outcome"] == "lift-off" and r["F_N_min"] == 0.0 and "lifted off" in r["message"]


def test_the_holding_numbers_in_the_docs_are_those_measured_now():
    text = (ROOT / "docs" / "sweeps.md").read_text()
    begin, end = "<!-- holding-facts:begin -->\n", "\n<!-- holding-facts:end -->"
    committed = text[text.index(begin) + len(begin):text.index(end)]
    assert committed == holding_facts_markdown(holding_facts(robot_fmu().read_bytes()))


def test_a_run_that_lifts_off_is_recorded_as_such_not_a_crash(dask_cluster):
    rows = run_study("monte-carlo", 4, scheduler=dask_cluster, overrides={"H": 0.5}, progress=None)
    assert [r["outcome"] for r in rows] == ["lift-off"] * 4
    assert all("lifted off" in r["message"] and r["t_end"] < 0.5 for r in rows)


def test_feed_forward_refuses_a_load_friction_cannot_carry():
    p = Parameters()
    assert feed_forward_torques(p, 1.75, 0.0, 51.5, 0.0) is not None
    assert feed_forward_torques(p, 1.75, 0.0, 20.0, 0.0) is None      # mu_r F_a < m g


def test_a_batch_size_below_one_is_refused_naming_it():
    with pytest.raises(ValueError, match="batch = 0: the samples per task must be at least 1"):
        run_study("monte-carlo", 4, batch=0, progress=None)


def test_batches_of_studies_that_differ_only_in_their_fmu_have_other_dask_keys():
    # the key named study, samples and settings: a second study on the same scheduler with
    # another FMU would have been given the first one's rows
    from wcr.studies.sweep import STUDIES, batch_key, fmu_key
    batch = STUDIES["monte-carlo"](4)[:2]
    data = robot_fmu().read_bytes()
    fmu = fmu_key(data)
    same = batch_key("monte-carlo", batch, 12, {}, fmu)
    assert same == batch_key("monte-carlo", batch, 12, {}, fmu_key(bytes(data)))
    assert same.startswith("monte-carlo-0-1-")
    others = {batch_key("monte-carlo", batch, 12, {}, fmu_key(data + b"\0")), batch_key("monte-carlo", batch, 11, {}, fmu),
              batch_key("monte-carlo", batch, 12, {"F_a": 40.0}, fmu)}
    assert same not in others and len(others) == 3


def _study_killing_workers(samples: int, choose):
    """The Monte-Carlo study of ``samples`` samples (batches of 2) on a new LocalCluster of 2
    workers, killing (SIGKILL) the workers ``choose(client)`` names at the first progress report
    at which it names any; (rows, the pids killed)."""
    from dask.distributed import Client, LocalCluster

    from wcr.stack_defects import DASK_HTTP_PORT          # not port 8787: other tests' clusters
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, silence_logs=50, **DASK_HTTP_PORT)
    client = Client(cluster)
    killed = []

    class Killer:
        def write(self, text):
            if not killed:
                workers = list(choose(client))
                pids = client.run(os.getpid, workers=workers) if workers else {}
                killed.extend(sorted(pids.values()))
                for pid in pids.values():
                    os.kill(pid, signal.SIGKILL)

        def flush(self):
            pass

    try:
        rows = run_study("monte-carlo", samples, scheduler=cluster.scheduler_address, batch=2, progress=Killer())
    finally:
        client.close()
        cluster.close()
    return rows, killed


def _without_reruns(rows):
    return [{k: v for k, v in r.items() if k != "reruns"} for r in rows]


def test_the_workers_holding_the_fmu_dying_mid_sweep_lose_no_sample(dask_cluster):
    """Every worker that holds the study's FMU is killed once the first batch is in. Dask's Active
    Memory Manager keeps one copy of data (a broadcast scatter is reduced within 2 s); scattered
    bytes died with their holder and every later batch came back "cancelled: already forgotten"
    (CI, 2026-12-21). The FMU is a task's result now: Dask makes it again and the rows are those of
    a run without deaths."""
    from wcr.studies.sweep import fmu_key

    clean = run_study("monte-carlo", 8, scheduler=dask_cluster, batch=2, progress=None)
    key = fmu_key(robot_fmu().read_bytes())
    # (who_has takes futures, not keys)
    rows, killed = _study_killing_workers(8, lambda client: client.who_has().get(key, ()))
    assert len(killed) >= 1                                # the FMU's holders were found and killed
    assert _without_reruns(rows) == _without_reruns(clean)
    assert all(r["outcome"] == "ok" for r in rows), [r["outcome"] for r in rows]


def test_a_worker_that_dies_mid_sweep_is_replaced_its_tasks_rerun_and_reported(dask_cluster):
    robot_fmu()
    clean = run_study("monte-carlo", 10, scheduler=dask_cluster, batch=2, progress=None)

    def killing_one_worker():
        # a worker busy with a batch, once the first one is done
        rows, killed = _study_killing_workers(
            10, lambda client: [worker for worker, keys in client.processing().items() if keys][:1])
        assert len(killed) == 1
        return rows

    # The worker is killed while the scheduler lists a batch on it; that batch may have finished
    # in the instant before (seen once in many runs: its result was in, nothing ran again). Then
    # the kill proved nothing about reruns and is made again, at most three times in all.
    for attempt in range(3):
        rows = killing_one_worker()
        assert _without_reruns(rows) == _without_reruns(clean)                            # every time
        if sum(r["reruns"] for r in rows) >= 1:
            break
    assert sum(r["reruns"] for r in rows) >= 1
