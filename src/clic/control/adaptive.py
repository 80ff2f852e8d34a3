"""Adaptive impedance control of [24], [25], as reconstructed in docs/design.md section 4.

It needs a real factorisation s^2 + Md^-1 Bd s + Md^-1 Kd = (s + l1)(s + l2) (Case 1:
(s + 3)(s + 7)); a profile without one (Case 2) is refused. With e~ = q - q_d::

    psi' = -l1 psi + Md^-1 tau_e,     z = de~ + l2 e~ - psi

so that (s + l1) z = -Md^-1 e with e the impedance error (5). Slotine-Li on z with reference
velocity v = dq_d - l2 e~ + psi::

    u = Y(v', v, q, dq) theta_hat - K z - tau_e,     theta_hat' = -Gamma Y^T z
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..util.arguments import positive, positive_gain
from .base import ImpedanceController
from .filters import FirstOrder
from .impedance import ImpedanceModel
from .trajectory import Trajectory

__all__ = ["AdaptiveImpedance"]


class AdaptiveImpedance(ImpedanceController):
    """Adaptive impedance controller [24, 25].

    Args:
        K: feedback gain on z (the paper: 2).
        Gamma: learning rate (the paper: 4).
        lambda2: which root of the factorisation multiplies e~ in z: ``"slow"`` (default,
            Case 1: z = de~ + 3 e~ - psi, psi' = -7 psi + Md^-1 tau_e) or ``"fast"``. The
            references leave it open; the slow root keeps z(0) small when q(0) != q_d(0).
        (others as :class:`~clic.control.base.ImpedanceController`)

    Raises:
        FactorisationError: if the impedance has no real factorisation.

    """

    name = "adaptive"

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None, *, K: ArrayLike = 2.0, Gamma: float = 4.0,
                 lambda2: str = "slow") -> None:
        slow, fast = impedance.factorisation()  # refuses Case 2 before anything else
        if lambda2 not in ("slow", "fast"):
            raise ValueError(f"lambda2={lambda2!r}: use 'slow' or 'fast'")
        self.l1, self.l2 = (fast, slow) if lambda2 == "slow" else (slow, fast)
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0)
        self.K, self.Gamma = positive_gain("K", K, robot.n), positive("Gamma", Gamma)
        # psi' = -l1 psi + Md^-1 tau_e, per joint; l1 > 0 since Md, Bd, Kd > 0
        self._psi = [FirstOrder(float(lam), dt, (1,), gain=1.0 / float(lam)) for lam in self.l1]

    @property
    def learning_rate(self) -> float:  # type: ignore[override]
        """Gamma of theta_hat' = -Gamma Y^T z."""
        return float(self.Gamma)

    def feedback_gain(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """K: u = Y theta_hat - K z - tau_e, z = de + lambda2 e - psi."""
        return self.K

    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Start at t with psi = 0 and theta_hat = theta_hat0."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        self.theta_hat = self.theta_hat0.copy()
        self._reference(t, tau_e, True, q, dq)
        for f in self._psi:
            f.x[:] = 0.0
        self._w = tau_e / self.impedance.md
        self._started = False

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Torque for the period starting at t, then theta_hat' = -Gamma Y^T z."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        w = tau_e / self.impedance.md
        if self._started:
            self._reference(t, tau_e, False, q, dq)
            for i, f in enumerate(self._psi):
                f.foh(self._w[i:i + 1], w[i:i + 1])
        self._started, self._w = True, w
        d = self.desired
        psi = np.array([f.x[0] for f in self._psi])
        dpsi = -self.l1 * psi + w
        e, de = q - d.q, dq - d.dq
        z = de + self.l2 * e - psi
        v = d.dq - self.l2 * e + psi
        dv = d.ddq - self.l2 * de + dpsi
        Y = self.Y(q, dq, dv, v)
        u = Y @ self.theta_hat - self.K * z - tau_e
        self._log(q, dq, z=z, psi=psi)
        self.theta_hat = self.theta_hat - self.dt * self.Gamma * (Y.T @ z)
        return u
