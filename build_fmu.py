"""Build every FMU of the project into build/ (python build_fmu.py [--out DIR])."""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from wcr.fmu_build import FMUS, build, compile_ahead  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "build"),
                        help="destination folder (default: build/)")
    args = parser.parse_args(argv)
    for spec in FMUS:
        t0 = time.perf_counter()
        fmu = build(spec, Path(args.out))
        print(f"built {fmu} ({fmu.stat().st_size / 1024:.0f} KiB, {time.perf_counter() - t0:.1f} s)")
        if "fmu_import" in spec.modules:
            print(f"  its compiled model is cached for this machine ({compile_ahead(fmu):.1f} s)")
    from wcr import mission
    print(f"wrote {mission.write(build_dir=Path(args.out))} (the closed loop as SSP 1.0)")


if __name__ == "__main__":
    main()
