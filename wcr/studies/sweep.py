"""Parameter studies of the robot FMU on Dask (dask.distributed).

Each run is one short FMU simulation with constant inputs. A study is a list of samples, each
deterministic and independent of the others; samples are grouped into batches (one Dask task
each, about :data:`TASK_SECONDS` of work) so that Dask's fixed cost per task stays a small share
of the sweep. Results do not depend on the batching, the number of workers or the order in which
tasks finish. The FMU travels to the workers as the bytes of one task; each worker process
unpacks it once and reuses one instance, reset between runs (fmi2Reset), never reloaded.

Built-in studies:

* ``holding-envelope``: over a grid of headings psi in [0, 2 pi) and payload masses, the smallest
  adhesion force F_a with which the robot (a) holds station and (b) climbs at 5 cm/s, found by
  bisection on F_a; both judged by the same rule (see :func:`judge` and docs/sweeps.md).
* ``monte-carlo``: the paper's Case 3 with mu_r, mu_s, m and H drawn from stated distributions
  (seeded); the end pose of each run.
* ``lift-off``: over the centre-of-mass height H and an equal drive torque on the four wheels
  (facing up, from rest, the paper's F_a), the smallest normal force of the run: the wheels'
  lift-off margin, zero where a wheel lifts.
"""
from __future__ import annotations

import contextlib
import hashlib
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..physics.cases import CASES
from ..physics.parameters import F_A_PAPER, Parameters

#: How runs are judged (holding-envelope).
JUDGE_TIME = 3.0           # s: the state at this time is judged
STEP = 0.05                # s, communication step of the study runs
SPEED_TOLERANCE = 0.005    # m/s: the velocity may differ from the one asked for by at most this
CLIMB_SPEED = 0.05         # m/s: the climbing speed asked for
SLIP_LIMIT = 0.05          # m/s: no contact may slip faster than this
F_A_RANGE = (2.0, 600.0)   # N, searched by bisection
PAYLOADS = (0.0, 1.5)      # kg, range of payload masses (added to m; I_z kept)

#: Monte-Carlo distributions (Case 3); seeded.
MONTE_CARLO = {
    "mu_r": ("uniform", 0.4, 0.6),
    "mu_s": ("uniform", 0.75, 1.05),
    "m": ("normal", 1.75, 0.1),
    "H": ("uniform", 0.03, 0.04),
}

#: Lift-off margin study: ranges of H and of the drive torque on each wheel; run length.
LIFT_OFF_H = (0.05, 0.65)        # m
LIFT_OFF_TORQUE = (0.0, 0.6)     # N m on each wheel, facing up (psi = 0), from rest
LIFT_OFF_TIME = 3.0              # s

#: Batching: a task should hold about this much work (Dask's guidance: 100 ms or more per task),
#: and each worker should get at least TASKS_PER_WORKER tasks, so that the last tasks balance.
TASK_SECONDS = 0.5
TASKS_PER_WORKER = 4
#: Seconds per FMU run of each study with the compiled model, measured on one quiet core: the
#: estimate batch_size works from (the SciPy fallback is slower, which only makes tasks longer).
RUN_SECONDS = {"holding-envelope": 0.0018, "monte-carlo": 0.0042, "lift-off": 0.0025}

#: Dask settings of the LocalCluster (its scheduler, nannies and workers), measured by
#: benchmarks/sweeps.py (docs/performance.md, "Sweeps on Dask"). No statistical profiler (it samples
#: the running task's stack every 10 ms, and nothing here reads the profiles). And the worker's
#: event loop wakes up once a second instead of 50 times (the tick that watches for a blocked loop,
#: default 20 ms) and 12 times (the memory monitor, 100 ms; the system monitor, 500 ms): each FMU
#: call goes through ctypes, which releases the GIL, so every wake-up of the loop takes the GIL
#: from the task's thread, which then sleeps until the loop lets go and, on busy cores, until a
#: core is free again; with Dask's defaults a task's thread slept 4-29 times per sample at load 3-7 (a plain
#: process: never), and issue 26 measured a worker 1.2-1.5 times as slow. Memory is still checked
#: every second (spilling, pausing; the nanny restarts a worker over its limit). On another
#: cluster the same settings go into the workers' environment:
#: DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL=1s
#: DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL=1s DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL=1s
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "1s",
                 "distributed.worker.memory.monitor-interval": "1s"}


# --- running the FMU on a worker ------------------------------------------------------------

_worker_fmus: dict = {}

OUTPUTS = ("X", "Y", "psi", "v_x", "v_y", "omega", "F_N1", "F_N2", "F_N3", "F_N4",
           "s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y3")


class _WorkerFmu:
    """One unpacked FMU and one instance per worker process, reset between runs."""

    def __init__(self, data: bytes):
        import shutil

        from ..fmi.runner import instantiate
        folder = Path(tempfile.mkdtemp(prefix="wcr_worker_"))
        try:
            path = folder / "model.fmu"
            path.write_bytes(data)
            # refusals are read from the FMU's `message` output, so its log is not collected
            self.fmu, self.folder, self.md = instantiate(path, f"sweep{os.getpid()}", logging=False)
        finally:                          # unpacked (runner.unpack): the archive is not needed
            shutil.rmtree(folder, ignore_errors=True)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.refs = [self.vr[n] for n in OUTPUTS]
        self.normal_refs = [self.vr[f"F_N{i}"] for i in range(1, 5)]
        self.fresh = True
        self.runs = 0

    def run(self, values: dict, stop_time: float, step: float, smallest_normal: bool = False) -> dict:
        """Simulate with start values/inputs ``values``; the outputs at the end or at the refusal.
        With ``smallest_normal`` also ``F_N_min``, the smallest normal force seen at any
        communication point (0 if a wheel lifted off)."""
        from fmpy.fmi1 import FMICallException
        fmu = self.fmu
        if not self.fresh:
            fmu.reset()
        self.fresh = False
        self.runs += 1
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in values.items():
            if isinstance(value, bool):
                fmu.setBoolean([self.vr[name]], [value])
            else:
                fmu.setReal([self.vr[name]], [float(value)])
        t, ok, message = 0.0, True, ""
        smallest = math.nan
        n_steps = int(round(stop_time / step))
        try:
            # refused start values: fmi2Error here through the FMU's guard, else at the first doStep
            fmu.exitInitializationMode()
            if smallest_normal:
                smallest = min(fmu.getReal(self.normal_refs))
            for k in range(n_steps):
                fmu.doStep(t, step)
                t = (k + 1) * step
                if smallest_normal:
                    smallest = min(smallest, *fmu.getReal(self.normal_refs))
        except FMICallException:
            ok, message = False, fmu.getString([self.vr["message"]])[0].decode()
            if "lifted off" in message:
                smallest = 0.0
        out = {"ok": ok, "t": t, "message": message, **dict(zip(OUTPUTS, fmu.getReal(self.refs)))}
        if smallest_normal:
            out["F_N_min"] = smallest
        return out


#: The bytes object last seen and its FMU: the tasks of a study hand every sample the same object
#: (the worker's copy of the FMU task's result), which is hashed once, not per sample (SHA-256 of the
#: 1.4 MB FMU takes 2 ms, 3 % of a holding-envelope sample). Bytes are immutable, and holding the
#: object keeps its identity from being reused.
_last_fmu: list = [None, None]


def _fmu_on_worker(data: bytes) -> _WorkerFmu:
    if _last_fmu[0] is data:
        return _last_fmu[1]
    key = hashlib.sha256(data).hexdigest()
    if key not in _worker_fmus:
        _worker_fmus[key] = _WorkerFmu(data)
    _last_fmu[:] = [data, _worker_fmus[key]]
    return _worker_fmus[key]


def batch_key(study: str, batch: list, iterations: int, overrides: dict, fmu: str) -> str:
    """The Dask key of a batch: its study, samples, settings and FMU (``fmu``: its
    :func:`fmu_key`, hashed once per study). Two studies on one scheduler that differ in any of
    them never share a task (Dask gives a key's first task to every later submission of the key)."""
    digest = hashlib.sha1(repr((study, iterations, sorted(overrides.items()), fmu)).encode()).hexdigest()
    return f"{study}-{batch[0].index}-{batch[-1].index}-{digest[:8]}"


def fmu_key(data: bytes) -> str:
    """The Dask key of a study's FMU: the same bytes, the same key on a shared scheduler."""
    return "wcr-fmu-" + hashlib.sha256(data).hexdigest()[:16]


# --- judging runs -----------------------------------------------------------------------------

def judge(out: dict, task: str) -> str:
    """'ok', or why not: 'lift-off', 'refused', 'slides', 'too slow', 'too fast', 'slips'.

    Hold and climb are judged by one rule: the velocity at JUDGE_TIME differs from the one asked
    for (0 for 'hold', CLIMB_SPEED along the heading for 'climb') by at most SPEED_TOLERANCE, and
    no contact slips faster than SLIP_LIMIT. A velocity error is called 'slides' when its lateral
    part dominates, else 'too slow' or 'too fast' (for 'hold': rolling back or forward).
    """
    if not out["ok"]:
        return "lift-off" if "lifted off" in out["message"] else "refused"
    e_x = out["v_x"] - (0.0 if task == "hold" else CLIMB_SPEED)
    e_y = out["v_y"]
    if math.hypot(e_x, e_y) > SPEED_TOLERANCE:
        if abs(e_y) >= abs(e_x):
            return "slides"
        return "too slow" if e_x < 0 else "too fast"
    slip = max(abs(out[k]) for k in ("s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y3"))
    return "slips" if slip > SLIP_LIMIT else "ok"


def feed_forward_torques(p: Parameters, mass: float, psi: float, F_a: float, speed: float):
    """Wheel torques, N m, for steady motion at ``speed`` along the heading, or None if friction
    cannot carry the load (the model-based feed-forward a holding controller would use).

    In a steady state the friction resultant carries gravity, S_x = m g cos psi and
    S_y = m g sin psi, which fixes the normal forces (Eqs. 1-4). Each wheel takes a share of S_x
    in proportion to its normal force, needs the slip the friction law gives for it (Eq. 7,
    lateral slip neglected), hence spins at (speed + s_xi)/r, and its torque balances friction
    and damping (Eq. 9). The lateral load cannot be actuated: it is left to lateral creep.
    """
    L = p.l_f + p.l_r
    S_x, S_y = mass * p.g * math.cos(psi), mass * p.g * math.sin(psi)
    F_N = (F_a * p.l_r / (2 * L) - p.H * S_x / (2 * L) - p.l_r * p.H * S_y / (p.b * L),
           F_a * p.l_r / (2 * L) - p.H * S_x / (2 * L) + p.l_r * p.H * S_y / (p.b * L),
           F_a * p.l_f / (2 * L) + p.H * S_x / (2 * L) - p.l_f * p.H * S_y / (p.b * L),
           F_a * p.l_f / (2 * L) + p.H * S_x / (2 * L) + p.l_f * p.H * S_y / (p.b * L))
    if min(F_N) <= 0:
        return None
    torques = []
    for N in F_N:
        F_x = S_x * N / F_a
        utilisation = F_x / (p.mu_r * N) if p.mu_r > 0 else math.inf
        if abs(utilisation) >= 1:
            return None
        slip = math.tan(0.5 * math.pi * utilisation) / p.k_s
        torques.append(p.r * F_x + p.c_r * (speed + slip) / p.r)
    return tuple(torques)


def _parameters(overrides: dict) -> Parameters:
    return Parameters().replace(**{k: v for k, v in overrides.items() if k in Parameters.__dataclass_fields__})


def steady_run(worker: _WorkerFmu, psi: float, mass: float, F_a: float, task: str,
               overrides: dict) -> dict | None:
    """One judged run: the feed-forward torques for ``task`` held constant for JUDGE_TIME;
    the outputs at the end, or None if friction cannot carry the load."""
    speed = 0.0 if task == "hold" else CLIMB_SPEED
    torques = feed_forward_torques(_parameters(overrides), mass, psi, F_a, speed)
    if torques is None:
        return None
    values = {**overrides, "m": mass, "psi_start": psi, "F_a": F_a,
              **dict(zip(("u_r1", "u_r2", "u_r3", "u_r4"), torques))}
    return worker.run(values, JUDGE_TIME, STEP)


def smallest_adhesion(worker: _WorkerFmu, psi: float, mass: float, task: str, iterations: int,
                      overrides: dict) -> dict:
    """Bisection on F_a for one heading, mass and task; the counts of each failure seen."""
    seen: dict = {}

    def feasible(F_a):
        out = steady_run(worker, psi, mass, F_a, task, overrides)
        verdict = "friction cannot carry the load" if out is None else judge(out, task)
        seen[verdict] = seen.get(verdict, 0) + 1
        return verdict

    lo, hi = F_A_RANGE
    top = feasible(hi)
    if top != "ok":
        return {"F_a": math.nan, "limit": top, "seen": seen}
    limit = "ok"
    if feasible(lo) == "ok":
        return {"F_a": lo, "limit": "none below range", "seen": seen}
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        verdict = feasible(mid)
        if verdict == "ok":
            hi = mid
        else:
            lo, limit = mid, verdict
    return {"F_a": hi, "limit": limit, "seen": seen}


def creep_limit(p: Parameters, mass: float, speed: float = SPEED_TOLERANCE) -> float:
    """N: the adhesion with which the robot, sideways, creeps down at ``speed`` (m/s): the
    lateral friction mu_s F_a (2/pi) atan(k_s v) carries m g (the wheels roll freely along the
    heading, so all of the contacts' slip is the creep)."""
    return math.pi * mass * p.g / (2 * p.mu_s * math.atan(p.k_s * speed))


def holding_facts(fmu_data: bytes, iterations: int = 12) -> dict:
    """The numbers docs/sweeps.md quotes, for the paper's robot, measured now: the smallest F_a to
    hold facing up, down and sideways (with what limits each), the closed-form creep limit, and
    the creep speed sideways at the paper's F_a."""
    worker = _fmu_on_worker(fmu_data)
    p = Parameters()
    facts = {}
    for name, psi in (("up", 0.0), ("sideways", 0.5 * math.pi), ("down", math.pi)):
        r = smallest_adhesion(worker, psi, p.m, "hold", iterations, {})
        facts[f"F_a_{name}"], facts[f"limit_{name}"] = r["F_a"], r["limit"]
    facts["resolution"] = (F_A_RANGE[1] - F_A_RANGE[0]) / 2 ** iterations
    facts["creep_limit"] = creep_limit(p, p.m)
    out = steady_run(worker, 0.5 * math.pi, p.m, F_A_PAPER, "hold", {})
    facts["creep_at_paper_F_a"] = abs(out["v_y"])
    return facts


_LIMITS = {"slips": "a contact slips faster than 5 cm/s", "slides": "the robot creeps sideways faster than 5 mm/s",
           "too slow": "the robot rolls back", "too fast": "the robot rolls forward", "lift-off": "a wheel lifts off",
           "friction cannot carry the load": "friction cannot carry the load"}


def climb_versus_hold(rows: list) -> dict:
    """How the smallest F_a to climb differs from the one to hold, over a study's rows."""
    both = [r for r in rows if math.isfinite(r.get("F_a_hold", math.nan)) and math.isfinite(r.get("F_a_climb", math.nan))]
    diff = [r["F_a_climb"] - r["F_a_hold"] for r in both]
    return {"rows": len(both), "differ": sum(1 for d in diff if d != 0), "max_abs": max(map(abs, diff), default=0.0),
            "climb_less": sum(1 for d in diff if d < 0)}


def holding_facts_markdown(facts: dict) -> str:
    """The sentence of docs/sweeps.md that quotes :func:`holding_facts` (written there by
    benchmarks/sweeps.py --write-docs, compared with a fresh measurement by the tests)."""
    def why(name):
        return _LIMITS.get(facts[f"limit_{name}"], facts[f"limit_{name}"])
    return (f"With the paper's robot (1.75 kg) holding station needs F_a = {facts['F_a_up']:.2f} N facing up "
            f"(below it {why('up')}), {facts['F_a_down']:.2f} N facing down (below it {why('down')}) and "
            f"{facts['F_a_sideways']:.2f} N sideways (below it {why('sideways')}), to the bisection's "
            f"resolution of {facts['resolution']:.2f} N. Sideways the limit is the lateral creep, which has "
            f"the closed form F_a = pi m g / (2 mu_s atan(k_s v)): {facts['creep_limit']:.2f} N for "
            f"v = 5 mm/s. The paper's {F_A_PAPER} N therefore holds facing up or down but lets the robot "
            f"creep sideways at {1000 * facts['creep_at_paper_F_a']:.1f} mm/s.")


# --- studies ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Sample:
    index: int
    values: dict


#: The most samples a study takes: its samples and rows are held in memory (about 1 kB each), and
#: 10^9 (a typo of 10^3) made `wcr sweep` build a list of a billion samples for minutes until the
#: machine ran out of memory; a million already takes days at the studies' rates.
MAX_SAMPLES = 1_000_000


def max_local_workers() -> int:
    """The most worker processes of a LocalCluster: 4 per core (each imports NumPy and SciPy and
    holds an FMU, about 150 MB; more processes than cores make a study no faster)."""
    return 4 * (os.cpu_count() or 1)


def holding_envelope_samples(n: int) -> list:
    n_mass = max(1, int(round(math.sqrt(n / 2.5))))
    n_psi = max(1, n // n_mass)
    psis = [2 * math.pi * i / n_psi for i in range(n_psi)]
    payloads = np.linspace(PAYLOADS[0], PAYLOADS[1], n_mass) if n_mass > 1 else [PAYLOADS[0]]
    p = Parameters()
    return [Sample(i, {"psi": psi, "payload": float(pl), "mass": p.m + float(pl)})
            for i, (pl, psi) in enumerate((pl, psi) for pl in payloads for psi in psis)]


def monte_carlo_samples(n: int, seed: int = 20261214) -> list:
    rng = np.random.default_rng(seed)
    draws = {}
    for name, (kind, a, b) in MONTE_CARLO.items():
        draws[name] = rng.uniform(a, b, n) if kind == "uniform" else np.clip(rng.normal(a, b, n), 0.5 * a, None)
    return [Sample(i, {name: float(draws[name][i]) for name in MONTE_CARLO}) for i in range(n)]


def lift_off_samples(n: int) -> list:
    """A grid of H (rows) by drive torque (columns), about n points."""
    n_H = max(1, int(round(math.sqrt(n))))
    n_u = max(1, n // n_H)
    Hs = np.linspace(*LIFT_OFF_H, n_H) if n_H > 1 else [LIFT_OFF_H[0]]
    us = np.linspace(*LIFT_OFF_TORQUE, n_u) if n_u > 1 else [LIFT_OFF_TORQUE[1]]
    return [Sample(i, {"H": float(H), "u_r": float(u)})
            for i, (H, u) in enumerate((H, u) for H in Hs for u in us)]


def run_sample(study: str, sample: Sample, fmu_data: bytes, iterations: int, overrides: dict) -> dict:
    """Everything for one sample, on whichever worker runs it."""
    worker = _fmu_on_worker(fmu_data)
    row = {"index": sample.index, **sample.values}
    if study == "holding-envelope":
        for task in ("hold", "climb"):
            r = smallest_adhesion(worker, sample.values["psi"], sample.values["mass"], task, iterations, overrides)
            row[f"F_a_{task}"] = r["F_a"]
            row[f"limit_{task}"] = r["limit"]
            row[f"lift_offs_{task}"] = r["seen"].get("lift-off", 0)
            row[f"runs_{task}"] = sum(r["seen"].values())
        row["outcome"] = "ok" if not (math.isnan(row["F_a_hold"]) or math.isnan(row["F_a_climb"])) else "no F_a in range"
    elif study == "monte-carlo":
        case = CASES[3]
        values = {**sample.values, **overrides, "psi_start": case.psi0}
        values.update(dict(zip(("u_r1", "u_r2", "u_r3", "u_r4"), case.segments[0].torques)))
        out = worker.run(values, case.stop_time, 0.1)
        row.update({k: out[k] for k in ("X", "Y", "psi")})
        row["outcome"] = "ok" if out["ok"] else ("lift-off" if "lifted off" in out["message"] else "refused")
        row["t_end"] = out["t"]
        row["message"] = out["message"]
    elif study == "lift-off":
        u = sample.values["u_r"]
        values = {"F_a": F_A_PAPER, **overrides, "H": sample.values["H"], "psi_start": 0.0,
                  "u_r1": u, "u_r2": u, "u_r3": u, "u_r4": u}
        out = worker.run(values, LIFT_OFF_TIME, STEP, smallest_normal=True)
        row["F_N_min"] = out["F_N_min"]
        row["outcome"] = "ok" if out["ok"] else ("lift-off" if "lifted off" in out["message"] else "refused")
        row["t_end"] = out["t"]
        row["message"] = out["message"]
    else:
        raise ValueError(f"unknown study {study!r}: choose one of {sorted(STUDIES)}")
    return row


def thread_sleeps() -> int:
    """How often the calling thread has gone to sleep so far (voluntary context switches; Linux,
    else 0). Between FMU calls only a wait for the GIL puts a run's thread to sleep: a plain
    process's count stays at 0 over a study."""
    try:
        import resource
        return resource.getrusage(resource.RUSAGE_THREAD).ru_nvcsw
    except (ImportError, AttributeError, OSError):
        return 0


def run_batch(study: str, samples: list, fmu_data: bytes, iterations: int, overrides: dict) -> dict:
    """One Dask task: the rows of a batch of samples, with the worker's pid, busy seconds, the
    CPU seconds of the thread that ran them and how often it slept (:func:`thread_sleeps`)."""
    started, cpu, sleeps = time.perf_counter(), time.thread_time(), thread_sleeps()
    rows = [run_sample(study, s, fmu_data, iterations, overrides) for s in samples]
    return {"rows": rows, "pid": os.getpid(), "seconds": time.perf_counter() - started,
            "cpu_seconds": time.thread_time() - cpu, "sleeps": thread_sleeps() - sleeps}


STUDIES = {"holding-envelope": holding_envelope_samples, "monte-carlo": monte_carlo_samples,
           "lift-off": lift_off_samples}


def sample_seconds(study: str, iterations: int = 12) -> float:
    """Estimated seconds of one sample (compiled model, one core)."""
    runs = 2 * (iterations + 2) if study == "holding-envelope" else 1
    return runs * RUN_SECONDS[study]


def batch_size(study: str, n: int, threads: int, iterations: int = 12) -> int:
    """Samples per task: about TASK_SECONDS of work, but at least TASKS_PER_WORKER tasks per
    worker thread (so that the last tasks are spread over the workers)."""
    by_cost = math.ceil(TASK_SECONDS / sample_seconds(study, iterations))
    by_balance = math.ceil(n / (TASKS_PER_WORKER * max(1, threads)))
    return max(1, min(by_cost, by_balance))


def nominal_row(study: str, fmu: Path, overrides: dict | None = None) -> dict | None:
    """The study's nominal run in this process (monte-carlo: Case 3 with the paper's
    parameters), for the figure; None for studies without one."""
    if study != "monte-carlo":
        return None
    p = Parameters()
    return run_sample(study, Sample(-1, {k: getattr(p, k) for k in MONTE_CARLO}), Path(fmu).read_bytes(),
                      0, overrides or {})


# --- running a study on Dask --------------------------------------------------------------------

@dataclass
class SweepStats:
    """What a run of :func:`run_study` measured (filled in when passed to it)."""
    batch: int = 0                   # samples per task
    tasks: int = 0
    threads: int = 0                 # worker threads of the cluster
    start_seconds: float = 0.0       # cluster start (or connection) and submitting the FMU
    sweep_seconds: float = 0.0       # first submission to last result
    busy_seconds: float = 0.0        # sum over tasks of the time spent in run_batch
    busy_cpu_seconds: float = 0.0    # ... and the CPU time of the threads that ran them
    busy_sleeps: int = 0             # ... and how often they slept (thread_sleeps: the GIL)
    client_cpu_seconds: float = 0.0  # CPU time of this process during the sweep (client; with a
                                     # LocalCluster also the scheduler, which runs in it)
    worker_rss: list = field(default_factory=list)   # (seconds into the sweep, {pid: bytes})

    @property
    def dask_share(self) -> float:
        """Share of the workers' time during the sweep not spent in the tasks' own work
        (scheduling, communication, idle waiting)."""
        capacity = self.threads * self.sweep_seconds
        return 1 - self.busy_seconds / capacity if capacity else math.nan

    @property
    def dask_seconds_per_task(self) -> float:
        """Seconds of the workers' time per task not spent in the tasks' own work."""
        return (self.threads * self.sweep_seconds - self.busy_seconds) / self.tasks if self.tasks else math.nan

    @property
    def client_share(self) -> float:
        """CPU time of the client (and a LocalCluster's scheduler) per second of the tasks' work."""
        return self.client_cpu_seconds / self.busy_seconds if self.busy_seconds else math.nan


def _progress(done, total, failed, started, stream):
    elapsed = time.perf_counter() - started
    rate = done / elapsed if elapsed > 0 else float("nan")
    left = (total - done) / rate if done else float("nan")
    filled = int(30 * done / total)
    stream.write(f"\r[{'#' * filled}{'-' * (30 - filled)}] {done}/{total} samples, {failed} failed, "
                 f"{rate:.1f} samples/s, {elapsed:.0f} s elapsed, {left:.0f} s left ")
    stream.flush()


def _reruns(keys, dask_scheduler=None):
    """How often each task ran again: after its worker died (suspicious) or after a failure (retries)."""
    out = {}
    for key in keys:
        ts = dask_scheduler.tasks.get(key)
        if ts is not None:
            out[key] = int(ts.suspicious) + (2 - int(ts.retries))
    return out


def _rss():
    import psutil
    return os.getpid(), psutil.Process().memory_info().rss


#: Seconds to wait for an existing Dask scheduler (--scheduler) to answer.
CONNECT_TIMEOUT = 5.0


class SchedulerUnreachable(RuntimeError):
    """No Dask scheduler answered at the address given."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a study: the rows of the samples that finished (in sample order)."""

    def __init__(self, rows: list, total: int):
        super().__init__(f"{len(rows)} of {total} samples finished")
        self.rows, self.total = rows, total


@contextlib.contextmanager
def _workers_ignore_interrupts():
    """Worker processes started inside inherit SIGINT ignored: a Ctrl-C in a terminal reaches
    the whole process group, and a worker stopped by it prints Dask's tracebacks; this process
    alone handles it, closing the cluster (Python keeps an inherited SIGINT ignored, and so
    does asyncio). Only in the main thread, where signals can be set."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_study(study: str, samples: int, workers: int = 2, scheduler: str | None = None,
              fmu: Path | None = None, iterations: int = 12, overrides: dict | None = None,
              progress=sys.stderr, batch: int | None = None, stats: SweepStats | None = None,
              memory_every: float | None = None, worker_config: dict | None = None) -> list:
    """Run a study on a LocalCluster of ``workers`` processes (or an existing scheduler); the rows
    in sample order.

    ``batch`` samples per task (default :func:`batch_size`). At most a few tasks per worker
    thread are in flight at a time, so neither the scheduler nor the client holds a million
    futures. With ``memory_every`` (s) the workers' resident memory is sampled into ``stats``.
    ``worker_config``: the Dask settings of a LocalCluster (default :data:`WORKER_CONFIG`).
    """
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    from ..fmi.runner import ensure_robot_fmu
    from ..stack_defects import DASK_HTTP_PORT, dask_data_that_survives_its_holder

    if study not in STUDIES:
        raise ValueError(f"unknown study {study!r}: choose one of {sorted(STUDIES)}")
    if samples < 1:
        raise ValueError(f"samples = {samples}: a study needs at least 1 sample")
    if samples > MAX_SAMPLES:
        raise ValueError(f"samples = {samples}: a study takes at most {MAX_SAMPLES} samples")
    if scheduler is None and workers > max_local_workers():
        raise ValueError(f"workers = {workers}: a local cluster on this machine takes at most {max_local_workers()} "
                         "worker processes (4 per core; a bigger cluster: scheduler)")
    if batch is not None and batch < 1:
        raise ValueError(f"batch = {batch}: the samples per task must be at least 1")
    if scheduler is None and workers < 1:
        raise ValueError(f"workers = {workers}: a local cluster needs at least 1 worker process")
    stats = SweepStats() if stats is None else stats
    overrides = overrides or {}
    t0 = time.perf_counter()
    fmu_path = ensure_robot_fmu() if fmu is None else Path(fmu)
    data = fmu_path.read_bytes()
    todo = STUDIES[study](samples)
    cluster = client = scratch = None
    rows_of, failed, reruns, interrupted = {}, 0, {}, False
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT)
            except Exception as exc:      # whatever a wrong address gives, in one line
                why = " ".join(str(exc).split())[:160] or type(exc).__name__
                if isinstance(exc, (ValueError, TypeError)):
                    text = f"not a Dask scheduler's address ({why})"
                elif isinstance(exc, (OSError, TimeoutError)):
                    text = f"no Dask scheduler answered within {CONNECT_TIMEOUT:g} s ({why})"
                else:                     # something answered that does not speak Dask's protocol
                    text = f"what answers there is no Dask scheduler ({type(exc).__name__}: {why})"
                raise SchedulerUnreachable(text) from None
        else:
            # Dask's scratch folders and the workers' temporary files (their unpacked FMU) in
            # one folder of ours, removed after the cluster, also when a worker is stopped in a
            # task (Ctrl-C) before its own clean-up; the workers' logs silenced below CRITICAL:
            # a task's error comes back with its future, and a worker still in a task when the
            # cluster closes logs errors about the scheduler it lost
            scratch = tempfile.mkdtemp(prefix="wcr_dask_")
            config = WORKER_CONFIG if worker_config is None else worker_config
            with dask.config.set({**config, "temporary-directory": scratch}), \
                    _workers_ignore_interrupts():
                # no dashboard, and no port 8787 taken (stack_defects.DASK_HTTP_PORT)
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       silence_logs=50, **DASK_HTTP_PORT,
                                       local_directory=scratch, env={"TMPDIR": scratch})
            client = Client(cluster)
        stats.threads = sum(client.nthreads().values()) or workers
        stats.batch = batch or batch_size(study, len(todo), stats.threads, iterations)
        batches = [todo[i:i + stats.batch] for i in range(0, len(todo), stats.batch)]
        stats.tasks = len(batches)
        # not scattered: scattered bytes die with their one holder (stack_defects)
        fmu_id = fmu_key(data)
        shared = dask_data_that_survives_its_holder(client, data, fmu_id)
        started, cpu_started = time.perf_counter(), time.process_time()
        stats.start_seconds = started - t0
        def submit(b):
            key = batch_key(study, b, iterations, overrides, fmu_id)
            return client.submit(run_batch, study, b, shared, iterations, overrides, key=key,
                                 retries=2, pure=False)

        # at most TASKS_PER_WORKER tasks per worker thread in flight; the window follows the
        # cluster's size (checked every second), so workers that join during a study get work
        window = TASKS_PER_WORKER * max(1, stats.threads)
        queue = iter(batches)
        batch_of, rows_of = {}, {}
        running = as_completed()

        def launch():
            b = next(queue, None)
            if b is not None:
                f = submit(b)
                batch_of[f.key] = b
                running.add(f)
            return b is not None

        in_flight = 0
        while in_flight < window and launch():
            in_flight += 1
        last_rss, last_size, done = -math.inf, time.perf_counter(), 0
        for future in running:
            in_flight -= 1
            b = batch_of[future.key]
            try:
                result = future.result()
                rows_of[future.key] = result["rows"]
                stats.busy_seconds += result["seconds"]
                stats.busy_cpu_seconds += result.get("cpu_seconds", math.nan)
                stats.busy_sleeps += result.get("sleeps", 0)
            except Exception as exc:   # a task that failed even after Dask's retries
                failed += len(b)
                rows_of[future.key] = [{"index": s.index, **s.values,
                                        "outcome": f"error: {type(exc).__name__}: {exc}"} for s in b]
            done += len(b)
            if time.perf_counter() - last_size >= 1.0:
                window = TASKS_PER_WORKER * max(1, sum(client.nthreads().values()))
                last_size = time.perf_counter()
            while in_flight < window and launch():
                in_flight += 1
            now = time.perf_counter()
            if memory_every is not None and now - last_rss >= memory_every:
                stats.worker_rss.append((now - started, dict(client.run(_rss).values())))
                last_rss = now
            if progress is not None:
                _progress(done, len(todo), failed, started, progress)
        stats.sweep_seconds = time.perf_counter() - started
        stats.client_cpu_seconds = time.process_time() - cpu_started
        reruns = client.run_on_scheduler(_reruns, list(rows_of))
        if progress is not None:
            lost = sum(reruns.values())
            progress.write(f"\n{lost} task run(s) repeated after a worker died or a run failed\n" if lost else "\n")
    except KeyboardInterrupt:          # keep what finished: the caller writes it
        interrupted = True
        if progress is not None and rows_of:   # end the progress bar's line
            progress.write("\n")
            progress.flush()
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if scratch is not None:
            import shutil
            shutil.rmtree(scratch, ignore_errors=True)
    rows = [{**row, "reruns": reruns.get(key, 0)} for key, batch_rows in rows_of.items() for row in batch_rows]
    rows.sort(key=lambda r: r["index"])
    if interrupted:
        raise Interrupted(rows, len(todo))
    return rows


def write_results(rows: list, out: Path) -> Path:
    """``out``/results.csv: one row per sample, every float as repr (exact)."""
    import csv
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    path = out / "results.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return path


# --- figures ------------------------------------------------------------------------------------

def _heading_axis(ax):
    ax.set_xlim(0, 2 * math.pi)
    ax.set_xticks([k * math.pi / 2 for k in range(5)], ["0\n(up)", "pi/2\n(left)", "pi\n(down)",
                                                        "3 pi/2\n(right)", "2 pi"])
    ax.set_xlabel("heading psi [rad]")


def _envelope_figure(rows, plt):
    psis = sorted({r["psi"] for r in rows})
    masses = sorted({r["mass"] for r in rows})
    grids = {}
    for task in ("hold", "climb"):
        grid = np.full((len(masses), len(psis)), np.nan)
        for r in rows:
            grid[masses.index(r["mass"]), psis.index(r["psi"])] = r.get(f"F_a_{task}", np.nan)
        grids[task] = grid
    diff = grids["climb"] - grids["hold"]
    spread = np.nanmax(np.abs(diff)) if np.isfinite(diff).any() else math.nan
    # headings are periodic: the column at 2 pi repeats the one at 0
    wrap = len(psis) > 1 and psis[0] == 0.0
    x = np.array(psis + [2 * math.pi]) if wrap else np.array(psis)
    ext = {k: (np.hstack([g, g[:, :1]]) if wrap else g) for k, g in {**grids, "diff": diff}.items()}
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4))
    ax = axes[0]
    climb_minus_hold = [(r["psi"], r["mass"], r.get("F_a_climb", np.nan) - r.get("F_a_hold", np.nan)) for r in rows]
    differ = [(psi, m, d) for psi, m, d in climb_minus_hold if np.isfinite(d) and d != 0]
    if len(masses) > 1 and len(psis) > 1:
        cs = ax.contourf(x, masses, ext["hold"], levels=12, cmap="viridis")
        ax.contour(x, masses, ext["hold"], levels=[F_A_PAPER], colors="red", linewidths=2)
        fig.colorbar(cs, ax=ax, label="smallest F_a to hold [N]")
        # samples on the edges drawn whole (clip_on=False), not cut in half by the axes
        ax.plot([r["psi"] for r in rows], [r["mass"] for r in rows], "k.", ms=3, label="samples", clip_on=False)
        ax.plot([], [], color="red", lw=2, label=f"paper's F_a = {F_A_PAPER} N")
        ax.set_ylabel("robot + payload mass [kg]")
        _heading_axis(ax)
        # the difference only where there is one (it is zero almost everywhere), on the left
        # panel's axes: the other samples as grey dots
        ax2 = axes[1]
        ax2.plot([r["psi"] for r in rows], [r["mass"] for r in rows], ".", color="0.6", ms=3, clip_on=False,
                 label="samples where climbing needs the same F_a")
        import matplotlib.cm
        import matplotlib.colors
        norm = matplotlib.colors.Normalize(-max(spread, 0.5), max(spread, 0.5)) if np.isfinite(spread) else \
            matplotlib.colors.Normalize(-0.5, 0.5)
        if differ:
            ax2.scatter([d[0] for d in differ], [d[1] for d in differ], c=[d[2] for d in differ], cmap="coolwarm",
                        norm=norm, s=40, edgecolors="k", linewidths=0.5, zorder=3, clip_on=False,
                        label="samples where climbing needs another F_a")
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap="coolwarm"), ax=ax2,
                     label="climb minus hold [N]")
        ax2.set_ylabel("robot + payload mass [kg]")
        _heading_axis(ax2)
        ax2.set_xlim(ax.get_xlim())
        ax2.set_ylim(ax.get_ylim())
        handles = ax.get_legend_handles_labels()
        more = ax2.get_legend_handles_labels()
        # below the panels, where it covers no sample
        fig.legend(handles[0] + more[0], handles[1] + more[1], loc="lower center", ncol=4, fontsize=8,
                   frameon=False)
    else:
        # one mass (or one heading): F_a along the other axis
        along_psi = len(psis) > 1 or len(masses) == 1
        for task, style in (("hold", "o-"), ("climb", "s--")):
            values = ext[task].ravel() if along_psi else grids[task].ravel()
            ax.plot(x if along_psi else masses, values, style, label=task, mfc="none")
        ax.axhline(F_A_PAPER, color="red", lw=2, label=f"paper's F_a = {F_A_PAPER} N")
        ax.set_ylabel("smallest F_a [N]")
        ax.legend(fontsize=8)
        if along_psi:
            _heading_axis(ax)
            ax.set_title(f"mass {masses[0]:g} kg")
        else:
            ax.set_xlabel("robot + payload mass [kg]")
        axes[1].plot(x if along_psi else masses, ext["diff"].ravel() if along_psi else diff.ravel(), "o-")
        axes[1].set_ylabel("climb minus hold [N]")
        if along_psi:
            _heading_axis(axes[1])
        else:
            axes[1].set_xlabel("robot + payload mass [kg]")
    axes[0].set_title("smallest F_a to hold station (|v| <= 5 mm/s)", fontsize=10)
    if differ:
        low, high = min(d[2] for d in differ), max(d[2] for d in differ)
        what = (f"climbing at 5 cm/s minus holding: another F_a at {len(differ)} of {len(rows)} samples\n"
                f"({low:+.2f} to {high:+.2f} N; same rule: velocity within 5 mm/s of the one asked for)")
    else:
        what = (f"climbing at 5 cm/s needs the same F_a as holding at all {len(rows)} samples\n"
                "(same rule: velocity within 5 mm/s of the one asked for)")
    axes[1].set_title(what, fontsize=10)
    return fig


def _monte_carlo_figure(rows, plt, nominal):
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ok = [r for r in rows if r["outcome"] == "ok"]
    ax.scatter([r["Y"] for r in ok], [r["X"] for r in ok], s=4 if len(ok) > 1000 else 12, alpha=0.5,
               label=f"{len(ok)} runs")
    bad = [r for r in rows if r["outcome"] != "ok"]
    if bad:
        ax.scatter([r.get("Y", np.nan) for r in bad], [r.get("X", np.nan) for r in bad], marker="x",
                   color="red", label=f"{len(bad)} failed")
    if nominal is not None:
        ax.plot(nominal["Y"], nominal["X"], "*", color="black", ms=14, label="nominal (paper's parameters)")
    ax.invert_xaxis()
    ax.set_xlabel("end Y [m] (+ to the left)")
    ax.set_ylabel("end X [m] (up)")
    ax.set_title("Case 3 end pose at 20 s: mu_r, mu_s, m, H uncertain", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _lift_off_figure(rows, plt, overrides):
    p = _parameters(overrides)
    F_a = overrides.get("F_a", F_A_PAPER)
    Hs = sorted({r["H"] for r in rows})
    us = sorted({r["u_r"] for r in rows})
    grid = np.full((len(Hs), len(us)), np.nan)
    for r in rows:
        grid[Hs.index(r["H"]), us.index(r["u_r"])] = r["F_N_min"]
    fig, ax = plt.subplots(figsize=(7.5, 6.2))
    if len(Hs) > 1 and len(us) > 1:
        cs = ax.contourf(us, Hs, grid, levels=12, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="smallest normal force of the run [N]")
    # the boundary: for each torque, between the highest H that held and the lowest that lifted off
    edge_u, edge_H = [], []
    for j, u in enumerate(us):
        lifted_H = [H for i, H in enumerate(Hs) if grid[i, j] == 0.0]
        if lifted_H:
            below = [H for H in Hs if H < min(lifted_H)]
            edge_u.append(u)
            edge_H.append(0.5 * (min(lifted_H) + max(below)) if below else min(lifted_H))
    if edge_u:
        ax.plot(edge_u, edge_H, color="red", lw=2, label="lift-off boundary (between samples)")
    lifted = [r for r in rows if r["outcome"] == "lift-off"]
    held = [r for r in rows if r["outcome"] != "lift-off"]
    ax.plot([r["u_r"] for r in held], [r["H"] for r in held], "k.", ms=3, label="samples")
    ax.plot([r["u_r"] for r in lifted], [r["H"] for r in lifted], "rx", ms=4, label="samples that lift off")
    L = p.l_f + p.l_r
    ax.axhline(p.l_r / p.mu_r, color="orange", ls="--",
               label=f"H = l_r/mu_r = {p.l_r / p.mu_r:.3f} m (friction saturated)")
    ax.axhline(F_a * p.l_r / (p.m * p.g), color="magenta", ls=":",
               label=f"H = F_a l_r/(m g) = {F_a * p.l_r / (p.m * p.g):.3f} m (friction carries gravity)")
    ax.set_xlabel("drive torque on each wheel [N m] (facing up, from rest)")
    ax.set_ylabel("centre-of-mass height H [m]")
    ax.set_title(f"lift-off margin: smallest F_N in {LIFT_OFF_TIME:g} s, F_a = {F_a:g} N "
                 f"(L = {L:.2f} m)", fontsize=10)
    # below the axes, where it covers no sample
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7, frameon=False)
    return fig


def figure(study: str, rows: list, out: Path, nominal: dict | None = None,
           overrides: dict | None = None) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path = Path(out) / f"{study}.png"
    if study == "holding-envelope":
        fig = _envelope_figure(rows, plt)
    elif study == "monte-carlo":
        fig = _monte_carlo_figure(rows, plt, nominal)
    else:
        fig = _lift_off_figure(rows, plt, overrides or {})
    # a legend of the figure's own sits in a band below the panels
    fig.tight_layout(rect=(0, 0.1 if study == "lift-off" else 0.06, 1, 1) if fig.legends else None)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
