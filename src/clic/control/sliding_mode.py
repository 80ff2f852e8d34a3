"""Sliding-mode impedance control [19] and robust impedance control [20] (docs/design.md section 4).

Both use e~ = q - q_d, the switching function r = de~ + z and the impedance filter::

    z' = A z + K_pz e~ + K_vz de~ - K_fz tau_e

r = 0 gives the target impedance exactly when A - K_vz = -Md^-1 Bd, K_pz = Md^-1 Kd,
K_fz = Md^-1; with the paper's K_vz = 0, A = -Md^-1 Bd (Case 2: A = -10 I, K_pz = 30 I, K_fz = I).
With e_eq = dq_d - z and its derivative de_eq = ddq_d - z', and theta_hat fixed at theta_hat0:

* [19], Eq. (39): u = Y(de_eq, e_eq) theta_hat - K_r r - tau_e - delta o sgn(r), with the
  switching gain delta_i = delta0 + bound * ||Y_i||, which exceeds
  |delta~_i| = |Y_i (theta - theta_hat)| whenever ||theta - theta_hat|| <= bound (the paper's
  1.08 bounds ||theta - theta_hat0|| = 0.887);
* [20], Eqs. (40)-(42): u = Y(de_eq, e_eq)(theta_hat + a) - K_r r - tau_e with
  a = -bound Y^T r / max(||Y^T r||, boundary); boundary = 0 is the pure law (41), 0.01 the
  boundary layer (42).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..util.arguments import positive
from .base import ImpedanceController
from .filters import FirstOrder
from .impedance import ImpedanceModel
from .trajectory import Trajectory

__all__ = ["RobustImpedance", "SlidingModeImpedance"]


class _SwitchingSurface(ImpedanceController):
    """Shared z-filter and switching function r."""

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None, theta_hat0: ArrayLike | None,
                 K_r: float, bound: float, K_vz: float = 0.0) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0)
        self.K_r = positive("K_r", K_r)
        self.bound = positive("bound", bound, allow_zero=True)
        imp = impedance
        self.A = -imp.bd / imp.md + K_vz
        self.K_pz, self.K_vz, self.K_fz = imp.kd / imp.md, np.full(imp.n, K_vz), 1.0 / imp.md
        if np.any(self.A >= 0):
            raise ValueError(f"A = K_vz - Md^-1 Bd = {self.A} must be negative: lower K_vz")
        # z' = A z + w per joint: the low-pass with pole -A and gain -1/A
        self._z = [FirstOrder(-a, dt, (1,), gain=-1.0 / a) for a in self.A]

    def feedback_gain(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """K_r on every joint: u = ... - K_r r, r = de + z."""
        return np.full(self.robot.n, self.K_r)

    def _w(self, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        d = self.desired
        return self.K_pz * (q - d.q) + self.K_vz * (dq - d.dq) - self.K_fz * tau_e

    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Start with z chosen so that r(0) = 0 (the sliding surface at t = 0)."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        self.theta_hat = self.theta_hat0.copy()
        self._reference(t, tau_e, True, q, dq)
        z0 = -(dq - self.desired.dq)
        for i, f in enumerate(self._z):
            f.x[:] = z0[i]
        self._wk = self._w(q, dq, tau_e)
        self._started = False

    def _surface(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray):  # type: ignore[no-untyped-def]
        if self._started:
            self._reference(t, tau_e, False, q, dq)
        w = self._w(q, dq, tau_e)
        if self._started:
            for i, f in enumerate(self._z):
                f.foh(self._wk[i:i + 1], w[i:i + 1])
        self._started, self._wk = True, w
        d = self.desired
        z = np.array([f.x[0] for f in self._z])
        dz = self.A * z + w
        r = (dq - d.dq) + z
        e_eq, de_eq = d.dq - z, d.ddq - dz
        return r, e_eq, de_eq, self.Y(q, dq, de_eq, e_eq)


class SlidingModeImpedance(_SwitchingSurface):
    """Sliding-mode impedance controller [19], Eq. (39).

    Args:
        K_r: gain on r (the paper: 5).
        bound: bound on ||theta - theta_hat0|| used for the switching gain (the paper's 1.08).
        delta0: [N m] margin added to the switching gain.

    """

    name = "smc"

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None, *, K_r: float = 5.0, bound: float = 1.08,
                 delta0: float = 0.05) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0, K_r, bound)
        self.delta0 = positive("delta0", delta0, allow_zero=True)

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Torque of Eq. (39) for the period starting at t."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        r, _, _, Y = self._surface(t, q, dq, tau_e)
        delta = self.delta0 + self.bound * np.linalg.norm(Y, axis=1)
        u = Y @ self.theta_hat - self.K_r * r - tau_e - delta * np.sign(r)
        self._log(q, dq, r=r, delta=delta)
        return u


class RobustImpedance(_SwitchingSurface):
    """Robust impedance controller [20], Eqs. (40)-(42).

    Args:
        K_r: gain on r (the paper: 5).
        bound: radius of the robust term a (the paper: 1.08).
        boundary: width of the boundary layer of (42) (the paper: 0.01; 0 gives (41)).

    """

    name = "robust"

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None, *, K_r: float = 5.0, bound: float = 1.08,
                 boundary: float = 0.01) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0, K_r, bound)
        self.boundary = positive("boundary", boundary, allow_zero=True)
        if self.boundary == 0.0:
            self.name = "robust_pure"

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Torque of Eq. (40) with a from (41) or (42) for the period starting at t."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        r, _, _, Y = self._surface(t, q, dq, tau_e)
        g = Y.T @ r
        norm = float(np.linalg.norm(g))
        denom = max(norm, self.boundary)
        a = -self.bound * g / denom if denom > 0 else np.zeros_like(g)
        u = Y @ (self.theta_hat + a) - self.K_r * r - tau_e
        self._log(q, dq, r=r, a=a)
        return u
