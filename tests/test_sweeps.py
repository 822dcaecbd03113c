"""Sweeps on Dask: results independent of the number of workers; failures are outcomes."""
import math


from wcr.studies.sweep import feed_forward_torques, run_study
from wcr.physics.parameters import Parameters

from fmu_helpers import robot_fmu


def test_a_small_sweep_gives_identical_results_on_one_and_two_workers():
    robot_fmu()
    one = run_study("holding-envelope", 8, workers=1, iterations=6, progress=None)
    two = run_study("holding-envelope", 8, workers=2, iterations=6, progress=None)
    assert one == two
    assert len(one) == 8 and all(r["outcome"] == "ok" for r in one)
    # sideways, holding is limited by the lateral creep (closed form: F_a = pi m g / (2 mu_s atan(k_s v)))
    p = Parameters()
    sideways = next(r for r in one if abs(r["psi"] - math.pi / 2) < 1e-12 and r["payload"] == 0.0)
    creep_limit = math.pi * p.m * p.g / (2 * p.mu_s * math.atan(p.k_s * 0.005))
    assert sideways["limit_hold"] == "slides"
    assert creep_limit <= sideways["F_a_hold"] <= creep_limit + 600 / 2 ** 6


def test_a_run_that_lifts_off_is_recorded_as_such_not_a_crash():
    rows = run_study("monte-carlo", 4, workers=2, overrides={"H": 0.5}, progress=None)
    assert [r["outcome"] for r in rows] == ["lift-off"] * 4
    assert all("lifted off" in r["message"] and r["t_end"] < 0.5 for r in rows)


def test_feed_forward_refuses_a_load_friction_cannot_carry():
    p = Parameters()
    assert feed_forward_torques(p, 1.75, 0.0, 51.5, 0.0) is not None
    assert feed_forward_torques(p, 1.75, 0.0, 20.0, 0.0) is None      # mu_r F_a < m g


def test_a_worker_that_dies_mid_sweep_is_replaced_its_tasks_rerun_and_reported():
    import os
    import signal

    from dask.distributed import Client, LocalCluster

    robot_fmu()
    clean = run_study("monte-carlo", 10, workers=1, progress=None)
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=50)
    client = Client(cluster)

    class KillAfterFirstResult:
        """A progress stream that kills a worker busy with a sample once the first one is done."""
        killed = False

        def write(self, text):
            if self.killed:
                return
            busy = [worker for worker, keys in client.processing().items() if keys]
            if busy:
                self.killed = True
                os.kill(client.run(os.getpid, workers=busy[:1])[busy[0]], signal.SIGKILL)

        def flush(self):
            pass

    try:
        progress = KillAfterFirstResult()
        rows = run_study("monte-carlo", 10, scheduler=cluster.scheduler_address, progress=progress)
    finally:
        client.close()
        cluster.close()
    assert progress.killed
    strip = [{k: v for k, v in r.items() if k != "reruns"} for r in rows]
    assert strip == [{k: v for k, v in r.items() if k != "reruns"} for r in clean]
    assert sum(r["reruns"] for r in rows) >= 1
