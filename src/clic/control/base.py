"""The controller protocol and the machinery every impedance controller shares.

A controller has ``reset(t, q, dq, tau_e)`` and ``step(t, q, dq, tau_e) -> u``; it is called
once per control period with the measured state and interaction torque, and returns the torque
held until the next call. It sees the robot's *structure* (its regressor) and never the true
parameters, except the computed-torque oracle, which is given them explicitly.

``telemetry`` holds what the controller chooses to log (reference, errors, estimates, ...).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..util.arguments import all_finite, as_vector, positive
from .impedance import ImpedanceModel, ReferenceGenerator
from .trajectory import Desired, Trajectory

_F64 = np.dtype(np.float64)

__all__ = ["Controller", "ImpedanceController", "ImpedanceSetup", "RegressorModel"]


class RegressorModel(Protocol):
    """What evaluates the Slotine-Li regressor on the base parameters."""

    def regressor(self, q: NDArray, dq: NDArray, phi1: NDArray, phi2: NDArray) -> NDArray:
        """Y with Y theta_b = M phi1 + C(q, dq) phi2 + g + F."""
        ...


class Controller(ABC):
    """The protocol of a sampled-data controller (Python or compiled).

    Attributes:
        name: short name, used in logs and errors.
        telemetry: what the last tick chooses to log (name -> array).
        desired: the desired motion at the last tick (impedance controllers).

    """

    name: str = "controller"
    telemetry: dict[str, NDArray[np.float64] | float]

    @abstractmethod
    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Initialise at time t [s] from the measured state."""

    @abstractmethod
    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Control torque u [N m] for the period starting at t."""

    def torque_applied(self, u: ArrayLike) -> None:  # noqa: B027 (an observer: optional)
        """[N m] the torque that acts over the period just commanded, after the drives.

        The simulator reports it after every :meth:`step` (on a robot: the measured or reported
        joint torque). A controller that learns from the torque that acted keeps it (CLIC with
        ``learn_from="applied"``); the others need not know it.
        """


class ImpedanceSetup(Controller):
    """What every impedance controller holds, Python or compiled: the problem it solves.

    Args:
        robot: the controller's model (structure only; a separate instance from the plant's).
        impedance: target impedance.
        trajectory: desired motion q_d(t).
        dt: [s] control period.
        parametrisation: theta_b = T theta' (default: the robot's base parameters).
        theta_hat0: initial estimate theta'(0) (default: zeros).

    """

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None) -> None:
        if impedance.n != robot.n or trajectory.n != robot.n:
            from ..errors import ShapeError

            raise ShapeError(
                f"impedance.n={impedance.n}, trajectory.n={trajectory.n} but robot.n={robot.n}")
        self.robot = robot
        self.impedance = impedance
        self.trajectory = trajectory
        self.dt = positive("dt", dt)
        self.par = parametrisation or robot.parametrisation()
        self.p = self.par.size
        self.theta_hat0 = (np.zeros(self.p) if theta_hat0 is None
                           else as_vector("theta_hat0", theta_hat0, self.p,
                                             "the parametrisation has p").copy())
        self.desired: Desired = trajectory(0.0)
        self.telemetry = {}

    def measured(self, q: ArrayLike, dq: ArrayLike, tau_e: ArrayLike
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The measured state and interaction torque, checked (shape n, finite).

        Raises:
            ShapeError, NonFiniteError: as the robot model would, on both backends.

        """
        n = self.robot.n
        f64 = _F64
        if (type(q) is np.ndarray and type(dq) is np.ndarray and type(tau_e) is np.ndarray
                and q.shape == dq.shape == tau_e.shape == (n,)
                and q.dtype is f64 and dq.dtype is f64 and tau_e.dtype is f64
                and all_finite(q, dq, tau_e)):  # the control loop's fast path
            return q, dq, tau_e
        return as_vector("q", q, n), as_vector("dq", dq, n), as_vector("tau_e", tau_e, n)

    #: the adaptation's learning rate (gamma of theta_hat' = gamma Y^T e2), None: no adaptation
    learning_rate: float | None = None

    def feedback_gain(self, q: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """[N m s/rad] the velocity-error feedback gain per joint at q (None: not known).

        What the sampled-data bound dt k / m of :mod:`clic.sim.diagnosis` is computed from.
        """
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(robot={self.robot.name!r}, {self.impedance}, dt={self.dt})"


class ImpedanceController(ImpedanceSetup):
    """The Python controllers' shared parts: reference generator (6), parametrised regressor.

    Args: as :class:`ImpedanceSetup`.

    """

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0)
        self.theta_hat = self.theta_hat0.copy()
        self.reference = ReferenceGenerator(impedance, dt)
        self._compiled: RegressorModel | None = None

    @property
    def compiled_model(self) -> bool:
        """Whether the regressor is evaluated by a compiled model (:meth:`use_compiled_model`)."""
        return self._compiled is not None

    def use_compiled_model(self, model: RegressorModel) -> None:
        """Evaluate the regressor with ``model`` instead of the Python model.

        ``model`` is a :class:`~clic.model.native_robot.NativeRobot` of the same robot: the same
        function, compiled.
        """
        self._compiled = model

    def Y(self, q: NDArray, dq: NDArray, phi1: NDArray, phi2: NDArray) -> NDArray[np.float64]:
        """Regressor in the controller's parametrisation, Y_b T."""
        model = self._compiled or self.robot
        return model.regressor(q, dq, phi1, phi2) @ self.par.T

    def _reference(self, t: float, tau_e: NDArray, first: bool, q: NDArray, dq: NDArray) -> None:
        """Advance (or, at reset, initialise) q_r to time t with the measured tau_e."""
        self.desired = d = self.trajectory(t)
        self.reference.update(d, tau_e, q, dq, first)  # at reset q_r(0) = q(0), dq_r(0) = dq(0)

    def _log(self, q: NDArray, dq: NDArray, **values: NDArray | float) -> None:
        """Record this tick's internals; e2 defaults to (dq_r - dq) + (q_r - q) (k1 = 1)."""
        ref = self.reference
        values.setdefault("e2", (ref.dq_r - dq) + (ref.q_r - q))
        self.telemetry = {"q_r": ref.q_r.copy(), "dq_r": ref.dq_r.copy(),
                          "theta_hat": self.theta_hat.copy(), **values}
