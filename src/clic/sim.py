"""The sampled-data closed loop: controller at a fixed rate, torque held, plant by RK4.

Each control tick k at t_k = k dt: the interaction torque tau_e = J(q)^T f_e(t) is measured at
the named frame, the controller returns u (clipped to the torque limits, if any), and the
plant's true dynamics M ddq + C dq + g + F = u + tau_e are integrated by RK4 over the period
(``substeps`` RK4 steps) with u held and f_e(t) evaluated at each stage. The plant is the
reduced closed-loop model (the passive joints solved at every stage). Pinocchio's constraint
dynamics of the tree is not used as the plant: at the five-bar's flat configuration (q1 = q2,
crossed by the paper's trajectory) the tree has an instantaneous extra degree of freedom and
the KKT solution leaves the parallelogram branch, which the real mechanism never does.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controllers.base import Controller
from .errors import AssemblyError, NonFiniteError, ShapeError, SimulationError
from .forces import ForceProfile
from .impedance import ImpedanceModel
from .metrics import compute_metrics
from .model import Robot
from .native import use_native
from .validation import as_vector, positive

__all__ = ["Result", "Simulator"]

#: series every Result holds (one row per tick)
REQUIRED = ("t", "q", "dq", "ddq", "u", "tau_e", "f_e", "q_d", "dq_d", "ddq_d", "q_r", "e",
            "e2", "theta_hat")


@dataclass
class Result:
    """Every time series of a run, its parameters, and its metrics.

    Attributes:
        series: name -> array with one row per tick (``t``, ``q``, ``dq``, ``ddq`` (the
            acceleration at t_k just before the torque update, with u_{k-1} held), ``u``,
            ``tau_e``, ``f_e``, ``q_d``, ``q_r``, ``e`` (impedance error (5)), ``e2``,
            ``theta_hat``, plus what the controller logs: ``lambda_min``, ``beta``, ...).
        theta_true: true parameters in the controller's parametrisation.
        params: JSON-serialisable description (robot, controller, rate, gains, T_e, ...).

    """

    series: dict[str, NDArray[np.float64]]
    theta_true: NDArray[np.float64]
    params: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> NDArray[np.float64]:
        series = self.__dict__.get("series", {})
        if name in series:
            return series[name]
        raise AttributeError(f"Result has no series {name!r}; it has {sorted(series)}")

    @property
    def T_e(self) -> float | None:
        """[s] excitation instant (None if never found or not applicable)."""
        return self.params.get("T_e")

    def metrics(self) -> dict[str, float | None]:
        """The figures of merit of :mod:`clic.metrics`."""
        s = self.series
        return compute_metrics(s["t"], s["e"], s["u"], s["theta_hat"], self.theta_true, self.T_e)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a ``.npz`` (no pickle): every series, ``theta_true`` and ``params`` as JSON."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **self.series, theta_true=self.theta_true,
                            params=np.array(json.dumps(self.params)))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Read a file written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as data:
            series = {k: data[k] for k in data.files if k not in ("theta_true", "params")}
            return cls(series, data["theta_true"], json.loads(str(data["params"])))

    def __repr__(self) -> str:
        p = self.params
        return (f"Result(robot={p.get('robot')!r}, controller={p.get('controller')!r}, "
                f"rate={p.get('rate_hz')} Hz, ticks={self.series['t'].size})")


class Simulator:
    """Sampled-data closed loop of ``plant`` and ``controller``.

    Args:
        plant: the true robot (a separate instance from the controller's model).
        controller: the controller; its impedance defines the logged impedance error.
        impedance: target impedance (for the error (5)).
        force: interaction force profile f_e(t) [N] (world frame), or None.
        frame: frame where the force acts (required with ``force``).
        dt: [s] control period (default 1 ms).
        substeps: RK4 steps per control period.
        torque_limit: [N m] optional symmetric limit on u (scalar or per joint).
        backend: ``"auto"`` / ``"native"`` run the whole loop compiled when the controller is a
            :class:`~clic.native.controller.NativeCLIC` (and, for any other controller, the
            plant's forward dynamics); ``"python"`` runs the reference loop (:mod:`clic.native`).

    """

    def __init__(self, plant: Robot, controller: Controller, impedance: ImpedanceModel,
                 force: ForceProfile | None = None, frame: str | None = None, dt: float = 1e-3,
                 substeps: int = 1, torque_limit: ArrayLike | None = None,
                 backend: str = "auto") -> None:
        self.plant, self.controller, self.impedance = plant, controller, impedance
        self.dt = positive("dt", dt)
        if int(substeps) < 1:
            raise ShapeError(f"substeps={substeps} must be >= 1")
        self.substeps = int(substeps)
        if force is not None and frame is None:
            raise ShapeError("a force profile needs the frame it acts on: pass frame=...")
        # unknown frame: FrameNotFoundError listing the frames
        self._fid = plant._frame_id(frame) if frame is not None else -1
        self.force, self.frame = force, frame
        self.torque_limit = (None if torque_limit is None else
                             np.broadcast_to(np.asarray(torque_limit, float), (plant.n,)).copy())
        self.native_plant = None
        if use_native(backend):
            from .native.robot import NativeRobot

            self.native_plant = NativeRobot(plant)
        self._fd = (self.native_plant.forward_dynamics if self.native_plant is not None
                    else plant.forward_dynamics)

    @property
    def _compiled_loop(self) -> bool:
        """Whether run() goes through the compiled loop (a compiled plant and a NativeCLIC)."""
        from .native.controller import NativeCLIC

        return self.native_plant is not None and isinstance(self.controller, NativeCLIC)

    def tau_e(self, t: float, q: NDArray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Interaction torque J^T f_e and the force f_e at time t, configuration q."""
        if self.force is None:
            return np.zeros(self.plant.n), np.zeros(3)
        f = np.asarray(self.force(t), dtype=float)
        assert self.frame is not None
        if self.native_plant is not None:
            return self.native_plant.frame_jacobian3(q, self._fid).T @ f, f
        return self.plant.frame_jacobian(q, self.frame)[:3].T @ f, f


    def _accel(self, t: float, q: NDArray, dq: NDArray, u: NDArray) -> NDArray[np.float64]:
        return self._fd(q, dq, u + self.tau_e(t, q)[0])

    def _rk4(self, t: float, q: NDArray, dq: NDArray, u: NDArray, h: float):  # type: ignore[no-untyped-def]
        a1 = self._accel(t, q, dq, u)
        q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
        a2 = self._accel(t + 0.5 * h, q2, v2, u)
        q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
        a3 = self._accel(t + 0.5 * h, q3, v3, u)
        q4, v4 = q + h * v3, dq + h * a3
        a4 = self._accel(t + h, q4, v4, u)
        return (q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4),
                dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))

    def run(self, q0: ArrayLike, dq0: ArrayLike, duration: float,
            progress: Callable[[float], None] | None = None) -> Result:
        """Simulate ``duration`` seconds from (q0, dq0); returns the logged :class:`Result`.

        Raises:
            SimulationError: if the state becomes non-finite or the plant cannot be assembled.

        """
        n = self.plant.n
        q = as_vector("q0", q0, n).copy()
        dq = as_vector("dq0", dq0, n).copy()
        duration = positive("duration", duration)
        ticks = int(round(duration / self.dt)) + 1
        ctrl, imp = self.controller, self.impedance
        log: dict[str, list] = {}
        h = self.dt / self.substeps
        wall = time.perf_counter()
        u_prev: NDArray[np.float64] | None = None
        if self._compiled_loop:
            from .native.loop import run_native

            assert self.native_plant is not None
            series = run_native(self, self.native_plant, q, dq, ticks)
            if progress is not None:
                progress(1.0)
            return self._result(series, duration, wall)
        for k in range(ticks):
            t = k * self.dt
            tau_e, f_e = self.tau_e(t, q)
            if k == 0:
                ctrl.reset(t, q, dq, tau_e)
            u = np.asarray(ctrl.step(t, q, dq, tau_e), dtype=float)
            if not np.all(np.isfinite(u)):
                raise SimulationError(f"{ctrl.name}: non-finite torque {u} at t={t:.4f} s")
            if self.torque_limit is not None:
                u = np.clip(u, -self.torque_limit, self.torque_limit)
            # the acceleration just before this torque update (u of the previous period
            # still held), so that e includes what the sample-and-hold costs
            ddq = self._fd(q, dq, (u if u_prev is None else u_prev) + tau_e)
            u_prev = u
            d = getattr(ctrl, "desired", None)
            row = {"t": t, "q": q.copy(), "dq": dq.copy(), "ddq": ddq, "u": u, "tau_e": tau_e,
                   "f_e": f_e}
            if d is not None:
                row.update(q_d=d.q, dq_d=d.dq, ddq_d=d.ddq,
                           e=imp.error(q, dq, ddq, d.q, d.dq, d.ddq, tau_e))
            row.update(ctrl.telemetry)
            for key, value in row.items():
                log.setdefault(key, []).append(np.copy(value))
            if k == ticks - 1:
                break
            try:
                for j in range(self.substeps):
                    q, dq = self._rk4(t + j * h, q, dq, u, h)
            except AssemblyError as exc:
                raise SimulationError(f"the plant left its workspace at t={t:.4f} s: {exc}") from None
            except NonFiniteError:
                raise SimulationError(
                    f"{ctrl.name}: the closed loop diverged at t={t:.4f} s (non-finite state "
                    "inside the RK4 step): lower the gains or raise the control rate") from None
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                raise SimulationError(f"{ctrl.name}: the state diverged at t={t:.4f} s (q={q})")
            if progress is not None and k % 200 == 0:
                progress(k / (ticks - 1))
        if progress is not None:
            progress(1.0)
        series = {k: np.asarray(v, dtype=float) for k, v in log.items()}
        return self._result(series, duration, wall)

    def _result(self, series: dict[str, NDArray], duration: float, wall: float) -> Result:
        ctrl, imp = self.controller, self.impedance
        missing = [k for k in REQUIRED if k not in series]
        if missing:
            raise SimulationError(f"{ctrl.name} did not log {missing}")
        par = getattr(ctrl, "par", None)
        theta_true = par.theta_true if par is not None else np.zeros(0)
        T_e = getattr(ctrl, "T_e", None)
        params = {"robot": self.plant.name, "controller": ctrl.name, "dt": self.dt,
                  "rate_hz": round(1.0 / self.dt), "substeps": self.substeps,
                  "duration": duration, "frame": self.frame, "T_e": T_e,
                  "impedance": {"Md": imp.md.tolist(), "Bd": imp.bd.tolist(), "Kd": imp.kd.tolist()},
                  "parameter_names": list(par.names) if par is not None else [],
                  "backend": "native" if self._compiled_loop else "python",
                  "wall_time_s": time.perf_counter() - wall}
        return Result(series, np.asarray(theta_true, dtype=float), params)
