"""Lifetimes of the helper processes clic starts (batch workers, the Meshcat server).

A helper must never outlive the process that started it: a SIGKILL or SIGHUP of its parent
runs no cleanup code, so the helper watches for it itself. :func:`die_with_parent` asks the
Linux kernel to send SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)``) and, on every
POSIX system, starts a daemon thread that exits the process once it has been re-parented.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent"]

_PR_SET_PDEATHSIG = 1
_POLL = 0.5  # [s]


def die_with_parent(parent: int | None = None) -> None:
    """End this process (SIGTERM) as soon as ``parent`` (default: the current parent) dies.

    Args:
        parent: pid of the process whose death ends this one; if it is already gone, this
            process exits at once.

    """
    parent = os.getppid() if parent is None else parent
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:  # it died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_POLL)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="clic-parent-watch", daemon=True).start()
