"""Batch runs behind the paper's Figs 2-8: simulations, ``.npz`` logs, metrics.json, report.md.

Figures are drawn by the viz layer (``scripts/reproduce_paper.py`` calls it); this module only
runs, saves and reports.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from ..model.paper import PAPER_THETA
from ..scenarios.paper import paper_case
from ..sim.run import run
from ..util.files import check_output_dir, remove_stale_temporaries, write_text
from ..util.progress import progress_bar
from .engine import Engine
from .report import evaluate_claims, render_report, run_key

__all__ = ["DEFAULT_RUNS", "FIGURES", "BatchInterrupted", "RunSpec", "default_specs", "run_batch"]

#: (case, controller) of every run behind Figs 2-8, plus the computed-torque ideal
DEFAULT_RUNS: tuple[tuple[int, str], ...] = (
    (1, "clic"), (1, "clic_no_beta"), (1, "adaptive"), (1, "ct"),
    (2, "clic"), (2, "clic_no_beta"), (2, "smc"), (2, "robust"), (2, "ct"),
)
#: figure number -> (case, controller), as in the paper
FIGURES: dict[int, tuple[int, str]] = {
    2: (1, "clic"), 3: (1, "clic_no_beta"), 4: (1, "adaptive"),
    5: (2, "clic"), 6: (2, "clic_no_beta"), 7: (2, "smc"), 8: (2, "robust"),
}

RunSpec = tuple[int, str, int]  # case, controller, rate [Hz]; controller "clic_exact0" is CLIC
#                                  started from the true parameters (theta_hat(0) = theta)
#: runs added by default to show what the paper's claim (1) needs (see the report's notes)
VARIANTS: tuple[tuple[int, str], ...] = ((1, "clic_exact0"), (2, "clic_exact0"))

METRICS_SCHEMA = {
    "schema": "clic.reproduce_paper/2",
    "complete": "true once every planned run is done and report.md is written; false while "
                "the batch runs and after an interruption (then 'missing' lists what is not done)",
    "runs": "run key 'case{N}_{controller}_{rate}' -> metrics (see clic.sim.metrics) + wall_time_s "
            "+ file (the .npz) + params",
    "claims": "list of {claim, criterion, rate_hz, measured, holds} (empty until complete)",
}
#: files of a batch in its output folder besides the .npz (replaced by every batch)
BATCH_FILES = ("metrics.json", "report.md", *(f"fig{n}.png" for n in FIGURES))


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) stopped a batch; the finished runs are kept and listed.

    Attributes:
        done: runs finished.
        total: runs planned.

    """

    def __init__(self, done: int, total: int, out: Path) -> None:
        super().__init__(f"interrupted: {done} of {total} runs finished and kept in {out}; "
                         "metrics.json says complete: false")
        self.done, self.total = done, total


def default_specs(rates: Iterable[int], cases: Iterable[int] | None = None,
                  controllers: Iterable[str] | None = None) -> list[RunSpec]:
    """Runs to do: the paper's set, filtered by case and controller (adaptive: Case 1 only)."""
    cases = set(cases) if cases else {1, 2}
    if controllers:
        pairs = [(c, n) for c in sorted(cases) for n in controllers
                 if not (n == "adaptive" and c == 2)]
    else:
        pairs = [(c, n) for c, n in (*DEFAULT_RUNS, *VARIANTS) if c in cases]
    return [(c, n, int(r)) for r in rates for c, n in pairs]


def _one(spec: RunSpec, out: str, duration: float | None, show: bool, batch: str,
         log_every: int = 1, backend: str = "auto") -> tuple[str, dict[str, Any]]:
    case, ctrl, rate = spec
    key = run_key(case, ctrl, rate)
    scenario = paper_case(case)
    if ctrl == "clic_exact0":
        scenario.theta_hat0 = PAPER_THETA.copy()
    with progress_bar(f"  {key:<24}", enabled=show) as progress:
        result = run(scenario, ctrl.removesuffix("_exact0"), rate, duration=duration,
                     progress=progress, log_every=log_every, backend=backend)
    result.params["variant"] = "theta_hat(0) = theta" if ctrl == "clic_exact0" else None
    result.params["batch"] = batch
    path = result.save(Path(out) / f"{key}.npz")
    metrics = result.metrics()
    metrics.update(wall_time_s=result.params["wall_time_s"], file=path.name, params=result.params)
    return key, metrics


def _run_task(task: tuple) -> tuple[str, dict[str, Any]]:
    return _one(*task)


class _BatchFile:
    """metrics.json of the batch, rewritten atomically after every finished run."""

    def __init__(self, out: Path, keys: list[str], duration: float | None) -> None:
        self.path = out / "metrics.json"
        self.keys, self.duration = keys, duration
        self.batch = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
        self.started = time.strftime("%Y-%m-%d %H:%M:%S")
        self.runs: dict[str, dict[str, Any]] = {}
        self.write(complete=False, claims=[])

    def write(self, complete: bool, claims: list[dict[str, Any]]) -> None:
        missing = [k for k in self.keys if k not in self.runs]
        write_text(self.path, json.dumps(
            {**METRICS_SCHEMA, "complete": complete, "batch": self.batch, "started": self.started,
             "duration": self.duration, "planned": self.keys, "missing": missing,
             "runs": self.runs, "claims": claims}, indent=2))


def run_batch(specs: list[RunSpec], out: str | os.PathLike[str], duration: float | None = None,
              engine: Engine | None = None, log: Callable[[str], None] = print,
              log_every: int = 1, backend: str = "auto") -> dict[str, dict[str, Any]]:
    """Run ``specs``, write one ``.npz`` each, ``metrics.json`` and ``report.md`` in ``out``.

    The runs go to ``engine`` (:class:`~clic.studies.engine.Engine`; default: a local Dask
    cluster of two workers; with a remote scheduler the workers write into ``out``, which must
    be their folder too; ``Engine(workers=0)`` runs them here, with a progress bar on a
    terminal). Every file is written atomically. ``metrics.json`` is written before the first
    run (``complete: false``) and after each one, so it always describes this batch; the files
    of an earlier batch (``report.md``, the figures) are removed first. Ctrl-C cancels the runs
    not started, stops the workers and raises :class:`BatchInterrupted`.

    Raises:
        OutputPathError: if ``out`` cannot be written (checked before anything runs).
        BatchInterrupted: on Ctrl-C or SIGTERM.

    """
    engine = engine or Engine()
    out = check_output_dir(out, "--out")
    remove_stale_temporaries(out)
    for name in BATCH_FILES[1:]:
        (out / name).unlink(missing_ok=True)
    keys = [run_key(*s) for s in specs]
    book = _BatchFile(out, keys, duration)

    def done(result: tuple[str, dict[str, Any]]) -> None:
        key, m = result
        book.runs[key] = m
        book.write(complete=False, claims=[])
        log(f"{key:<26} {m['wall_time_s']:7.1f} s   max|e| last 2 s {m['e_max_last2s']:.4f}   "
            f"T_e {m['T_e'] if m['T_e'] is not None else '-'}")

    tasks = ((s, str(out), duration, engine.here and sys.stderr.isatty(), book.batch, log_every,
              backend) for s in specs)
    try:
        engine.run(_run_task, tasks, done, key=lambda task: f"clic-{book.batch}-{run_key(*task[0])}")
    except KeyboardInterrupt:
        remove_stale_temporaries(out)  # what a stopped worker was writing
        raise BatchInterrupted(len(book.runs), len(specs), out) from None
    rates = sorted({s[2] for s in specs})
    flat = {k: {kk: vv for kk, vv in v.items() if kk != "params"} for k, v in book.runs.items()}
    claims = evaluate_claims(flat, rates)
    write_text(out / "report.md", render_report(claims, flat, _notes(flat, rates, duration)))
    book.write(complete=True, claims=[c.__dict__ for c in claims])
    return book.runs


def _notes(m: dict[str, dict[str, Any]], rates: list[int], duration: float | None) -> list[str]:
    notes = [
        "Settings (docs/design.md section 4): q(0) = 0, q_r(0) = q(0), theta_hat(0) = "
        "[0.6, 0.8, 1.0, 0.4, 0.4] for every model-based controller, CLIC k1 = 1, k2 = 2, "
        "gamma = 2, k_p = 4, eps = 0.01, alpha = 1, tau_d = 4 s, rho = 0.01 (not given by the "
        "paper), T_e = first full window with lambda_min(Q) >= rho.",
        "e is the impedance error (5) with the plant's acceleration just before each torque "
        "update, so it includes the sample-and-hold error; the plant is RK4 on the reduced "
        "closed-chain model of the URDF, torque held over each period.",
    ]
    if duration is not None:
        notes.append(f"Runs shortened to {duration} s (--duration): the claims about the end of "
                     "the 18 s runs are not meaningful.")
    for r in rates:
        ct = [m.get(run_key(c, "ct", r)) for c in (1, 2)]
        if all(ct):
            notes.append(
                f"Sample-and-hold floor at {r} Hz: computed torque with the exact model gives "
                f"max |e| over the last 2 s = {ct[0]['e_max_last2s']:.3g} (Case 1), "  # type: ignore[index]
                f"{ct[1]['e_max_last2s']:.3g} (Case 2): no controller can go below this at "  # type: ignore[index]
                "this rate.")
    return notes
