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
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from .paper import PAPER_THETA
from .report import evaluate_claims, render_report, run_key
from .scenarios import paper_case, run

__all__ = ["DEFAULT_RUNS", "FIGURES", "RunSpec", "default_specs", "run_batch"]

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
    "schema": "clic.reproduce_paper/1",
    "runs": "run key 'case{N}_{controller}_{rate}' -> metrics (see clic.metrics) + wall_time_s "
            "+ file (the .npz) + params",
    "claims": "list of {claim, criterion, rate_hz, measured, holds}",
}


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


def _one(spec: RunSpec, out: str, duration: float | None, show: bool) -> tuple[str, dict[str, Any]]:
    case, ctrl, rate = spec
    key = run_key(case, ctrl, rate)
    progress = _bar(key) if show else None
    start = time.perf_counter()
    scenario = paper_case(case)
    if ctrl == "clic_exact0":
        scenario.theta_hat0 = PAPER_THETA.copy()
    result = run(scenario, ctrl.removesuffix("_exact0"), rate, duration=duration, progress=progress)
    result.params["variant"] = "theta_hat(0) = theta" if ctrl == "clic_exact0" else None
    wall = time.perf_counter() - start
    path = result.save(Path(out) / f"{key}.npz")
    metrics = result.metrics()
    metrics.update(wall_time_s=wall, file=path.name, params=result.params)
    return key, metrics


def _bar(label: str) -> Callable[[float], None]:
    def show(frac: float) -> None:
        n = int(30 * frac)
        sys.stderr.write(f"\r  {label:<24} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f} %")
        if frac >= 1.0:
            sys.stderr.write("\r" + " " * 70 + "\r")
        sys.stderr.flush()
    return show


def run_batch(specs: list[RunSpec], out: str | os.PathLike[str], duration: float | None = None,
              jobs: int = 1, log: Callable[[str], None] = print) -> dict[str, dict[str, Any]]:
    """Run ``specs``, write one ``.npz`` each, ``metrics.json`` and ``report.md`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}

    def done(key: str, m: dict[str, Any]) -> None:
        results[key] = m
        log(f"{key:<26} {m['wall_time_s']:7.1f} s   max|e| last 2 s {m['e_max_last2s']:.4f}   "
            f"T_e {m['T_e'] if m['T_e'] is not None else '-'}")

    if jobs <= 1:
        for spec in specs:
            done(*_one(spec, str(out), duration, show=sys.stderr.isatty()))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_one, s, str(out), duration, False) for s in specs]
            for fut in as_completed(futures):
                done(*fut.result())
    rates = sorted({s[2] for s in specs})
    flat = {k: {kk: vv for kk, vv in v.items() if kk != "params"} for k, v in results.items()}
    claims = evaluate_claims(flat, rates)
    (out / "metrics.json").write_text(json.dumps(
        {**METRICS_SCHEMA, "runs": results, "claims": [c.__dict__ for c in claims]}, indent=2))
    (out / "report.md").write_text(render_report(claims, flat, _notes(flat, rates, duration)))
    return results


def _notes(m: dict[str, dict[str, Any]], rates: list[int], duration: float | None) -> list[str]:
    notes = [
        "Settings (DESIGN.md section 4): q(0) = 0, q_r(0) = q(0), theta_hat(0) = "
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
