"""Reproduce the paper's simulations (Figs 2-8) and check its claims.

By default every run behind Figs 2-8 (Case 1: CLIC, CLIC without encouragement, adaptive
[24, 25]; Case 2: CLIC, CLIC without encouragement, sliding-mode [19], robust [20] with the
boundary layer), plus the exact-model computed-torque ideal, at 1 kHz and 10 kHz. Writes into
--out: one .npz per run (case1_clic_1000.npz, ...), metrics.json, fig2.png ... fig8.png (from
the highest rate run) and report.md (paper claim -> our number -> holds or not).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from ..errors import ClicError, OptionalDependencyError
from ..sim.controllers import CONTROLLERS
from ..sim.result import Result
from ..studies.report import run_key
from ..studies.reproduction import FIGURES, BatchInterrupted, default_specs, run_batch
from ..util.files import check_output_dir
from . import add_backend, add_workers, engine


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    p = argparse.ArgumentParser(prog="clic-reproduce", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--out", default="out/paper",
                   help="output folder (default: out/paper); an earlier batch's metrics.json, "
                        "report.md and figures there are replaced, its other .npz files are "
                        "left alone (metrics.json lists this batch's runs)")
    p.add_argument("--rate", type=int, action="append", metavar="HZ",
                   help="control rate [Hz], repeatable (default: 1000 and 10000)")
    p.add_argument("--case", type=int, action="append", choices=(1, 2),
                   help="paper case, repeatable (default: both)")
    p.add_argument("--controller", action="append", choices=sorted(CONTROLLERS), metavar="NAME",
                   help="controller, repeatable (default: the paper's set); one of "
                   + ", ".join(CONTROLLERS))
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the paper's 18 s)")
    add_workers(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--log-every", type=int, default=1, metavar="K",
                   help="keep every K-th tick in the .npz files (default 1: every tick); the "
                        "metrics are computed on every tick regardless")
    add_backend(p)
    args = p.parse_args(argv)
    rates = args.rate or [1000, 10000]
    if any(r <= 0 for r in rates):
        p.error("--rate must be a positive number of Hz")
    if args.duration is not None and args.duration <= 0:
        p.error("--duration must be > 0 seconds")
    if args.log_every < 1:
        p.error("--log-every must be >= 1")
    specs = default_specs(rates, args.case, args.controller)
    # SIGTERM stops the batch as Ctrl-C does (workers stopped, metrics.json left incomplete)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        check_output_dir(args.out, "--out")
        batch = engine(args)
        runs = f"{len(specs)} run{'s' if len(specs) != 1 else ''}"
        where = ("in this process, one after the other" if batch.here else
                 f"on {args.scheduler}" if args.scheduler else f"on {args.workers} Dask workers")
        print(f"{runs} into {args.out} ({where})", flush=True)
        metrics = run_batch(specs, args.out, args.duration, batch, log_every=args.log_every,
                            log=lambda line: print(line, flush=True), backend=args.backend)
    except BatchInterrupted as exc:
        print(f"\n{exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("\ninterrupted before the first run", file=sys.stderr)
        return 130
    except ClicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not args.no_figures:
        try:
            from clic_viz.figures import paper_figure
        except OptionalDependencyError as exc:
            print(f"error: {exc} (or pass --no-figures)", file=sys.stderr)
            return 2

        for num, (case, ctrl) in FIGURES.items():
            keys = [run_key(case, ctrl, r) for r in sorted(rates, reverse=True)]
            key = next((k for k in keys if k in metrics), None)
            if key is None:
                continue
            res = Result.load(Path(args.out) / f"{key}.npz")
            path = paper_figure(res, Path(args.out) / f"fig{num}.png",
                                title=f"Fig. {num}: Case {case}, {CONTROLLERS[ctrl].description} "
                                      f"({res.params['rate_hz']} Hz)")
            print(f"wrote {path}")
    print(f"wrote {Path(args.out) / 'metrics.json'} and {Path(args.out) / 'report.md'}")
    return 0
