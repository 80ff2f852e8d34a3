"""One state of a robot: its Pinocchio data, its closure assembly, and every query on them.

A :class:`Robot` is made from a :class:`~clic.model.description.RobotModel` (the immutable
description, shared): M, C, g, F, forward and inverse dynamics, Jacobians and the polarised
regressors of the independent coordinates (the description's module docstring gives the
math). Two states never share mutable data, so each thread or controller can own one.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidArgumentError, ShapeError, SingularInertiaError
from ..util.arguments import as_vector, finite_output
from .closure import Assembly, continuation
from .regressor import Parametrisation

if TYPE_CHECKING:  # the description makes states of itself; typing only
    from .description import RobotModel

__all__ = ["DESCRIPTION_FIELDS", "POLARISATION_BALANCE", "Robot", "balanced",
           "balanced_with_units", "singular_inertia_message"]


# [rad/s] velocity pairs up to this size are polarised as given; larger ones are balanced first
# (see balanced): 2^8, so that every run at physical speeds keeps today's exact arithmetic
POLARISATION_BALANCE = 2.0**8


def balanced(u: NDArray[np.float64], w: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """(u / l, l w) with l a power of two making both the same size: Gamma(u, w) is unchanged.

    Polarisation evaluates a symmetric bilinear term Gamma(u, w) (the Christoffel term, the
    closure's acceleration bias) as 1/4 [h(u + w) - h(u - w)] of its quadratic form h. When
    |u| >> |w| the two quadratic terms are |u|^2 and their difference |u| |w|: the digits of
    the result cancel away (|dq| = 1e10 left rounding noise of 1e4), and at |u| ~ 1e155 the
    squares overflow. Balancing the pair by a power of two (exact in floating point) keeps the
    relative error at rounding level. Pairs below POLARISATION_BALANCE are returned as given;
    a zero operand gives Gamma = 0, so both are returned as zeros.
    """
    nu, nw = float(np.abs(u).max()), float(np.abs(w).max())
    if max(nu, nw) <= POLARISATION_BALANCE:
        return u, w
    if nu == 0.0 or nw == 0.0:
        return np.zeros_like(u), np.zeros_like(w)
    k = round(0.5 * (math.log2(nu) - math.log2(nw)))
    return np.ldexp(u, -k), np.ldexp(w, k)


def balanced_with_units(dq: NDArray[np.float64], eye: NDArray[np.float64]
                        ) -> list[tuple[NDArray, NDArray]]:
    """:func:`balanced` (dq, e_i) for every row e_i of ``eye`` (one size test for all of them)."""
    if float(np.abs(dq).max()) <= POLARISATION_BALANCE:
        return [(dq, e) for e in eye]
    return [balanced(dq, e) for e in eye]


def singular_inertia_message(q: NDArray[np.float64]) -> str:
    """Why forward dynamics failed at q: M(q) is singular (both backends raise with this)."""
    return (f"the reduced inertia matrix M(q) is singular at q={np.array2string(q, precision=4)}: "
            "some joint moves no mass or inertia (check the URDF's <inertial> elements)")


#: the description's fields a Robot state exposes as its own (read them, do not write them)
DESCRIPTION_FIELDS = (
    "source", "locked_joints", "check_inertia", "doc", "name", "model", "closures", "n", "nv",
    "joint_names", "passive_names", "independent", "passive", "identity", "terms", "damping",
    "coulomb", "offset", "armature", "lower", "upper", "velocity_limit", "effort_limit",
    "friction_joints", "reference_assembly", "q_ref", "pi", "full_parameter_names", "base",
    "inertial_columns", "friction_columns", "armature_columns", "theta",
)


class Robot:
    """One state of a robot: its Pinocchio data, its closure assembly, and every query on them.

    ``Robot(model)`` or ``model.create_state()`` makes a state of a description, sharing it
    (:func:`~clic.model.description.load_robot` loads a description and gives its first state).
    Every field of the description (``n``, ``joint_names``, ``theta``, ``base``, ``model``,
    ...) reads on the state as on the description. Two states never share mutable data, so
    each thread or controller can own one.

    Args:
        description: the :class:`~clic.model.description.RobotModel` this is a state of.

    """

    def __init__(self, description: RobotModel) -> None:
        self.description = description
        for name in DESCRIPTION_FIELDS:  # aliases (no copies) of what the description has so far
            if name in description.__dict__:
                self.__dict__[name] = description.__dict__[name]
        self.data = description.model.createData()
        self._asm = dataclasses.replace(description.reference_assembly, cache={})
        self._zeros_v = np.zeros(self.nv)
        self._zeros_n = np.zeros(self.n)
        self._eye_n = np.eye(self.n)
        self._tril = np.tril_indices(self.nv, -1)
        self._ind, self._pas = description.independent, description.passive
        self._identity = description.identity
        self._friction_joints = description.friction_joints
        terms = description.terms
        self._kinds, self._v_c = terms.kinds, terms.coulomb_velocity
        nf = description.friction_joints.size
        self._all_ai = np.arange(nf if terms.armature else 0)
        # the friction terms actually present in the dynamics (the Python reference adds no zeros)
        self._coulomb_on, self._offset_on = description.coulomb.any(), description.offset.any()
        # before the base parameters are known (while they are identified): the full columns
        self._ii = description.__dict__.get("inertial_columns", slice(None))
        self._fi = description.__dict__.get("friction_columns", slice(None))
        self._ai = description.__dict__.get("armature_columns", self._all_ai)

    def create_state(self) -> Robot:
        """Another state of the same description (see :meth:`RobotModel.create_state`)."""
        return Robot(self.description)

    # -- kinematics of the closed chain ------------------------------------------------------

    def _assemble(self, q: NDArray[np.float64]) -> Assembly:
        """Solve the passive joints at q by continuation from the current assembly."""
        assert self.closures is not None
        self._asm = continuation(self.closures, self.model, self.data, self._asm, q,
                                 self.reference_assembly)
        return self._asm

    def _at(self, q: NDArray[np.float64]) -> Assembly:
        asm = self._asm
        if (q == asm.q).all():
            return asm
        if self.closures is None:
            x = asm.x.copy()
            x[self._ind] = q
            self._asm = Assembly.of_tree(q.copy(), x, asm.S)
            return self._asm
        return self._assemble(q)

    def _bias(self, asm: Assembly, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tree acceleration b with Jc (S ddq + b) + dJc v = 0 at tree velocity v."""
        b = np.zeros(self.nv)
        if self.closures is not None and v.any():  # b is quadratic in v
            pin.forwardKinematics(self.model, self.data, asm.x, v, self._zeros_v)
            b[self._pas] = self.closures.bias_passive(asm, *self.closures.gamma(self.model, self.data))
        return b

    def _check(self, name: str, value: ArrayLike) -> NDArray[np.float64]:
        return as_vector(name, value, self.n)

    def frame_id(self, frame: str | int) -> int:
        """Pinocchio id of a frame given by name (or an id, checked): see RobotModel.frame_id."""
        return self.description.frame_id(frame)

    @property
    def frame_names(self) -> list[str]:
        """Names of the model's frames (links, joints, tool frames, closure points)."""
        return self.description.frame_names

    def full_configuration(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tree configuration x (all joints, passive ones solved) for independent q."""
        return self._at(self._check("q", q)).x.copy()

    def tangent_map(self, q: ArrayLike) -> NDArray[np.float64]:
        """(nv, n) tangent map S with dx = S dq."""
        return self._at(self._check("q", q)).S.copy()

    def closure_residual(self, q: ArrayLike) -> float:
        """[m] max |c(x)| of the loop-closure residual at q (0 for a tree)."""
        return self._at(self._check("q", q)).residual

    def closure_condition(self, q: ArrayLike) -> float:
        """Condition number sigma_max / sigma_min of the passive closure Jacobian at q.

        1 for a tree; inf at a singular posture of the closure (the five-bar's flat
        parallelogram). The closed-chain quantities at q are exact to about
        NOISE_ULPS eps kappa^2 relative (docs/design.md section 2), so a kappa of 1e3 leaves
        ~1e-8 and the edge of the workspace (kappa -> inf) is where the model ends.
        """
        return self._at(self._check("q", q)).kappa

    def acceleration_bias(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Tree acceleration bias b(x, S dq) with ddx = S ddq + b."""
        asm = self._at(self._check("q", q))
        dq = self._check("dq", dq)
        return finite_output("acceleration_bias", self._bias(asm, asm.S @ dq), asm.q, dq)

    def frame_position(self, q: ArrayLike, frame: str) -> NDArray[np.float64]:
        """[m] position of ``frame`` in the world."""
        fid = self.frame_id(frame)
        asm = self._at(self._check("q", q))
        pin.forwardKinematics(self.model, self.data, asm.x)
        return pin.updateFramePlacement(self.model, self.data, fid).translation.copy()

    def frame_placement(self, q: ArrayLike, frame: str) -> pin.SE3:
        """Pose of ``frame`` in the world."""
        fid = self.frame_id(frame)
        asm = self._at(self._check("q", q))
        pin.forwardKinematics(self.model, self.data, asm.x)
        return pin.updateFramePlacement(self.model, self.data, fid).copy()

    def frame_jacobian(self, q: ArrayLike, frame: str) -> NDArray[np.float64]:
        """(6, n) Jacobian of ``frame``, rows [linear; angular], world-aligned at the frame.

        The interaction torque of a force f [N] at the frame origin is ``J[:3].T @ f``.
        """
        fid = self.frame_id(frame)
        asm = self._at(self._check("q", q))
        J = pin.computeFrameJacobian(
            self.model, self.data, asm.x, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return J.reshape(6, self.nv) @ asm.S  # Pinocchio returns a 1-D array when nv = 1

    def frame_bias(self, q: ArrayLike, dq: ArrayLike, frame: str) -> NDArray[np.float64]:
        """(6,) dJ/dt dq of ``frame``: its classical acceleration at ddq = 0, [linear; angular].

        World-aligned at the frame, as :meth:`frame_jacobian`; on a closed chain the passive
        joints' acceleration bias b (ddx = S ddq + b) is included.
        """
        fid = self.frame_id(frame)
        asm = self._at(self._check("q", q))
        v = asm.S @ self._check("dq", dq)
        b = self._bias(asm, v)
        pin.forwardKinematics(self.model, self.data, asm.x, v, b)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid,
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return finite_output("frame_bias", acc.vector.copy(), asm.q, dq)

    def frame_jacobian3(self, q: ArrayLike, frame: str | int) -> NDArray[np.float64]:
        """(3, n) linear rows of :meth:`frame_jacobian` (the Jacobian of the force frame)."""
        return self.frame_jacobian(q, frame)[:3]

    def frame_state(self, q: ArrayLike, frame: str | int
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """((3, n) linear Jacobian, [m] world position) of a frame."""
        return self.frame_jacobian(q, frame)[:3], self.frame_position(q, frame)

    # -- dynamics ----------------------------------------------------------------------------

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """Reduced inertia matrix M(q) = S^T M_tree S."""
        asm = self._at(self._check("q", q))
        S = asm.S
        return finite_output("mass_matrix", S.T @ self._crba(asm.x) @ S, asm.q)

    def _crba(self, x: NDArray) -> NDArray[np.float64]:
        """Full symmetric tree inertia (Pinocchio fills the upper triangle only)."""
        M = pin.crba(self.model, self.data, x)
        M[self._tril] = M.T[self._tril]
        return M

    def _rnea(self, asm: Assembly, dq: NDArray, ddq: NDArray) -> NDArray[np.float64]:
        v = asm.S @ dq
        a = asm.S @ ddq + self._bias(asm, v)
        return asm.S.T @ pin.rnea(self.model, self.data, asm.x, v, a)

    def coriolis_matrix(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Christoffel-form Coriolis matrix C(q, dq) (so M' - 2C is skew-symmetric).

        Column i is C(q, dq) e_i = 1/4 [h(dq + e_i) - h(dq - e_i)], with h the quadratic
        velocity term: exact by polarisation, no finite differences.
        """
        q, dq = self._check("q", q), self._check("dq", dq)
        asm = self._at(q)
        C = np.empty((self.n, self.n))
        zero = self._zeros_n
        for i, (u, w) in enumerate(balanced_with_units(dq, self._eye_n)):
            C[:, i] = 0.25 * (self._rnea(asm, u + w, zero) - self._rnea(asm, u - w, zero))
        return finite_output("coriolis_matrix", C, q, dq)

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """Reduced gravity torque g(q) = S^T g_tree."""
        asm = self._at(self._check("q", q))
        return finite_output("gravity", asm.S.T @ pin.computeGeneralizedGravity(
            self.model, self.data, asm.x), asm.q)

    def _friction(self, asm: Assembly, dq: NDArray) -> NDArray[np.float64]:
        v = asm.S @ dq
        f = self.damping * v
        if self._coulomb_on:
            f = f + self.coulomb * np.tanh(v / self._v_c)
        if self._offset_on:
            f = f + self.offset
        return asm.S.T @ f

    def friction(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Friction F = S^T (D v + F_c tanh(v / v_c) + f_o), v = S dq (the model's terms).

        D is the URDF ``<dynamics damping>``, F_c its ``friction`` and f_o zero, each where the
        robot's :class:`~clic.model.joint_terms.JointTerms` has the term (zero otherwise).
        """
        asm = self._at(self._check("q", q))
        dq = self._check("dq", dq)
        return finite_output("friction", self._friction(asm, dq), asm.q, dq)

    def nonlinear_effects(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """C(q, dq) dq + g(q) + F(dq)."""
        asm = self._at(self._check("q", q))
        dq = self._check("dq", dq)
        return finite_output("nonlinear_effects",
                             self._rnea(asm, dq, self._zeros_n) + self._friction(asm, dq), asm.q, dq)

    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> NDArray[np.float64]:
        """Torque M ddq + C dq + g + F of the independent joints."""
        asm = self._at(self._check("q", q))
        dq, ddq = self._check("dq", dq), self._check("ddq", ddq)
        return finite_output("inverse_dynamics", self._rnea(asm, dq, ddq) + self._friction(asm, dq),
                             asm.q, dq)

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """Acceleration ddq solving M ddq + C dq + g + F = tau (tau: [N m] on each joint)."""
        asm = self._at(self._check("q", q))
        dq, tau = self._check("dq", dq), self._check("tau", tau)
        Mr = asm.S.T @ self._crba(asm.x) @ asm.S
        rhs = finite_output("forward_dynamics: tau - C dq - g - F",
                            tau - self._rnea(asm, dq, self._zeros_n) - self._friction(asm, dq),
                            asm.q, dq)
        try:
            ddq = np.linalg.solve(Mr, rhs)
        except np.linalg.LinAlgError:
            ddq = np.full(self.n, np.nan)
        if not np.all(np.isfinite(ddq)):
            raise SingularInertiaError(singular_inertia_message(asm.q))
        return ddq

    # -- regressors --------------------------------------------------------------------------

    def _tree_regressor(self, asm: Assembly, v: NDArray, a: NDArray,
                        cols: NDArray[np.intp] | slice = slice(None),
                        arm: NDArray[np.intp] | None = None) -> NDArray[np.float64]:
        """S^T [Y_t(x, S v, S a + b(S v))[:, cols], armature]: the tree's torque regressor.

        The armature columns ``arm`` (of the friction joints f) are S_f^T a_f with a = S a + b
        the tree acceleration: the armature's torque I_a a_f is linear in I_a as the bodies'
        is in their parameters, so every polarised form below serves both.
        """
        model, data = self.model, self.data
        arm = self._ai if arm is None else arm
        if self._identity:  # S = I: no mapping, no closure bias
            Y = pin.computeJointTorqueRegressor(model, data, asm.x, v, a)
            Y = Y.reshape(self.nv, -1)[:, cols]  # Pinocchio returns a 1-D array when nv = 1
            if not arm.size:
                return Y
            fj = self._friction_joints[arm]
            A = np.zeros((self.n, arm.size))
            A[fj, np.arange(arm.size)] = a[fj]
            return np.hstack([Y, A])
        S = asm.S
        vt = S @ v
        at = S @ a + self._bias(asm, vt)
        Y = pin.computeJointTorqueRegressor(model, data, asm.x, vt, at).reshape(self.nv, -1)
        Y = S.T @ Y[:, cols]
        if not arm.size:
            return Y
        fj = self._friction_joints[arm]
        return np.hstack([Y, S[fj].T * at[fj]])

    def _gravity_regressor(self, asm: Assembly, cols: NDArray[np.intp] | slice = slice(None),
                           arm: NDArray[np.intp] | None = None) -> NDArray:
        """S^T Y_t(x, 0, 0)[:, cols] (armature columns zero), cached per configuration."""
        key = "Yg_all" if isinstance(cols, slice) else "Yg_base"  # the two column sets used
        Yg = asm.cache.get(key)
        if Yg is None:
            Yg = asm.cache[key] = self._tree_regressor(asm, self._zeros_n, self._zeros_n, cols, arm)
        return Yg

    def _friction_columns(self, asm: Assembly, dq: NDArray) -> NDArray[np.float64]:
        """The friction block, term-major: per term, one column S_f^T phi(v_f) per friction joint."""
        rows = asm.S[self._friction_joints]  # (nf, n)
        v = rows @ dq
        if self._kinds == ("viscous",):  # the paper's model: no other term evaluated
            return rows.T * v
        phi = {"viscous": lambda: v, "coulomb": lambda: np.tanh(v / self._v_c),
               "offset": lambda: np.ones_like(v)}
        return np.hstack([rows.T * phi[k]() for k in self._kinds]) if self._kinds else \
            np.zeros((self.n, 0))

    def _with_friction(self, Yt: NDArray, F: NDArray, ni: int) -> NDArray[np.float64]:
        """[inertial | friction | armature] from the tree part [inertial | armature] and F."""
        if Yt.shape[1] == ni:
            return np.hstack([Yt, F])
        return np.hstack([Yt[:, :ni], F, Yt[:, ni:]])

    def _slotine_li(self, q: NDArray, dq: NDArray, phi1: NDArray, phi2: NDArray,
                    ii: NDArray[np.intp] | slice = slice(None),
                    fi: NDArray[np.intp] | slice = slice(None),
                    ai: NDArray[np.intp] | None = None) -> NDArray:
        """Polarised regressor on the inertial ``ii``, friction ``fi`` and armature ``ai`` columns."""
        asm = self._at(q)
        ai = self._all_ai if ai is None else ai
        u, w = balanced(dq, phi2)
        Yt = 0.25 * (self._tree_regressor(asm, u + w, 2.0 * phi1, ii, ai)
                     - self._tree_regressor(asm, u - w, -2.0 * phi1, ii, ai))
        Yt += self._gravity_regressor(asm, ii, ai)
        Y = self._with_friction(Yt, self._friction_columns(asm, dq)[:, fi], Yt.shape[1] - ai.size)
        return finite_output("regressor", Y, q, dq)

    def regressor_full(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Regressor on the full parameters ``pi`` (10 per body, then friction, then armature)."""
        q, dq = self._check("q", q), self._check("dq", dq)
        return self._slotine_li(q, dq, self._check("phi1", phi1), self._check("phi2", phi2))

    def regressor(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Slotine-Li regressor on the base parameters, Eq. (2).

        ``Y @ robot.theta == M(q) phi1 + C(q, dq) phi2 + g(q) + F(dq)``.
        """
        q, dq = self._check("q", q), self._check("dq", dq)
        phi1, phi2 = self._check("phi1", phi1), self._check("phi2", phi2)
        return self._slotine_li(q, dq, phi1, phi2, self._ii, self._fi, self._ai)

    def regressors(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(Slotine-Li Y, momentum Y_p, remaining Y_o) on the base parameters."""
        return (self.regressor(q, dq, phi1, phi2), self.momentum_regressor(q, dq),
                self.remaining_regressor(q, dq))

    def momentum_remaining(self, q: ArrayLike, dq: ArrayLike
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(momentum Y_p, remaining Y_o) on the base parameters: what the filtered regressor needs."""
        return self.momentum_regressor(q, dq), self.remaining_regressor(q, dq)

    def momentum_regressor(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Y_p with ``Y_p @ theta == M(q) dq`` (the momentum; no friction part)."""
        q, dq = self._check("q", q), self._check("dq", dq)
        asm, ii = self._at(q), self._ii
        Yp = self._tree_regressor(asm, self._zeros_n, dq, ii) - self._gravity_regressor(asm, ii)
        Yp = self._with_friction(Yp, np.zeros((self.n, self._fi.size)), Yp.shape[1] - self._ai.size)
        return finite_output("momentum_regressor", Yp, q, dq)

    def remaining_regressor(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Y_o with ``Y_o @ theta == -C(q, dq)^T dq + g(q) + F(dq)``.

        With Y_p this gives the dynamics without accelerations:
        ``M ddq + C dq + g + F = d/dt(Y_p theta) + Y_o theta`` (since M' = C + C^T).
        Row i of the C^T dq part is dq^T C(q, e_i) dq, by polarisation.
        """
        q, dq = self._check("q", q), self._check("dq", dq)
        asm, ii = self._at(q), self._ii
        zero = self._zeros_n
        Y = self._gravity_regressor(asm, ii).copy()
        for i, (u, w) in enumerate(balanced_with_units(dq, self._eye_n)):
            Ce = (self._tree_regressor(asm, u + w, zero, ii)
                  - self._tree_regressor(asm, u - w, zero, ii))
            Y[i] -= 0.25 * (dq @ Ce)
        Y = self._with_friction(Y, self._friction_columns(asm, dq)[:, self._fi], Y.shape[1] - self._ai.size)
        return finite_output("remaining_regressor", Y, q, dq)

    def parametrisation(self, T: ArrayLike | None = None, names: list[str] | None = None) -> Parametrisation:
        """A parametrisation ``theta = T theta'`` of the base parameters (identity by default).

        Raises:
            ShapeError: if T has not one row per base parameter.
            InvalidArgumentError: if the robot's true base parameters are not in the range of
                T (then the prior knowledge encoded by T is wrong for this robot).

        """
        r = self.base.rank
        if T is None:
            return Parametrisation.identity(self.base.names, self.theta)
        T = np.asarray(T, dtype=float)
        if T.ndim != 2 or T.shape[0] != r:
            raise ShapeError(f"T.shape={T.shape} but the robot has {r} base parameters: T has one "
                             "row per base parameter (robot.base.names)")
        sol, *_ = np.linalg.lstsq(T, self.theta, rcond=None)
        if np.max(np.abs(T @ sol - self.theta)) > 1e-9 * max(1.0, np.max(np.abs(self.theta))):
            raise InvalidArgumentError("the robot's base parameters are not of the form T theta': "
                                       "T's columns must span them (check T against robot.base.names)")
        labels = tuple(names) if names else tuple(f"theta'_{k + 1}" for k in range(T.shape[1]))
        return Parametrisation(T, labels, sol)

    def clone(self) -> Robot:
        """Another state of the same description: own Pinocchio data and assembly, shared model.

        Cheap (no URDF parsing, no base-parameter identification): see :meth:`create_state`.
        """
        return Robot(self.description)

    def __repr__(self) -> str:
        closures = [c.name for c in self.doc.constraints]
        return (
            f"Robot({self.name!r}, n={self.n}, joints={self.joint_names}, "
            f"passive={self.passive_names}, closures={closures}, base_parameters={self.base.rank})"
        )
