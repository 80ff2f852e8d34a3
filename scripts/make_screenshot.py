#!/usr/bin/env python
"""Render a README picture: animate a run headless and screenshot it in Chromium.

Writes docs/animation.png (Case 1) by default; with --scenario NAME the named scenario
(e.g. five_bar_wall -> docs/five_bar_wall.png, panda_surface -> docs/panda_surface.png). Extra
arguments after ``--`` go to scripts/animate.py (e.g. ``-- --noise 1``). Needs chromium,
chromium-driver and selenium: pip install -e ".[test]".
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    from clic.scenarios import SCENARIOS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", choices=list(SCENARIOS), default=None, metavar="NAME",
                   help="a named scenario (" + ", ".join(SCENARIOS) + "); default: the paper's "
                        "Case 1 as scripts/animate.py runs it with no flags")
    p.add_argument("--out", type=Path, default=None,
                   help="PNG to write (default docs/animation.png, or docs/NAME.png with --scenario)")
    p.add_argument("--time", type=float, default=None,
                   help="animation time of the picture [s] (default 2.5, 3 with --scenario)")
    p.add_argument("animate_args", nargs="*", metavar="-- ANIMATE_ARGS",
                   help="more arguments for scripts/animate.py, after --")
    args = p.parse_args(argv)
    if args.out is None:
        args.out = ROOT / "docs" / ("animation.png" if args.scenario is None
                                    else f"{args.scenario}.png")
    if args.time is None:
        args.time = 2.5 if args.scenario is None else 3.0
    if not args.time >= 0:
        p.error(f"--time must be >= 0, got {args.time!r}")
    from clic.errors import ClicError
    from clic.util.files import check_output_file, write_with
    from clic_viz.browser import screenshots

    try:
        check_output_file(args.out, "--out")
    except ClicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "anim.html"
        extra = [] if args.scenario is None else ["--scenario", args.scenario]
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), "--no-wait",
                               "--save", str(page), "--duration", str(args.time + 1), *extra,
                               *args.animate_args])
        if proc.returncode != 0:  # animate.py printed why
            return proc.returncode
        (shot,) = screenshots(page, [args.time], tmp)
        write_with(args.out, lambda tmp: shutil.copyfile(shot, tmp))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
