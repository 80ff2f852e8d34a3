"""The progress bar of long runs: one helper for every program and batch (tqdm)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

__all__ = ["progress_bar"]


@contextlib.contextmanager
def progress_bar(label: str, enabled: bool | None = None) -> Iterator[Callable[[float], None]]:
    """A tqdm bar on stderr fed with fractions of the work done (``run(..., progress=...)``).

    Shown only on a terminal (``enabled=None``), so logs and pipes stay clean. A bar not shown
    makes no tqdm object at all (tqdm's lock is a semaphore, which a worker killed mid-run
    would leave to the resource tracker to report as leaked).
    """
    show = sys.stderr.isatty() if enabled is None else enabled
    if not show:
        yield lambda fraction: None
        return
    from tqdm import tqdm

    bar = tqdm(total=1000, desc=label, leave=False, file=sys.stderr,
               bar_format="{desc} {bar} {percentage:3.0f}% [{elapsed}<{remaining}]")

    def update(fraction: float) -> None:
        bar.n = min(1000, int(round(1000 * fraction)))
        bar.refresh()

    try:
        yield update
    finally:
        bar.close()
