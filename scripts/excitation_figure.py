"""Figure of the designed excitation on one robot: q_d, lambda_min(Q) and the parameter error.

Runs the generic scenario twice at 1 kHz for --duration seconds (the task alone with the
paper's k_p, then the designed excitation with the rate-set k_p) and writes the PNG.
Usage: python scripts/excitation_figure.py [--robot panda] [--out docs/excitation.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from clic.errors import ClicError
from clic.scenarios.generic import generic_scenario
from clic.sim.run import run
from clic.util.files import check_output_file
from clic_viz.figures import excitation_figure


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run both scenarios, write the figure."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="panda", help="robot name or URDF path (default: panda)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default: 10)")
    p.add_argument("--out", type=Path, default=Path("docs/excitation.png"),
                   help="the PNG to write (default: docs/excitation.png)")
    args = p.parse_args(argv)
    try:
        check_output_file(args.out, "--out")
        before = run(generic_scenario(args.robot, duration=args.duration, excitation="none",
                                      rate=None), "clic", 1000)
        designed = generic_scenario(args.robot, duration=args.duration)
        after = run(designed, "clic", 1000)
        print(excitation_figure(before, after, args.out, rho=designed.gains["clic"]["rho"]))
    except ClicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
