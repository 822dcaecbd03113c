"""The paper's cases through the FMU: CSVs, figures and a printed summary (examples/paper_cases.py)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..physics.cases import CASES
from ..fmi.runner import EarlyEnd, simulate_fmu_case
from .plotting import case_figure


def write_result_csv(result, path: Path) -> None:
    names = result.dtype.names
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in result:
            w.writerow([repr(float(v)) for v in row])


def summarize(result) -> dict:
    def extreme(prefix, fn):
        return {f"{prefix}{i}": float(fn(result[f"{prefix}{i}"])) for i in range(1, 5)}
    return {
        "t_end": float(result["time"][-1]),
        "final": {n: float(result[n][-1]) for n in ("X", "Y", "psi")},
        "s_x_min": min(extreme("s_x", np.min).values()), "s_x_max": max(extreme("s_x", np.max).values()),
        "s_y_min": min(extreme("s_y", np.min).values()), "s_y_max": max(extreme("s_y", np.max).values()),
        "F_N_min": min(extreme("F_N", np.min).values()), "F_N_max": max(extreme("F_N", np.max).values()),
    }


def run_paper_cases(out: Path, interval: float = 0.01, paper_signs: bool = False,
                    numbers=(1, 2, 3), fmu: Path | None = None, dpi: int = 80, echo=print,
                    write_csv: bool = True) -> dict:
    """Run the cases through the FMU; write DIR/caseN.csv and DIR/caseN.png; return summaries."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summaries = {}
    variant = "paper signs (printed Eqs.)" if paper_signs else "consistent model"
    for n in numbers:
        case = CASES[n]
        failure = None
        try:
            result = simulate_fmu_case(case, interval, fmu=fmu, paper_signs=paper_signs)
        except EarlyEnd as exc:
            result, failure = exc.result, str(exc).split(": ", 1)[-1]
        suffix = "_paper_signs" if paper_signs else ""
        if write_csv:
            write_result_csv(result, out / f"{case.name}{suffix}.csv")
        case_figure(result, f"Case {n} ({variant}): {case.title}", out / f"{case.name}{suffix}.png",
                    failure=failure, dpi=dpi)
        s = summarize(result)
        s["failure"] = failure
        summaries[n] = s
        f = s["final"]
        echo(f"Case {n}: t_end = {s['t_end']:.2f} s, final X = {f['X']:+.4f} m, Y = {f['Y']:+.4f} m, "
             f"psi = {f['psi']:+.4f} rad; s_x in [{s['s_x_min']:+.4f}, {s['s_x_max']:+.4f}] m/s, "
             f"s_y in [{s['s_y_min']:+.2e}, {s['s_y_max']:+.2e}] m/s, "
             f"F_N in [{s['F_N_min']:.3f}, {s['F_N_max']:.3f}] N")
        if failure:
            echo(f"        ended early: {failure}")
    return summaries
