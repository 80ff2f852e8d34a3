"""The batch engine: independent runs on Dask, or one after the other in this process.

Every batch of clic runs goes through an :class:`Engine`: the studies of TOML files
(:mod:`clic.studies.study`), the paper's batch (:mod:`clic.studies.reproduction`) and the
robustness study (:mod:`clic.studies.robustness`). Each is a definition (the tasks to run, a
top-level function that runs one in a worker, and what to do with each result in this
process); the engine is the same for all three (docs/design.md section 8):

* ``workers = 0``: the tasks run here, one after the other (the reference the parallel runs are
  compared with; no Dask needed);
* otherwise a Dask client: a ``LocalCluster`` of ``workers`` single-threaded processes (started
  with SIGINT ignored, so a terminal's Ctrl-C reaches only this process, which cancels the
  runs and stops the cluster), or an existing scheduler (probed first: a wrong address is one
  line, not a hang);
* at most :data:`IN_FLIGHT_PER_WORKER` tasks per worker are in flight: the tasks are drawn
  lazily and the client holds only those, so memory does not grow with the batch;
* the results are handed to ``record`` in this process as they arrive (completion order), so
  the output files are written by one process, atomically;
* Ctrl-C (KeyboardInterrupt) cancels the tasks in flight, closes the cluster and is raised
  again; a worker that dies is survived (Dask reschedules its tasks on the others).
"""

from __future__ import annotations

import contextlib
import itertools
import re
import socket
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, TypeVar

from ..errors import OptionalDependencyError, StudyError

__all__ = ["CONNECT_TIMEOUT", "IN_FLIGHT_PER_WORKER", "WORKER_WAIT", "Engine",
           "check_scheduler_address", "dask_client", "probe_scheduler", "require_dask"]

#: tasks in flight per worker (enough to keep each busy, few enough to bound memory)
IN_FLIGHT_PER_WORKER = 2
#: [s] how long a scheduler has to answer, and to show a first worker
CONNECT_TIMEOUT, WORKER_WAIT = 10.0, 60.0

T = TypeVar("T")
R = TypeVar("R")


def require_dask() -> None:
    """Check that Dask's distributed scheduler is installed.

    Raises:
        OptionalDependencyError: it is not, naming the extra that installs it and the
            in-process alternative.

    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise OptionalDependencyError(
            "parallel runs need Dask: pip install -e \".[study]\" (dask[distributed]), or run "
            "them in this process, one after the other, with workers=0 (--workers 0)") from None


@dataclass(frozen=True)
class Engine:
    """Where a batch's runs go, and how (checked when made).

    Attributes:
        workers: local Dask worker processes; 0 runs the tasks here, one after the other,
            without Dask.
        scheduler: an existing Dask scheduler's address (tcp://HOST:8786), in place of a local
            cluster.
        worker_wait: with ``scheduler``: how long to wait for a first worker [s].
        client: a Dask client to use as it is (it is not closed), in place of both.
        on_client: sees the client first (e.g. to print its dashboard; a local cluster then
            starts its dashboard on a free port of 127.0.0.1).
        say: one line per thing worth telling (a wait for workers).

    Raises:
        StudyError: ``workers`` is not a whole number >= 0, or the scheduler's address is not
            one.
        OptionalDependencyError: Dask is needed and not installed.

    """

    workers: int = 2
    scheduler: str | None = None
    worker_wait: float = WORKER_WAIT
    client: Any = None
    on_client: Callable[[Any], None] | None = field(default=None, compare=False)
    say: Callable[[str], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0:
            raise StudyError(f"workers must be a whole number >= 0, got {self.workers!r}")
        if self.scheduler is not None:
            check_scheduler_address(self.scheduler)
        if not self.here and self.client is None:
            require_dask()

    @property
    def here(self) -> bool:
        """Whether the tasks run in this process (``workers = 0``, no scheduler or client)."""
        return self.workers == 0 and self.scheduler is None and self.client is None

    def run(self, function: Callable[[T], R], tasks: Iterable[T], record: Callable[[R], None],
            key: Callable[[T], str] | None = None) -> None:
        """Run ``function(task)`` for every task and give each result to ``record``, here.

        Args:
            function: a module-level function (sent to the workers by reference); it should
                return its failures as results (a raised exception ends the batch).
            tasks: the tasks, drawn lazily (a generator is never listed).
            record: called in this process with each result, in completion order.
            key: a Dask key per task (its name on the dashboard); default: Dask's own.

        Raises:
            StudyError: a scheduler that cannot be reached, is not Dask's, or has no worker.
            KeyboardInterrupt: Ctrl-C, after the tasks in flight are cancelled and the local
                cluster is stopped.

        """
        if self.here:
            for task in tasks:
                record(function(task))
            return
        if self.client is not None:
            _submit_all(self.client, function, iter(tasks), record, key)
            return
        with dask_client(self.workers, self.scheduler, dashboard=self.on_client is not None,
                         worker_wait=self.worker_wait, say=self.say) as client:
            if self.on_client is not None:
                self.on_client(client)
            _submit_all(client, function, iter(tasks), record, key)


def _submit_all(client: Any, function: Callable[[T], R], todo: Iterator[T],
                record: Callable[[R], None], key: Callable[[T], str] | None) -> None:
    """Submit ``todo`` with a bounded number in flight; record results as they complete."""
    from distributed import as_completed

    def submit(task: T) -> Any:
        if key is None:
            return client.submit(function, task, pure=False)
        return client.submit(function, task, key=key(task), pure=False)

    n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    first = [submit(task) for task in itertools.islice(todo, IN_FLIGHT_PER_WORKER * n_workers)]
    done = as_completed(first)
    try:
        for future in done:
            record(future.result())
            future.release()
            nxt = next(todo, _END)
            if nxt is not _END:
                done.add(submit(nxt))  # type: ignore[arg-type]
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(done.futures))
        raise


_END = object()


_ADDRESS = re.compile(r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-_]+):(\d{1,5})")


def check_scheduler_address(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of a Dask scheduler address, or a StudyError saying what to give."""
    how = ("give the scheduler's address, tcp://HOST:PORT (`dask scheduler` prints it; its "
           "default port is 8786)")
    if not isinstance(address, str):
        raise StudyError(f"--scheduler {address!r} is not an address: {how}")
    if address.startswith(("http://", "https://")):
        raise StudyError(f"--scheduler {address!r} is a web address (the dashboard's, port 8787 "
                         f"by default), not the scheduler's: {how}")
    match = _ADDRESS.fullmatch(address.strip())
    if match is None or not 0 < int(match.group(3)) < 65536:
        raise StudyError(f"--scheduler {address!r} is not a Dask scheduler address: {how}")
    return match.group(1) or "tcp", match.group(2).strip("[]"), int(match.group(3))


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Check that a Dask scheduler answers at ``address`` within ``timeout`` seconds.

    A Dask scheduler greets a new TCP connection with its handshake; a port where nothing
    listens, a host that does not answer, or a server that is not Dask's (an HTTP server says
    nothing, or something else) is reported before Dask's client is started (which would wait
    for ever on a server that accepts the connection and never answers).

    Raises:
        StudyError: what was found there and how to start a scheduler.

    """
    scheme, host, port = check_scheduler_address(address)
    start = ("start a scheduler with `dask scheduler` (it prints its address, tcp://HOST:8786) "
             "and workers with `dask worker ADDRESS`")
    if scheme != "tcp":  # TLS and the others are left to Dask's own timeout
        return
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            try:
                greeting = sock.recv(4096)
            except TimeoutError:
                greeting = None
    except TimeoutError:
        raise StudyError(f"no answer from {host}:{port} within {timeout:g} s: {start}") from None
    except OSError as exc:
        raise StudyError(f"no Dask scheduler at {address} ({exc.strerror or exc}): {start}"
                         ) from None
    if greeting is None:
        raise StudyError(f"{host}:{port} accepts connections but says nothing within "
                         f"{timeout:g} s: it is not a Dask scheduler (a scheduler greets its "
                         f"clients at once); {start}")
    if b"pickle-protocol" not in greeting:
        shown = greeting[:40].decode("ascii", "replace").splitlines()[0] if greeting else ""
        raise StudyError(f"{host}:{port} is not a Dask scheduler (it answered {shown!r}); {start}")


@contextlib.contextmanager
def dask_client(workers: int, scheduler: str | None, dashboard: bool = False,
                worker_wait: float = WORKER_WAIT,
                say: Callable[[str], None] | None = None) -> Iterator[Any]:
    """A Dask client to ``scheduler``, or to a LocalCluster of ``workers`` processes.

    The local cluster's workers are single-threaded processes (clic's runs hold the GIL in
    Python between chunks), started ignoring SIGINT (a Ctrl-C at the terminal reaches the
    whole process group: the client cancels the runs and stops the cluster, the workers do
    not print tracebacks of their own), its dashboard on a free port of 127.0.0.1 if
    ``dashboard`` (it needs bokeh); it is shut down on exit. A ``scheduler`` is probed first
    (:func:`probe_scheduler`), then given ``worker_wait`` seconds to show a worker (``say``
    is told it waits).

    Raises:
        StudyError: a scheduler that cannot be reached, is not Dask's, or has no worker.

    """
    require_dask()
    from distributed import Client, LocalCluster

    if scheduler is not None:
        probe_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudyError(f"cannot connect to the Dask scheduler at {scheduler} ({exc})"
                             ) from None
        try:
            if not client.scheduler_info().get("workers"):
                if say is not None:
                    say(f"Dask: the scheduler at {scheduler} has no worker yet; waiting up to "
                        f"{worker_wait:g} s for one")
                try:
                    client.wait_for_workers(1, timeout=worker_wait)
                except TimeoutError:
                    raise StudyError(f"the Dask scheduler at {scheduler} has no worker after "
                                     f"{worker_wait:g} s: start some with `dask worker "
                                     f"{scheduler}`") from None
            yield client
        finally:
            client.close()
        return
    import signal
    import threading

    # the worker processes inherit SIGINT ignored (signals are set from the main thread only;
    # from another thread the workers keep their default, as before)
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the port and memory chatter of a local cluster
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0" if dashboard else None,
                                   silence_logs=50)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    client = Client(cluster)
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        with contextlib.suppress(Exception):
            cluster.close()
