"""Run a study: a parameter sweep or Monte Carlo of clic runs on Dask (clic.studies.study).

The study is a TOML file: [study] name, metrics, samples, seed; [fixed] settings shared by
every run; [grid] axis = [values]; [random] axis = {uniform = [lo, hi]} (or loguniform,
choice). Runs go to a local Dask cluster of --workers processes (0: in this process, one after
the other), or to an existing scheduler (--scheduler tcp://HOST:8786, started with
`dask scheduler` and `dask worker tcp://HOST:8786`). Rows are appended to OUT/runs.csv as runs
finish; running the same study again skips the finished ones. At the end: OUT/summary.md and
OUT/study.png (each metric's distribution per axis value, and the success rate).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..studies.study import StudyLock, load_study, read_rows, run_study, summarise
from ..util.files import check_output_dir, write_text
from . import add_workers, engine, run_main


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    p = argparse.ArgumentParser(prog="clic-study", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--config", required=True, type=Path, help="the study's TOML file")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/studies/NAME)")
    add_workers(p)
    p.add_argument("--no-figure", action="store_true", help="no figure (no matplotlib needed)")
    args = p.parse_args(argv)

    def body() -> int:
        study = load_study(args.config)
        out = args.out or Path("out/studies") / study.name
        from tqdm import tqdm

        bar = tqdm(total=0, desc=study.name, disable=not sys.stderr.isatty(), file=sys.stderr)
        started = time.perf_counter()

        def show(state) -> None:  # type: ignore[no-untyped-def]
            bar.total = state.total
            bar.n = state.done + state.skipped
            bar.set_postfix_str(f"done {state.done}, failed {state.failed}, "
                                f"skipped {state.skipped}")

        with StudyLock(check_output_dir(out)):  # the table, the summary and the figure: one study's
            try:
                table = run_study(study, out, engine(args), progress=show)
            finally:
                bar.close()
            rows = read_rows(table)
            summary = summarise(study, rows)
            write_text(Path(out) / "summary.md", summary + "\n")
            print(summary)
            print(f"{len(rows)} rows in {table} ({time.perf_counter() - started:.1f} s)")
            if not args.no_figure:
                from clic_viz.figures import study_figure

                print(f"wrote {study_figure(study, rows, Path(out) / 'study.png')}")
        return 0

    return run_main(body)
