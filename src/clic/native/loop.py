"""The sampled-data loop of :meth:`clic.sim.Simulator.run`, compiled, for a :class:`NativeCLIC`.

The run goes in chunks of :data:`clic.sim.CHUNK_TICKS` ticks. For each chunk Python evaluates
what the user supplies (the desired motion at every tick, the force profile at every tick and
RK4 stage time, with the same expressions as the Python loop); the kernel then runs controller,
torque limit and RK4 plant over the chunk in one call and fills preallocated arrays, which go
to the simulator's recorder (log decimation, metrics) and divergence guard. Between chunks
Python handles signals, so Ctrl-C stops a run within one chunk's time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import ClicError, ShapeError
from ..forces import sample_forces
from ..trajectory import sample
from .controller import NativeCLIC, telemetry_of
from .robot import NativeRobot, check, ptr

if TYPE_CHECKING:
    from ..sim import Recorder, Simulator

__all__ = ["run_native"]


def _forces(sim: Simulator, t: NDArray, ticks: int) -> tuple[NDArray | None, NDArray | None]:
    """f_e at the ticks ``t`` and at their RK4 stage times t + j h + {0, h/2, h}.

    The run's last tick has no RK4 period: its stage rows stay zero (not evaluated).
    """
    if sim.force is None:
        return None, None
    dt, sub = sim.dt, sim.substeps
    h = dt / sub
    periods = t[t < (ticks - 1.5) * dt]  # every tick but the run's last
    tj = periods[:, None] + np.arange(sub) * h  # (periods, substeps)
    stages = np.zeros((t.size, sub, 3, 3))
    stages[:periods.size] = sample_forces(sim.force, np.stack([tj, tj + 0.5 * h, tj + h], axis=-1))
    return np.ascontiguousarray(sample_forces(sim.force, t)), stages


def run_native(sim: Simulator, plant: NativeRobot, q0: NDArray, dq0: NDArray, ticks: int,
               recorder: Recorder, progress: Callable[[float], None] | None) -> None:
    """Run ``ticks`` control periods in the kernel, chunk by chunk, into ``recorder``.

    Raises:
        SimulationError: the divergence guard, a non-finite torque or state, or a plant or
            model outside its workspace (the message names the time, like the Python loop's).

    """
    from ..sim import CHUNK_TICKS

    ctrl = sim.controller
    assert isinstance(ctrl, NativeCLIC)
    n, p, dt = plant.n, ctrl.p, sim.dt
    lib = ctrl._lib
    limit = None if sim.torque_limit is None else np.ascontiguousarray(sim.torque_limit, dtype=float)
    q = np.array(q0, dtype=float)
    dq = np.array(dq0, dtype=float)
    u_prev = np.zeros(n)
    done = np.zeros(2, dtype=np.intc)
    imp = sim.impedance
    tel = np.zeros(0)
    for k0 in range(0, ticks, CHUNK_TICKS):
        count = min(CHUNK_TICKS, ticks - k0)
        t = (k0 + np.arange(count)) * dt
        # what the user supplies is checked before it crosses into the kernel: the chunk stops
        # before the first tick with a non-finite input, which then fails as in the Python loop
        try:
            desired = np.ascontiguousarray(np.hstack(sample(ctrl.trajectory, t)), dtype=float)
            if desired.shape != (count, 3 * n):
                raise ShapeError(f"the desired trajectory has shape {desired.shape}, expected "
                                 f"{(count, 3 * n)}")
            f_tick, f_stage = _forces(sim, t, ticks)
            if f_tick is not None and f_tick.shape != (count, 3):
                raise ShapeError(f"the force profile returned shape {f_tick.shape[1:]} per "
                                 "instant, expected (3,) [N]")
        except ClicError as exc:
            raise sim.failure(k0 * dt, str(exc)) from exc
        rows_ok = [np.isfinite(desired).all(axis=1)]
        if f_tick is not None and f_stage is not None:
            rows_ok += [np.isfinite(f_tick).all(axis=1),
                        np.isfinite(f_stage.reshape(count, -1)).all(axis=1)]
        good = np.logical_and.reduce(rows_ok)
        bad = None if good.all() else int(np.argmin(good))
        if bad == 0:
            raise sim.failure(k0 * dt, "the desired motion or the force profile is not finite "
                                       "at this tick")
        count = count if bad is None else bad
        t, desired = t[:count], desired[:count]
        if f_tick is not None and f_stage is not None:
            f_tick, f_stage = np.ascontiguousarray(f_tick[:count]), np.ascontiguousarray(f_stage[:count])
        out = np.zeros((count, 3 * n))
        u, tau_e = np.zeros((count, n)), np.zeros((count, n))
        tel = np.zeros((count, 4 * n + 2 * p + 2))
        status = lib.clic_simulate(
            plant.handle, ctrl.handle, k0, count, ticks, dt, sim.substeps, ptr(q), ptr(dq),
            ptr(u_prev), ptr(desired), None if f_tick is None else ptr(f_tick),
            None if f_stage is None else ptr(f_stage), sim.frame_id,
            None if limit is None else ptr(limit), ptr(out), ptr(u), ptr(tau_e), ptr(tel), ptr(done))
        rows = int(done[0])
        sim.check_guard(k0, out[:rows, :n], out[:rows, n:2 * n], u[:rows])  # the first violation wins
        if status:
            t_fail = int(done[1]) * dt
            try:
                check(status)
            except ClicError as exc:
                raise sim.failure(t_fail, str(exc)) from exc
        series = {"t": t, "q": out[:, :n], "dq": out[:, n:2 * n], "ddq": out[:, 2 * n:], "u": u,
                  "tau_e": tau_e, "f_e": np.zeros((count, 3)) if f_tick is None else f_tick,
                  "q_d": desired[:, :n], "dq_d": desired[:, n:2 * n], "ddq_d": desired[:, 2 * n:]}
        series["e"] = imp.error(series["q"], series["dq"], series["ddq"], series["q_d"],
                                series["dq_d"], series["ddq_d"], tau_e)
        series.update(telemetry_of(tel, n, p))
        recorder.add(k0, series)
        if bad is not None:
            raise sim.failure((k0 + bad) * dt, "the desired motion or the force profile is not "
                                               "finite at this tick")
        if progress is not None:
            progress((k0 + count) / ticks)
    ctrl._tel[:] = tel[-1]
    ctrl._stepped = True
    ctrl.desired = ctrl.trajectory(float((ticks - 1) * dt))
