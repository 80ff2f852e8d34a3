"""The compiled twin of a :class:`clic.model.state.Robot`: the same model, evaluated in C++.

The kernel's model is made once per :class:`~clic.model.description.RobotModel` (its Pinocchio model
serialised, its closure point frames, base columns, tolerances and reference assembly, all read
from the description's public fields) and shared; each :class:`NativeRobot` is a state of it,
as a :class:`~clic.model.state.Robot` is of the description. Only the per-tick quantities are
compiled: the regressors (Slotine-Li, momentum, remaining) on the base columns, the full
configuration, the frame Jacobian and the forward dynamics. Everything else (base parameters,
parametrisations, checks) stays in Python; ``tests/test_native.py`` checks both against each
other.
"""

from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import NativeUnavailableError
from ..native import kernel
from ..util.arguments import as_vector, finite_output
from . import closure, state
from .description import RobotModel
from .joint_terms import FRICTION_TERMS
from .state import Robot

__all__ = ["NativeRobot", "kernel_model", "tolerances"]


def tolerances() -> object:
    """The kernel's ``Tolerances``, read by the kernel's own list of field names.

    Each of its FIELDS is the constant of the same name in capitals in clic.model.closure or
    clic.model.state.

    Raises:
        NativeUnavailableError: if the kernel is not installed here.

    """
    K = kernel()
    source = {**vars(closure), **vars(state)}
    missing = [name for name in K.Tolerances.FIELDS if name.upper() not in source]
    if missing:  # a kernel built from other sources than this package's
        raise NativeUnavailableError(
            f"the kernel's tolerances {missing} have no constant in clic.model.closure or "
            "clic.model.state: reinstall clic (pip install -e .) so the kernel is rebuilt")
    return K.Tolerances(**{name: source[name.upper()] for name in K.Tolerances.FIELDS})


#: the kernel's model of each description, made once and dropped with the description
_KERNEL_MODELS: weakref.WeakKeyDictionary[RobotModel, object] = weakref.WeakKeyDictionary()


def kernel_model(description: RobotModel) -> object:
    """The kernel's ``Model`` of a description, made once per description and shared.

    Raises:
        NativeUnavailableError: if the kernel is not installed here.

    """
    made = _KERNEL_MODELS.get(description)
    if made is None:
        made = _KERNEL_MODELS[description] = _make_kernel_model(description)
    return made


def _make_kernel_model(description: RobotModel) -> object:
    if tuple(kernel().FRICTION_TERMS) != FRICTION_TERMS:  # a kernel built from other sources
        raise NativeUnavailableError(
            f"the kernel's friction terms {kernel().FRICTION_TERMS} are not clic's "
            f"{FRICTION_TERMS}: reinstall clic (pip install -e .) so the kernel is rebuilt")
    asm = description.reference_assembly
    closures = description.closures
    pairs = closures.pairs if closures is not None else []
    revolute = closures.revolute.tolist() if closures is not None else []
    return kernel().Model(
        text=description.model.saveToString().encode(), n=description.n,
        independent=description.independent.tolist(), passive=description.passive.tolist(),
        revolute=revolute, pairs=[(int(a), int(b)) for a, b in pairs],
        damping=description.damping, coulomb=description.coulomb, offset=description.offset,
        coulomb_velocity=description.terms.coulomb_velocity,
        friction_joints=description.friction_joints.tolist(),
        friction_terms=description.terms.codes,
        inertial_columns=description.inertial_columns.tolist(),
        friction_columns=description.friction_columns.tolist(),
        armature_columns=description.armature_columns.tolist(), tolerances=tolerances(),
        q0=asm.q, x0=asm.x, S0=asm.S)


class NativeRobot:
    """C++ evaluation of ``robot``'s per-tick model quantities (a state of its own).

    Args:
        robot: the Python model (a state or its description); it is read, never modified.

    Raises:
        NativeUnavailableError: if the kernel is not installed here.

    """

    def __init__(self, robot: Robot | RobotModel) -> None:
        self.description = robot.description if isinstance(robot, Robot) else robot
        self.robot = robot
        self.n, self.nv = self.description.n, self.description.nv
        self.state = kernel().Robot(kernel_model(self.description))

    def _vec(self, name: str, value: ArrayLike) -> NDArray[np.float64]:
        return as_vector(name, value, self.n)

    def regressors(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike
                   ) -> tuple[NDArray, NDArray, NDArray]:
        """Slotine-Li Y, momentum Y_p and remaining Y_o on the base parameters."""
        q, dq = self._vec("q", q), self._vec("dq", dq)
        Y, Yp, Yo = self.state.regressors(q=q, dq=dq, phi1=self._vec("phi1", phi1),
                                          phi2=self._vec("phi2", phi2), with_W=True)
        return (finite_output("regressor", Y, q, dq), finite_output("momentum_regressor", Yp, q, dq),
                finite_output("remaining_regressor", Yo, q, dq))

    def regressor(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Slotine-Li regressor on the base parameters, as :meth:`Robot.regressor`."""
        q, dq = self._vec("q", q), self._vec("dq", dq)
        Y = self.state.regressors(q=q, dq=dq, phi1=self._vec("phi1", phi1),
                                  phi2=self._vec("phi2", phi2), with_W=False)[0]
        return finite_output("regressor", Y, q, dq)

    def momentum_remaining(self, q: ArrayLike, dq: ArrayLike) -> tuple[NDArray, NDArray]:
        """(momentum Y_p, remaining Y_o) on the base parameters (one kinematic pass)."""
        zero = np.zeros(self.n)
        return self.regressors(q, dq, zero, zero)[1:]

    def full_configuration(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tree configuration x at q, as :meth:`Robot.full_configuration`."""
        return self.state.full_configuration(self._vec("q", q))[0]

    def tangent_map(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tangent map S at q, as :meth:`Robot.tangent_map`."""
        return self.state.full_configuration(self._vec("q", q))[1]

    def frame_jacobian3(self, q: ArrayLike, frame: str | int) -> NDArray[np.float64]:
        """(3, n) linear rows of the world-aligned Jacobian of a frame (name or Pinocchio id).

        Raises:
            FrameNotFoundError: for an unknown name or an id out of range, as
                :meth:`Robot.frame_jacobian` (the kernel checks the id too).

        """
        fid = self.description.frame_id(frame)
        return self.state.frame_jacobian3(self._vec("q", q), fid)

    def frame_state(self, q: ArrayLike, frame: str | int) -> tuple[NDArray, NDArray]:
        """(3, n) linear Jacobian and [m] world position of a frame, from one kinematics pass."""
        fid = self.description.frame_id(frame)
        J, p = self.state.frame_state(self._vec("q", q), fid)
        return J, p

    def acceleration_bias(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Tree acceleration bias b(x, S dq) with ddx = S ddq + b, as :meth:`Robot.acceleration_bias`."""
        q, dq = self._vec("q", q), self._vec("dq", dq)
        return finite_output("acceleration_bias", self.state.acceleration_bias(q=q, dq=dq), q, dq)

    def tangent_rate(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """(nv, n) S' = dS/dt at (q, dq), from the remaining regressor's kinematic pass.

        The Python model has no S' of its own (its remaining regressor polarises the tree
        regressors instead): S' e_i is the polarised term 1/4 [b(dq + e_i) - b(dq - e_i)] of
        :meth:`Robot.acceleration_bias`, and the derivative of :meth:`Robot.tangent_map` along dq.
        """
        q, dq = self._vec("q", q), self._vec("dq", dq)
        return finite_output("tangent_rate", self.state.tangent_rate(q=q, dq=dq), q, dq)

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """Acceleration ddq of M ddq + C dq + g + F = tau, as :meth:`Robot.forward_dynamics`."""
        return self.state.forward_dynamics(q=self._vec("q", q), dq=self._vec("dq", dq),
                                           tau=self._vec("tau", tau))

    def __repr__(self) -> str:
        return f"NativeRobot({self.description.name!r}, n={self.n})"
