"""Timing of the control tick, of whole simulations and of studies (used by scripts/benchmark.py).

Every number is measured in this process, after a warm-up, as the median and 99th percentile
over many repetitions; compare ratios measured in one run (the machines are shared and noisy).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.clic import CLIC
from ..control.native_clic import NativeCLIC
from ..control.trajectory import sample
from ..errors import SimulationError
from ..model.description import load_robot
from ..model.paper import PaperFiveBar, paper_parametrisation
from ..model.state import Robot
from ..scenarios import get
from ..scenarios.generic import generic_scenario
from ..scenarios.paper import PAPER_THETA_HAT0, paper_case
from ..sim.controllers import make_controller
from ..sim.run import run
from ..sim.scenario import Scenario, with_realism
from ..sim.simulator import Result
from .engine import Engine, dask_client
from .study import Progress, Study, read_rows, run_one, run_study

__all__ = ["BUDGET_PARTS", "LEARNING_TARGETS", "TARGETS", "budget", "client_memory",
           "format_budget", "format_table", "learning_summary", "measure", "replay",
           "run_benchmarks", "throughput"]

#: the parts of a tick's budget (the kernel's Profile parts, then what Python costs), with labels
BUDGET_PARTS = (
    ("assembly", "closure assembly (Newton, tangent map), every caller"),
    ("regressor", "Slotine-Li regressor Y"),
    ("filtered_regressor", "filtered regressor W (Y_p, Y_o, S', filters)"),
    ("window", "window Q, N and the T_e test"),
    ("update", "parameter update"),
    ("controller", "the rest of the CLIC tick (reference, torque)"),
    ("world", "world: force and J at the tick and RK4 stages, sensors, drives"),
    ("plant", "plant: forward dynamics at the RK4 stages"),
    ("loop", "the loop's own copies"),
    ("python", "Python: desired motion, forces, noise, log, metrics, guard"),
)


def measure(fn: Callable[[int], Any], reps: int, warmup: int = 200) -> dict[str, float]:
    """Median, 99th percentile, mean and maximum [us] of ``fn(i)`` over ``reps`` calls."""
    for i in range(warmup):
        fn(i)
    samples = np.empty(reps)
    clock = time.perf_counter_ns
    for i in range(reps):
        t0 = clock()
        fn(warmup + i)
        samples[i] = clock() - t0
    return {**_stats(samples), "reps": reps}


def _stats(samples_ns: np.ndarray) -> dict[str, float]:
    """Median, 99th percentile, mean and maximum [us] of timings in ns."""
    us = samples_ns * 1e-3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "max_us": float(np.max(us))}


def _floor(robot: Robot, reps: int) -> dict[str, float]:
    """One computeJointTorqueRegressor call on the robot's tree (the floor)."""
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    xs = rng.uniform(-1, 1, (64, 3, model.nv))
    return measure(lambda i: pin.computeJointTorqueRegressor(model, data, *xs[i % 64]), reps)


def replay(controller: CLIC, result: Result) -> dict[str, float]:
    """Time every tick of a recorded closed-loop run, fed its own states and torques.

    Unlike a synthetic sequence this goes through everything a run does: the window filling,
    the T_e search (lambda_min every tick while searching) and the composite updates after
    it. A first replay warms up (caches, the compiled kernel's first calls); the statistics are
    the second's. ``fastest_median_us`` and ``fastest_p99_us`` take each tick's faster of the
    two: an interruption of the process rarely hits the same tick twice, so these leave out
    most interruptions and keep the ticks that do more work (a load lasting through both
    passes stays in them).
    """
    t, q, dq, tau_e = result.t, result.q, result.dq, result.tau_e
    clock = time.perf_counter_ns
    samples = np.empty((2, t.size - 1))
    for rep in range(2):
        controller.reset(t[0], q[0], dq[0], tau_e[0])
        for k in range(1, t.size):
            t0 = clock()
            controller.step(t[k], q[k], dq[k], tau_e[k])
            samples[rep, k - 1] = clock() - t0
    fastest = _stats(samples.min(axis=0))
    return {**_stats(samples[1]), "fastest_median_us": fastest["median_us"],
            "fastest_p99_us": fastest["p99_us"], "ticks": int(samples.shape[1])}


def _sim(scenario: Scenario, rate: int, duration: float, backend: str) -> tuple[Result, dict[str, Any]]:
    """One run of ``scenario`` with CLIC at ``rate``.

    The real-time factor is that of the simulation proper (``Simulator.run``: controller, RK4
    plant, sampling of the desired motion and the force, logging); the model construction
    (URDF, base parameters, kernel objects) is reported apart as ``setup_s``.
    """
    t0 = time.perf_counter()
    res = run(scenario, "clic", rate, duration=duration, backend=backend)
    total = time.perf_counter() - t0
    wall = float(res.params["wall_time_s"])
    return res, {"simulated_s": duration, "wall_s": wall, "realtime_factor": duration / wall,
                 "us_per_tick": wall / (duration * rate) * 1e6, "setup_s": total - wall,
                 "backend": backend}


def budget(scenario: Scenario, rate: int = 1000) -> dict[str, Any]:
    """Where a compiled run's time goes: [us] per tick for each part of :data:`BUDGET_PARTS`.

    The kernel times its parts (exclusive, so they add up to the time spent in the kernel)
    while the run goes; Python is the rest of ``Simulator.run``'s wall time. Timing costs a
    few percent: the figure is a budget, the speed itself is measured without it. The counts
    (per tick) say what the assembly does: closure assemblies, walks from the reference
    posture, Newton solves and iterations; and what the window's T_e test does: tests, tests
    decided by the last failure's certificate without a factorisation, eigen-decompositions.
    """
    from ..native import kernel

    K = kernel()
    K.profile_start()
    try:
        res = run(scenario, "clic", rate, backend="native")
    finally:
        parts = K.profile_stop()
    ticks = int(parts.pop("ticks"))
    counts = {name: parts.pop(name) / ticks
              for name in ("assemblies", "reference_walks", "solves", "iterations", "te_tests",
                           "te_certified", "eigensolves")}
    wall = float(res.params["wall_time_s"])
    us = {name: seconds / ticks * 1e6 for name, seconds in parts.items()}
    us["python"] = max(0.0, wall / ticks * 1e6 - sum(us.values()))
    return {"us_per_tick": us, "total_us_per_tick": wall / ticks * 1e6, "per_tick": counts,
            "ticks": ticks}


def run_benchmarks(reps: int = 3000, sim_duration: float = 18.0, python: bool = True,
                   log: Callable[[str], None] = print) -> dict[str, dict[str, Any]]:
    """Run every benchmark; returns the nested JSON-ready dict.

    The compiled backend is what clic runs by default; with ``python`` the Python reference
    implementation (the code before the compiled kernel) is measured in the same process for
    comparison (keys ``python_*``; Case 1 at 10 kHz only compiled: the Python run takes ~6 min).
    """
    out: dict[str, dict[str, Any]] = {}
    case1 = paper_case(1)
    robot = load_robot("five_bar")
    floor = _floor(robot, reps)["median_us"]
    # whole runs: the paper's Case 1, controller + RK4 plant on the generic closed-loop model
    res1, out["case1_1khz"] = _sim(case1, 1000, sim_duration, "native")
    log(f"case1_1khz done: {out['case1_1khz']['wall_s']:.2f} s")
    _, out["case1_10khz"] = _sim(case1, 10000, sim_duration, "native")
    log(f"case1_10khz done: {out['case1_10khz']['wall_s']:.2f} s")
    # five-bar ticks, replaying the 1 kHz run: generic Pinocchio path (compiled and Python) and
    # the paper's closed form (Python)
    par = paper_parametrisation(robot)
    make = lambda cls, model, p: cls(model, case1.impedance, case1.trajectory, 1e-3, p,  # noqa: E731
                                     PAPER_THETA_HAT0)
    tick = replay(make(NativeCLIC, robot, par), res1)
    paper = PaperFiveBar()
    tick_cf = replay(make(CLIC, paper, paper.parametrisation()), res1)
    out["five_bar"] = {
        "floor_median_us": floor, "tick_median_us": tick["median_us"], "tick_p99_us": tick["p99_us"],
        "tick_max_us": tick["max_us"], "tick_over_floor": tick["median_us"] / floor,
        "p99_over_median": tick["p99_us"] / tick["median_us"],
        "tick_fastest_median_us": tick["fastest_median_us"], "tick_fastest_p99_us": tick["fastest_p99_us"],
        "fastest_p99_over_median": tick["fastest_p99_us"] / tick["fastest_median_us"],
        "closed_form_tick_median_us": tick_cf["median_us"], "closed_form_tick_p99_us": tick_cf["p99_us"],
        "ticks": tick["ticks"],
    }
    if python:
        py = replay(make(CLIC, load_robot("five_bar"), par), res1)
        out["five_bar"].update(python_tick_median_us=py["median_us"], python_tick_p99_us=py["p99_us"],
                               python_tick_over_floor=py["median_us"] / floor)
    log(f"five_bar done: tick {tick['median_us']:.1f} us")
    # Panda (arm joints, fingers locked), the generic scenario's CLIC, replaying its 1 kHz run
    # the tick's speed on the task alone (as measured before designed excitation existed)
    sc = generic_scenario("panda", duration=min(5.0, sim_duration), excitation="none", rate=None)
    panda = sc.load_robot()
    pres = run(sc, "clic", 1000, backend="native")
    pfloor = _floor(panda, reps)["median_us"]
    ptick = replay(make_controller("clic", sc, panda, 1e-3, backend="native"), pres)
    out["panda"] = {
        "floor_median_us": pfloor, "tick_median_us": ptick["median_us"], "tick_p99_us": ptick["p99_us"],
        "tick_max_us": ptick["max_us"], "tick_over_floor": ptick["median_us"] / pfloor,
        "p99_over_median": ptick["p99_us"] / ptick["median_us"],
        "tick_fastest_median_us": ptick["fastest_median_us"], "tick_fastest_p99_us": ptick["fastest_p99_us"],
        "fastest_p99_over_median": ptick["fastest_p99_us"] / ptick["fastest_median_us"],
        "parameters": panda.base.rank,
        "ticks": ptick["ticks"], "T_e": pres.T_e,
    }
    if python:
        pp = replay(make_controller("clic", sc, sc.load_robot(), 1e-3, backend="python"), pres)
        out["panda"].update(python_tick_median_us=pp["median_us"], python_tick_p99_us=pp["p99_us"],
                            python_tick_over_floor=pp["median_us"] / pfloor)
    log(f"panda done: tick {ptick['median_us']:.1f} us")
    # the world: a contact with realistic sensors and a measurement delay; Panda on a table
    wall = with_realism(get("five_bar_wall"), noise=1.0, delay=1)
    _, out["five_bar_wall"] = _sim(wall, 1000, wall.duration, "native")
    log(f"five_bar_wall done: {out['five_bar_wall']['realtime_factor']:.1f}x")
    surface = get("panda_surface")
    _, out["panda_surface"] = _sim(surface, 1000, surface.duration, "native")
    log(f"panda_surface done: {out['panda_surface']['realtime_factor']:.1f}x")
    # MuJoCo's plant with the compiled controller (the Python loop), when the extra is here
    try:
        import mujoco  # noqa: F401
    except ImportError:
        log("panda_mujoco skipped: no mujoco (pip install -e \".[mujoco]\")")
    else:
        engine = get("panda_mujoco")
        res_mj, out["panda_mujoco"] = _sim(engine, 1000, engine.duration, "native")
        seconds = res_mj.params["plant"]["seconds"]
        ticks = engine.duration * 1000
        out["panda_mujoco"].update(
            mujoco_us_per_tick=(seconds["observe"] + seconds["step"]) / ticks * 1e6,
            observe_us_per_tick=seconds["observe"] / ticks * 1e6,
            step_us_per_tick=seconds["step"] / ticks * 1e6)
        log(f"panda_mujoco done: {out['panda_mujoco']['realtime_factor']:.1f}x")
    # where the time goes: the paper's loop and Panda's, against their floors
    out["budget_case1"] = {**budget(case1), "floor_us": floor}
    out["budget_panda_surface"] = {**budget(surface), "floor_us": pfloor}
    log("budget done")
    if python:
        _, py1 = _sim(case1, 1000, sim_duration, "python")
        out["case1_1khz"].update(python_wall_s=py1["wall_s"], python_realtime_factor=py1["realtime_factor"])
        log(f"case1_1khz (python) done: {py1['wall_s']:.1f} s")
    return out


#: the targets of the learning table (issue: every robot, 1 kHz, 10 s): relative theta error
#: at 10 s, max |e| over the last 2 s relative to the peak |u|
LEARNING_TARGETS = {"theta_rel_error_10s": 0.05, "e_over_peak_u": 0.02}


def learning_summary(name: str, excitation: str = "designed", rate: float | None = 1.0,
                     duration: float = 10.0, backend: str = "auto", tick: bool = False
                     ) -> dict[str, Any]:
    """One row of the robot table (docs/robots.md): CLIC at 1 kHz on the generic scenario.

    T_e, lambda_min(Q_e), the relative parameter error at 5 s and at the end, max |e| over the
    last 2 s, the peak |u| and their ratio, the design's lambda_min and run time, and with
    ``tick`` the median CLIC tick [us] (every tick of the run replayed). A run that diverges is
    a row with ``failed`` (the error without its diagnosis) and ``likely_cause``.
    """
    sc = generic_scenario(name, duration=duration, excitation=excitation, rate=rate)
    robot = sc.load_robot()
    try:
        res = run(sc, "clic", 1000, backend=backend)
    except SimulationError as exc:
        return {"robot": name, "excitation": excitation, "rate": rate, "n": robot.n,
                "base_parameters": robot.base.rank, "gamma": sc.gains["clic"]["gamma"],
                "failed": exc.describe(hint=False), "likely_cause": exc.hint,
                "targets_met": False}
    # what the excitation costs the task: the motion's distance from the task's q_d
    off_task = res.q - sample(sc.task or sc.trajectory, res.t).q
    if tick:
        replayed = replay(make_controller("clic", sc, robot, 1e-3, backend=backend), res)  # type: ignore[arg-type]
    rel = res.theta_error  # against the plant's parameters in the controller's base
    last = res.t >= res.t[-1] - 2.0
    e_last = float(np.max(np.abs(res.e[last])))
    peak_u = float(np.max(np.abs(res.u)))
    lam = res.lambda_min
    te = res.T_e
    row: dict[str, Any] = {
        "robot": name, "excitation": excitation, "rate": rate, "n": robot.n,
        "base_parameters": robot.base.rank, "T_e": te, "gamma": sc.gains["clic"]["gamma"],
        "theta_truth": res.params["theta_truth"],
        "lambda_e": float(lam[np.searchsorted(res.t, te)]) if te is not None else None,
        "theta_rel_error_0": float(rel[0]), "theta_rel_error_5s": float(rel[np.searchsorted(res.t, 5.0)]),
        "theta_rel_error_10s": float(rel[-1]), "e_max_last2s": e_last, "peak_u": peak_u,
        "e_over_peak_u": e_last / peak_u if peak_u > 0 else float("inf"),
        "off_task_rms_last2s": float(np.sqrt(np.mean(np.sum(off_task[last] ** 2, axis=1)))),
    }
    if excitation != "none":
        from ..scenarios.generic import designed_excitation

        d = designed_excitation(robot)
        row.update(design_lambda_min=d.lambda_min, design_s=d.seconds,
                   design_evaluations=d.evaluations)
    row["targets_met"] = bool(te is not None and all(row[k] <= v for k, v in LEARNING_TARGETS.items()))
    if tick:
        row["tick_median_us"] = replayed["median_us"]
    row["wall_s"] = res.params["wall_time_s"]
    return row


#: (label, group, key, python key or None, format, target as (op, bound) or None)
TARGETS: tuple[tuple[str, str, str, str | None, str, tuple[str, float] | None], ...] = (
    ("five-bar floor: one computeJointTorqueRegressor [us]", "five_bar", "floor_median_us", None,
     "{:.2f}", None),
    ("five-bar CLIC tick, median [us]", "five_bar", "tick_median_us", "python_tick_median_us",
     "{:.1f}", None),
    ("five-bar CLIC tick, p99 [us]", "five_bar", "tick_p99_us", "python_tick_p99_us", "{:.1f}", None),
    ("five-bar tick / floor", "five_bar", "tick_over_floor", "python_tick_over_floor", "{:.2f}",
     ("<=", 5.0)),
    ("five-bar tick p99 / median", "five_bar", "p99_over_median", None, "{:.2f}", ("<=", 2.0)),
    ("five-bar tick p99 / median, each tick's faster of two replays", "five_bar",
     "fastest_p99_over_median", None, "{:.2f}", None),
    ("five-bar tick, paper's closed form (Python) [us]", "five_bar", "closed_form_tick_median_us",
     None, "{:.1f}", None),
    ("Panda floor [us]", "panda", "floor_median_us", None, "{:.2f}", None),
    ("Panda CLIC tick, median [us]", "panda", "tick_median_us", "python_tick_median_us", "{:.1f}",
     ("<=", 100.0)),
    ("Panda tick / floor", "panda", "tick_over_floor", "python_tick_over_floor", "{:.2f}",
     ("<=", 5.0)),
    ("Panda tick p99 / median", "panda", "p99_over_median", None, "{:.2f}", ("<=", 2.0)),
    ("Panda tick p99 / median, each tick's faster of two replays", "panda",
     "fastest_p99_over_median", None, "{:.2f}", None),
    ("Case 1 at 1 kHz, 18 s: wall time [s]", "case1_1khz", "wall_s", "python_wall_s", "{:.2f}", None),
    ("Case 1 at 1 kHz: real-time factor", "case1_1khz", "realtime_factor", "python_realtime_factor",
     "{:.1f}x", (">=", 60.0)),
    ("Case 1 at 10 kHz: real-time factor", "case1_10khz", "realtime_factor", None, "{:.2f}x",
     (">=", 6.0)),
    ("five_bar_wall, noise x1 + 1-tick delay, 1 kHz: real-time factor", "five_bar_wall",
     "realtime_factor", None, "{:.1f}x", (">=", 40.0)),
    ("panda_surface at 1 kHz: real-time factor", "panda_surface", "realtime_factor", None,
     "{:.1f}x", (">=", 20.0)),
    ("panda_mujoco (MuJoCo's plant, compiled controller) at 1 kHz: real-time factor",
     "panda_mujoco", "realtime_factor", None, "{:.1f}x", (">=", 10.0)),
    ("panda_mujoco: a tick [us]", "panda_mujoco",
     "us_per_tick", None, "{:.0f}", None),
    ("panda_mujoco: MuJoCo's plant per tick [us]", "panda_mujoco", "mujoco_us_per_tick", None,
     "{:.0f}", None),
)


def format_table(res: dict[str, dict[str, Any]]) -> str:
    """The speed table (docs/speed.md): compiled and Python values, the target and the verdict."""
    lines = ["| quantity | compiled | Python reference | target | verdict |", "|---|---|---|---|---|"]
    for label, group, key, py_key, fmt, target in TARGETS:
        vals = res.get(group, {})
        if key not in vals:
            continue
        value = vals[key]
        py = fmt.format(vals[py_key]) if py_key and py_key in vals else ""
        if target is None:
            goal, verdict = "", ""
        else:
            op, bound = target
            ok = value <= bound if op == "<=" else value >= bound
            goal, verdict = f"{op} {bound:g}", "**met**" if ok else "**missed**"
        lines.append(f"| {label} | {fmt.format(value)} | {py} | {goal} | {verdict} |")
    return "\n".join(lines)


def format_budget(res: dict[str, dict[str, Any]]) -> str:
    """Where a tick's time goes, per part [us] and as a multiple of the run's floor."""
    groups = [(key, label) for key, label in (("budget_case1", "Case 1, 1 kHz"),
                                              ("budget_panda_surface", "panda_surface, 1 kHz"))
              if key in res]
    if not groups:
        return ""
    head = " | ".join(f"{label} [us] | x floor" for _, label in groups)
    lines = [f"| part of a tick | {head} |", "|---|" + "---|---|" * len(groups)]
    for name, label in BUDGET_PARTS:
        cells = []
        for key, _ in groups:
            b = res[key]
            value = b["us_per_tick"].get(name, 0.0)
            cells.append(f"{value:.2f} | {value / b['floor_us']:.2f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    total = " | ".join(f"**{res[k]['total_us_per_tick']:.2f}** | "
                       f"**{res[k]['total_us_per_tick'] / res[k]['floor_us']:.2f}**" for k, _ in groups)
    lines.append(f"| whole tick (controller, world, plant, Python) | {total} |")
    counts = "; ".join(f"{label}: " + ", ".join(f"{v:.2f} {n.replace('_', ' ')}"
                                                  for n, v in res[k]["per_tick"].items())
                       for k, label in groups)
    return "\n".join(lines) + f"\n\nper tick: {counts}"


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
            table = run_study(study, tmp, Engine(client=client))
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
        run_study(study, tmp, Engine(workers=workers), progress=sample)
    return samples
