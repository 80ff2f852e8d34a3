"""The robot model: a Pinocchio tree, its loop closures, and dynamics in independent coordinates.

Independent coordinates ``q`` are the actuated joints (the ``<transmission>`` joints, or every
movable joint when the URDF has none). Passive joints are solved from ``q`` by the closures
(:mod:`clic.model.closure`), and every quantity below is reduced to ``q``::

    M_r = S^T M S,   tau_r = S^T tau_tree(x, S dq, S ddq + b)

The reduced Coriolis matrix is the Christoffel one (M_r' - 2 C_r skew), obtained by polarising
the quadratic velocity term, and the Slotine-Li regressor is built the same way from Pinocchio's
joint-torque regressor (docs/design.md section 3)::

    M phi1 + C(q, dq) phi2 + g = 1/4 [Y_t(dq + phi2, 2 phi1) - Y_t(dq - phi2, -2 phi1)] + Y_t(0, 0)

Friction is viscous by default, ``F = S^T D S dq`` with D the URDF ``<dynamics damping>``;
Coulomb friction, an offset and armature are parameters on request (:mod:`.joint_terms`).
Pinocchio's RNEA and regressor ignore friction and its regressor ignores armature, so clic
adds them (and their regressor columns) itself.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import (
    AssemblyError,
    FloatingBaseWarning,
    FrameNotFoundError,
    InvalidArgumentError,
    NonFiniteError,
    ShapeError,
    UrdfError,
)
from .closure import Assembly, ClosureSet, continuation
from .consistency import check_body, check_massless, check_physical, check_readers, read_reference
from .joint_terms import COULOMB_VELOCITY, PREFIX, JointTerms
from .regressor import BaseParameters, compute_base_parameters
from .state import Robot
from .urdf import RobotSource, UrdfDocument, parse_urdf, resolve_robot, without_links

__all__ = ["RobotModel", "load_robot"]

_PARAM_SUFFIXES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
_SEED = 20260101
#: movable joints beyond which a robot is refused (see compute_base_parameters' cost)
MAX_JOINTS = 256








def load_robot(
    name_or_path: str | os.PathLike[str],
    *,
    locked_joints: list[str] | None = None,
    check_inertia: bool = True,
    friction: str = "viscous",
    armature: bool = False,
    coulomb_velocity: float = COULOMB_VELOCITY,
    without: list[str] | None = None,
    parameters: ArrayLike | str | os.PathLike[str] | None = None,
) -> Robot:
    """Load a robot by name (``"five_bar"``, ``"panda"``, ``"ur5"``, ...) or URDF path.

    Args:
        name_or_path: a name of :func:`clic.model.urdf.known_robots` or a path to a URDF file.
        locked_joints: joints to lock at zero (added to the robot's default, e.g. Panda's
            fingers).
        check_inertia: refuse physically impossible inertias and massless joints
            (:mod:`clic.model.consistency`); False loads them anyway.
        friction: the friction terms that are parameters: ``"viscous"`` (the paper's),
            ``"viscous+coulomb"``, ``"viscous+coulomb+offset"``, ``"none"``, ...
            (:class:`~clic.model.joint_terms.JointTerms`). The model's dynamics have exactly
            these terms: ``"none"`` ignores the URDF's damping, and Coulomb friction is the
            URDF's ``<dynamics friction>`` only when ``coulomb`` is a term.
        armature: whether armature (rotor inertia) is a parameter, one per friction joint.
        coulomb_velocity: [rad/s] v_c of the Coulomb term's tanh(v / v_c).
        without: links removed with everything below them (a tool or hand that is not
            mounted, e.g. ``["panda_hand"]``; :func:`~clic.model.urdf.without_links`).
        parameters: the robot's own full parameters instead of the URDF's
            (:meth:`RobotModel.with_parameters`): ``full_parameter_names``-ordered values, or
            the path of ``clic-identify --consistent``'s identification.json.

    Raises:
        UrdfNotFoundError, UrdfError, ClosureError: see :class:`Robot`.
        UnknownNameError, InvalidArgumentError: for a friction or armature not understood.

    """
    desc = RobotModel(resolve_robot(name_or_path), locked_joints=locked_joints,
                      check_inertia=check_inertia,
                      terms=JointTerms(friction, armature, coulomb_velocity),
                      without=without)
    if parameters is not None:
        desc = desc.with_parameters(parameters)
    return desc.create_state()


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
        terms: the friction and armature parameters (:class:`~clic.model.joint_terms.JointTerms`;
            None: viscous friction only, the paper's).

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
        terms: the :class:`~clic.model.joint_terms.JointTerms` (friction terms, armature, v_c).
        damping: [N m s/rad] viscous friction per tree velocity (URDF ``<dynamics damping>``;
            zero unless ``viscous`` is a term).
        coulomb: [N m] Coulomb friction per tree velocity (URDF ``<dynamics friction>``; zero
            unless ``coulomb`` is a term); offset: [N m] per tree velocity (zero for a URDF).
        armature: [kg m^2] per tree velocity (zero for a URDF; a changed model's otherwise).
        lower, upper, velocity_limit, effort_limit: URDF limits of the independent joints.
        friction_joints: tree velocities with friction (and armature) parameters.
        reference_assembly: the :class:`~clic.model.closure.Assembly` every state starts from, at q_ref.
        pi, full_parameter_names: the 10 inertial parameters per body, then per friction term
            one per friction joint (``kv_``, ``fc_``, ``fo_``), then armature (``Ia_``).
        base: the :class:`~clic.model.regressor.BaseParameters` (``theta = base.B @ pi``).
        inertial_columns, friction_columns, armature_columns: the base columns, split (tree
            regressor; friction block, term-major; armature block).
        theta: the true base-parameter vector.

    """

    def __init__(
        self,
        source: RobotSource | str | os.PathLike[str],
        *,
        locked_joints: list[str] | None = None,
        check_inertia: bool = True,
        model: pin.Model | None = None,
        terms: JointTerms | None = None,
        without: list[str] | tuple[str, ...] | None = None,
        offset: ArrayLike | None = None,
    ) -> None:
        self.terms = terms if terms is not None else JointTerms()
        if not isinstance(self.terms, JointTerms):
            raise InvalidArgumentError(f"terms={terms!r} must be a JointTerms (or None)")
        if not isinstance(source, RobotSource):
            source = resolve_robot(source)
        self.source = source
        self.locked_joints = tuple(locked_joints or ())
        self.check_inertia = bool(check_inertia)
        self.without = tuple(without or ())
        self.doc: UrdfDocument = without_links(parse_urdf(source.path), self.without)
        if self.doc.floating is not None:
            warnings.warn(f"{source.name}: loaded as a fixed-base robot (its root link bolted to "
                          f"the world), but it looks floating-base: {self.doc.floating}; clic "
                          "models fixed-base robots only", FloatingBaseWarning, stacklevel=3)
        self.name = source.name
        # the source's default locks (a gripper's fingers) go with the links they move
        defaults = [j for j in source.locked_joints if j in self.doc.joints]
        built = self._build_tree(self.doc, [*defaults, *self.locked_joints], self.check_inertia)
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
        terms = self.terms
        self.damping = np.array(model.damping, dtype=float) * terms.has("viscous")
        self.coulomb = np.array(model.friction, dtype=float) * terms.has("coulomb")
        self.offset = (np.zeros(self.nv) if offset is None
                       else np.asarray(offset, dtype=float) * terms.has("offset"))
        if not changed:  # a URDF has no armature (Pinocchio's CRBA and RNEA would add it)
            self.model.armature[:] = 0.0
        self.armature = np.array(model.armature, dtype=float)
        ind = self.independent
        self.lower = np.array(model.lowerPositionLimit[ind], dtype=float)
        self.upper = np.array(model.upperPositionLimit[ind], dtype=float)
        # [rad/s or m/s], [N m or N] URDF <limit velocity, effort> (0 where the URDF gives none)
        self.velocity_limit = np.array(model.velocityLimit[ind], dtype=float)
        self.effort_limit = np.array(model.effortLimit[ind], dtype=float)
        actuated_v = set(ind.tolist())
        self.friction_joints = np.array(
            [j for j in range(self.nv) if j in actuated_v or model.damping[j] != 0
             or (terms.has("coulomb") and model.friction[j] != 0)], dtype=np.intp)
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
        n_fr = len(terms.kinds) * self.friction_joints.size
        self.inertial_columns = ind_b[ind_b < n_in]
        self.friction_columns = ind_b[(ind_b >= n_in) & (ind_b < n_in + n_fr)] - n_in
        self.armature_columns = ind_b[ind_b >= n_in + n_fr] - n_in - n_fr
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
                   check_inertia=description.check_inertia, model=model, terms=description.terms,
                   without=description.without, offset=description.offset)

    def with_parameters(self, parameters: ArrayLike | str | os.PathLike[str]) -> RobotModel:
        """A description of the same robot with its full parameters ``parameters``.

        ``parameters``: values in :attr:`full_parameter_names`' order (10 per body in
        Pinocchio's order, then the friction terms, then armature), or the path of
        ``clic-identify --consistent``'s identification.json (its consistent fit, made on a
        robot loaded as this one: same ``without``, friction and armature).

        Raises:
            ShapeError: for the wrong number of values (names what is expected).
            UrdfError: for a body that no real body could be (its inertia not positive
                semidefinite, or violating the triangle inequality).
            InvalidArgumentError: for a file without a consistent fit, or made on another robot.

        """
        if isinstance(parameters, (str, os.PathLike)):
            pi = self._identified_parameters(Path(parameters))
        else:
            pi = np.asarray(parameters, dtype=float).reshape(-1)
        if pi.shape != self.pi.shape:
            raise ShapeError(f"{self.name}: {pi.size} parameters given, {self.pi.size} expected "
                             f"({', '.join(self.full_parameter_names[:3])}, ...: "
                             "robot.full_parameter_names)")
        if not np.all(np.isfinite(pi)):
            raise NonFiniteError(f"{self.name}: the parameters hold non-finite values")
        model = self.model.copy()
        bodies = self.model.njoints - 1
        for j, body in enumerate(self._body_names()):
            p = pi[10 * j:10 * j + 10]
            if p[0] <= 0:
                raise UrdfError(f"{self.name}: body {body!r} would have the mass {p[0]:g} kg; "
                                "give physically consistent parameters (clic-identify "
                                "--consistent)")
            inertia = pin.Inertia.FromDynamicParameters(p)
            check_body(f"{self.name} with the given parameters", body, float(p[0]),
                        np.array(inertia.inertia))
            model.inertias[j + 1] = inertia
        fj, k = self.friction_joints, 10 * bodies
        offset = np.zeros(self.nv)
        for kind in self.terms.kinds:
            values = pi[k:k + fj.size]
            k += fj.size
            if kind == "viscous":
                model.damping[fj] = values
            elif kind == "coulomb":
                model.friction[fj] = values
            else:
                offset[fj] = values
        if self.terms.armature:
            model.armature[fj] = pi[k:k + fj.size]
        return RobotModel(self.source, locked_joints=list(self.locked_joints),
                          check_inertia=self.check_inertia, model=model, terms=self.terms,
                          without=self.without, offset=offset)

    def _identified_parameters(self, path: Path) -> NDArray[np.float64]:
        import json

        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InvalidArgumentError(f"parameters={str(path)!r}: not a readable JSON file "
                                       f"({exc})") from None
        forms = doc.get("forms", {}) if isinstance(doc, dict) else {}
        found = [f for f in forms.values() if isinstance(f, dict) and f.get("consistent")]
        if not found:
            raise InvalidArgumentError(f"{path}: no physically consistent fit in the file; run "
                                       "clic-identify with --consistent")
        fit = found[0]["consistent"]
        if fit.get("status") != "optimal":
            raise InvalidArgumentError(f"{path}: the consistent fit ended {fit.get('status')!r}, "
                                       "not 'optimal': its parameters may be inaccurate")
        names = fit.get("full_names", [])
        if list(names) != list(self.full_parameter_names):
            raise InvalidArgumentError(
                f"{path}: identified on another robot or with other joint terms "
                f"({len(names)} full parameters, {self.name} loaded here has "
                f"{len(self.full_parameter_names)}): load it as clic-identify did (same "
                f"without=, friction= and armature=; the file says {doc.get('robot')})")
        return np.asarray(fit["full"], dtype=float)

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
        fj = self.friction_joints
        values = {"viscous": self.damping, "coulomb": self.coulomb, "offset": self.offset}
        extra = [values[k][fj] for k in self.terms.kinds]
        if self.terms.armature:
            extra.append(self.armature[fj])
        return np.concatenate([*inertial, *extra])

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
        kinds = [*self.terms.kinds, *(["armature"] if self.terms.armature else [])]
        names += [f"{PREFIX[k]}_{joint_of_v[j]}" for k in kinds for j in self.friction_joints]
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
        terms = "" if self.terms == JointTerms() else f", {self.terms}"
        return (
            f"RobotModel({self.name!r}, n={self.n}, joints={self.joint_names}, "
            f"passive={self.passive_names}, closures={closures}, "
            f"base_parameters={base.rank if base is not None else '?'}{terms})"
        )




