#!/usr/bin/env python
"""Render the README picture: animate Case 1 headless and screenshot it in Chromium.

Writes docs/animation.png (needs chromium, chromium-driver and selenium: pip install -e ".[test]").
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
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "animation.png", help="PNG to write")
    p.add_argument("--time", type=float, default=2.5, help="animation time of the picture [s]")
    args = p.parse_args(argv)
    from clic.errors import ClicError
    from clic.files import check_output_file, write_with
    from clic_viz.browser import screenshots

    try:
        check_output_file(args.out, "--out")
    except ClicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "anim.html"
        subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), "--no-wait",
                        "--save", str(page), "--duration", str(args.time + 1)], check=True)
        (shot,) = screenshots(page, [args.time], tmp)
        write_with(args.out, lambda tmp: shutil.copyfile(shot, tmp))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
