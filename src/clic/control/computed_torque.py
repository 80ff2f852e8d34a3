"""Computed-torque impedance control with the exact model: the ideal the others aim at.

It imposes the target impedance (4) by inverse dynamics::

    ddq* = ddq_d + Md^-1 [Bd (dq_d - dq) + Kd (q_d - q) + tau_e]
    u    = Y(ddq*, dq, q, dq) theta - tau_e

It is the one controller given the true parameters (``theta``), explicitly: an oracle that
shows what the sample-and-hold alone costs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.regressor import Parametrisation
from ..model.state import Robot
from .base import ImpedanceController
from .impedance import ImpedanceModel
from .trajectory import Trajectory

__all__ = ["ComputedTorqueImpedance"]


class ComputedTorqueImpedance(ImpedanceController):
    """Exact-model computed-torque impedance controller (the ideal reference point).

    Args:
        theta: the true parameters in the parametrisation (the oracle's knowledge).

    """

    name = "ct"

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta: ArrayLike | None = None) -> None:
        par = parametrisation or robot.parametrisation()
        super().__init__(robot, impedance, trajectory, dt, par,
                         par.theta_true if theta is None else theta)

    def feedback_gain(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """M(q) Md^-1 Bd, per joint: the inverse dynamics of ddq = ... + Md^-1 Bd (dq_d - dq)."""
        M = self.robot.mass_matrix(q)
        return np.diag(M) * self.impedance.bd / self.impedance.md

    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Start at t (q_r is logged for comparison)."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        self._reference(t, tau_e, True, q, dq)
        self._started = False

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray:
        """Inverse-dynamics torque imposing (4) over the period starting at t."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        if self._started:
            self._reference(t, tau_e, False, q, dq)
        self._started = True
        d, imp = self.desired, self.impedance
        ddq = d.ddq + (imp.bd * (d.dq - dq) + imp.kd * (d.q - q) + tau_e) / imp.md
        u = self.Y(q, dq, ddq, dq) @ self.theta_hat - tau_e
        self._log(q, dq)
        return u
