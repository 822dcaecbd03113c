"""Build every FMU of the project into build/ (python build_fmu.py [--out DIR])."""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from wcr.fmi.build import build_all  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "build"),
                        help="destination folder (default: build/)")
    args = parser.parse_args(argv)
    build_all(Path(args.out))
    from wcr.cosim import mission
    print(f"wrote {mission.write(build_dir=Path(args.out))} (the closed loop as SSP 1.0)")


if __name__ == "__main__":
    main()
