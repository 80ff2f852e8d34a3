"""The CLIC controller with its tick compiled: same arguments, same law, one C++ call per tick.

:class:`NativeCLIC` is not a subclass of :class:`~clic.control.clic.CLIC`: both implement
the :class:`~clic.control.base.Controller` protocol from the same problem
(:class:`~clic.control.base.ImpedanceSetup`) and the same checked
:class:`~clic.control.clic.CLICGains`. The constants the tick needs (reference-generator
exponentials, filter weights, window length, parametrisation) are computed by the same Python
functions the reference implementation uses; the kernel then does the regressors, the filtered
regressor, the window, T_e and the parameter update (``tests/test_native.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.native_robot import NativeRobot
from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..native import kernel
from ..native.layout import split
from ..util.arguments import as_vector
from .base import ImpedanceSetup
from .cartesian import CartesianImpedance, cartesian_constants
from .clic import NOISE_TIME, CLICGains, CLICLoopGains, clic_gains
from .excitation import LAMBDA_STRIDE, window_periods
from .filters import first_order_weights
from .impedance import ImpedanceModel, reference_matrices
from .native_motion import compile_motion
from .trajectory import Desired, Trajectory

__all__ = ["NativeCLIC"]


class NativeCLIC(CLICLoopGains, ImpedanceSetup):
    """CLIC, Eqs. (12), (13), (21), with its tick in the compiled kernel.

    Args:
        robot, impedance, trajectory, dt, parametrisation, theta_hat0, gains, cartesian,
            overrides: as :class:`~clic.control.clic.CLIC`.

    Raises:
        NativeUnavailableError: if the kernel is not installed here.

    """

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None, gains: CLICGains | None = None,
                 cartesian: CartesianImpedance | None = None, **overrides: object) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0)
        self.cartesian = cartesian
        self.gains = g = clic_gains(robot.n, gains, overrides)
        self.name = g.name
        self.native_robot = NativeRobot(robot)
        ref = reference_matrices(impedance, dt)
        w = first_order_weights(g.alpha, dt)
        K = kernel()
        constants = K.ClicConstants(
            T=self.par.T, k1=g.k1, k2=g.k2, gamma=g.gamma, k_p=g.k_p, eps=g.eps, alpha=g.alpha,
            rho=g.rho, rate=g.rate or 0.0, relearn=g.relearn or 0.0, encourage=g.encourage,
            rule_max=g.te_rule == "max", stride=LAMBDA_STRIDE,
            window=window_periods(dt, g.tau_d, robot.n, self.p), dt=dt, Phi=ref.Phi, G0=ref.G0,
            G1=ref.G1, md=impedance.md, bd=impedance.bd, kd=impedance.kd, decay=w.decay,
            b_zoh=w.b_zoh, b0=w.b0, b1=w.b1, theta0=self.theta_hat0,
            learn_applied=g.learn_from == "applied", beta_filtered=g.beta_filter is not None,
            beta_deadzone=g.beta_deadzone is not None,
            beta_a=0.0 if g.beta_filter is None else float(np.exp(-g.beta_filter * dt)),
            beta_kappa=g.beta_deadzone or 0.0, noise_w=1.0 - float(np.exp(-dt / NOISE_TIME)))
        if cartesian is None:
            self.kernel = K.Clic(self.native_robot.state, constants)
        else:  # the reference's kinematics on a state of its own, as CartesianReference's
            self._reference_robot = NativeRobot(robot)
            self.kernel = K.Clic(self.native_robot.state, constants,
                                 self._reference_robot.state, cartesian_constants(
                                     K, robot, cartesian, dt))
        self._telemetry = K.TELEMETRY
        self._last: NDArray[np.float64] | None = None  # the last tick's telemetry row
        self._motion: Any | None = None  # the kernel's copy of self.trajectory, if it has one
        self._motion_of: Trajectory | None = None  # the trajectory it was compiled from

    # read from the kernel: a tick only copies the state in and the torque out
    @property
    def T_e(self) -> float | None:
        """[s] the excitation instant found so far (None before it)."""
        if self._last is None:
            return None
        T_e = float(split(self._telemetry, self._last, self.robot.n, self.p)["T_e"])
        return None if np.isnan(T_e) else T_e

    @property
    def telemetry(self) -> dict[str, NDArray]:  # type: ignore[override]
        """The last tick's internals (q_r, dq_r, theta_hat before the update, e2, beta, e_p, ...)."""
        if self._last is None:
            return {}
        series = split(self._telemetry, self._last, self.robot.n, self.p)
        series.pop("T_e")
        return series

    @property
    def relearn_residual(self) -> float:
        """The re-learning rule's last relative residual r (0 before it is first computed)."""
        return float(self.kernel.residual)

    @property
    def rearm_times(self) -> list[float]:
        """[s] the instants the re-learning rule re-armed the excitation window."""
        return list(self.kernel.rearms)

    @telemetry.setter
    def telemetry(self, value: dict) -> None:
        if value:
            raise AttributeError("NativeCLIC's telemetry comes from the kernel; it cannot be set")

    @property
    def theta_hat(self) -> NDArray[np.float64]:
        """The current estimate (after the last update); settable, as on the Python CLIC."""
        return np.asarray(self.kernel.theta)

    @theta_hat.setter
    def theta_hat(self, value: ArrayLike) -> None:
        self.kernel.theta = as_vector("theta_hat", value, self.p, "the parametrisation has p")

    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Start at t with q_r = q, dq_r = dq and all filters at rest."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        self.desired = d = self.trajectory(t)
        self.kernel.reset(q=q, dq=dq, tau_e=tau_e, q_d=d.q, dq_d=d.dq, ddq_d=d.ddq)
        self._last = None

    @property
    def desired(self) -> Desired:
        """The desired motion at the last tick (read from the kernel when it evaluated it)."""
        if self._desired is None:
            self._desired = Desired(*self.kernel.last_desired)
        return self._desired

    @desired.setter
    def desired(self, value: Desired) -> None:
        self._desired = value

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Torque for the period starting at t, then the parameter update (compiled).

        A trajectory of :mod:`clic.control.trajectory`'s families is evaluated in the kernel
        (:mod:`clic.control.native_motion`), any other in Python.
        """
        q, dq, tau_e = self.measured(q, dq, tau_e)
        if self.trajectory is not self._motion_of:  # compiled once per trajectory object
            self._motion, self._motion_of = compile_motion(self.trajectory), self.trajectory
        if self._motion is not None:
            try:
                u, self._last = self.kernel.step_motion(self._motion, t, q, dq, tau_e)
            except BaseException:  # desired: what the kernel evaluated last, if it did
                if len(self.kernel.last_desired[0]):
                    self._desired = None
                raise
            self._desired = None
            return u
        self.desired = d = self.trajectory(t)
        u, self._last = self.kernel.step(t=t, q=q, dq=dq, tau_e=tau_e, q_d=d.q, dq_d=d.dq,
                                         ddq_d=d.ddq)
        return u

    def torque_applied(self, u: ArrayLike) -> None:
        """The torque that acts over the period just commanded, as :meth:`CLIC.torque_applied`."""
        self.kernel.applied(u=as_vector("u", u, self.robot.n))

    def finish_run(self, t_last: float, telemetry_row: NDArray[np.float64]) -> None:
        """After the compiled loop ran the kernel: the state the last tick left (for T_e, ...)."""
        self._last = np.array(telemetry_row, dtype=float)
        self.desired = self.trajectory(t_last)

    def __repr__(self) -> str:
        return (f"NativeCLIC(robot={self.robot.name!r}, {self.impedance}, dt={self.dt}, "
                f"gains={self.gains})")
