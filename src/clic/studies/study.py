"""Studies: parameter sweeps and Monte Carlo over scenarios, run on Dask.

A study is a base scenario and controller, fixed settings, axes (grid values and random
distributions drawn with the study's seed) and the metrics to keep (docs/design.md section 8).
:func:`expand` turns it into runs, each a dict of fully resolved settings with a stable id (a
hash of those settings), deterministic from them alone. :func:`run_study` gives the runs that
the output table does not hold yet to the batch engine (:mod:`clic.studies.engine`: a local
Dask cluster by default, an existing scheduler, or this process) and appends one row per
finished run (settings, metrics, wall time, status, error) to ``runs.csv`` as the results
arrive:

* the table is CSV (readable with pandas or the csv module, no extra dependency such as
  pyarrow, append-only). Each row is written with one ``write`` of a complete line, flushed and
  fsync'ed, so an interruption leaves at most a truncated last line, which :func:`read_rows`
  drops (and the resume re-runs);
* re-running the same study skips the ids already in the table; a run that raises (a
  divergence, a posture outside the workspace) is a row with status ``failed`` and its error;
  a worker that dies is survived (Dask reschedules its tasks on the others);
* the runs are generated lazily and only those in flight are held: memory does not grow with
  the study.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import io
import json
import math
import os
import re
import socket
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from ..errors import (
    ClicError,
    ClicWarning,
    InvalidGainError,
    SimulationError,
    StudyError,
    UnknownNameError,
)
from ..sim.controllers import CONTROLLERS
from ..sim.metrics import METRICS
from ..util.arguments import number
from ..util.files import check_output_dir, read_regular, write_text
from ..world.realism import REALISM
from .engine import Engine

__all__ = ["GAINS", "MAX_RUNS", "Study", "StudyLock", "StudyWarning", "TableScan",
           "count_runs", "expand", "load_study", "read_rows", "run_one", "run_study",
           "scan_table", "summarise"]


#: settings that are controller gains (passed as overrides to clic.sim.run.run): every gain of
#: every controller of clic.sim.controllers.CONTROLLERS; the realism settings are
#: clic.world.realism.REALISM
GAINS = tuple(dict.fromkeys(g for spec in CONTROLLERS.values() for g in spec.gains))
#: the other settings a run understands
RUN_SETTINGS = ("scenario", "controller", "rate_hz", "duration", "theta0_spread", "theta0_seed",
                "backend")
#: the keys of a study file's [study] section
STUDY_KEYS = ("name", "metrics", "samples", "seed")
#: columns every row has besides the settings and the metrics
STATUS_COLUMNS = ("id", "status", "error", "wall_s")
#: a run keeps one tick in LOG_EVERY (its metrics use every tick): a worker's memory per run
LOG_EVERY = 100
#: the most runs a study may have (the table of resumed ids is held in memory)
MAX_RUNS = 10_000_000
#: [bytes] the largest study file read
MAX_STUDY_BYTES = 1 << 20
#: the lock file of an output folder (held by the study writing into it)
LOCK_NAME = ".clic-study.lock"
_ID = re.compile(r"[0-9a-f]{16}")


class StudyWarning(ClicWarning):
    """Something a study dropped or skipped (a damaged table row, ...), said once per item."""


def _ints(name: str, values: object) -> list[int]:
    if not isinstance(values, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in values):
        raise InvalidGainError(f"{name} must be a list of whole numbers, got {values!r}")
    return values


def _range(study: str, name: str, spec: object) -> range:
    """{range = [a, b]} or [a, b, step]: the integers a, a + step, ... before b (lazily)."""
    args = _ints(f"study {study!r}: grid axis {name!r} range", spec)
    if len(args) not in (2, 3) or (len(args) == 3 and args[2] == 0):
        raise InvalidGainError(f"study {study!r}: grid axis {name!r} range must be [a, b] or "
                               f"[a, b, step] with step != 0, got {spec!r}")
    values = range(*args)
    if not values:
        raise InvalidGainError(f"study {study!r}: grid axis {name!r} range {spec!r} is empty")
    return values


def _law(study: str, name: str, law: object) -> dict[str, list[Any]]:
    """A random axis' law, checked: uniform / loguniform [lo, hi], or choice [values]."""
    where = f"study {study!r}: random axis {name!r}"
    if not (isinstance(law, dict) and len(law) == 1
            and next(iter(law)) in ("uniform", "loguniform", "choice")):
        raise InvalidGainError(f"{where} must be {{uniform = [lo, hi]}}, {{loguniform = [lo, hi]}}"
                               " or {choice = [...]}")
    kind, args = next(iter(law.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise InvalidGainError(f"{where}: choice needs a non-empty list of values")
        return law
    def finite(v: object) -> bool:
        try:
            return math.isfinite(number("a bound", v))
        except InvalidGainError:  # not a number, or an int beyond double precision
            return False

    ok = isinstance(args, list) and len(args) == 2 and all(map(finite, args)) and args[0] < args[1]
    if not ok:
        raise InvalidGainError(f"{where}: {kind} needs [lo, hi], two finite numbers with lo < hi, "
                               f"got {args!r}")
    if kind == "loguniform" and args[0] <= 0:
        raise InvalidGainError(f"{where}: loguniform needs 0 < lo < hi, got {args!r}")
    return law


@dataclass(frozen=True)
class Study:
    """A study's definition (see the module docstring and :func:`load_study`).

    Attributes:
        name: a name for the output; fixed: settings shared by every run (``scenario``,
            ``controller``, ``duration``, ``rate_hz``, gains, realism, ...).
        grid: axis -> list of values, or {"range": [a, b]} / {"range": [a, b, step]} for the
            integers a, a + step, ... before b (the runs take every combination).
        random: axis -> {"uniform": [lo, hi]} or {"loguniform": [lo, hi]} or
            {"choice": [...]}, ``samples`` draws with ``seed`` (each draw is combined with
            every grid point).
        samples: how many random draws; seed: their seed.
        metrics: the metrics of ``Result.params["metrics"]`` to keep (plus ``T_e``).

    Raises:
        UnknownNameError: for an unknown setting or metric.
        InvalidGainError: for a malformed axis, a study of more than MAX_RUNS runs (counted,
            not expanded), ...

    """

    name: str
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, Any] = field(default_factory=dict)
    random: dict[str, dict[str, list[Any]]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    metrics: tuple[str, ...] = ("e_max_last2s", "e_rms_transient", "u_peak", "theta_rel_error")

    def __post_init__(self) -> None:
        for what in ("fixed", "grid", "random"):
            if not isinstance(getattr(self, what), dict):
                raise InvalidGainError(f"study {self.name!r}: {what} must be a table of settings")
        known = set(GAINS) | set(REALISM) | set(RUN_SETTINGS)
        for name in [*self.fixed, *self.grid, *self.random]:
            if name not in known:
                raise UnknownNameError(f"study {self.name!r}: unknown setting {name!r}; the "
                                       f"settings are {', '.join(sorted(known))}")
        grid = dict(self.grid)
        for name, values in grid.items():
            if isinstance(values, dict) and list(values) == ["range"]:
                grid[name] = _range(self.name, name, values["range"])
            elif not isinstance(values, (list, range)) or not values:
                raise InvalidGainError(f"study {self.name!r}: grid axis {name!r} needs a "
                                       "non-empty list of values (or {range = [a, b]})")
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "random", {name: _law(self.name, name, law)
                                            for name, law in self.random.items()})
        for key in ("samples", "seed"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise InvalidGainError(f"study {self.name!r}: {key} must be a whole number >= 0, "
                                       f"got {value!r}")
        if self.random and self.samples < 1:
            raise InvalidGainError(f"study {self.name!r}: random axes need samples >= 1")
        if not isinstance(self.metrics, (list, tuple)) or not all(isinstance(m, str)
                                                                   for m in self.metrics):
            raise InvalidGainError(f"study {self.name!r}: metrics must be a list of names, got "
                                   f"{self.metrics!r} (write metrics = [\"u_peak\"])")
        unknown = [m for m in self.metrics if m not in METRICS]
        if unknown:
            raise UnknownNameError(f"study {self.name!r}: unknown metrics {unknown}; the metrics "
                                   f"are {', '.join(METRICS)}")
        object.__setattr__(self, "metrics", tuple(dict.fromkeys(m for m in self.metrics
                                                                 if m != "T_e")))
        if "scenario" not in self.fixed and "scenario" not in self.grid:
            raise InvalidGainError(f"study {self.name!r}: give a scenario (fixed or an axis)")
        if any("theta0_seed" in part for part in (self.fixed, self.grid, self.random)) and not \
                any("theta0_spread" in part for part in (self.fixed, self.grid, self.random)):
            raise InvalidGainError(f"study {self.name!r}: theta0_seed draws theta_hat(0) within "
                                   "theta0_spread, which is not given: add theta0_spread")
        total = count_runs(self)
        if total > MAX_RUNS:
            raise InvalidGainError(f"study {self.name!r} has {total:.4g} runs, more than the "
                                   f"{MAX_RUNS} a study may have: split it or draw fewer samples")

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
        raw = read_regular(path, "study file", MAX_STUDY_BYTES, InvalidGainError)
    except InvalidGainError as exc:
        raise InvalidGainError(f"cannot read the study: {exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InvalidGainError(f"cannot read the study {path}: it is not UTF-8 text ({exc})"
                               ) from None
    except tomllib.TOMLDecodeError as exc:
        raise InvalidGainError(f"cannot read the study {path}: {exc}") from None
    unknown = sorted(set(data) - {"study", "fixed", "grid", "random"})
    if unknown:
        raise UnknownNameError(f"{path}: unknown sections {unknown}; use [study], [fixed], "
                               "[grid], [random]")
    head = data.get("study", {})
    if not isinstance(head, dict):
        raise InvalidGainError(f"{path}: [study] must be a table")
    extra = sorted(set(head) - set(STUDY_KEYS))
    if extra:
        raise UnknownNameError(f"{path}: unknown keys {extra} in [study]; its keys are "
                               f"{', '.join(STUDY_KEYS)}")
    return Study(name=str(head.get("name", Path(path).stem)), fixed=data.get("fixed", {}),
                 grid=data.get("grid", {}), random=data.get("random", {}),
                 samples=head.get("samples", 0), seed=head.get("seed", 0),
                 metrics=head.get("metrics", Study.__dataclass_fields__["metrics"].default))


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


def _length(values: list[Any] | range) -> int:
    """Values on a grid axis (a range's length computed, however large)."""
    if isinstance(values, range):  # len() fails beyond sys.maxsize
        span = values.stop - values.start
        return max(0, (span + values.step - (1 if values.step > 0 else -1)) // values.step)
    return len(values)


def count_runs(study: Study) -> int:
    """How many runs ``study`` has, without expanding it."""
    return math.prod(_length(v) for v in study.grid.values()) * (study.samples if study.random
                                                                else 1)


def _draws(study: Study) -> Iterator[dict[str, Any]]:
    """The random draws in order, generated anew on each call (nothing is kept)."""
    if not study.random:
        yield {}
        return
    rng = np.random.default_rng(study.seed)
    for _ in range(study.samples):
        yield {name: _draw(law, rng) for name, law in study.random.items()}


def expand(study: Study) -> Iterator[dict[str, Any]]:
    """Every run's resolved settings (with ``id``), in a deterministic order, lazily.

    The grid is walked as a product of its axes (a ``range`` axis is never listed) and the
    random draws are generated again for each grid point from the study's seed, so memory does
    not grow with the study.
    """
    names = list(study.grid)
    axes = [study.grid[n] for n in names]
    sizes = [_length(a) for a in axes]
    for index in range(math.prod(sizes)):  # itertools.product's order, the last axis fastest
        combo = []
        for axis, size in zip(reversed(axes), reversed(sizes), strict=True):
            index, digit = divmod(index, size)
            combo.append(axis[digit])  # a range is indexed, never listed
        for draw in _draws(study):
            settings = {**study.fixed, **dict(zip(names, reversed(combo), strict=True)), **draw}
            yield {"id": run_id(settings), **settings}


def run_one(settings: dict[str, Any], metrics: tuple[str, ...]) -> dict[str, Any]:
    """Run one study run and return its row (settings, metrics, status, error, wall time).

    A failing simulation does not raise: its error is the row's ``error`` (a divergence without
    its diagnosis, which :class:`~clic.errors.SimulationError` keeps apart). A run whose metrics
    are not finite is a failure too (a table row never holds NaN for "ok").
    """
    from ..scenarios import get
    from ..sim.run import run
    from ..sim.scenario import with_realism

    row: dict[str, Any] = dict(settings)
    start = time.perf_counter()
    try:
        sc = get(settings["scenario"])
        real = {k: v for k, v in settings.items() if k in REALISM and v is not None}
        if real:
            sc = with_realism(sc, **real)
        spread = settings.get("theta0_spread")
        if spread is not None:
            from ..util.arguments import positive, whole

            truth = sc.make_parametrisation(sc.load_robot()).theta_true
            u = np.random.default_rng(whole("theta0_seed", settings.get("theta0_seed", 0))
                                      ).uniform(-1.0, 1.0, truth.size)
            sc = replace(sc, theta_hat0=truth * (1.0 + positive("theta0_spread", spread,
                                                                allow_zero=True) * u))
        gains = {k: (None if v == "none" else v) for k, v in settings.items() if k in GAINS}
        result = run(sc, str(settings.get("controller", "clic")),
                     settings.get("rate_hz", 1000.0), duration=settings.get("duration"),
                     backend=str(settings.get("backend", "auto")), log_every=LOG_EVERY, **gains)
        m = result.params["metrics"]
        bad = [k for k in metrics if m.get(k) is not None and not math.isfinite(m[k])]
        if bad:
            raise SimulationError(f"the metrics {bad} are not finite")
        row.update({k: m.get(k) for k in metrics}, T_e=result.params.get("T_e"), status="ok",
                   error="")
    except (ClicError, TypeError, ValueError) as exc:
        text = exc.describe(hint=False) if isinstance(exc, SimulationError) else str(exc)
        row.update({k: None for k in metrics}, T_e=None, status="failed",
                   error=" ".join(f"{type(exc).__name__}: {text}".split()))  # one line
    row["wall_s"] = time.perf_counter() - start
    return row


def columns(study: Study) -> list[str]:
    """The table's columns: id, the settings, the metrics, T_e, status, error, wall time."""
    return ["id", *dict.fromkeys([*study.fixed, *study.axes]), *study.metrics, "T_e", "status",
            "error", "wall_s"]


@dataclass
class TableScan:
    """What :func:`scan_table` found in a study table.

    Attributes:
        rows: the usable rows, in file order (one per id; empty unless asked for).
        ids: the ids of the usable rows.
        spans: (start, end) byte offsets of each usable row's line in the file.
        dropped: (line number, reason, raw bytes) of every line that was not usable.
        header: the header's columns (None: no complete header).

    """

    rows: list[dict[str, str]] = field(default_factory=list)
    ids: set[str] = field(default_factory=set)
    spans: list[tuple[int, int]] = field(default_factory=list)
    dropped: list[tuple[int, str, bytes]] = field(default_factory=list)
    header: list[str] | None = None


def _row_problem(row: dict[str, str], metrics: Iterable[str]) -> str | None:
    """Why a row of the right width cannot be used, or None."""
    if not _ID.fullmatch(row["id"]):
        return f"its id {row['id'][:40]!r} is not a run id (16 hex digits)"
    if row["status"] not in ("ok", "failed"):
        return f"its status {row['status'][:40]!r} is neither ok nor failed"
    if row["status"] == "ok":
        for m in [*metrics, "T_e", "wall_s"]:
            value = row.get(m, "")
            if value == "":
                continue
            try:
                if not math.isfinite(float(value)):
                    return f"it is 'ok' with {m} = {value}"
            except ValueError:
                return f"it is 'ok' with {m} = {value[:40]!r}, not a number"
    return None


def scan_table(path: str | os.PathLike[str], cols: list[str] | None = None,
               metrics: Iterable[str] = (), keep_rows: bool = True) -> TableScan:
    """Read a study table line by line, keeping what is usable and saying what is not.

    Each row is one line (clic writes no newline inside a field). A line is dropped when it is
    not complete (no newline: an interrupted write), is not valid UTF-8, does not parse as
    one CSV record of the header's width (a garbage line, an unterminated quote, too many or
    too few fields), has an id that is not 16 hex digits or a status that is neither ok nor
    failed, is "ok" with a metric that is not a finite number, or repeats an id already seen.
    ``keep_rows``: also return the rows as dicts (a resume needs only their ids).

    Raises:
        StudyError: if the table is a folder or another non-file, its header is not ``cols``
            (another study's table), or it has no ``id`` and ``status`` columns.

    """
    path = Path(path)
    scan = TableScan()
    if not path.exists():
        return scan
    data = read_regular(path, "study table", 1 << 40, StudyError)
    seen: dict[str, int] = {}
    width = 0
    at, line_no = 0, 0
    while at < len(data):
        end = data.find(b"\n", at)
        complete = end >= 0
        end = end if complete else len(data)
        raw, start, at = data[at:end], at, end + 1
        line_no += 1
        if scan.header is None:
            if not complete:  # an interrupted first write: no header yet
                break
            scan.header = next(csv.reader([raw.decode("utf-8", errors="replace")]), [])
            width = len(scan.header)
            if cols is not None and scan.header != cols:
                raise StudyError(f"{path} holds another study's table (its columns differ); "
                                 "use another --out folder")
            if not {"id", "status"} <= set(scan.header):
                raise StudyError(f"{path} is not a study table (its header has no id and "
                                 "status columns)")
            continue
        why = None
        try:
            text = raw.decode("utf-8")
            records = list(csv.reader([text], strict=True))
        except UnicodeDecodeError:
            why = "it is not valid UTF-8"
        except csv.Error as exc:
            why = f"it is not a CSV record ({exc})"
        if not complete:
            why = "an interrupted write: no newline at its end"
        elif why is None and (len(records) != 1 or len(records[0]) != width):
            why = f"it has {len(records[0]) if records else 0} fields, the header {width}"
        if why is None:
            row = dict(zip(scan.header, records[0], strict=True))
            why = _row_problem(row, metrics)
            if why is None and row["id"] in seen:
                why = f"it repeats the id {row['id']} of line {seen[row['id']]}"
        if why is not None:
            scan.dropped.append((line_no, why, raw))
            continue
        seen[row["id"]] = line_no
        scan.ids.add(row["id"])
        scan.spans.append((start, end + 1))
        if keep_rows:
            scan.rows.append(row)
    return scan


def read_rows(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The usable rows of a study table (:func:`scan_table`: damaged lines left out)."""
    return scan_table(Path(path)).rows


#: the output folders this process holds locked: folder -> (lock file descriptor, depth)
_HELD: dict[Path, tuple[int, int]] = {}


class StudyLock:
    """An exclusive lock on a study's output folder, held while a study writes into it.

    ``fcntl.flock`` on ``LOCK_NAME`` in the folder, which records who holds it (pid, host,
    since when); the lock dies with its holder, however it ends (a lock file left by a killed
    study is free again). A second study on the same folder is refused at once, naming the
    first. Re-entrant within one process (it keeps processes apart, not the threads of one).
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder).resolve()
        self.path = self.folder / LOCK_NAME

    def __enter__(self) -> StudyLock:
        import fcntl

        held = _HELD.get(self.folder)
        if held is not None:
            _HELD[self.folder] = (held[0], held[1] + 1)
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:  # a folder in its place, a read-only folder
            raise StudyError(f"cannot open the lock file {self.path} ({exc.strerror}); remove "
                             "what is there, or give another --out folder") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            os.close(fd)
            raise StudyError(f"{self.folder} is in use by another study ({holder}): wait for it "
                             "to finish, or give another --out folder") from None
        except OSError as exc:
            os.close(fd)
            raise StudyError(f"cannot lock {self.path} ({exc.strerror})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, since "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
        _HELD[self.folder] = (fd, 1)
        return self

    def __exit__(self, *exc: object) -> None:
        fd, depth = _HELD[self.folder]
        if depth > 1:
            _HELD[self.folder] = (fd, depth - 1)
            return
        del _HELD[self.folder]
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # releases the lock


class _Table:
    """The CSV table, appended row by row (one write, flush, fsync each); opened under the lock.

    On opening, the lines :func:`scan_table` drops are moved to ``runs.rejected.txt`` (with
    the reason) and the table is rewritten with the usable rows only, atomically: nothing is
    lost, and the runs those lines held are run again.
    """

    def __init__(self, path: Path, cols: list[str], metrics: tuple[str, ...],
                 say: Callable[[str], None]) -> None:
        self.path, self.cols = path, cols
        scan = scan_table(path, cols, metrics, keep_rows=False)
        self.done = scan.ids
        if scan.dropped:
            rejected = path.with_name(path.stem + ".rejected.txt")
            with open(rejected, "ab") as fh:
                for line_no, why, raw in scan.dropped:
                    fh.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} {path.name} line "
                             f"{line_no}: {why}\n".encode() + raw + b"\n")
            for line_no, why, _ in scan.dropped:
                say(f"{path} line {line_no} dropped ({why}); its run, if any, is done again "
                    f"(the line is kept in {rejected.name})")
        if scan.header is None or scan.dropped:
            data = path.read_bytes() if scan.spans else b""  # read once, under the lock
            kept = b"".join(data[a:b] for a, b in scan.spans).decode()
            write_text(path, self._line(dict(zip(cols, cols, strict=True))) + kept)
        self.fh = open(path, "a", buffering=1)  # noqa: SIM115 (closed by close())

    def _line(self, row: dict[str, Any]) -> str:
        buf = io.StringIO()
        cells = {k: ("" if row.get(k) is None else " ".join(str(row.get(k)).split()))
                 for k in self.cols}  # one line per row: no newline inside a field
        csv.DictWriter(buf, self.cols, lineterminator="\n", extrasaction="ignore").writerow(cells)
        return buf.getvalue()

    def append(self, row: dict[str, Any]) -> None:
        self.fh.write(self._line(row))
        self.fh.flush()
        os.fsync(self.fh.fileno())
        self.done.add(str(row["id"]))

    def close(self) -> None:
        self.fh.close()


@dataclass
class Progress:
    """What a study has done so far (for the progress bar)."""

    total: int
    done: int = 0
    failed: int = 0
    skipped: int = 0


def _warn(text: str) -> None:
    warnings.warn(text, StudyWarning, stacklevel=3)


def run_study(study: Study, out: str | os.PathLike[str], engine: Engine | None = None, *,
              progress: Callable[[Progress], None] | None = None) -> Path:
    """Run the runs of ``study`` that ``out/runs.csv`` does not hold yet; return the table.

    The output folder is locked for the whole study (:class:`StudyLock`): a second study on it
    is refused. The runs go to ``engine`` (default: a local Dask cluster of two workers;
    ``Engine(workers=0)`` runs them in this process, the reference the Dask runs are compared
    with), generated lazily (:func:`expand`): only those in flight are held. The engine's
    ``say`` gets one line per thing worth telling (a damaged table line dropped, a wait for
    workers; default: a :class:`StudyWarning`). Ctrl-C cancels the runs in flight and raises
    KeyboardInterrupt; the rows written so far stay.

    Raises:
        StudyError: the folder is in use, the table is not a file, the scheduler is unusable.

    """
    engine = engine or Engine()
    if engine.say is None:
        engine = replace(engine, say=_warn)
    say = engine.say
    folder = check_output_dir(out)
    with StudyLock(folder):
        table = _Table(folder / "runs.csv", columns(study), study.metrics, say)
        state = Progress(total=count_runs(study))
        done = table.done

        def todo() -> Iterator[dict[str, Any]]:
            for settings in expand(study):
                if settings["id"] in done:
                    state.skipped += 1
                    if progress is not None and state.skipped % 1000 == 0:
                        progress(state)
                else:
                    yield settings

        def record(row: dict[str, Any]) -> None:
            table.append(row)
            state.done += 1
            state.failed += row["status"] != "ok"
            if progress is not None:
                progress(state)

        try:
            if progress is not None:
                progress(state)
            engine.run(functools.partial(run_one, metrics=study.metrics), todo(), record,
                       key=lambda s: f"clic-run-{s['id']}")
            if progress is not None:
                progress(state)
        finally:
            table.close()
    return table.path


def summarise(study: Study, rows: list[dict[str, str]]) -> str:
    """Per axis value: runs, success rate, and the median of each metric (Markdown).

    Only the rows of this study count (a table may also hold runs of an earlier version of
    it, with the same columns).
    """
    ids = {s["id"] for s in expand(study)} if count_runs(study) <= 1_000_000 else None
    if ids is not None:
        rows = [r for r in rows if r["id"] in ids]
    lines = [f"# Study {study.name}: {len(rows)} runs", ""]
    ok = [r for r in rows if r["status"] == "ok"]
    lines.append(f"{len(ok)} succeeded, {len(rows) - len(ok)} failed.")
    lines.append("")
    if "theta_rel_error" in study.metrics:
        lines += ["theta_rel_error is measured against the plant's parameters in the "
                  "controller's base at the end of each run (a payload or scaled inertias move "
                  "them; armature and Coulomb friction count where the model has their "
                  "columns, and are left out otherwise).", ""]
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
