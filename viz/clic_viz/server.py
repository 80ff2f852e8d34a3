"""A Meshcat server on 127.0.0.1 for the lifetime of a ``with`` block."""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Iterator

from ._deps import require

__all__ = ["meshcat_server"]


@contextlib.contextmanager
def meshcat_server() -> Iterator[object]:
    """Start ``meshcat-server`` (listening on 127.0.0.1 only) and stop it on exit.

    Yields the ``meshcat.Visualizer`` connected to it.
    """
    meshcat = require("meshcat")
    vis = meshcat.Visualizer()
    try:
        yield vis
    finally:
        proc = getattr(vis.window, "server_proc", None)
        with contextlib.suppress(Exception):
            vis.window.zmq_socket.close(linger=0)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
