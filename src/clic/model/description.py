"""The robot model: a Pinocchio tree, its loop closures, and dynamics in independent coordinates.

Independent coordinates ``q`` are the actuated joints (the ``<transmission>`` joints, or every
movable joint when the URDF has none). Passive joints are solved from ``q`` by the closures
(:mod:`clic.model.closure`), and every quantity below is reduced to ``q``::

    M_r = S^T M S,   tau_r = S^T tau_tree(x, S dq, S ddq + b)

The reduced Coriolis matrix is the Christoffel one (M_r' - 2 C_r skew), obtained by polarising
the quadratic velocity term, and the Slotine-Li regressor is built the same way from Pinocchio's
joint-torque regressor (docs/design.md section 3)::

    M phi1 + C(q, dq) phi2 + g = 1/4 [Y_t(dq + phi2, 2 phi1) - Y_t(dq - phi2, -2 phi1)] + Y_t(0, 0)

Friction is viscous, ``F = S^T D S dq`` with D the URDF ``<dynamics damping>``; Pinocchio's RNEA
and regressor ignore it, so clic adds it (and its regressor columns) itself.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import AssemblyError, FloatingBaseWarning, FrameNotFoundError, SingularInertiaError, UrdfError
from ..util.arguments import as_vector, finite_output
from .closure import Assembly, ClosureSet, continuation
from .consistency import check_massless, check_physical, check_readers, read_reference
from .regressor import BaseParameters, Parametrisation, compute_base_parameters
from .urdf import RobotSource, UrdfDocument, parse_urdf, resolve_robot

__all__ = ["DESCRIPTION_FIELDS", "Robot", "RobotModel", "load_robot"]

_PARAM_SUFFIXES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
_SEED = 20260101
#: movable joints beyond which a robot is refused (see compute_base_parameters' cost)
MAX_JOINTS = 256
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


def load_robot(
    name_or_path: str | os.PathLike[str],
    *,
    locked_joints: list[str] | None = None,
    check_inertia: bool = True,
) -> Robot:
    """Load a robot by name (``"five_bar"``, ``"panda"``, ``"ur5"``, ...) or URDF path.

    Args:
        name_or_path: a name of :func:`clic.model.urdf.known_robots` or a path to a URDF file.
        locked_joints: joints to lock at zero (added to the robot's default, e.g. Panda's
            fingers).
        check_inertia: refuse physically impossible inertias and massless joints
            (:mod:`clic.model.consistency`); False loads them anyway.

    Raises:
        UrdfNotFoundError, UrdfError, ClosureError: see :class:`Robot`.

    """
    return Robot(resolve_robot(name_or_path), locked_joints=locked_joints,
                 check_inertia=check_inertia)


class RobotModel:
    """The immutable description of a fixed-base robot, with or without loop closures.

    Everything that does not change while the robot moves: the URDF, the Pinocchio model, the
    closures, the index sets, the limits, the base parameters. One description can be shared
    by any number of :class:`Robot` states (as Pinocchio's ``Model`` by its ``Data``), which
    :meth:`create_state` makes cheaply; nothing here changes after construction (do not write
    into its arrays or into ``model``).

    Args:
        source: a :class:`~clic.model.urdf.RobotSource`, a robot name or a URDF path.
        locked_joints: joints locked at their zero position (removed from the model).
        check_inertia: refuse physically impossible inertias and massless joints.
        model: the URDF's Pinocchio model with other inertias or armature (a plant's, see
            :meth:`with_model`); None: the URDF's, armature zeroed.

    Raises:
        UrdfError: a malformed or unsafe URDF, one that Pinocchio reads differently from the
            file, non-finite numbers, a zero joint axis, or (``check_inertia``) a physically
            impossible body or a joint that moves no mass (:mod:`clic.model.consistency`).

    Attributes:
        n: number of independent coordinates; nv: of tree velocities.
        joint_names, passive_names: the independent (actuated) and passive joints.
        independent, passive: their tree velocity indices.
        identity: whether the tangent map S is the identity (a tree listed in tree order).
        model: the Pinocchio tree (closure point frames added, locked joints removed).
        closures: the :class:`~clic.model.closure.ClosureSet`, or None for a tree.
        damping: [N m s/rad] viscous friction per tree velocity (URDF ``<dynamics damping>``).
        lower, upper, velocity_limit, effort_limit: URDF limits of the independent joints.
        friction_joints: tree velocities with a friction parameter.
        reference_assembly: the :class:`~clic.model.closure.Assembly` every state starts from, at q_ref.
        pi, full_parameter_names: the 10 inertial parameters per body, then friction.
        base: the :class:`~clic.model.regressor.BaseParameters` (``theta = base.B @ pi``).
        inertial_columns, friction_columns: the base columns, split (tree regressor, friction).
        theta: the true base-parameter vector.

    """

    def __init__(
        self,
        source: RobotSource | str | os.PathLike[str],
        *,
        locked_joints: list[str] | None = None,
        check_inertia: bool = True,
        model: pin.Model | None = None,
    ) -> None:
        if not isinstance(source, RobotSource):
            source = resolve_robot(source)
        self.source = source
        self.locked_joints = tuple(locked_joints or ())
        self.check_inertia = bool(check_inertia)
        self.doc: UrdfDocument = parse_urdf(source.path)
        if self.doc.floating is not None:
            warnings.warn(f"{source.name}: loaded as a fixed-base robot (its root link bolted to "
                          f"the world), but it looks floating-base: {self.doc.floating}; clic "
                          "models fixed-base robots only", FloatingBaseWarning, stacklevel=3)
        self.name = source.name
        built = self._build_tree(self.doc, [*source.locked_joints, *self.locked_joints],
                                 self.check_inertia)
        changed = model is not None
        if model is None:
            model = built
        elif model.nv != built.nv or list(model.names) != list(built.names) or \
                [f.name for f in built.frames] != [f.name for f in model.frames][:built.nframes]:
            raise UrdfError(f"{self.name}: the model given has other joints or frames than the "
                            "URDF's; change inertias and armature only")
        movable = list(model.names)[1:]
        actuated = [j for j in self.doc.actuated if j in movable] or movable
        idx = {name: model.joints[model.getJointId(name)].idx_v for name in movable}
        self.joint_names: list[str] = actuated
        self.passive_names: list[str] = [j for j in movable if j not in actuated]
        self.independent = np.array([idx[j] for j in actuated], dtype=np.intp)
        self.passive = np.array([idx[j] for j in self.passive_names], dtype=np.intp)
        if self.passive.size and not self.doc.constraints:
            raise UrdfError(
                f"{self.name}: joints {self.passive_names} have no <transmission> and no "
                "<constraint> determines them; add transmissions for every joint, or lock them"
            )
        self.closures = (
            ClosureSet(model, self.doc.constraints, self.independent, self.passive)
            if self.doc.constraints else None
        )
        self.model = model
        self.n = len(actuated)
        self.nv = model.nv
        # S is the identity only for a tree whose actuated joints are listed in tree order;
        # transmissions in another order make it a permutation, which must be applied
        self.identity = self.closures is None and np.array_equal(self.independent, np.arange(self.nv))
        self.damping = np.array(model.damping, dtype=float)
        if not changed:  # the regressor has no armature term (docs/design.md section 3)
            self.model.armature[:] = 0.0
        ind = self.independent
        self.lower = np.array(model.lowerPositionLimit[ind], dtype=float)
        self.upper = np.array(model.upperPositionLimit[ind], dtype=float)
        # [rad/s or m/s], [N m or N] URDF <limit velocity, effort> (0 where the URDF gives none)
        self.velocity_limit = np.array(model.velocityLimit[ind], dtype=float)
        self.effort_limit = np.array(model.effortLimit[ind], dtype=float)
        actuated_v = set(ind.tolist())
        self.friction_joints = np.array(
            [j for j in range(self.nv) if j in actuated_v or self.damping[j] != 0], dtype=np.intp)
        x0 = pin.neutral(model)
        if self.closures is None:
            S = np.eye(self.nv)[:, ind]
            asm = Assembly.of_tree(x0[ind].copy(), x0, S)
        else:
            asm = self._seed_assembly(x0)
        self.reference_assembly = asm
        self.q_ref = asm.q.copy()
        state = Robot(self)  # a state of the description built so far: for what follows
        if self.check_inertia:
            check_massless(state.mass_matrix(self.q_ref), self.joint_names, self.name)
        self.pi = self._full_parameters()
        self.full_parameter_names = self._full_parameter_names()
        self.base: BaseParameters = self._identify_base(state)
        ind_b = self.base.independent
        n_in = 10 * (self.model.njoints - 1)
        self.inertial_columns = ind_b[ind_b < n_in]
        self.friction_columns = ind_b[ind_b >= n_in] - n_in
        self.theta: NDArray[np.float64] = self.base.B @ self.pi
        for value in vars(self).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        self._frozen = True

    @classmethod
    def with_model(cls, description: RobotModel, model: pin.Model) -> RobotModel:
        """A description of the same URDF whose Pinocchio model is ``model`` (a plant's).

        ``model`` must have the URDF's joints and frames; its inertias and armature may differ
        (:mod:`clic.world.plant`). Base parameters and ``theta`` are identified anew on it.
        """
        return cls(description.source, locked_joints=list(description.locked_joints),
                   check_inertia=description.check_inertia, model=model)

    def __setattr__(self, name: str, value: object) -> None:
        if self.__dict__.get("_frozen"):
            raise AttributeError(f"RobotModel is immutable: {name!r} cannot be set (create "
                                 "another RobotModel, or set it on your Robot state)")
        super().__setattr__(name, value)

    def create_state(self) -> Robot:
        """A new :class:`Robot` of this description (its own Pinocchio data and assembly)."""
        return Robot(self)

    def frame_id(self, frame: str | int) -> int:
        """Pinocchio id of a frame given by name (or an id, checked).

        Raises:
            FrameNotFoundError: for an unknown name or an id out of range (lists the frames).

        """
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
            if 0 <= int(frame) < self.model.nframes:
                return int(frame)
        elif isinstance(frame, str) and self.model.existFrame(frame):
            return int(self.model.getFrameId(frame))
        known = sorted({f.name for f in self.model.frames} - {"universe"})
        raise FrameNotFoundError(
            f"frame {frame!r} is not in robot {self.name!r} (ids 0..{self.model.nframes - 1}); "
            f"known frames: {', '.join(known)}")


    @property
    def frame_names(self) -> list[str]:
        """Names of the model's frames (links, joints, tool frames, closure points)."""
        return [f.name for f in self.model.frames]

    # -- construction ----------------------------------------------------------------------

    @staticmethod
    def _build_tree(doc: UrdfDocument, locked: list[str], check_inertia: bool) -> pin.Model:
        reference = read_reference(doc)  # yourdfpy: the independent reader
        check_physical(doc, reference, check_inertia)
        try:
            model = pin.buildModelFromXML(doc.xml)
        except Exception as exc:  # urdfdom reports through RuntimeError/ValueError
            raise UrdfError(f"{doc.path}: Pinocchio could not read the URDF ({exc})") from None
        if model.nv > MAX_JOINTS:
            raise UrdfError(
                f"{doc.path}: {model.nv} movable joints; clic supports up to {MAX_JOINTS}: "
                "identifying the base parameters grows as the cube of the joint count (200 "
                "joints take about 10 s and 1 GB); lock joints you do not control")
        for j in range(1, model.njoints):
            jm = model.joints[j]
            if jm.nq != 1 or jm.nv != 1:
                raise UrdfError(
                    f"{doc.path}: joint {model.names[j]!r} ({jm.shortname()}) has "
                    f"nq={jm.nq}, nv={jm.nv}; clic handles fixed-base robots with revolute and "
                    "prismatic joints"
                )
        check_readers(doc, reference, model)
        unknown = [j for j in locked if not model.existJointName(j)]
        if unknown:
            raise UrdfError(
                f"cannot lock unknown joints {unknown}; joints: {list(model.names)[1:]}"
            )
        if locked:
            ids = [model.getJointId(j) for j in locked]
            try:
                model = pin.buildReducedModel(model, ids, pin.neutral(model))
            except ValueError as exc:  # e.g. a joint named as a link: two frames of one name
                raise UrdfError(f"{doc.path}: Pinocchio cannot lock {locked} ({exc}); rename "
                                "the joint or the link that shares its name") from None
        if model.nv == 0:
            raise UrdfError(f"{doc.path}: the robot has no movable joint; nothing to control")
        return model

    def _seed_assembly(self, x0: NDArray[np.float64]) -> Assembly:
        """Assemble at the neutral posture, choosing the branch from a perturbed posture.

        The neutral posture can be a singular one (the five-bar is flat at q = 0), where the
        branches meet. The branch is the one Newton reaches from the neutral passive joints at
        a slightly perturbed q. The tangent map that seeds the continuation back is solved
        afresh at the best-conditioned of a few postures around q_ref on that branch: where S
        is constant (a parallelogram) it is then kept through the singularity with the
        accuracy of a well-conditioned solve (docs/design.md section 2).
        """
        assert self.closures is not None
        closures, model = self.closures, self.model
        data = model.createData()
        q_ref = x0[self.independent].copy()
        rng = np.random.default_rng(_SEED)
        delta = 0.05 * rng.uniform(0.5, 1.0, self.n) * rng.choice([-1.0, 1.0], self.n)
        asm = closures.solve(model, data, q_ref + delta, x0, None)
        if asm.rank < self.passive.size:
            raise UrdfError(
                f"{self.name}: the closures do not determine the passive joints "
                f"{self.passive_names} (closure Jacobian rank {asm.rank} < {self.passive.size}); "
                "add a transmission or a constraint"
            )
        best = asm
        for d in (0.3 * np.eye(self.n)).tolist() + (-0.3 * np.eye(self.n)).tolist():
            try:
                found = continuation(closures, model, data, asm, q_ref + np.asarray(d))
            except AssemblyError:
                continue
            if found.kappa < best.kappa:
                best = found
        best = closures.solve(model, data, best.q, best.x, None)
        return continuation(closures, model, data, best, q_ref)

    def _full_parameters(self) -> NDArray[np.float64]:
        inertial = [self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)]
        friction = self.damping[self.friction_joints]
        return np.concatenate([*inertial, friction])

    def _body_names(self) -> list[str]:
        names = []
        for j in range(1, self.model.njoints):
            bodies = [f.name for f in self.model.frames
                      if f.type == pin.FrameType.BODY and f.parentJoint == j]
            names.append(bodies[0] if bodies else self.model.names[j])
        return names

    def _full_parameter_names(self) -> list[str]:
        names = [f"{s}_{b}" for b in self._body_names() for s in _PARAM_SUFFIXES]
        joint_of_v = {self.model.joints[j].idx_v: self.model.names[j]
                      for j in range(1, self.model.njoints)}
        names += [f"kv_{joint_of_v[j]}" for j in self.friction_joints]
        return names

    def _identify_base(self, state: Robot) -> BaseParameters:
        rng = np.random.default_rng(_SEED)
        p = self.pi.size
        states = int(np.ceil(3 * p / self.n)) + 10
        stack = np.empty((states * self.n, p))  # filled in place: no list of blocks to join
        rows = 0
        half = 1.0  # postures the closures cannot reach are skipped
        span = np.where(self.upper > self.lower, np.minimum(self.upper - self.lower, 2 * half), 2 * half)
        for _ in range(states):
            q = self.q_ref + span * rng.uniform(-0.5, 0.5, self.n)
            q = np.where(self.upper > self.lower, np.clip(q, self.lower, self.upper), q)
            try:
                state.full_configuration(q)
            except AssemblyError:
                continue
            dq, phi1, phi2 = rng.standard_normal((3, self.n))
            stack[rows:rows + self.n] = state.regressor_full(q, dq, phi1, phi2)
            rows += self.n
        return compute_base_parameters(stack[:rows], self.full_parameter_names)

    def __repr__(self) -> str:
        closures = [c.name for c in self.doc.constraints]
        base = self.__dict__.get("base")
        return (
            f"RobotModel({self.name!r}, n={self.n}, joints={self.joint_names}, "
            f"passive={self.passive_names}, closures={closures}, "
            f"base_parameters={base.rank if base is not None else '?'})"
        )


#: the description's fields a Robot state exposes as its own (read them, do not write them)
DESCRIPTION_FIELDS = (
    "source", "locked_joints", "check_inertia", "doc", "name", "model", "closures", "n", "nv",
    "joint_names", "passive_names", "independent", "passive", "identity", "damping", "lower",
    "upper", "velocity_limit", "effort_limit", "friction_joints", "reference_assembly", "q_ref",
    "pi", "full_parameter_names", "base", "inertial_columns", "friction_columns", "theta",
)


class Robot:
    """One state of a robot: its Pinocchio data, its closure assembly, and every query on them.

    ``Robot(source)`` loads a new :class:`RobotModel` (as :func:`load_robot`); ``Robot(model)``
    or ``model.create_state()`` makes another state of an existing description, sharing it.
    Every field of the description (``n``, ``joint_names``, ``theta``, ``base``, ``model``,
    ...) reads on the state as on the description. Two states never share mutable data, so
    each thread or controller can own one.

    Args:
        source: a :class:`RobotModel` to share, or what :class:`RobotModel` takes.
        locked_joints, check_inertia: see :class:`RobotModel` (for a new description).

    """

    def __init__(
        self,
        source: RobotModel | RobotSource | str | os.PathLike[str],
        *,
        locked_joints: list[str] | None = None,
        check_inertia: bool = True,
    ) -> None:
        if isinstance(source, RobotModel):
            if locked_joints or not check_inertia:
                raise UrdfError("locked_joints and check_inertia belong to a new RobotModel, "
                                "not to a state of an existing one")
            description = source
        else:
            description = RobotModel(source, locked_joints=locked_joints,
                                     check_inertia=check_inertia)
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
        self._ii = description.__dict__.get("inertial_columns", slice(None))
        self._fi = description.__dict__.get("friction_columns", slice(None))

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
        return asm.S.T @ (self.damping * (asm.S @ dq))

    def friction(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Viscous friction F = S^T D S dq (D from the URDF ``<dynamics damping>``)."""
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
                        cols: NDArray[np.intp] | slice = slice(None)) -> NDArray[np.float64]:
        """S^T Y_t(x, S v, S a + b(S v))[:, cols]: reduced torque regressor, inertial columns."""
        model, data = self.model, self.data
        if self._identity:  # S = I: no mapping, no closure bias
            Y = pin.computeJointTorqueRegressor(model, data, asm.x, v, a)
            return Y.reshape(self.nv, -1)[:, cols]  # Pinocchio returns a 1-D array when nv = 1
        S = asm.S
        vt = S @ v
        at = S @ a + self._bias(asm, vt)
        Y = pin.computeJointTorqueRegressor(model, data, asm.x, vt, at).reshape(self.nv, -1)
        return S.T @ Y[:, cols]

    def _gravity_regressor(self, asm: Assembly, cols: NDArray[np.intp] | slice = slice(None)) -> NDArray:
        """S^T Y_t(x, 0, 0)[:, cols], cached per configuration."""
        key = "Yg_all" if isinstance(cols, slice) else "Yg_base"  # the two column sets used
        Yg = asm.cache.get(key)
        if Yg is None:
            Yg = asm.cache[key] = self._tree_regressor(asm, self._zeros_n, self._zeros_n, cols)
        return Yg

    def _friction_columns(self, asm: Assembly, dq: NDArray) -> NDArray[np.float64]:
        rows = asm.S[self._friction_joints]  # (nf, n)
        return rows.T * (rows @ dq)

    def _slotine_li(self, q: NDArray, dq: NDArray, phi1: NDArray, phi2: NDArray,
                    ii: NDArray[np.intp] | slice = slice(None),
                    fi: NDArray[np.intp] | slice = slice(None)) -> NDArray:
        """Polarised regressor on the inertial columns ``ii`` and friction columns ``fi``."""
        asm = self._at(q)
        u, w = balanced(dq, phi2)
        Yi = 0.25 * (self._tree_regressor(asm, u + w, 2.0 * phi1, ii)
                     - self._tree_regressor(asm, u - w, -2.0 * phi1, ii))
        Yi += self._gravity_regressor(asm, ii)
        return finite_output("regressor", np.hstack([Yi, self._friction_columns(asm, dq)[:, fi]]),
                             q, dq)

    def regressor_full(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Regressor on the full parameters ``pi`` (10 per body, then friction)."""
        q, dq = self._check("q", q), self._check("dq", dq)
        return self._slotine_li(q, dq, self._check("phi1", phi1), self._check("phi2", phi2))

    def regressor(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Slotine-Li regressor on the base parameters, Eq. (2).

        ``Y @ robot.theta == M(q) phi1 + C(q, dq) phi2 + g(q) + F(dq)``.
        """
        q, dq = self._check("q", q), self._check("dq", dq)
        phi1, phi2 = self._check("phi1", phi1), self._check("phi2", phi2)
        return self._slotine_li(q, dq, phi1, phi2, self._ii, self._fi)

    def momentum_regressor(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """Y_p with ``Y_p @ theta == M(q) dq`` (the momentum; no friction part)."""
        q, dq = self._check("q", q), self._check("dq", dq)
        asm, ii = self._at(q), self._ii
        Yp = self._tree_regressor(asm, self._zeros_n, dq, ii) - self._gravity_regressor(asm, ii)
        return finite_output("momentum_regressor", np.hstack([Yp, np.zeros((self.n, self._fi.size))]),
                             q, dq)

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
        return finite_output("remaining_regressor",
                             np.hstack([Y, self._friction_columns(asm, dq)[:, self._fi]]), q, dq)

    def parametrisation(self, T: ArrayLike | None = None, names: list[str] | None = None) -> Parametrisation:
        """A parametrisation ``theta = T theta'`` of the base parameters (identity by default).

        Raises:
            ValueError: if the robot's true base parameters are not in the range of T (then
                the prior knowledge encoded by T is wrong for this robot).

        """
        r = self.base.rank
        if T is None:
            return Parametrisation.identity(self.base.names, self.theta)
        T = np.asarray(T, dtype=float)
        if T.ndim != 2 or T.shape[0] != r:
            raise UrdfError(f"T.shape={T.shape} but the robot has {r} base parameters")
        sol, *_ = np.linalg.lstsq(T, self.theta, rcond=None)
        if np.max(np.abs(T @ sol - self.theta)) > 1e-9 * max(1.0, np.max(np.abs(self.theta))):
            raise UrdfError("the robot's base parameters are not of the form T theta'")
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
