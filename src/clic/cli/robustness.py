"""Run the robustness study: CLIC against the baselines under each non-ideal factor.

The paper's gains on paper1 (Case 1) and on five_bar_wall, one factor at a time: sensor noise
at three levels, a measurement delay of 1 and 2 ticks, a command delay, a torque limit, a
torque-rate limit, Coulomb friction, a payload; and panda_surface's Cartesian contact for the
CLIC variants under noise, a delay, the rate limit and all of them (clic.studies.robustness).
Writes into --out: robustness.md (the tables, and panda_payload's re-learning table),
robustness.json (every row) and robustness.png (the figure). 129 runs, about 6 min on 2
cores; --workers local Dask worker processes (default 2; 0: in this process), or --scheduler.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..studies.robustness import relearning_rows, render, render_relearning, run_study
from ..util.files import check_output_dir, write_text
from . import add_workers, engine, progress_bar, run_main


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    p = argparse.ArgumentParser(prog="clic-robustness", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--out", default="docs", help="output folder (default: docs)")
    add_workers(p)
    p.add_argument("--no-figure", action="store_true", help="tables only (no matplotlib needed)")
    args = p.parse_args(argv)

    def body() -> int:
        out = check_output_dir(args.out)
        with progress_bar("robustness") as bar:
            rows = run_study(engine(args), bar)
        relearn = relearning_rows()
        table = render(rows)
        write_text(Path(out) / "robustness.json",
                   json.dumps({"rows": rows, "relearning": relearn}, indent=1) + "\n")
        write_text(Path(out) / "robustness.md", "# Robustness: CLIC against the baselines\n\n"
                   "Written by `python scripts/robustness.py` (clic.studies.robustness: what each factor "
                   "is; the paper's gains, and panda_surface's own on its table).\n\n" + table
                   + "\n### Re-learning after a payload (panda_payload)\n\n"
                   + render_relearning(relearn))
        print(render_relearning(relearn))
        print(table)
        if not args.no_figure:
            from clic_viz.figures import robustness_figure

            print(f"wrote {robustness_figure(rows, Path(out) / 'robustness.png')}")
        return 0

    return run_main(body)
