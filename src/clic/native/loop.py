"""The sampled-data loop of :meth:`clic.sim.Simulator.run`, compiled, for a :class:`NativeCLIC`.

Python evaluates what the user supplies (the desired motion at every tick, the force profile at
every tick and RK4 stage time, computed with the same expressions as the Python loop); the
kernel then runs controller, torque limit and RK4 plant for the whole run in one call and fills
preallocated arrays. The result is the :class:`~clic.sim.Result` the Python loop would give.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import AssemblyError, SimulationError
from ..forces import sample_forces
from ..trajectory import sample
from .controller import NativeCLIC, telemetry_of
from .robot import NativeRobot, check, ptr

if TYPE_CHECKING:
    from ..sim import Simulator

__all__ = ["run_native"]


def _forces(sim: Simulator, ticks: int) -> tuple[NDArray | None, NDArray | None]:
    """f_e at every tick and at every RK4 stage time t + j h + {0, h/2, h} (same expressions)."""
    if sim.force is None:
        return None, None
    dt, sub = sim.dt, sim.substeps
    h = dt / sub
    t = np.arange(ticks) * dt
    tj = t[:-1, None] + np.arange(sub) * h  # (ticks - 1, substeps)
    stages = np.stack([tj, tj + 0.5 * h, tj + h], axis=-1)
    return (np.ascontiguousarray(sample_forces(sim.force, t)),
            np.ascontiguousarray(sample_forces(sim.force, stages)))


def run_native(sim: Simulator, plant: NativeRobot, q0: NDArray, dq0: NDArray, ticks: int
               ) -> dict[str, NDArray]:
    """Run ``ticks`` control periods in the kernel; returns the logged series.

    Raises:
        SimulationError: non-finite torque, diverged state or a plant outside its workspace
            (the message names the time, like the Python loop's).

    """
    ctrl = sim.controller
    assert isinstance(ctrl, NativeCLIC)
    n, p, dt = plant.n, ctrl.p, sim.dt
    t = np.arange(ticks) * dt
    desired = np.ascontiguousarray(np.hstack(sample(ctrl.trajectory, t)), dtype=float)
    f_tick, f_stage = _forces(sim, ticks)
    limit = None if sim.torque_limit is None else np.ascontiguousarray(sim.torque_limit, dtype=float)
    out = np.zeros((ticks, 3 * n))
    u, tau_e = np.zeros((ticks, n)), np.zeros((ticks, n))
    tel = np.zeros((ticks, 4 * n + 2 * p + 2))
    done = np.zeros(1, dtype=np.intc)
    q0c, dq0c = np.ascontiguousarray(q0, dtype=float), np.ascontiguousarray(dq0, dtype=float)
    status = ctrl._lib.clic_simulate(
        plant.handle, ctrl.handle, ticks, dt, sim.substeps, ptr(q0c), ptr(dq0c), ptr(desired),
        None if f_tick is None else ptr(f_tick), None if f_stage is None else ptr(f_stage), sim._fid,
        None if limit is None else ptr(limit), ptr(out), ptr(u), ptr(tau_e), ptr(tel), ptr(done))
    if status:
        t_fail = int(done[0]) * dt
        try:
            check(status)
        except AssemblyError as exc:
            raise SimulationError(f"the plant left its workspace at t={t_fail:.4f} s: {exc}") from None
        except Exception as exc:  # non-finite torque or diverged state
            raise SimulationError(f"{ctrl.name}: {exc}; lower the gains or raise the control rate") from None
    ctrl._tel[:] = tel[-1]
    ctrl._stepped = True
    ctrl.desired = ctrl.trajectory(float(t[-1]))
    series = {"t": t, "q": out[:, :n], "dq": out[:, n:2 * n], "ddq": out[:, 2 * n:], "u": u,
              "tau_e": tau_e,
              "f_e": np.zeros((ticks, 3)) if f_tick is None else f_tick,
              "q_d": desired[:, :n], "dq_d": desired[:, n:2 * n], "ddq_d": desired[:, 2 * n:]}
    series.update(telemetry_of(tel, n, p))
    imp = sim.impedance
    series["e"] = imp.error(series["q"], series["dq"], series["ddq"], series["q_d"],
                            series["dq_d"], series["ddq_d"], tau_e)
    return {key: np.ascontiguousarray(v, dtype=float) for key, v in series.items()}
