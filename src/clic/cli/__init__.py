"""The command-line programs and what they share.

The programs: ``clic-validate``, ``clic-reproduce``, ``clic-bench`` (the viz layer adds
``clic-animate``). What they share: argument types, the ``--backend`` option, the progress bar
(:mod:`clic.util.progress`), and how a program ends (one line and exit status 2 for a refused input,
130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

from ..errors import ClicError, ClicWarning
from ..native import BACKENDS
from ..util.progress import progress_bar

if TYPE_CHECKING:
    from ..studies.engine import Engine

__all__ = ["add_backend", "add_workers", "engine", "positive", "progress_bar", "run_main"]


def positive(kind: type, name: str, *, allow_zero: bool = False) -> Callable[[str], object]:
    """An argparse type: a finite number of ``kind``, > 0 (>= 0 with ``allow_zero``).

    The error message names the option.
    """
    def parse(text: str) -> object:
        try:
            value = kind(text)
        except ValueError:
            what = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if not (value >= 0 if allow_zero else value > 0):
            bound = ">= 0" if allow_zero else "> 0"
            raise argparse.ArgumentTypeError(f"{name} must be {bound}, got {text!r}")
        return value
    return parse


def add_backend(parser: argparse.ArgumentParser) -> None:
    """The ``--backend`` option every simulating program takes."""
    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help="auto (the compiled kernel when it is installed, else Python with a "
                             "warning), native (compiled or an error) or python (the reference "
                             "implementation); default auto")


def add_workers(parser: argparse.ArgumentParser) -> None:
    """The batch engine's options: ``--workers``, ``--scheduler``, ``--worker-wait``."""
    from ..studies.engine import WORKER_WAIT

    parser.add_argument("--workers", type=positive(int, "--workers", allow_zero=True), default=2,
                        help="local Dask worker processes (default 2; 0: run here, one after "
                             "the other, without Dask)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="an existing Dask scheduler (tcp://HOST:8786) instead of a local "
                             "cluster")
    parser.add_argument("--worker-wait", type=positive(float, "--worker-wait"),
                        default=WORKER_WAIT, metavar="S",
                        help="with --scheduler: how long to wait for a first worker [s] "
                             f"(default {WORKER_WAIT:g})")


def engine(args: argparse.Namespace) -> Engine:
    """The batch engine (:mod:`clic.studies.engine`) of the options of :func:`add_workers`.

    It prints ``Dask: N workers, dashboard URL`` once its client is up, and its waits on stderr.

    Raises:
        OptionalDependencyError: ``--workers`` > 0 without Dask installed.
        StudyError: a ``--scheduler`` that is not an address.

    """
    from ..studies.engine import Engine

    def banner(client) -> None:  # type: ignore[no-untyped-def]
        link = getattr(client, "dashboard_link", None)
        local = args.scheduler is None  # a remote scheduler's dashboard is its own
        print(f"Dask: {len(client.scheduler_info()['workers'])} workers"
              + (f", dashboard {link}" if link and local else ""), flush=True)

    return Engine(workers=args.workers, scheduler=args.scheduler, worker_wait=args.worker_wait,
                  on_client=banner, say=lambda text: print(text, file=sys.stderr, flush=True))


def run_main(main: Callable[[], int]) -> int:
    """Call a program's body: a refused input is one line and status 2, Ctrl-C status 130.

    clic's own warnings (:class:`~clic.errors.ClicWarning`: a robot loaded fixed-base that
    looks floating-base, a damaged table line dropped) are printed as one line each.
    """
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
        if issubclass(category, ClicWarning):
            print(f"warning: {message}", file=sys.stderr, flush=True)
        else:
            shown(message, category, filename, lineno, file, line)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            return main()
    except ClicError as exc:
        print(f"\nerror: {exc}" if sys.stderr.isatty() else f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
