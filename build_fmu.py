"""Build every FMU of the project and the closed-loop mission's SSP into build/ (python build_fmu.py
[--out DIR]): the same as ``wcr build``, for a source tree without an installed wcr."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from wcr.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
