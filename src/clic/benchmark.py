"""Timing of the control tick and of whole simulations (used by scripts/benchmark.py).

Every number is measured in this process, after a warm-up, as the median and 99th percentile
over many repetitions; compare ratios measured in one run (the machines are shared and noisy).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from .controllers import CLIC
from .impedance import ImpedanceModel
from .model import Robot, load_robot
from .paper import PaperFiveBar, paper_parametrisation
from .scenarios import PAPER_THETA_HAT0, paper_case, run
from .trajectory import PaperTrajectory, SumOfSines

__all__ = ["measure", "run_benchmarks"]


def measure(fn: Callable[[int], Any], reps: int, warmup: int = 200) -> dict[str, float]:
    """Median, 99th percentile and mean [us] of ``fn(i)`` over ``reps`` calls."""
    for i in range(warmup):
        fn(i)
    samples = np.empty(reps)
    clock = time.perf_counter_ns
    for i in range(reps):
        t0 = clock()
        fn(warmup + i)
        samples[i] = clock() - t0
    samples *= 1e-3
    return {"median_us": float(np.median(samples)), "p99_us": float(np.percentile(samples, 99)),
            "mean_us": float(np.mean(samples)), "reps": reps}


def _floor(robot: Robot, reps: int) -> dict[str, float]:
    """One computeJointTorqueRegressor call on the robot's tree (the floor)."""
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    xs = rng.uniform(-1, 1, (64, 3, model.nv))
    return measure(lambda i: pin.computeJointTorqueRegressor(model, data, *xs[i % 64]), reps)


def _tick(controller: CLIC, states: np.ndarray, dt: float, reps: int) -> dict[str, float]:
    """One CLIC step (regressor, filtered regressor, window update, parameter update)."""
    n = states.shape[1] // 2
    tau_e = np.full(n, 1.0)
    controller.reset(0.0, states[0, :n], states[0, n:], tau_e)
    count = states.shape[0]

    def step(i: int) -> None:
        s = states[1 + i % (count - 1)]
        controller.step((1 + i) * dt, s[:n], s[n:], tau_e)

    return measure(step, reps)


def _five_bar_states(count: int, dt: float) -> np.ndarray:
    traj = PaperTrajectory()
    return np.array([np.concatenate(traj(k * dt)[:2]) for k in range(count)])


def run_benchmarks(reps: int = 3000, sim_duration: float = 18.0,
                   log: Callable[[str], None] = print) -> dict[str, dict[str, float]]:
    """Run every benchmark; returns the nested JSON-ready dict."""
    dt = 1e-3
    out: dict[str, dict[str, float]] = {}
    # five-bar: generic Pinocchio path and closed form, along the paper's trajectory
    robot = load_robot("five_bar")
    case1 = paper_case(1)
    states = _five_bar_states(reps + 400, dt)
    floor = _floor(robot, reps)
    ctrl = CLIC(robot, case1.impedance, case1.trajectory, dt, paper_parametrisation(robot),
                PAPER_THETA_HAT0)
    tick = _tick(ctrl, states, dt, reps)
    paper = PaperFiveBar()
    ctrl_cf = CLIC(paper, case1.impedance, case1.trajectory, dt, paper.parametrisation(),  # type: ignore[arg-type]
                   PAPER_THETA_HAT0)
    tick_cf = _tick(ctrl_cf, states, dt, reps)
    out["five_bar"] = {
        "floor_median_us": floor["median_us"], "tick_median_us": tick["median_us"],
        "tick_p99_us": tick["p99_us"], "closed_form_tick_median_us": tick_cf["median_us"],
        "closed_form_tick_p99_us": tick_cf["p99_us"],
        "tick_over_floor": tick["median_us"] / floor["median_us"],
        "p99_over_median": tick["p99_us"] / tick["median_us"],
    }
    log(f"five_bar done: tick {tick['median_us']:.0f} us")
    # Panda (arm joints, fingers locked), base parameters
    panda = load_robot("panda")
    n = panda.n
    traj = SumOfSines(np.zeros(n) + 0.2, np.full((n, 1), 0.3), np.full((n, 1), 4.0),
                      np.linspace(0, 2, n)[:, None])
    pstates = np.array([np.concatenate(traj(k * dt)[:2]) for k in range(reps + 400)])
    imp = ImpedanceModel(1.0, 10.0, 21.0, n=n)
    pctrl = CLIC(panda, imp, traj, dt)
    pfloor = _floor(panda, reps)
    ptick = _tick(pctrl, pstates, dt, reps)
    out["panda"] = {
        "floor_median_us": pfloor["median_us"], "tick_median_us": ptick["median_us"],
        "tick_p99_us": ptick["p99_us"], "tick_over_floor": ptick["median_us"] / pfloor["median_us"],
        "parameters": float(pctrl.p),
    }
    log(f"panda done: tick {ptick['median_us']:.0f} us")
    # whole runs: the paper's Case 1, controller + RK4 plant on the generic closed-loop model
    for rate, key in ((1000, "case1_1khz"), (10000, "case1_10khz")):
        t0 = time.perf_counter()
        run(case1, "clic", rate, duration=sim_duration)
        wall = time.perf_counter() - t0
        out[key] = {"simulated_s": sim_duration, "wall_s": wall, "realtime_factor": sim_duration / wall,
                    "us_per_tick": wall / (sim_duration * rate) * 1e6}
        log(f"{key} done: {wall:.1f} s")
    return out


def robot_summary(name: str, duration: float = 5.0, reps: int = 500) -> dict[str, float | str | None]:
    """One row of the README's robot table: the generic scenario with CLIC at 1 kHz.

    n, base-parameter count, T_e, final relative parameter error, max |e| over the last
    second, and the median CLIC tick [us] (replayed on the run's own states).
    """
    from .scenarios import generic_scenario, make_controller

    sc = generic_scenario(name, duration=duration)
    res = run(sc, "clic", 1000)
    m = res.metrics()
    last = res.t >= res.t[-1] - 1.0
    robot = sc.load_robot()
    ctrl = make_controller("clic", sc, robot, 1e-3)
    states = np.hstack([res.q, res.dq])
    tick = _tick(ctrl, states, 1e-3, min(reps, states.shape[0] - 250))  # type: ignore[arg-type]
    return {"robot": name, "n": robot.n, "base_parameters": robot.base.rank, "T_e": res.T_e,
            "theta_rel_error_start": m["theta_rel_error_start"],
            "theta_rel_error_end": m["theta_rel_error"],
            "e_max_last1s": float(np.max(np.abs(res.e[last]))),
            "tick_median_us": tick["median_us"], "wall_s": res.params["wall_time_s"]}
