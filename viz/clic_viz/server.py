"""A Meshcat server on 127.0.0.1 (web and ZMQ) for the lifetime of a ``with`` block."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import time
from collections.abc import Iterator

from ._deps import require

__all__ = ["meshcat_server"]

_START_TIMEOUT = 30.0  # [s]


def _start() -> tuple[subprocess.Popen[str], str, str]:
    """Start the server process; return it with its ZMQ and web URLs."""
    proc = subprocess.Popen([sys.executable, "-u", "-m", "clic_viz._server_main"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            env={**os.environ, "CLIC_PARENT_PID": str(os.getpid())})
    urls: dict[str, str] = {}
    deadline = time.monotonic() + _START_TIMEOUT
    assert proc.stdout is not None
    while len(urls) < 2:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError("the Meshcat server did not start (is meshcat installed?)")
            continue
        key, _, value = line.strip().partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
    return proc, urls["zmq_url"], urls["web_url"]


def _stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@contextlib.contextmanager
def meshcat_server() -> Iterator[object]:
    """Start a Meshcat server listening on 127.0.0.1 only, and stop it on exit.

    Yields the ``meshcat.Visualizer`` connected to it.
    """
    meshcat = require("meshcat")
    proc, zmq_url, web_url = _start()
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # its own "You can open ..." lines
            vis = meshcat.Visualizer(zmq_url=zmq_url)
        try:
            yield vis
        finally:
            with contextlib.suppress(Exception):
                vis.window.zmq_socket.close(linger=0)
    finally:
        _stop(proc)
