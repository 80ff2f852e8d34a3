"""The robustness study: CLIC against the baselines, one non-ideal factor at a time.

The paper's gains (the scenario's own on panda_surface); the factors: noise, delays, torque
and rate limits, Coulomb friction, a payload.

Three tables (docs/robustness.md, written by ``scripts/robustness.py``):

* ``tracking``: the paper's Case 1 (``paper1``, 18 s, its force (38)) under each factor of
  :data:`FACTORS`, for :data:`CONTROLLERS`: max |e| over the last 2 s, RMS |e|, the final
  parameter error and the peak torque, or the failure (the divergence guard's message);
* ``contact``: ``five_bar_wall`` (12 s) under :data:`CONTACT_FACTORS`: the contact metrics of
  :mod:`clic.sim.contact` (steady-state force error against the force the target impedance
  implies, overshoot, losses, peak penetration) and max |e| over the last 2 s;
* ``panda``: ``panda_surface`` (10 s, its Cartesian target) under :data:`PANDA_FACTORS`, for
  the CLIC variants (:data:`PANDA_CONTROLLERS`, the controllers that take a Cartesian target):
  the same contact metrics.

Every run is independent; they go to the batch engine (:mod:`clic.studies.engine`: local Dask
workers, an existing scheduler, or this process). Nothing is tuned: each factor is a named
physical value (module constants below).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import ClicError, SimulationError
from ..scenarios import get
from ..sim.contact import contact_metrics, relearning_metrics
from ..sim.run import run
from ..sim.scenario import Scenario, with_realism
from ..world.plant import Payload, PlantChanges
from ..world.realism import typical_sensors
from .engine import Engine

__all__ = ["CONTACT_FACTORS", "CONTROLLERS", "FACTORS", "PANDA_CONTROLLERS", "PANDA_FACTORS",
           "RELEARN_RULES", "TABLES", "relearning_rows",
           "render", "render_relearning", "run_study"]

#: the controllers compared, with the paper's gains (CLIC without beta: what the encouragement
#: term costs under noise)
CONTROLLERS = ("clic", "clic_no_beta", "clic_real", "adaptive", "smc", "robust")
#: [N m] the torque limit of the "torque limit" factor (the ideal CLIC's peak is ~22 N m)
TORQUE_LIMIT = 10.0
#: [kg] the payload at P from t = 5 s (the five-bar's links weigh 0.2-0.6 kg)
PAYLOAD = 0.2


def _payload(sc: Scenario) -> Scenario:
    return dataclasses.replace(sc, changes=PlantChanges(payload=Payload(PAYLOAD, sc.frame or "P",
                                                                        t_on=5.0)))


#: factor name -> how it changes a scenario
FACTORS: dict[str, Callable[[Scenario], Scenario]] = {
    "ideal": lambda sc: sc,
    "noise x0.5": lambda sc: dataclasses.replace(sc, sensors=typical_sensors(0.5)),
    "noise x1": lambda sc: dataclasses.replace(sc, sensors=typical_sensors(1.0)),
    "noise x2": lambda sc: dataclasses.replace(sc, sensors=typical_sensors(2.0)),
    "delay 1 tick": lambda sc: with_realism(sc, delay=1),
    "delay 2 ticks": lambda sc: with_realism(sc, delay=2),
    "command delay 1 tick": lambda sc: with_realism(sc, command_delay=1),
    f"torque limit {TORQUE_LIMIT:g} N m": lambda sc: with_realism(sc, torque_limit=TORQUE_LIMIT),
    "rate limit 1 N m/ms": lambda sc: with_realism(sc, rate_limit=1000.0),
    "Coulomb 0.1 N m": lambda sc: with_realism(sc, coulomb=0.1),
    "Coulomb 0.5 N m": lambda sc: with_realism(sc, coulomb=0.5),
    f"payload {PAYLOAD:g} kg at 5 s": _payload,
}
#: the realism panda_surface must hold its contact with: typical sensors, a one-tick delay,
#: libfranka's torque-rate limit and the URDF torque limits (the scenario's drives)
REALISM = "noise+delay+rate+URDF"
PANDA_FACTORS = {**{f: FACTORS[f] for f in ("ideal", "noise x1", "delay 1 tick",
                                            "rate limit 1 N m/ms")},
                 REALISM: lambda sc: with_realism(sc, noise=1.0, delay=1, rate_limit=1000.0,
                                                  torque_limit="urdf")}
#: the controllers of the Panda table: those that take its Cartesian target
PANDA_CONTROLLERS = ("clic", "clic_no_beta", "clic_real")
#: the scenario of each table
TABLES = {"tracking": "paper1", "contact": "five_bar_wall", "panda": "panda_surface"}
#: the factors of the contact table
CONTACT_FACTORS = ("ideal", "noise x1", "delay 1 tick", "command delay 1 tick",
                   f"torque limit {TORQUE_LIMIT:g} N m", "Coulomb 0.1 N m",
                   f"payload {PAYLOAD:g} kg at 5 s")

Job = tuple[str, str, str]  # table, factor, controller


def _one(job: Job) -> dict[str, Any]:
    """Run one (table, factor, controller) and return its row."""
    table, factor, controller = job
    base = get(TABLES[table])
    sc = (PANDA_FACTORS if table == "panda" else FACTORS)[factor](base)
    row: dict[str, Any] = {"table": table, "factor": factor, "controller": controller}
    try:
        r = run(sc, controller)
        m = r.params["metrics"]
        row.update(e_max_last2s=m["e_max_last2s"], e_rms=m["e_rms"],
                   theta_rel_error=m["theta_rel_error"], u_peak=m["u_peak"],
                   wall_time_s=r.params["wall_time_s"], unmodelled=r.params["unmodelled"])
        if table in ("contact", "panda"):
            row.update(contact_metrics(r, sc.force, sc.load_robot(), sc.cartesian or sc.impedance,
                                       sc.trajectory, sc.frame or "P"))
    except ClicError as exc:
        row["failed"] = exc.describe(hint=False) if isinstance(exc, SimulationError) else str(exc)
        if isinstance(exc, SimulationError) and exc.hint:
            row["likely_cause"] = exc.hint
    return row


def jobs() -> list[Job]:
    """Every run of the study."""
    return ([("tracking", f, c) for f in FACTORS for c in CONTROLLERS]
            + [("contact", f, c) for f in CONTACT_FACTORS for c in CONTROLLERS]
            + [("panda", f, c) for f in PANDA_FACTORS for c in PANDA_CONTROLLERS])


def run_study(engine: Engine | None = None, progress: Callable[[float], None] | None = None,
              only: list[Job] | None = None) -> list[dict[str, Any]]:
    """Run the study (or the ``only`` jobs); its rows, in job order.

    The runs go to ``engine`` (:class:`~clic.studies.engine.Engine`; default: a local Dask
    cluster of two workers; ``Engine(workers=0)``: this process). Ctrl-C stops the workers and
    raises KeyboardInterrupt.
    """
    engine = engine or Engine()
    todo = only if only is not None else jobs()
    order = {job: i for i, job in enumerate(todo)}
    rows: list[dict[str, Any]] = []

    def record(row: dict[str, Any]) -> None:
        rows.append(row)
        if progress is not None:
            progress(len(rows) / len(todo))

    engine.run(_one, todo, record, key=lambda job: "clic-robustness-" + "-".join(job))
    return sorted(rows, key=lambda r: order[(r["table"], r["factor"], r["controller"])])


def _cell(row: dict[str, Any], key: str, fmt: str) -> str:
    if "failed" in row:
        return "diverged"
    value = row.get(key)
    return "-" if value is None else format(value, fmt)


def render(rows: list[dict[str, Any]]) -> str:
    """The two tables in Markdown (one line per factor, a column per controller)."""
    lines = []
    for table, key, fmt, title in (
            ("tracking", "e_max_last2s", ".4f", "paper1 (Case 1, 18 s): max |e| over the last 2 s [N m]"),
            ("tracking", "theta_rel_error", ".3f", "paper1: final parameter error ||theta~|| / "
                                                   "||theta||, against the plant's parameters in "
                                                   "the controller's base (with the payload from "
                                                   "5 s on its row)"),
            ("contact", "force_error_ss", ".3f", "five_bar_wall (12 s): steady-state normal-force "
                                                  "error against the target impedance's [N]"),
            ("contact", "peak_penetration", ".2e", "five_bar_wall: peak penetration [m]"),
            ("contact", "contact_losses", "d", "five_bar_wall: contact losses after the first contact"),
            ("contact", "held_from", ".3f", "five_bar_wall: contact held without a loss from [s]"),
            ("contact", "e_max_last2s", ".4f", "five_bar_wall: max |e| over the last 2 s [N m]"),
            ("panda", "force_error_ss", ".3f", "panda_surface (10 s, the Cartesian target): "
                                                "steady-state normal-force error [N]"),
            ("panda", "contact_losses", "d", "panda_surface: contact losses after the first "
                                            "contact"),
            ("panda", "held_from", ".3f", "panda_surface: contact held without a loss from [s]"),
            ("panda", "e_max_last2s", ".4f", "panda_surface: max |J^T e_x| over the last 2 s "
                                             "(the Cartesian impedance error) [N m]")):
        sub = [r for r in rows if r["table"] == table]
        if not sub:
            continue
        ctrls = list(dict.fromkeys(r["controller"] for r in sub))
        lines += [f"### {title}", "", "| factor | " + " | ".join(ctrls) + " |",
                  "|---|" + "---|" * len(ctrls)]
        for factor in dict.fromkeys(r["factor"] for r in sub):
            cells = [next((_cell(r, key, fmt) for r in sub
                           if r["factor"] == factor and r["controller"] == c), "")
                     for c in ctrls]
            lines.append(f"| {factor} | " + " | ".join(cells) + " |")
        lines.append("")
        if key == "theta_rel_error":  # what that truth leaves out, per factor
            notes = {r["factor"]: r["unmodelled"] for r in sub if r.get("unmodelled")}
            lines += [f"- {factor}: not in the controller's base: {'; '.join(what)}"
                      for factor, what in notes.items()]
            lines += [""] if notes else []
    failures = [r for r in rows if "failed" in r]
    if failures:
        lines += ["### Runs that diverged", ""]
        lines += [f"- {r['table']}, {r['factor']}, {r['controller']}: {r['failed']}"
                  + (f". Likely cause: {r['likely_cause']}" if r.get("likely_cause") else "")
                  for r in failures]
        lines.append("")
    return "\n".join(lines)


def summary_arrays(rows: list[dict[str, Any]], table: str, key: str
                   ) -> tuple[list[str], list[str], np.ndarray]:
    """(factors, controllers, values) of one metric; NaN where a run diverged."""
    sub = [r for r in rows if r["table"] == table]
    factors = list(dict.fromkeys(r["factor"] for r in sub))
    ctrls = list(dict.fromkeys(r["controller"] for r in sub))
    values = np.full((len(factors), len(ctrls)), np.nan)
    for r in sub:
        if "failed" not in r and r.get(key) is not None:
            values[factors.index(r["factor"]), ctrls.index(r["controller"])] = r[key]
    return factors, ctrls, values


#: the re-learning thresholds compared on panda_payload (None: the paper's frozen rule)
RELEARN_RULES = (None, 0.05, 0.02)


def relearning_rows(rules: tuple[float | None, ...] = RELEARN_RULES) -> list[dict[str, Any]]:
    """panda_payload with each rule: the re-learning metrics against the plant with the payload."""
    sc = get("panda_payload")
    assert sc.changes is not None and sc.changes.payload is not None
    t_on = sc.changes.payload.t_on
    rows = []
    for rule in rules:
        r = run(sc, "clic", relearn=rule)  # theta_true: the plant with the payload, at the end
        rows.append({"relearn": rule, **relearning_metrics(r, t_on, r.theta_true),
                     "T_e": r.params["T_e"]})
    return rows


def render_relearning(rows: list[dict[str, Any]]) -> str:
    """The re-learning table in Markdown."""
    lines = ["| rule | re-armed at [s] | new T_e [s] | theta~ before / at 15 s | max abs e, 1 s "
             "before the change / last 2 s [N m] | recovery [s] |", "|---|---|---|---|---|---|"]
    for r in rows:
        name = "paper (frozen)" if r["relearn"] is None else f"relearn r* = {r['relearn']:g}"
        rec = "never" if r["recovery_time"] is None else f"{r['recovery_time']:.2f}"
        lines.append(f"| {name} | {', '.join(f'{t:.3f}' for t in r['rearm_times']) or '-'} | "
                     f"{'-' if r['T_e'] is None else format(r['T_e'], '.3f')} | "
                     f"{r['theta_error_before']:.3f} / {r['theta_error_after']:.2e} | "
                     f"{r['e_before']:.3f} / {r['e_after']:.3f} | {rec} |")
    return "\n".join(lines) + "\n"
