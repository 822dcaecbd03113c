"""Run the paper's Cases 1-3 through build/WallClimbingRobot.fmu with fmpy (building it if missing).

    python examples/paper_cases.py --out results [--variant paper] [--interval 0.01]

Writes results/caseN.csv (time and every FMU output) and results/caseN.png, and prints a summary
(with --variant paper: caseN_paper_signs.*). docs/figures and the summary in docs/reproduction.md
are made with
    python examples/paper_cases.py --write-docs
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from wcr import cli  # noqa: E402
from wcr.studies.reproduction import DOC, write_docs  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results", help="output folder (default: results)")
    parser.add_argument("--variant", choices=("consistent", "paper"), default="consistent",
                        help="'paper' uses the printed signs, which diverge")
    parser.add_argument("--interval", type=float, default=0.01, help="communication step, s")
    parser.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3])
    parser.add_argument("--figures-only", action="store_true",
                        help="write only the PNGs (as for docs/figures)")
    parser.add_argument("--write-docs", action="store_true",
                        help="make docs/figures and write the summary into docs/reproduction.md "
                             "(ignores the other options)")
    args = parser.parse_args(argv)
    if args.write_docs:
        write_docs()
        print(f"figures in docs/figures, summary in {DOC}")
        return
    # as `wcr paper` runs them: the output folder and the interval checked first, a mistake one line
    # with exit 2, Ctrl-C one line with exit 130 (it was a traceback)
    args.csv = not args.figures_only
    return cli.run_guarded(Path(__file__).name, lambda: cli._paper(args), argv)


if __name__ == "__main__":
    sys.exit(main())
