"""The paper's cases through the FMU: CSVs, figures and a printed summary (examples/paper_cases.py)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..physics.cases import CASES
from ..fmi.runner import EarlyEnd, case_input, simulate_fmu_case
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


def summary_line(n: int, s: dict) -> str:
    """The one-line summary of case ``n`` (summarize's dict, with "failure")."""
    f = s["final"]
    line = (f"Case {n}: t_end = {s['t_end']:.2f} s, final X = {f['X']:+.4f} m, Y = {f['Y']:+.4f} m, "
            f"psi = {f['psi']:+.4f} rad; s_x in [{s['s_x_min']:+.4f}, {s['s_x_max']:+.4f}] m/s, "
            f"s_y in [{s['s_y_min']:+.2e}, {s['s_y_max']:+.2e}] m/s, "
            f"F_N in [{s['F_N_min']:.3f}, {s['F_N_max']:.3f}] N")
    if s.get("failure"):
        line += f"\n        ended early: {s['failure']}"
    return line


def run_paper_cases(out: Path | None, interval: float = 0.01, paper_signs: bool = False,
                    numbers=(1, 2, 3), fmu: Path | None = None, dpi: int = 80, echo=print,
                    write_csv: bool = True) -> dict:
    """Run the cases through the FMU; write DIR/caseN.csv and DIR/caseN.png (nothing with
    ``out`` None); return summaries (summarize's, with "failure" and "line", the printed line)."""
    from ..fmi.runner import compile_notice, ensure_robot_fmu
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
    fmu = ensure_robot_fmu() if fmu is None else Path(fmu)
    notice = compile_notice(fmu)
    if notice:
        echo(notice)
    summaries = {}
    variant = "the paper's printed signs" if paper_signs else "consistent model"
    finished = []
    for n in numbers:
        case = CASES[n]
        failure = None
        suffix = "_paper_signs" if paper_signs else ""
        files = [] if out is None else [out / f"{case.name}{suffix}.png"] + (
            [out / f"{case.name}{suffix}.csv"] if write_csv else [])
        try:
            try:
                result = simulate_fmu_case(case, interval, fmu=fmu, paper_signs=paper_signs)
            except EarlyEnd as exc:
                result, failure = exc.result, str(exc).split(": ", 1)[-1]
            if out is not None and write_csv:
                write_result_csv(result, files[1])
            if out is not None:
                case_figure(result, f"Case {n}, {variant}: {case.title}", files[0],
                            failure=failure, dpi=dpi, inputs=case_input(case))
        except KeyboardInterrupt:       # Ctrl-C: the cases finished stay, this one's files go
            for path in files:
                path.unlink(missing_ok=True)
            kept = (f"Case{'s' if len(finished) > 1 else ''} {', '.join(map(str, finished))} written to {out}"
                    if finished and out is not None else "no case finished")
            raise KeyboardInterrupt(kept) from None
        finished.append(n)
        s = summarize(result)
        s["failure"] = failure
        s["line"] = summary_line(n, s)
        summaries[n] = s
        echo(s["line"])
    return summaries


DOC = Path(__file__).resolve().parent.parent.parent / "docs" / "reproduction.md"
SUMMARY_MARKERS = ("<!-- summary:begin (written by examples/paper_cases.py --write-docs) -->\n",
                   "\n<!-- summary:end -->")


def docs_summary(consistent: dict, paper: dict) -> str:
    """The block docs/reproduction.md shows between SUMMARY_MARKERS."""
    block = ["Consistent model (rtol = 1e-6, 10 ms communication steps):", ""]
    block += ["    " + line for s in consistent.values() for line in s["line"].splitlines()]
    block += ["", "With the paper's printed signs:", ""]
    block += ["    " + line for s in paper.values() for line in s["line"].splitlines()]
    return "\n".join(block)


def committed_summary(doc: Path = DOC) -> str:
    text = Path(doc).read_text()
    begin, end = SUMMARY_MARKERS
    return text[text.index(begin) + len(begin):text.index(end)]


def write_docs(figures: Path | None = None, doc: Path = DOC, echo=print) -> str:
    """Make docs/figures (the three cases, Case 3 with the printed signs) and write their summary
    into ``doc`` between SUMMARY_MARKERS; return the summary."""
    figures = Path(doc).parent / "figures" if figures is None else Path(figures)
    summary = docs_summary(run_paper_cases(figures, write_csv=False, echo=echo),
                           run_paper_cases(figures, paper_signs=True, numbers=(3,), write_csv=False, echo=echo))
    text = Path(doc).read_text()
    begin, end = SUMMARY_MARKERS
    Path(doc).write_text(text[:text.index(begin) + len(begin)] + summary + text[text.index(end):])
    return summary
