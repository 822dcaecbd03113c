"""Parameter studies of the robot FMU on Dask (dask.distributed).

Each run is one short FMU simulation with constant inputs, judged by :func:`judge`. A study is a
list of samples; each sample is one task, deterministic and independent of the others, so results
do not depend on the number of workers or on the order in which tasks finish. The FMU travels to
the workers once (scattered as bytes); each worker process unpacks it once and reuses one
instance, reset between runs (fmi2Reset), never reloaded.

Built-in studies:

* ``holding-envelope``: over a grid of headings psi in [0, 2 pi) and payload masses, the smallest
  adhesion force F_a with which the robot (a) holds station and (b) climbs at 5 cm/s, found by
  bisection on F_a (see docs/sweeps.md for how each run is judged).
* ``monte-carlo``: the paper's Case 3 with mu_r, mu_s, m and H drawn from stated distributions
  (seeded); the end pose of each run.
"""
from __future__ import annotations

import hashlib
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..physics.cases import CASES
from ..physics.parameters import Parameters

#: How runs are judged (holding-envelope).
SETTLE_TIME = 2.0          # s of constant inputs before the judgement
JUDGE_TIME = 3.0           # s: the state at this time is judged
STEP = 0.05                # s, communication step of the study runs
HOLD_SPEED = 0.005         # m/s: holding station means moving slower than this
CLIMB_SPEED = 0.05         # m/s: the climbing speed asked for
CLIMB_TOLERANCE = 0.01     # m/s: climbing means forward speed within CLIMB_SPEED +/- this, ...
SLIP_LIMIT = 0.05          # m/s: ... and no contact slipping faster than this
F_A_RANGE = (2.0, 600.0)   # N, searched by bisection
PAYLOADS = (0.0, 1.5)      # kg, range of payload masses (added to m; I_z kept)

#: Monte-Carlo distributions (Case 3); seeded.
MONTE_CARLO = {
    "mu_r": ("uniform", 0.4, 0.6),
    "mu_s": ("uniform", 0.75, 1.05),
    "m": ("normal", 1.75, 0.1),
    "H": ("uniform", 0.03, 0.04),
}


# --- running the FMU on a worker ------------------------------------------------------------

_worker_fmus: dict = {}


class _WorkerFmu:
    """One unpacked FMU and one instance per worker process, reset between runs."""

    def __init__(self, data: bytes):
        from ..fmi.runner import instantiate
        path = Path(tempfile.mkdtemp(prefix="wcr_worker_")) / "model.fmu"
        path.write_bytes(data)
        # refusals are read from the FMU's `message` output, so its log is not collected
        self.fmu, self.folder, self.md = instantiate(path, f"sweep{os.getpid()}", logging=False)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fresh = True
        self.runs = 0

    def run(self, values: dict, stop_time: float, step: float) -> dict:
        """Simulate with start values/inputs ``values``; the outputs at the end or the refusal."""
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
        fmu.exitInitializationMode()
        names = ["X", "Y", "psi", "v_x", "v_y", "omega", "F_N1", "F_N2", "F_N3", "F_N4",
                 "s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y3"]
        refs = [self.vr[n] for n in names]
        t = 0.0
        n_steps = int(round(stop_time / step))
        try:
            for k in range(n_steps):
                fmu.doStep(t, step)
                t = (k + 1) * step
        except FMICallException:
            message = fmu.getString([self.vr["message"]])[0].decode()
            return {"ok": False, "t": t, "message": message, **dict(zip(names, fmu.getReal(refs)))}
        return {"ok": True, "t": t, "message": "", **dict(zip(names, fmu.getReal(refs)))}


def _fmu_on_worker(data: bytes) -> _WorkerFmu:
    key = hashlib.sha256(data).hexdigest()
    if key not in _worker_fmus:
        _worker_fmus[key] = _WorkerFmu(data)
    return _worker_fmus[key]


# --- judging runs -----------------------------------------------------------------------------

def judge(out: dict, task: str) -> str:
    """'ok', or why not: 'lift-off', 'refused', 'slides', 'slips', 'too slow', 'too fast'."""
    if not out["ok"]:
        return "lift-off" if "lifted off" in out["message"] else "refused"
    slip = max(abs(out[k]) for k in ("s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y3"))
    if task == "hold":
        if math.hypot(out["v_x"], out["v_y"]) > HOLD_SPEED:
            return "slides"
        return "slips" if slip > SLIP_LIMIT else "ok"
    if abs(out["v_y"]) > HOLD_SPEED:
        return "slides"
    if slip > SLIP_LIMIT:
        return "slips"
    if out["v_x"] < CLIMB_SPEED - CLIMB_TOLERANCE:
        return "too slow"
    if out["v_x"] > CLIMB_SPEED + CLIMB_TOLERANCE:
        return "too fast"
    return "ok"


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


def smallest_adhesion(worker: _WorkerFmu, psi: float, mass: float, task: str, iterations: int,
                      overrides: dict) -> dict:
    """Bisection on F_a for one heading, mass and task; the counts of each failure seen."""
    p = Parameters().replace(**{k: v for k, v in overrides.items() if k in Parameters.__dataclass_fields__})
    speed = 0.0 if task == "hold" else CLIMB_SPEED
    base = {**overrides, "m": mass, "psi_start": psi}
    seen: dict = {}

    def feasible(F_a):
        torques = feed_forward_torques(p, mass, psi, F_a, speed)
        if torques is None:
            verdict = "friction cannot carry the load"
        else:
            values = {**base, "F_a": F_a, **dict(zip(("u_r1", "u_r2", "u_r3", "u_r4"), torques))}
            verdict = judge(worker.run(values, JUDGE_TIME, STEP), task)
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


# --- studies ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Sample:
    index: int
    values: dict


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


def run_sample(study: str, sample: Sample, fmu_data: bytes, iterations: int, overrides: dict) -> dict:
    """One task: everything for one sample, on whichever worker runs it."""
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
    else:
        raise ValueError(f"unknown study {study!r}: choose holding-envelope or monte-carlo")
    return row


STUDIES = {"holding-envelope": holding_envelope_samples, "monte-carlo": monte_carlo_samples}


def _progress(done, total, failed, started, stream):
    elapsed = time.perf_counter() - started
    left = elapsed / done * (total - done) if done else float("nan")
    bar = "#" * int(30 * done / total) + "-" * (30 - int(30 * done / total))
    stream.write(f"\r[{bar}] {done}/{total} samples, {failed} failed, {elapsed:.0f} s elapsed, "
                 f"{left:.0f} s left ")
    stream.flush()


def _reruns(keys, dask_scheduler=None):
    """How often each task ran again: after its worker died (suspicious) or after a failure (retries)."""
    out = {}
    for key in keys:
        ts = dask_scheduler.tasks.get(key)
        if ts is not None:
            out[key] = int(ts.suspicious) + (2 - int(ts.retries))
    return out


def run_study(study: str, samples: int, workers: int = 2, scheduler: str | None = None,
              fmu: Path | None = None, iterations: int = 12, overrides: dict | None = None,
              progress=sys.stderr) -> list:
    """Run a study on a LocalCluster of ``workers`` processes (or an existing scheduler)."""
    from dask.distributed import Client, LocalCluster, as_completed

    from ..fmi.runner import ensure_robot_fmu

    if study not in STUDIES:
        raise ValueError(f"unknown study {study!r}: choose one of {sorted(STUDIES)}")
    fmu_path = ensure_robot_fmu() if fmu is None else Path(fmu)
    data = fmu_path.read_bytes()
    todo = STUDIES[study](samples)
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    rows, failed = [], 0
    started = time.perf_counter()
    try:
        shared = client.scatter(data, broadcast=True)
        futures = [client.submit(run_sample, study, s, shared, iterations, overrides or {},
                                 key=f"{study}-{s.index}-{hashlib.sha1(repr(s.values).encode()).hexdigest()[:8]}",
                                 retries=2, pure=False)
                   for s in todo]
        index_of = {f.key: s.index for f, s in zip(futures, todo)}
        for future in as_completed(futures):
            try:
                rows.append(future.result())
            except Exception as exc:   # a task that failed even after Dask's retries
                failed += 1
                rows.append({"index": index_of[future.key], **todo[index_of[future.key]].values,
                             "outcome": f"error: {type(exc).__name__}: {exc}"})
            if progress is not None:
                _progress(len(rows), len(todo), failed, started, progress)
        reruns = client.run_on_scheduler(_reruns, [f.key for f in futures])
        for row in rows:
            key = next(k for k, i in index_of.items() if i == row["index"])
            row["reruns"] = reruns.get(key, 0)
        if progress is not None:
            lost = sum(reruns.values())
            progress.write(f"\n{lost} task run(s) repeated after a worker died or a run failed\n" if lost else "\n")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    rows.sort(key=lambda r: r["index"])
    return rows


def write_results(rows: list, out: Path) -> Path:
    import csv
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


def figure(study: str, rows: list, out: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ..physics.parameters import F_A_PAPER
    path = out / f"{study}.png"
    if study == "holding-envelope":
        psis = sorted({r["psi"] for r in rows})
        masses = sorted({r["mass"] for r in rows})
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
        for ax, task in zip(axes, ("hold", "climb")):
            grid = np.full((len(masses), len(psis)), np.nan)
            for r in rows:
                grid[masses.index(r["mass"]), psis.index(r["psi"])] = r.get(f"F_a_{task}", np.nan)
            if len(psis) > 1 and len(masses) > 1:
                cs = ax.contourf(psis, masses, grid, levels=12, cmap="viridis")
                ax.contour(psis, masses, grid, levels=[F_A_PAPER], colors="red", linewidths=2)
                fig.colorbar(cs, ax=ax, label="smallest F_a [N]")
            else:
                ax.plot(psis if len(psis) > 1 else masses, grid.ravel(), "o-")
            ax.set_title(f"{task}: smallest F_a (red: paper's {F_A_PAPER} N)")
            ax.set_xlabel("heading psi [rad] (0 = up, pi/2 = sideways)")
        axes[0].set_ylabel("robot + payload mass [kg]")
    else:
        fig, ax = plt.subplots(figsize=(6, 5))
        ok = [r for r in rows if r["outcome"] == "ok"]
        ax.scatter([r["Y"] for r in ok], [r["X"] for r in ok], s=12, label=f"{len(ok)} runs")
        bad = [r for r in rows if r["outcome"] != "ok"]
        if bad:
            ax.scatter([r.get("Y", np.nan) for r in bad], [r.get("X", np.nan) for r in bad], marker="x",
                       color="red", label=f"{len(bad)} failed")
        ax.invert_xaxis()
        ax.set_xlabel("end Y [m] (+ to the left)")
        ax.set_ylabel("end X [m] (up)")
        ax.set_title("Case 3 end pose: mu_r, mu_s, m, H uncertain")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
