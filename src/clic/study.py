"""Studies: parameter sweeps and Monte Carlo over scenarios, run on Dask.

A study is a base scenario and controller, fixed settings, axes (grid values and random
distributions drawn with the study's seed) and the metrics to keep (docs/design.md section 8).
:func:`expand` turns it into runs, each a dict of fully resolved settings with a stable id (a
hash of those settings), deterministic from them alone. :func:`run_study` submits the runs
that the output table does not hold yet to a Dask client (a ``LocalCluster`` of worker
processes by default, or an existing scheduler), at most a few per worker in flight, and
appends one row per finished run (settings, metrics, wall time, status, error) to
``runs.csv`` as the results arrive:

* the table is CSV (readable with pandas or the csv module, no extra dependency such as
  pyarrow, append-only). Each row is written with one ``write`` of a complete line, flushed and
  fsync'ed, so an interruption leaves at most a truncated last line, which :func:`read_rows`
  drops (and the resume re-runs);
* re-running the same study skips the ids already in the table; a run that raises (a
  divergence, a posture outside the workspace) is a row with status ``failed`` and its error;
  a worker that dies is survived (Dask reschedules its tasks on the others);
* the client holds only the runs in flight: memory does not grow with the study.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from .errors import ClicError, InvalidGainError, OptionalDependencyError
from .files import check_output_dir, write_text

__all__ = ["GAINS", "REALISM", "Study", "expand", "load_study", "read_rows", "run_one",
           "run_study", "summarise"]

#: settings that are controller gains (passed as overrides to clic.scenarios.run)
GAINS = ("k1", "k2", "gamma", "k_p", "eps", "alpha", "tau_d", "rho", "rate", "relearn",
         "te_rule", "encourage", "K", "lam", "gain", "bound", "boundary")
#: settings that are realism (clic.scenarios.with_realism)
REALISM = ("noise", "delay", "command_delay", "torque_limit", "rate_limit", "sensor_seed",
           "coulomb")
#: the other settings a run understands
RUN_SETTINGS = ("scenario", "controller", "rate_hz", "duration", "theta0_spread", "theta0_seed",
                "backend")
#: columns every row has besides the settings and the metrics
STATUS_COLUMNS = ("id", "status", "error", "wall_s")
#: a run keeps one tick in LOG_EVERY (its metrics use every tick): a worker's memory per run
LOG_EVERY = 100
#: runs in flight per worker (enough to keep each busy, few enough to bound memory)
IN_FLIGHT_PER_WORKER = 2


@dataclass(frozen=True)
class Study:
    """A study's definition (see the module docstring and :func:`load_study`).

    Attributes:
        name: a name for the output; fixed: settings shared by every run (``scenario``,
            ``controller``, ``duration``, ``rate_hz``, gains, realism, ...).
        grid: axis -> list of values, or {"range": [a, b]} for the integers a..b-1 (the runs
            take every combination).
        random: axis -> {"uniform": [lo, hi]} or {"loguniform": [lo, hi]} or
            {"choice": [...]}, ``samples`` draws with ``seed`` (each draw is combined with
            every grid point).
        samples: how many random draws; seed: their seed.
        metrics: the metrics of ``Result.params["metrics"]`` to keep (plus ``T_e``).

    """

    name: str
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    random: dict[str, dict[str, list[Any]]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    metrics: tuple[str, ...] = ("e_max_last2s", "e_rms_transient", "u_peak", "theta_rel_error")

    def __post_init__(self) -> None:
        known = set(GAINS) | set(REALISM) | set(RUN_SETTINGS)
        for name in [*self.fixed, *self.grid, *self.random]:
            if name not in known:
                raise InvalidGainError(f"study {self.name!r}: unknown setting {name!r}; the "
                                       f"settings are {', '.join(sorted(known))}")
        for name, values in list(self.grid.items()):
            if isinstance(values, dict) and list(values) == ["range"]:  # {range = [a, b]}
                values = list(range(*(int(v) for v in values["range"])))
                self.grid[name] = values
            if not isinstance(values, list) or not values:
                raise InvalidGainError(f"study {self.name!r}: grid axis {name!r} needs a "
                                       "non-empty list of values")
        for name, law in self.random.items():
            if not (isinstance(law, dict) and len(law) == 1
                    and next(iter(law)) in ("uniform", "loguniform", "choice")):
                raise InvalidGainError(f"study {self.name!r}: random axis {name!r} must be "
                                       "{uniform = [lo, hi]}, {loguniform = [lo, hi]} or "
                                       "{choice = [...]}")
        if self.random and self.samples < 1:
            raise InvalidGainError(f"study {self.name!r}: random axes need samples >= 1")
        if "scenario" not in self.fixed and "scenario" not in self.grid:
            raise InvalidGainError(f"study {self.name!r}: give a scenario (fixed or an axis)")

    @property
    def axes(self) -> list[str]:
        """The names of the varied settings, grid first."""
        return [*self.grid, *self.random]


def load_study(path: str | os.PathLike[str]) -> Study:
    """Read a study from a TOML file (``[study]``, ``[fixed]``, ``[grid]``, ``[random]``).

    Raises:
        InvalidGainError: for a malformed file or an unknown setting (the message names it).

    """
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InvalidGainError(f"{path}: cannot read the study ({exc})") from None
    head = data.get("study", {})
    unknown = sorted(set(data) - {"study", "fixed", "grid", "random"})
    if unknown:
        raise InvalidGainError(f"{path}: unknown sections {unknown}; use [study], [fixed], "
                               "[grid], [random]")
    return Study(name=str(head.get("name", Path(path).stem)), fixed=dict(data.get("fixed", {})),
                 grid=dict(data.get("grid", {})), random=dict(data.get("random", {})),
                 samples=int(head.get("samples", 0)), seed=int(head.get("seed", 0)),
                 metrics=tuple(head.get("metrics", Study.__dataclass_fields__["metrics"].default)))


def run_id(settings: dict[str, Any]) -> str:
    """A stable id of fully resolved settings (16 hex digits of a SHA-256 of their JSON)."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _draw(law: dict[str, list[Any]], rng: np.random.Generator) -> Any:
    kind, args = next(iter(law.items()))
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    lo, hi = float(args[0]), float(args[1])
    if kind == "uniform":
        return float(rng.uniform(lo, hi))
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def expand(study: Study) -> Iterator[dict[str, Any]]:
    """Every run's resolved settings (with ``id``), in a deterministic order, lazily."""
    rng = np.random.default_rng(study.seed)
    draws = [{name: _draw(law, rng) for name, law in study.random.items()}
             for _ in range(study.samples)] if study.random else [{}]
    names = list(study.grid)
    for combo in itertools.product(*(study.grid[n] for n in names)):
        for draw in draws:
            settings = {**study.fixed, **dict(zip(names, combo, strict=True)), **draw}
            yield {"id": run_id(settings), **settings}


def run_one(settings: dict[str, Any], metrics: tuple[str, ...]) -> dict[str, Any]:
    """Run one study run and return its row (settings, metrics, status, error, wall time).

    A failing simulation does not raise: its error is the row's ``error``.
    """
    from .scenarios import get, run, with_realism

    row: dict[str, Any] = dict(settings)
    start = time.perf_counter()
    try:
        sc = get(str(settings["scenario"]))
        real = {("seed" if k == "sensor_seed" else k): v for k, v in settings.items()
                if k in REALISM and v is not None}
        if real:
            sc = with_realism(sc, **real)
        spread = settings.get("theta0_spread")
        if spread is not None:
            truth = sc.make_parametrisation(sc.load_robot()).theta_true
            u = np.random.default_rng(int(settings.get("theta0_seed", 0))).uniform(
                -1.0, 1.0, truth.size)
            sc = replace(sc, theta_hat0=truth * (1.0 + float(spread) * u))
        gains = {k: (None if v == "none" else v) for k, v in settings.items() if k in GAINS}
        result = run(sc, str(settings.get("controller", "clic")),
                     float(settings.get("rate_hz", 1000.0)), duration=settings.get("duration"),
                     backend=str(settings.get("backend", "auto")), log_every=LOG_EVERY, **gains)
        m = result.params["metrics"]
        row.update({k: m.get(k) for k in metrics}, T_e=result.params.get("T_e"), status="ok",
                   error="")
    except (ClicError, TypeError, ValueError) as exc:  # a gain a controller does not take too
        row.update({k: None for k in metrics}, T_e=None, status="failed",
                   error=f"{type(exc).__name__}: {str(exc).split('. Likely cause')[0]}")
    row["wall_s"] = time.perf_counter() - start
    return row


def columns(study: Study) -> list[str]:
    """The table's columns: id, the settings, the metrics, T_e, status, error, wall time."""
    settings = [k for k in [*study.fixed, *study.axes] if k != "id"]
    return ["id", *dict.fromkeys(settings), *study.metrics, "T_e", "status", "error", "wall_s"]


def read_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a study table (a truncated last line is dropped)."""
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):  # interrupted mid-line: that run is re-run
        text = text[:text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


class _Table:
    """The CSV table, appended row by row (one write, flush, fsync each)."""

    def __init__(self, path: Path, cols: list[str]) -> None:
        self.path, self.cols = path, cols
        rows = read_rows(path)
        if rows and list(rows[0]) != cols:
            raise InvalidGainError(f"{path} holds another study's table (its columns differ); "
                                   "use another --out folder")
        self.done = {r["id"] for r in rows}
        if not rows:  # a fresh table (or only a truncated header): written atomically
            write_text(path, self._line(dict(zip(cols, cols, strict=True))))
        else:  # drop a truncated last line by rewriting the complete ones
            buf = io.StringIO()
            w = csv.DictWriter(buf, cols, lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
            if buf.getvalue() != path.read_text():
                write_text(path, buf.getvalue())
        self.fh = open(path, "a", buffering=1)  # noqa: SIM115 (closed by close())

    def _line(self, row: dict[str, Any]) -> str:
        buf = io.StringIO()
        csv.DictWriter(buf, self.cols, lineterminator="\n", extrasaction="ignore").writerow(
            {k: ("" if row.get(k) is None else row.get(k)) for k in self.cols})
        return buf.getvalue()

    def append(self, row: dict[str, Any]) -> None:
        self.fh.write(self._line(row))
        self.fh.flush()
        os.fsync(self.fh.fileno())
        self.done.add(str(row["id"]))

    def close(self) -> None:
        self.fh.close()


@contextlib.contextmanager
def dask_client(workers: int, scheduler: str | None, dashboard: bool = False) -> Iterator[Any]:
    """A Dask client to ``scheduler``, or to a LocalCluster of ``workers`` processes.

    The local cluster's workers are single-threaded processes (clic's runs hold the GIL in
    Python between chunks), its dashboard on a free port of 127.0.0.1 if ``dashboard`` (it
    needs bokeh); it is shut down on exit.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise OptionalDependencyError("studies need Dask: pip install -e \".[study]\" "
                                      "(dask[distributed])") from None
    if scheduler is not None:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1",
                           dashboard_address="127.0.0.1:0" if dashboard else None,
                           silence_logs=40)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@dataclass
class Progress:
    """What a study has done so far (for the progress bar)."""

    total: int
    done: int = 0
    failed: int = 0
    skipped: int = 0


def run_study(study: Study, out: str | os.PathLike[str], *, workers: int = 2,
              scheduler: str | None = None, client: Any = None,
              progress: Callable[[Progress], None] | None = None,
              on_client: Callable[[Any], None] | None = None) -> Path:
    """Run the runs of ``study`` that ``out/runs.csv`` does not hold yet; return the table.

    ``workers = 0`` runs them in this process, one after the other (the reference the Dask
    runs are compared with); otherwise a Dask ``client`` (given, or made by
    :func:`dask_client` from ``workers`` / ``scheduler``; ``on_client`` sees it first, e.g.
    to print its dashboard). Ctrl-C cancels the runs in flight and raises KeyboardInterrupt;
    the rows written so far stay.
    """
    folder = check_output_dir(out)
    table = _Table(folder / "runs.csv", columns(study))
    state = Progress(total=0)
    todo = []
    for settings in expand(study):
        state.total += 1
        if settings["id"] in table.done:
            state.skipped += 1
        else:
            todo.append(settings)

    def record(row: dict[str, Any]) -> None:
        table.append(row)
        state.done += 1
        state.failed += row["status"] != "ok"
        if progress is not None:
            progress(state)

    try:
        if progress is not None:
            progress(state)
        if workers == 0 and client is None and scheduler is None:
            for settings in todo:
                record(run_one(settings, study.metrics))
        elif client is not None:
            _submit_all(client, todo, study.metrics, record)
        else:
            with dask_client(workers, scheduler, dashboard=on_client is not None) as c:
                if on_client is not None:
                    on_client(c)
                _submit_all(c, todo, study.metrics, record)
    finally:
        table.close()
    return table.path


def _submit_all(client: Any, todo: list[dict[str, Any]], metrics: tuple[str, ...],
                record: Callable[[dict[str, Any]], None]) -> None:
    """Submit ``todo`` with a bounded number in flight; record rows as they complete."""
    from distributed import as_completed

    n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    limit = IN_FLIGHT_PER_WORKER * n_workers
    pending = iter(todo)
    first = [client.submit(run_one, s, metrics, key=f"clic-run-{s['id']}", pure=False)
             for s in itertools.islice(pending, limit)]
    done = as_completed(first)
    try:
        for future in done:
            record(future.result())
            future.release()
            nxt = next(pending, None)
            if nxt is not None:
                done.add(client.submit(run_one, nxt, metrics, key=f"clic-run-{nxt['id']}",
                                       pure=False))
    except BaseException:
        client.cancel(list(done.futures))
        raise


def summarise(study: Study, rows: list[dict[str, str]]) -> str:
    """Per axis value: runs, success rate, and the median of each metric (Markdown)."""
    lines = [f"# Study {study.name}: {len(rows)} runs", ""]
    ok = [r for r in rows if r["status"] == "ok"]
    lines.append(f"{len(ok)} succeeded, {len(rows) - len(ok)} failed.")
    lines.append("")
    for axis in study.axes:
        values = list(dict.fromkeys(r.get(axis, "") for r in rows))
        if len(values) > 12:  # a continuous random axis: by quartile bins
            continue
        lines += [f"## {axis}", "", "| value | runs | success | "
                  + " | ".join(f"median {m}" for m in study.metrics) + " |",
                  "|---|---|---|" + "---|" * len(study.metrics)]
        for v in values:
            sub = [r for r in rows if r.get(axis, "") == v]
            good = [r for r in sub if r["status"] == "ok"]
            meds = []
            for m in study.metrics:
                xs = [float(r[m]) for r in good if r.get(m) not in ("", None)]
                meds.append(f"{np.median(xs):.4g}" if xs else "-")
            lines.append(f"| {v} | {len(sub)} | {len(good) / len(sub):.0%} | "
                         + " | ".join(meds) + " |")
        lines.append("")
    return "\n".join(lines)


def throughput(n_runs: int = 200, duration: float = 2.0, worker_counts: tuple[int, ...] = (1, 2)
               ) -> dict[str, Any]:
    """Runs per second of an ``n_runs`` study of ``duration``-second Case 1 runs, per worker count.

    Each count gets a fresh LocalCluster (started before the clock starts) and a fresh table.
    The Dask overhead per run is (workers x elapsed - the runs' own time) / runs: what the
    scheduler, the transfers and the table cost beside the simulations, as a fraction of a
    run's own mean time.
    """
    import tempfile

    # distinct gamma values make distinct ids (nothing is skipped); the runs cost the same
    study = Study(name="throughput", fixed={"scenario": "paper1", "controller": "clic",
                                             "duration": duration},
                  grid={"gamma": [2.0 + 1e-9 * k for k in range(n_runs)]},
                  metrics=("e_max_last2s",))
    out: dict[str, Any] = {"runs": n_runs, "duration_s": duration}
    for workers in worker_counts:
        with tempfile.TemporaryDirectory() as tmp, dask_client(workers, None) as client:
            client.submit(run_one, {"scenario": "paper1", "duration": 0.01}, ()).result()
            client.run(lambda: run_one({"scenario": "paper1", "duration": 0.01}, ()))  # warm
            start = time.perf_counter()
            table = run_study(study, tmp, client=client)
            elapsed = time.perf_counter() - start
            own = sum(float(r["wall_s"]) for r in read_rows(table))
        out[f"workers_{workers}"] = {
            "elapsed_s": elapsed, "runs_per_s": n_runs / elapsed,
            "run_mean_s": own / n_runs,
            "overhead_per_run": (workers * elapsed - own) / own}
    first, last = worker_counts[0], worker_counts[-1]
    out["speedup"] = out[f"workers_{last}"]["runs_per_s"] / out[f"workers_{first}"]["runs_per_s"]
    return out


def client_memory(n_runs: int = 1000, every: int = 100, workers: int = 2) -> list[tuple[int, float]]:
    """[(runs done, MiB)]: the client process's resident memory during a study.

    The study has ``n_runs`` very short runs (0.01 s of Case 1); the curve is flat if nothing
    accumulates per run.
    """
    import tempfile

    import psutil  # a dependency of distributed

    me = psutil.Process()
    samples: list[tuple[int, float]] = []
    study = Study(name="memory", fixed={"scenario": "paper1", "controller": "clic",
                                         "duration": 0.01},
                  grid={"gamma": [2.0 + 1e-9 * k for k in range(n_runs)]},
                  metrics=("e_max_last2s",))

    def sample(state: Progress) -> None:
        if state.done % every == 0:
            samples.append((state.done, me.memory_info().rss / 2**20))

    with tempfile.TemporaryDirectory() as tmp:
        run_study(study, tmp, workers=workers, progress=sample)
    return samples
