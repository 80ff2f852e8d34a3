"""The plant: the true robot, which need not be the controller's model.

A :class:`Plant` is the URDF plus what the controller's model does not know (docs/design.md
section 7):

* a :class:`Payload` (mass, centre of mass and inertia at a named frame), rigidly attached at
  ``t_on`` and optionally removed at ``t_off``: the plant switches between two descriptions at
  those instants, with the state (q, dq) continuous;
* link inertias scaled by given factors (mass and rotational inertia, centre of mass kept);
* armature (rotor inertia reflected through the gear) on the actuated joints, added to the
  mass matrix by Pinocchio's CRBA and RNEA;
* Coulomb friction on the actuated joints, tau_c = -f_c tanh(dq / v_c), smooth so that RK4
  integrates it, added by the simulator to the plant's input on both backends.

A controller's model loaded with those terms as parameters (``load_robot(...,
friction="viscous+coulomb", armature=True)``, :mod:`clic.model.joint_terms`) can express the
armature and the Coulomb friction: :meth:`Plant.truth` then counts them in the plant's true
parameters, and names them as unmodelled otherwise.

The changes are applied to the Pinocchio model before the description's base parameters are
identified, so ``Plant.robot_at(t).theta`` is the plant's true parameter vector in its own
base; :meth:`Plant.theta_in` expresses it in the controller's base.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidGainError, UnknownNameError, UrdfError
from ..model.description import RobotModel
from ..model.joint_terms import COULOMB_VELOCITY
from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..util.arguments import positive, positive_gain, real_array, vector3

__all__ = ["Payload", "Plant", "PlantChanges", "PlantTruth"]

#: relative residual above which a parametrisation does not express the plant's parameters
EXPRESS_RTOL = 1e-9


@dataclass(frozen=True)
class Payload:
    """A rigid body attached to the robot at ``frame``.

    Attributes:
        mass: [kg] (> 0); frame: the frame it is attached at (a tool or link frame).
        com: [m] its centre of mass in ``frame``'s axes and origin.
        inertia: [kg m^2] its rotational inertia about the centre of mass, in ``frame``'s axes
            (3x3, or 3 diagonal entries; default zero: a point mass).
        t_on: [s] when it is attached; t_off: when it is removed (None: never).

    """

    mass: float
    frame: str
    com: ArrayLike = (0.0, 0.0, 0.0)
    inertia: ArrayLike = (0.0, 0.0, 0.0)
    t_on: float = 0.0
    t_off: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", positive("mass", self.mass))
        if not isinstance(self.frame, str):
            raise InvalidGainError(f"frame={self.frame!r} must be a frame name (a str)")
        com = vector3("com", self.com, "m")
        inertia = real_array("inertia", self.inertia)
        inertia = np.diag(inertia) if inertia.shape == (3,) else inertia
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)) or \
                np.abs(inertia - inertia.T).max() > 1e-12 or np.linalg.eigvalsh(inertia)[0] < 0:
            raise InvalidGainError("inertia must be a symmetric positive semi-definite 3x3 "
                                   "matrix (or 3 diagonal entries) [kg m^2]")
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "t_on", positive("t_on", self.t_on, allow_zero=True))
        eig = np.linalg.eigvalsh(inertia)
        if eig[2] > eig[0] + eig[1] + 1e-12 * max(eig[2], 1e-30):
            raise InvalidGainError(f"inertia has principal moments {eig}: a rigid body's "
                                   "largest may not exceed the sum of the other two")
        if self.t_off is not None and not (positive("t_off", self.t_off) > self.t_on):
            raise InvalidGainError(f"t_off={self.t_off!r} must be after t_on={self.t_on!r} "
                                   "(or None: never removed)")


@dataclass(frozen=True)
class PlantChanges:
    """What the plant has and the controller's model does not (module docstring).

    Attributes:
        payload: a :class:`Payload` or None.
        coulomb: [N m] Coulomb friction level per actuated joint (scalar or n values).
        coulomb_velocity: [rad/s] v_c of tanh(dq / v_c) (> 0).
        armature: [kg m^2] per actuated joint (scalar or n values).
        damping: [N m s/rad] viscous friction per actuated joint, in place of the URDF's
            ``<dynamics damping>`` (scalar or n values; None: the URDF's).
        inertia_scale: joint name -> factor (> 0) on the inertial parameters of the body that
            joint moves (its link and the fixed links merged into it): mass and rotational
            inertia scaled, centre of mass kept.

    """

    payload: Payload | None = None
    coulomb: ArrayLike | None = None
    coulomb_velocity: float = COULOMB_VELOCITY
    armature: ArrayLike | None = None
    inertia_scale: dict[str, float] = field(default_factory=dict)
    damping: ArrayLike | None = None

    def __post_init__(self) -> None:
        positive("coulomb_velocity", self.coulomb_velocity)
        for name in ("coulomb", "armature", "damping"):
            value = getattr(self, name)
            if value is not None:
                arr = real_array(name, value)
                if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                    raise InvalidGainError(f"{name}={value!r} must be finite and >= 0")
        if not isinstance(self.inertia_scale, dict):
            raise InvalidGainError(f"inertia_scale={self.inertia_scale!r} must be a dict "
                                   "{joint name: factor}")
        for joint, factor in self.inertia_scale.items():
            positive(f"inertia_scale[{joint!r}]", factor)

    def summary(self) -> str:
        """What differs from the URDF, in words (for messages and tables)."""
        parts = []
        if self.payload is not None:
            parts.append(f"a payload of {self.payload.mass:g} kg at {self.payload.frame}")
        if self.inertia_scale:
            parts.append("inertias scaled by " + ", ".join(
                f"{f:g} on {j}" for j, f in self.inertia_scale.items()))
        if self.armature is not None:
            parts.append(f"armature {np.array2string(np.asarray(self.armature), precision=3)} "
                         "kg m^2")
        if self.coulomb is not None:
            parts.append(f"Coulomb friction {np.array2string(np.asarray(self.coulomb), precision=3)}"
                         " N m")
        if self.damping is not None:
            parts.append(f"damping {np.array2string(np.asarray(self.damping), precision=3)} "
                         "N m s/rad")
        return ", ".join(parts) or "none"

    @property
    def any(self) -> bool:
        """Whether anything differs from the URDF."""
        return (self.payload is not None or self.coulomb is not None or self.armature is not None
                or self.damping is not None or bool(self.inertia_scale))


def _changed_model(base: RobotModel, changes: PlantChanges, with_payload: bool) -> pin.Model:
    """The base description's Pinocchio model with ``changes`` applied."""
    model = pin.Model(base.model)
    for joint, factor in changes.inertia_scale.items():
        if not model.existJointName(joint):
            raise UnknownNameError(f"inertia_scale: {joint!r} is not a joint of {base.name} "
                                   f"(joints: {', '.join(list(model.names)[1:])})")
        j = model.getJointId(joint)
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(factor * inertia.mass, inertia.lever,
                                        factor * inertia.inertia)
    if changes.armature is not None:
        arm = positive_gain("armature", changes.armature, base.n, allow_zero=True)
        model.armature[base.independent] = arm
    if changes.damping is not None:
        model.damping[base.independent] = positive_gain("damping", changes.damping, base.n,
                                                        allow_zero=True)
    if with_payload and changes.payload is not None:
        pl = changes.payload
        fid = base.frame_id(pl.frame)
        frame = model.frames[fid]
        body = pin.Inertia(pl.mass, pl.com, pl.inertia)
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + \
            frame.placement.act(body)
    return model


class Plant:
    """The true robot of a simulation: one description, or two around a payload's change.

    Args:
        robot: the URDF's robot (a :class:`~clic.model.state.Robot`); it is not modified.
        changes: a :class:`PlantChanges` (None: the plant is the URDF).

    Attributes:
        phases: [(t_start, Robot)] in time order; the robot of the last phase whose t_start
            is <= t is the plant at t.
        coulomb: [N m] per actuated joint, or None; coulomb_velocity: [rad/s].

    """

    def __init__(self, robot: Robot, changes: PlantChanges | None = None) -> None:
        self.changes = changes = changes or PlantChanges()
        self.urdf = robot
        if changes.damping is not None and not robot.terms.has("viscous"):
            raise InvalidGainError(
                f"{robot.name} is loaded without viscous friction (friction="
                f"{'+'.join(robot.terms.kinds) or 'none'!r}), so the plant's damping would have "
                "no effect: load it with friction='viscous' (or a sum with it)")
        n = robot.n
        self.coulomb = (None if changes.coulomb is None
                        else positive_gain("coulomb", changes.coulomb, n, allow_zero=True))
        self.coulomb_velocity = float(changes.coulomb_velocity)
        without = with_ = robot
        if changes.any and (changes.armature is not None or changes.damping is not None
                            or changes.inertia_scale):
            without = self._changed(robot, False)
        pl = changes.payload
        if pl is not None:
            robot.frame_id(pl.frame)  # unknown frame: FrameNotFoundError listing the frames
            with_ = self._changed(robot, True)
            self.phases = [(0.0, without), (pl.t_on, with_)] if pl.t_on > 0 else [(0.0, with_)]
            if pl.t_off is not None:
                self.phases.append((pl.t_off, without))
        else:
            self.phases = [(0.0, without)]

    def _changed(self, robot: Robot, with_payload: bool) -> Robot:
        """The URDF's robot with the changes (and the payload, if ``with_payload``) applied.

        Raises:
            InvalidGainError: if the changed robot cannot be simulated (the URDF itself loaded,
                so the changes are the cause: a payload or a scale beyond double precision).

        """
        model = _changed_model(robot.description, self.changes, with_payload)
        try:
            return Robot(RobotModel.with_model(robot.description, model))
        except UrdfError:
            mass = sum(float(i.mass) for i in robot.model.inertias)
            with np.errstate(all="ignore"):
                M = pin.crba(model, model.createData(), pin.neutral(model))
                eig = np.linalg.eigvalsh(0.5 * (M + M.T)) if np.all(np.isfinite(M)) else None
            spread = ("not finite" if eig is None else
                      f"eigenvalues from {eig[0]:.3g} to {eig[-1]:.3g}")
            raise InvalidGainError(
                f"{robot.name}: the plant's changes ({self.changes.summary()}; the URDF's links "
                f"weigh {mass:.4g} kg) give an inertia matrix double precision cannot invert "
                f"({spread}): check their units and size") from None

    def with_joint_values(self, armature: ArrayLike | None = None,
                          damping: ArrayLike | None = None,
                          coulomb: ArrayLike | None = None) -> Plant:
        """The same plant with other armature, damping and Coulomb level on the actuated joints.

        None keeps this plant's value.
        """
        ch = self.changes
        return Plant(self.urdf, dataclasses.replace(
            ch, armature=ch.armature if armature is None else armature,
            damping=ch.damping if damping is None else damping,
            coulomb=ch.coulomb if coulomb is None else coulomb))

    @classmethod
    def of(cls, plant: Robot | Plant) -> Plant:
        """``plant`` itself, or an unchanged plant of a :class:`~clic.model.state.Robot`."""
        return plant if isinstance(plant, Plant) else cls(plant)

    @property
    def first(self) -> Robot:
        """The plant at t = 0."""
        return self.phases[0][1]

    @property
    def events(self) -> list[float]:
        """[s] the instants at which the plant changes (after 0)."""
        return [t for t, _ in self.phases[1:]]

    def robot_at(self, t: float) -> Robot:
        """The plant's description in force at time t."""
        current = self.phases[0][1]
        for start, robot in self.phases:
            if start <= t:
                current = robot
        return current

    def coulomb_torque(self, dq: NDArray[np.float64]) -> NDArray[np.float64]:
        """tau_c = -f_c tanh(dq / v_c) (zero without Coulomb friction)."""
        if self.coulomb is None:
            return np.zeros_like(dq)
        return -self.coulomb * np.tanh(dq / self.coulomb_velocity)

    def full_parameters_in(self, model: Robot, t: float) -> NDArray[np.float64] | None:
        """The plant's full parameters at t, in ``model``'s full parameters (names), or None.

        The inertial parameters are the plant's bodies' (None if the plant's bodies are not the
        model's); each joint term the model has is the plant's physical value, whatever the
        plant's own parametrisation: its damping, its Coulomb friction (the URDF's, when a term
        of the plant's, plus the change's; :meth:`truth` names a v_c other than the model's),
        its offset and its armature.
        """
        robot = self.robot_at(t)
        names = list(model.full_parameter_names)
        n_in = 10 * (model.model.njoints - 1)
        if list(robot.full_parameter_names[:n_in]) != names[:n_in] or \
                robot.model.njoints != model.model.njoints:
            return None
        coulomb = robot.coulomb.copy()  # zero unless the plant's own terms have it
        if self.coulomb is not None:
            coulomb[robot.independent] += self.coulomb
        values = {"kv": robot.damping, "fc": coulomb, "fo": robot.offset,
                  "Ia": robot.model.armature}  # Pinocchio's CRBA and RNEA add armature always
        joint_v = {robot.model.names[j]: robot.model.joints[j].idx_v
                   for j in range(1, robot.model.njoints)}
        pi = np.empty(len(names))
        pi[:n_in] = robot.pi[:n_in]
        for k, name in enumerate(names[n_in:], start=n_in):
            prefix, joint = name.split("_", 1)
            pi[k] = values[prefix][joint_v[joint]]
        return pi

    def _theta_of(self, model: Robot, pi: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """B_model pi (NaN where the plant is another robot: pi is None)."""
        return np.full(model.base.rank, np.nan) if pi is None else model.base.B @ pi

    def theta_in(self, model: Robot, t: float) -> NDArray[np.float64]:
        """The plant's true parameters at t in ``model``'s base parameters (B_model pi_plant).

        pi_plant is :meth:`full_parameters_in` (NaN where the plant is another robot). What the
        model's terms leave out (armature or Coulomb friction without a column) is not in it:
        :meth:`truth` names it.
        """
        return self._theta_of(model, self.full_parameters_in(model, t))

    def truth(self, model: Robot, parametrisation: Parametrisation) -> PlantTruth:
        """The plant's true parameters as the controller (``model``, ``parametrisation``) sees them.

        Per phase of the plant: B_model pi_plant expressed in the parametrisation
        (:meth:`~clic.model.regressor.Parametrisation.express`), and everything the controller's
        parameters cannot express: armature and Coulomb friction where its model has no column
        for them, and the part of the base parameters the parametrisation misses.
        """
        p = parametrisation.size
        unmodelled: list[str] = []
        starts, thetas, residuals = [], [], []
        for start, _ in self.phases:
            starts.append(float(start))
            pi = self.full_parameters_in(model, start)
            if pi is None:
                thetas.append(np.full(p, np.nan))
                residuals.append(float("nan"))
                continue
            theta, res = parametrisation.express(self._theta_of(model, pi))
            thetas.append(theta)
            residuals.append(res)
        if any(np.isnan(r) for r in residuals):
            unmodelled.append(f"the plant ({self.urdf.name}) is not the controller's robot "
                              f"({model.name}): its parameters have no place in the "
                              "controller's base")
        for (start, _), res in zip(self.phases, residuals, strict=True):
            if res > EXPRESS_RTOL:
                unmodelled.append(f"from t={start:g} s the controller's {p} parameters express "
                                  f"the plant's base parameters only to a relative residual of "
                                  f"{res:.3g}")
        ch, terms = self.changes, model.terms
        if ch.armature is not None and np.any(np.asarray(ch.armature, dtype=float) > 0) and \
                not terms.armature:
            unmodelled.append(f"armature {np.array2string(np.asarray(ch.armature, dtype=float), precision=3)}"
                              " kg m^2 (no armature column in the controller's regressor: load "
                              "the robot with armature=True)")
        if self.coulomb is not None and np.any(self.coulomb > 0):
            level = np.array2string(self.coulomb, precision=3)
            if not terms.has("coulomb"):
                unmodelled.append(f"Coulomb friction {level} N m (no Coulomb column in the "
                                  "controller's regressor: load the robot with "
                                  "friction='viscous+coulomb')")
            elif terms.coulomb_velocity != self.coulomb_velocity:
                unmodelled.append(f"Coulomb friction {level} N m with v_c = "
                                  f"{self.coulomb_velocity:g} rad/s (the controller's tanh has "
                                  f"v_c = {terms.coulomb_velocity:g} rad/s)")
        return PlantTruth(tuple(starts), np.array(thetas, dtype=float).reshape(len(starts), p),
                          tuple(residuals), tuple(unmodelled))

    def __repr__(self) -> str:
        return f"Plant({self.urdf.name!r}, {self.changes})"


@dataclass(frozen=True)
class PlantTruth:
    """The plant's parameters in the controller's parametrisation, phase by phase.

    Attributes:
        starts: [s] when each phase of the plant begins (the first at 0).
        theta: (phases, p) the plant's parameters in each phase (NaN: not expressible at all).
        residuals: per phase, the relative part of the plant's base parameters the
            parametrisation cannot express (0 to rounding: all of it is expressed).
        unmodelled: what the controller's parameters leave out, in words (empty: nothing).

    """

    starts: tuple[float, ...]
    theta: NDArray[np.float64]
    residuals: tuple[float, ...]
    unmodelled: tuple[str, ...]

    def describe(self) -> str:
        """Which truth the parameter error is measured against, in one sentence."""
        text = ("the plant's parameters in the controller's base"
                + (" (they change at t = " + ", ".join(f"{s:g}" for s in self.starts[1:])
                   + " s)" if len(self.starts) > 1 else ""))
        if self.unmodelled:
            text += "; not in that base: " + "; ".join(self.unmodelled)
        return text
