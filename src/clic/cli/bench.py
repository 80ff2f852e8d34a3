"""Benchmark the CLIC control tick and whole simulations; print a table, optionally JSON.

Measured in one process: one Pinocchio computeJointTorqueRegressor call from Python (the
floor), the CLIC tick (regressor, filtered regressor, window update, parameter update) timed at
every tick of a recorded closed-loop run (window filling, T_e search and composite updates
included, after an untimed warm-up replay) on the five-bar through the generic Pinocchio path
(compiled, and the Python reference) and through the paper's closed form, the same on Panda,
and the wall time / real-time factor of the paper's Case 1 (18 s simulated) at 1 kHz and
10 kHz (compiled loop; Python loop at 1 kHz for comparison). JSON schema in the README.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..benchmark import format_table, run_benchmarks
from ..errors import ClicError
from ..files import check_output_file, write_text


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    p = argparse.ArgumentParser(prog="clic-bench", description=__doc__.split("\n\n")[0],
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--json", type=Path, metavar="PATH", help="also write the results as JSON")
    p.add_argument("--reps", type=int, default=3000, help="timed repetitions of the floor call")
    p.add_argument("--no-python", action="store_true",
                   help="skip the Python-backend comparison (the code before the compiled kernel)")
    p.add_argument("--sim-duration", type=float, default=18.0,
                   help="simulated seconds of the Case 1 runs (default: the paper's 18)")
    p.add_argument("--robots", nargs="*", metavar="NAME",
                   help="instead: the README's robot table (generic scenario, CLIC, 1 kHz, 5 s) "
                        "for these robots (default: panda ur5 double_pendulum z1 "
                        "five_bar_nonparallel)")
    args = p.parse_args(argv)
    if args.reps < 10 or args.sim_duration <= 0:
        p.error("--reps must be >= 10 and --sim-duration > 0")
    if args.json is not None:
        try:
            check_output_file(args.json, "--json")
        except ClicError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if args.robots is not None:
        from ..benchmark import robot_summary

        names = args.robots or ["panda", "ur5", "double_pendulum", "z1", "five_bar_nonparallel"]
        print("| robot | n | base parameters | T_e [s] | rel. theta error (0 -> 5 s) "
              "| max abs e, last 1 s [N m] | CLIC tick [us] |")
        print("|---|---|---|---|---|---|---|")
        rows = []
        for name in names:
            r = robot_summary(name)
            rows.append(r)
            print(f"| {r['robot']} | {r['n']} | {r['base_parameters']} | {r['T_e']} | "
                  f"{r['theta_rel_error_start']:.2f} -> {r['theta_rel_error_end']:.3f} | "
                  f"{r['e_max_last1s']:.4f} | {r['tick_median_us']:.0f} |", flush=True)
        if args.json:
            write_text(args.json, json.dumps(rows, indent=2))
        return 0
    res = run_benchmarks(args.reps, args.sim_duration, python=not args.no_python,
                         log=lambda s: print(s, file=sys.stderr))
    print("\n" + format_table(res))
    if args.json:
        write_text(args.json, json.dumps(res, indent=2))
        print(f"\nwrote {args.json}")
    return 0
