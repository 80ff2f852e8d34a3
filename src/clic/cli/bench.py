"""Benchmark the CLIC control tick and whole simulations; print a table, optionally JSON.

Measured in one process: one Pinocchio computeJointTorqueRegressor call from Python (the
floor), the CLIC tick (regressor, filtered regressor, window update, parameter update) timed at
every tick of a recorded closed-loop run (window filling, T_e search and composite updates
included, after an untimed warm-up replay) on the five-bar through the generic Pinocchio path
(compiled, and the Python reference) and through the paper's closed form, the same on Panda,
and the wall time / real-time factor of the paper's Case 1 (18 s simulated) at 1 kHz and
10 kHz (compiled loop; Python loop at 1 kHz for comparison), the world's two runs, and where
a tick's time goes (the kernel's own timers against the floor). JSON schema in docs/speed.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import ClicError
from ..studies.benchmark import format_budget, format_table, run_benchmarks
from ..util.files import check_output_file, write_text

#: the robots of the robot table (docs/robots.md): every robot the project knows (the registered
#: example-robot-data arms and clic's own mechanisms, two of them designed so that nobody
#: tuned clic for them)
ROBOTS = ("panda", "ur3", "ur5", "ur10", "z1", "xarm7", "kinova", "so100", "so101", "finger_edu",
          "double_pendulum", "five_bar", "five_bar_nonparallel", "five_bar_heavy", "four_bar")


def _robot_row(name: str, before: dict, after: dict, dither: dict) -> str:
    """One line of the robot table (a run that diverged shows where)."""
    from ..studies.benchmark import LEARNING_TARGETS

    def cell(r: dict, key: str, fmt: str) -> str:
        if "failed" in r:
            return "diverged"
        return "never" if r.get(key) is None else format(r[key], fmt)

    def arrow(key: str, fmt: str) -> str:
        return " -> ".join(cell(r, key, fmt) for r in (before, after))

    if "failed" in after:
        verdict = "missed: diverged"
    elif after["targets_met"]:
        verdict = "met"
    else:
        missed = ([] if after["T_e"] is not None else ["T_e never found"]) + [
            k for k, v in LEARNING_TARGETS.items() if not after[k] <= v]
        verdict = "missed: " + ", ".join(missed)

    def error(r: dict) -> str:
        return "diverged" if "failed" in r else f"{r['e_max_last2s']:.3g} ({r['e_over_peak_u']:.2%})"

    return (f"| {name} | {after['n']} | {after['base_parameters']} | {after['gamma']:.3g} | "
            f"{arrow('T_e', 'g')} | {arrow('lambda_e', '.2g')} | "
            f"{cell(before, 'theta_rel_error_5s', '.3f')} / "
            f"{cell(before, 'theta_rel_error_10s', '.3f')} -> "
            f"{cell(after, 'theta_rel_error_5s', '.4f')} / "
            f"{cell(after, 'theta_rel_error_10s', '.4f')} | {error(before)} -> {error(after)} | "
            f"{verdict} | {cell(after, 'design_s', '.1f')} | "
            f"{cell(dither, 'theta_rel_error_10s', '.4f')}, "
            f"{cell(dither, 'off_task_rms_last2s', '.3f')} (task alone "
            f"{cell(before, 'off_task_rms_last2s', '.3f')}) | "
            f"{cell(after, 'tick_median_us', '.0f')} |")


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
                   help="instead: the robot table of docs/robots.md (generic scenario, CLIC, 1 kHz, 10 s, "
                        "the task alone with the paper's k_p before, the designed excitation with "
                        "rate-set k_p after) for these robots (default: " + " ".join(ROBOTS) + ")")
    p.add_argument("--study", action="store_true",
                   help="instead: the throughput of a 200-run study of 2 s Case 1 runs on a "
                        "local Dask cluster of 1 and 2 workers (clic.studies.benchmark.throughput)")
    args = p.parse_args(argv)
    if args.study:
        from ..studies.benchmark import throughput

        res = throughput()
        for w in (1, 2):
            r = res[f"workers_{w}"]
            print(f"{w} worker(s): {r['runs_per_s']:.2f} runs/s ({r['elapsed_s']:.1f} s for "
                  f"{res['runs']} runs of {r['run_mean_s']:.3f} s), Dask overhead per run "
                  f"{r['overhead_per_run']:.1%}")
        print(f"2 workers / 1 worker: {res['speedup']:.2f}x (target >= 1.7)")
        from ..studies.benchmark import client_memory

        mem = client_memory()
        res["client_rss_mib"] = mem
        print("client memory [MiB] after N runs of a 1000-run study: "
              + ", ".join(f"{n}: {m:.0f}" for n, m in mem))
        if args.json is not None:
            write_text(args.json, json.dumps(res, indent=1) + "\n")
        return 0
    if args.reps < 10 or args.sim_duration <= 0:
        p.error("--reps must be >= 10 and --sim-duration > 0")
    if args.json is not None:
        try:
            check_output_file(args.json, "--json")
        except ClicError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if args.robots is not None:
        from ..studies.benchmark import learning_summary

        print("(theta error: against the plant's parameters in the controller's base; the plant "
              "is the URDF here; a run that diverged shows where, its cause below the table)")
        print("| robot | n | p | gamma (designed run) | T_e [s] | lambda_min(Q_e) | rel. theta "
              "error at 5 s / 10 s | max abs e, last 2 s [N m] (/ peak abs u) | targets | design [s] "
              "| dither: theta error at 10 s, off-task rms [rad] | CLIC tick [us] |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        rows, failures = [], []
        for name in args.robots or ROBOTS:
            before = learning_summary(name, "none", None)
            after = learning_summary(name, "designed", 1.0, tick=True)
            dither = learning_summary(name, "dither", 1.0)
            rows.append({"before": before, "after": after, "dither": dither})
            failures += [(name, run_) for run_ in (before, after, dither) if "failed" in run_]
            print(_robot_row(name, before, after, dither), flush=True)
        for name, run_ in failures:
            print(f"- {name}, {run_['excitation']}: {run_['failed']}. Likely cause: "
                  f"{run_['likely_cause']}")
        if args.json:
            write_text(args.json, json.dumps(rows, indent=2))
        return 0
    res = run_benchmarks(args.reps, args.sim_duration, python=not args.no_python,
                         log=lambda s: print(s, file=sys.stderr))
    print("\n" + format_table(res))
    print("\nwhere a tick's time goes (the kernel's own timers; the floor is one "
          "computeJointTorqueRegressor call of the robot):\n\n" + format_budget(res))
    if args.json:
        write_text(args.json, json.dumps(res, indent=2))
        print(f"\nwrote {args.json}")
    return 0
