"""A MuJoCo model of a clic robot: its URDF read by MuJoCo, edited through ``mujoco.MjSpec``.

:func:`build_model` makes the MuJoCo model of a :class:`~clic.world.plant.Plant`'s robot:

* **the links**: the robot's URDF with its own parameters (:mod:`clic.model.urdf_export`: the
  plant's inertias, links removed by ``without=`` gone, locked joints fixed), read by MuJoCo's
  URDF importer with every link kept as a body (``fusestatic="false"``) and no geometry (the
  dynamics come from the ``<inertial>`` elements, not from meshes);
* **the joints**, mapped by name: their armature, viscous damping and dry friction
  (``frictionloss``, MuJoCo's own Coulomb friction, a constraint) are the plant's
  (:class:`JointValues` overrides them), their limits off as in clic's plant, gravity the
  model's;
* **the loops**: each ``<constraint>`` becomes equalities between sites at its cut points:
  ``connect`` for a spherical cut, two ``connect`` on its axis for a revolute one (LOOP_LEVER
  apart, as clic's closure holds it), ``weld`` for a fixed one, near-hard
  (:data:`LOOP_SOLREF`, :data:`LOOP_SOLIMP`);
* **no actuator**: the torque is applied through ``qfrc_applied`` on the independent joints;
* **the environment**: a sphere of :data:`PROBE_RADIUS` on a massless body at the force frame
  and a plane per wall, shifted by the radius so that contact starts where clic's wall starts it
  (the frame on the surface); they touch through an explicit pair, the only contact there is.

The contact (docs/mujoco.md): MuJoCo's soft constraint with impedance d resolves the normal
force f = (aref - a0) / (A + R), R = (1 - d) / d w, with aref = -b v - k d r, k = -solref[0] /
d^2 and b = -solref[1] / d (the direct form). With a small constant d (:data:`CONTACT_IMPEDANCE`)
R dominates and f = -(K r + B v) - d F when solref = (-K w, -B w), w the inverse weight MuJoCo
gives the probe's body (its estimate of A): a penalty spring with the wall's stiffness K [N/m]
and damping B [N s/m], as clic's (a Hunt-Crossley wall linearised at 1 mm,
:meth:`~clic.world.environments.Wall.linearised`). The cone is elliptic, so that the normal
force is one row. The tangential rows are MuJoCo's: a damper up to the cone mu f_n, by default
with the contact's own damping (MuJoCo's default, ``MujocoOptions.friction_damping`` sets it).
A stiffer damper overloads the soft cone at sliding speed, and MuJoCo's projection onto it then
raises the normal force (docs/mujoco.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin
from lxml import etree
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidArgumentError, OptionalDependencyError, UnknownNameError
from ..model.state import Robot
from ..model.urdf import SAFE_PARSER
from ..model.urdf_export import identified_urdf
from ..util.arguments import positive, positive_gain
from ..world.environments import Environment, PrescribedForce, Spring, Wall

__all__ = ["CONTACT_IMPEDANCE", "INTEGRATOR", "INTEGRATORS", "mjcf_model", "LOOP_SOLIMP", "LOOP_SOLREF",
           "MENAGERIE_PANDA", "PROBE_RADIUS", "MujocoOptions",
           "BuiltModel", "JointValues", "build_model", "require"]

#: the least principal moment MuJoCo gets, relative to the largest (:func:`_positive_moments`)
MIN_MOMENT = 1e-9
#: MuJoCo's integrator by default: RK4, as clic's own plant; the integrators it has
INTEGRATOR = "RK4"
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
#: [m] the radius of the sphere at the force frame that touches the world's walls
PROBE_RADIUS = 0.005
#: the name of the massless body (and its site) MuJoCo's model gets at the force frame
PROBE_BODY = "clic_frame"
#: MuJoCo's impedance d of the contact: small, so that its soft constraint is a penalty spring
#: in N/m (module docstring); the part of the applied force it takes, d F, stays below 0.1 %
CONTACT_IMPEDANCE = 1e-3
#: the loops' equalities: a time constant of two steps (MuJoCo's least, refsafe) and an
#: impedance near 1 (near-hard)
LOOP_SOLREF = (0.0, 1.0)  # 0: twice the timestep, filled in at build time
#: [m] the second point of a revolute cut along its axis (clic's closure's lever)
LOOP_LEVER = 0.1
LOOP_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)


def require() -> ModuleType:
    """The ``mujoco`` module, or an OptionalDependencyError naming the extra."""
    try:
        import mujoco
    except ImportError:
        raise OptionalDependencyError(
            "MuJoCo is not installed: pip install -e \".[mujoco]\" (or pip install mujoco)"
        ) from None
    return mujoco


@dataclass(frozen=True)
class JointValues:
    """Joint values of the MuJoCo plant that replace the plant's (None: the plant's own).

    Attributes:
        armature: [kg m^2] per independent joint (scalar or n values).
        damping: [N m s/rad] viscous, per independent joint.
        frictionloss: [N m] MuJoCo's dry friction, per independent joint.
        source: where the numbers come from (for the docs and the run's parameters).

    """

    armature: ArrayLike | None = None
    damping: ArrayLike | None = None
    frictionloss: ArrayLike | None = None
    source: str = ""


#: MuJoCo Menagerie's Panda (google-deepmind/mujoco_menagerie, franka_emika_panda/panda.xml,
#: Apache-2.0): armature 0.1 kg m^2 and damping 1 N m s/rad on every arm joint (its default
#: class "panda"); the numbers only, set on clic's own Panda URDF
MENAGERIE_PANDA = JointValues(armature=0.1, damping=1.0,
                              source="MuJoCo Menagerie's franka_emika_panda/panda.xml "
                                     "(armature 0.1, damping 1 on every arm joint)")


@dataclass(frozen=True)
class MujocoOptions:
    """How MuJoCo simulates a plant (docs/mujoco.md).

    Attributes:
        joints: joint values replacing the plant's (:data:`MENAGERIE_PANDA`; None: the plant's).
        integrator: MuJoCo's integrator: ``"RK4"`` (clic's own plant's), ``"Euler"``,
            ``"implicit"`` or ``"implicitfast"``.
        friction_damping: [N s/m] the slope of MuJoCo's friction below sliding: its friction
            rows are a damper up to the cone mu f_n (None: MuJoCo's default, the contact's own
            damping).
        mjcf: an MJCF file to simulate instead of the robot's URDF (:func:`mjcf_model`; None:
            the URDF read by MuJoCo); joint_map: clic's joint names to the file's (None: the
            same names).

    """

    joints: JointValues | None = None
    integrator: str = INTEGRATOR
    friction_damping: float | None = None
    mjcf: str | None = None
    joint_map: dict[str, str] | None = None

    def __post_init__(self) -> None:
        if self.mjcf is not None:
            path = Path(self.mjcf)
            if not path.is_file():
                raise InvalidArgumentError(f"mjcf={self.mjcf!r}: no such file")
            object.__setattr__(self, "mjcf", str(path))
        if self.joint_map is not None and not (
                isinstance(self.joint_map, dict)
                and all(isinstance(k, str) and isinstance(v, str)
                        for k, v in self.joint_map.items())):
            raise InvalidArgumentError("joint_map must map clic's joint names to the MJCF "
                                       "file's (a dict of str to str)")
        if self.integrator not in INTEGRATORS:
            raise InvalidArgumentError(f"integrator={self.integrator!r}: use one of "
                                       f"{', '.join(INTEGRATORS)}")
        if self.friction_damping is not None:
            positive("friction_damping", self.friction_damping)


@dataclass
class BuiltModel:
    """A compiled MuJoCo model of a robot and how its coordinates map onto clic's.

    Attributes:
        model: the ``mujoco.MjModel``.
        xml: the MJCF it compiles from (``MjSpec.to_xml``), for inspection.
        qpos, dof: per tree joint of the robot (Pinocchio's order), its address in qpos and qvel.
        independent: qvel addresses of the robot's independent joints; independent_qpos their
            qpos addresses.
        probe_body: the MuJoCo body carrying the force frame (-1: no frame).
        probe_geom: the probe sphere's geom (-1: no contact), probe_site its site.
        wall_geoms: the planes of the walls, in the environment's order.
        prescribed: the environment's forces of time only (applied through xfrc_applied).

    """

    model: Any
    xml: str
    qpos: NDArray[np.intp]
    dof: NDArray[np.intp]
    independent: NDArray[np.intp]
    independent_qpos: NDArray[np.intp]
    probe_body: int = -1
    probe_site: int = -1
    probe_geom: int = -1
    wall_geoms: tuple[int, ...] = ()
    prescribed: tuple[PrescribedForce, ...] = ()


def _mujoco_urdf(robot: Robot) -> str:
    """The robot's URDF for MuJoCo's importer: its own parameters, no geometry, no extensions."""
    root = etree.fromstring(identified_urdf(robot.description, drop=True).encode(), SAFE_PARSER)
    for tag in ("constraint", "transmission", "gazebo"):
        for el in root.findall(tag):
            root.remove(el)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
        inertia = link.find("inertial/inertia")
        if inertia is not None:
            _positive_moments(inertia)
    mj = etree.SubElement(root, "mujoco")
    etree.SubElement(mj, "compiler", fusestatic="false", discardvisual="true",
                     strippath="false", balanceinertia="false", inertiafromgeom="false",
                     autolimits="true")
    return etree.tostring(root, encoding="unicode")


def _positive_moments(el: Any) -> None:
    """Raise a principal moment of zero (a thin rod about its axis) to MIN_MOMENT of the largest.

    MuJoCo refuses a body without positive principal moments; a rod's zero moment about its
    own axis is what its URDF says. The floor changes nothing a test can see: the five-bar's
    rods turn about z only.
    """
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    xx, xy, xz, yy, yz, zz = (float(el.get(k, "0")) for k in keys)
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    lam, vec = np.linalg.eigh(tensor)
    floor = MIN_MOMENT * lam[-1]
    if lam[-1] <= 0 or lam[0] >= floor:
        return
    tensor = tensor + sum((floor - lam[i]) * np.outer(vec[:, i], vec[:, i])
                          for i in range(3) if lam[i] < floor)
    for k, (i, j) in zip(keys, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)), strict=True):
        el.set(k, repr(float(tensor[i, j])))


def _quat_from_z(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """A MuJoCo quaternion (w, x, y, z) turning +z onto ``normal``."""
    z = np.array([0.0, 0.0, 1.0])
    rot = pin.Quaternion.FromTwoVectors(z, normal)
    return np.array([rot.w, rot.x, rot.y, rot.z])


def _frame_on_link(robot: Robot, frame: str) -> tuple[str, pin.SE3]:
    """The URDF link carrying Pinocchio frame ``frame`` and the frame's pose on that link.

    The link is the first body of the frame's joint (its child link, which MuJoCo keeps as a
    body); both placements are relative to that joint.
    """
    model = robot.model
    f = model.frames[robot.frame_id(frame)]
    bodies = [fr for fr in model.frames
              if fr.type == pin.FrameType.BODY and fr.parentJoint == f.parentJoint]
    if not bodies:
        raise UnknownNameError(f"frame {frame!r} is on no link MuJoCo keeps as a body")
    return bodies[0].name, bodies[0].placement.actInv(f.placement)


def _set_linear(joint: Any, attr: str, value: float) -> None:
    """Set a joint's coefficient; MuJoCo 4's damping is a polynomial in |v| (the rest 0)."""
    current = getattr(joint, attr)
    if np.ndim(current):
        coefficients = np.zeros(np.size(current))
        coefficients[0] = value
        setattr(joint, attr, coefficients)
    else:
        setattr(joint, attr, value)


_INTEGRATORS = {"RK4": "mjINT_RK4", "Euler": "mjINT_EULER", "implicit": "mjINT_IMPLICIT",
                "implicitfast": "mjINT_IMPLICITFAST"}


def build_model(robot: Robot, *, timestep: float, options: MujocoOptions | None = None,
                coulomb: NDArray[np.float64] | None = None,
                environment: Environment | None = None, frame: str | None = None) -> BuiltModel:
    """The MuJoCo model of ``robot`` (module docstring), or of ``options.mjcf``'s file.

    Args:
        robot: the plant's robot (its inertias, damping and armature are the plant's).
        timestep: [s] MuJoCo's step.
        options: the integrator, joint values replacing the plant's, the friction's slope, an
            MJCF file (:class:`MujocoOptions`; None: the defaults).
        coulomb: [N m] per independent joint, the plant's Coulomb friction level, set as
            MuJoCo's ``frictionloss`` (None: the robot's own ``<dynamics friction>``).
        environment: the world (walls become planes, prescribed forces are applied by the
            plant; springs are refused: MuJoCo has no spring to a moving anchor here).
        frame: the force frame (required with an environment).

    Raises:
        OptionalDependencyError: without MuJoCo.
        InvalidArgumentError: for an environment without a frame, a spring, or a joint MuJoCo
            does not have.

    """
    mujoco = require()
    timestep = positive("timestep", timestep)
    options = options or MujocoOptions()
    if environment is not None and frame is None:
        raise InvalidArgumentError("an environment acts at a frame: pass frame=...")
    if options.mjcf is not None:
        return mjcf_model(robot, timestep=timestep, options=options, environment=environment,
                          frame=frame)
    spec = mujoco.MjSpec.from_string(_mujoco_urdf(robot))
    spec.option.gravity = np.asarray(robot.model.gravity.linear, dtype=float)
    desc, pm = robot.description, robot.model
    names = {pm.names[j]: pm.names[j] for j in range(1, pm.njoints)}
    _set_joints(spec, robot, names, options.joints, coulomb, own=True)
    solref = (2.0 * timestep, LOOP_SOLREF[1])
    for c in desc.doc.constraints:
        # a revolute cut holds two points on its axis (clic's closure does the same: 5 rows),
        # a spherical one a point, a fixed one the frames
        points = [0.0, LOOP_LEVER] if c.type == "revolute" else [0.0]
        for k, lever in enumerate(points):
            for side, link, xyz, rpy, axis in (
                    ("a", c.parent, c.parent_xyz, c.parent_rpy, c.parent_axis),
                    ("b", c.child, c.child_xyz, c.child_rpy, c.child_axis)):
                body = spec.body(link)
                if body is None:
                    raise InvalidArgumentError(f"{robot.name}: constraint {c.name!r} is on link "
                                               f"{link!r}, which MuJoCo's model does not have")
                rot = pin.Quaternion(pin.rpy.rpyToMatrix(*np.asarray(rpy, dtype=float)))
                pos = np.asarray(xyz, dtype=float) + lever * np.asarray(axis, dtype=float)
                body.add_site(name=f"{c.name}_{side}{k}", pos=pos,
                              quat=[rot.w, rot.x, rot.y, rot.z])
            kind = mujoco.mjtEq.mjEQ_WELD if c.type == "fixed" else mujoco.mjtEq.mjEQ_CONNECT
            spec.add_equality(name=f"{c.name}_{k}", type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE,
                              name1=f"{c.name}_a{k}", name2=f"{c.name}_b{k}",
                              solref=list(solref), solimp=list(LOOP_SOLIMP))
    probe = None if frame is None else _frame_on_link(robot, frame)
    return _finish(spec, robot, names, timestep, options, environment, probe)


def mjcf_model(robot: Robot, *, timestep: float, options: MujocoOptions,
               environment: Environment | None = None, frame: str | None = None) -> BuiltModel:
    """MuJoCo's model of ``options.mjcf``, a file of the same robot, mapped onto ``robot``.

    The file's own bodies, joints, equalities, contacts and joint values stay (``options.joints``
    replaces the latter); its actuators and keyframes are removed, since the torque is applied
    through ``qfrc_applied``. ``options.joint_map`` names the file's joint for each of clic's
    tree joints (default: the same name). The force frame is put on the body of the file's joint
    that moves it, at clic's pose relative to that joint: :class:`~clic.mujoco.plant.MujocoPlant`
    checks that it lands where clic's frame is.

    Raises:
        InvalidArgumentError: for a file MuJoCo cannot compile, or a joint of the robot the map
            does not find in it (lists the file's joints).

    """
    mujoco = require()
    try:
        spec = mujoco.MjSpec.from_file(str(options.mjcf))
    except ValueError as exc:
        raise InvalidArgumentError(f"{options.mjcf}: MuJoCo cannot read it ({exc})") from None
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for key in list(spec.keys):
        spec.delete(key)
    pm = robot.model
    names = _joint_names(robot, spec, options)
    _set_joints(spec, robot, names, options.joints, None, own=False)
    probe = None
    if frame is not None:
        # the frame's pose on the body of the file's joint that moves it, from where that body
        # is at clic's reference posture (a file's joint need not sit at its body's origin)
        f = pm.frames[robot.frame_id(frame)]
        joint = spec.joint(names[pm.names[f.parentJoint]]) if f.parentJoint > 0 else None
        body = joint.parent.name if joint is not None else "world"
        first = spec.compile()
        data = mujoco.MjData(first)
        _set_posture(first, data, robot, names, robot.q_ref)
        mujoco.mj_kinematics(first, data)
        bid = first.body(body).id
        world_body = pin.SE3(np.asarray(data.xmat[bid]).reshape(3, 3).copy(),
                             np.asarray(data.xpos[bid]).copy())
        probe = (body, world_body.actInv(robot.frame_placement(robot.q_ref,
                                                               robot.frame_id(frame))))
    return _finish(spec, robot, names, timestep, options, environment, probe)


def _joint_names(robot: Robot, spec: Any, options: MujocoOptions) -> dict[str, str]:
    """The file's joint for each of clic's tree joints, checked.

    Every joint is mapped once, to a joint of the same kind, and the file has no other joint.
    """
    mujoco = require()
    pm = robot.model
    tree = [pm.names[j] for j in range(1, pm.njoints)]
    mapping = options.joint_map or {}
    unknown = sorted(set(mapping) - set(tree))
    if unknown:
        raise InvalidArgumentError(f"joint_map names {unknown}, which {robot.name} does not "
                                   f"have (its joints: {', '.join(tree)})")
    names = {nm: mapping.get(nm, nm) for nm in tree}
    twice = sorted({v for v in names.values() if list(names.values()).count(v) > 1})
    if twice:
        raise InvalidArgumentError(f"joint_map maps two of clic's joints onto {twice}")
    by_name = {joint.name: joint for joint in spec.joints}
    missing = sorted(nm for nm, theirs in names.items() if theirs not in by_name)
    if missing:
        raise InvalidArgumentError(
            f"{options.mjcf}: no joint for {missing} (its joints: {', '.join(sorted(by_name))}); "
            "give MujocoOptions(joint_map={clic's: the file's})")
    extra = sorted(set(by_name) - set(names.values()))
    if extra:
        free = [nm for nm in extra if by_name[nm].type == mujoco.mjtJoint.mjJNT_FREE]
        raise InvalidArgumentError(
            f"{options.mjcf}: joints {extra} have no counterpart in {robot.name}"
            + (": weld the base to the world (remove its free joint)" if free else
               ": remove them from the file, or lock them in it"))
    for j in range(1, pm.njoints):
        kind = pm.joints[j].shortname()
        want = (mujoco.mjtJoint.mjJNT_HINGE if kind.startswith("JointModelR")
                else mujoco.mjtJoint.mjJNT_SLIDE)
        if by_name[names[pm.names[j]]].type != want:
            raise InvalidArgumentError(
                f"{options.mjcf}: joint {names[pm.names[j]]!r} is not a "
                f"{'hinge' if want == mujoco.mjtJoint.mjJNT_HINGE else 'slide'} joint, as "
                f"{robot.name}'s {pm.names[j]!r} is")
    return names


def _set_posture(model: Any, data: Any, robot: Robot, names: dict[str, str],
                 q: NDArray[np.float64]) -> None:
    """MuJoCo's qpos at clic's independent q (the passive joints solved by clic)."""
    pm = robot.model
    x = robot.full_configuration(q)
    for j in range(1, pm.njoints):
        data.qpos[model.jnt_qposadr[model.joint(names[pm.names[j]]).id]] = x[pm.joints[j].idx_q]


def _set_joints(spec: Any, robot: Robot, names: dict[str, str], values: JointValues | None,
                coulomb: NDArray[np.float64] | None, own: bool) -> None:
    """Map clic's tree joints onto the spec's, limits off, joint values set.

    ``own``: the spec is clic's URDF, whose joints take the plant's values (else the file's
    stay); ``values`` override either on the independent joints.
    """
    mujoco = require()
    desc, pm, n = robot.description, robot.model, robot.n
    values = values or JointValues()
    tree_v = {pm.names[j]: pm.joints[j].idx_v for j in range(1, pm.njoints)}
    independent_names = list(robot.joint_names)

    def per_joint(name: str, value: ArrayLike | None) -> NDArray[np.float64] | None:
        return None if value is None else positive_gain(name, value, n, allow_zero=True)

    overrides = {"armature": per_joint("armature", values.armature),
                 "damping": per_joint("damping", values.damping),
                 "frictionloss": per_joint("frictionloss", values.frictionloss)}
    if overrides["frictionloss"] is None and coulomb is not None:
        overrides["frictionloss"] = np.asarray(coulomb, dtype=float)
    by_name = {joint.name: joint for joint in spec.joints}
    missing = sorted(clic for clic, theirs in names.items() if theirs not in by_name)
    if missing:
        raise InvalidArgumentError(
            f"{robot.name}: MuJoCo's model has no joint for {missing} (its joints: "
            f"{', '.join(sorted(by_name))}); give MujocoOptions(joint_map={{clic's: its}})")
    for clic_name, theirs in names.items():
        joint, v = by_name[theirs], tree_v[clic_name]
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        value = ({"armature": desc.armature[v], "damping": desc.damping[v],
                  "frictionloss": desc.coulomb[v]} if own else {})
        if clic_name in independent_names:
            i = independent_names.index(clic_name)
            value.update({attr: o[i] for attr, o in overrides.items() if o is not None})
        for attr, x in value.items():
            _set_linear(joint, attr, float(x))


def _finish(spec: Any, robot: Robot, names: dict[str, str], timestep: float,
            options: MujocoOptions, environment: Environment | None,
            probe_on: tuple[str, pin.SE3] | None) -> BuiltModel:
    """The world's environment added to ``spec``, compiled, and the coordinates mapped.

    ``names``: clic's tree joint -> the spec's; ``probe_on``: the body the force frame is on
    and its pose there (None: no frame).
    """
    mujoco = require()
    spec.option.timestep = timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, _INTEGRATORS[options.integrator])
    # the elliptic cone keeps the normal force one row of its own, whose stiffness is the
    # wall's (module docstring); the pyramidal one spreads it over 2 (condim - 1) edges
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    pm = robot.model
    walls: list[Wall] = []
    prescribed: list[PrescribedForce] = []
    for part in (environment.parts if environment is not None else ()):
        if isinstance(part, Wall):
            walls.append(part)
        elif isinstance(part, PrescribedForce):
            prescribed.append(part)
        elif isinstance(part, Spring):
            raise InvalidArgumentError("a Spring has no MuJoCo counterpart here: use clic's own "
                                       "plant for it, or a Wall")
        else:
            raise InvalidArgumentError(f"{type(part).__name__} has no MuJoCo counterpart: the "
                                       "MuJoCo plant takes walls and prescribed forces")
    probe_link = None
    if probe_on is not None:
        # a massless body at the frame: MuJoCo applies xfrc_applied at a body's centre of mass,
        # which for it is the frame's point, at every stage of its integrator
        link, pose = probe_on
        rot = pin.Quaternion(pose.rotation)
        parent = spec.worldbody if link == "world" else spec.body(link)
        probe = parent.add_body(name=PROBE_BODY, pos=np.asarray(pose.translation,
                                                                          dtype=float),
                                         quat=[rot.w, rot.x, rot.y, rot.z], mass=0.0,
                                         ipos=np.zeros(3), iquat=[1.0, 0.0, 0.0, 0.0],
                                         explicitinertial=True)
        probe.add_site(name=PROBE_BODY)
        probe_link = PROBE_BODY
        if walls:
            probe.add_geom(name="clic_probe", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                           size=[PROBE_RADIUS, 0, 0], contype=0, conaffinity=0, mass=0.0,
                           density=0.0)
    for k, wall in enumerate(walls):
        normal = np.asarray(wall.normal, dtype=float)
        normal = normal / np.linalg.norm(normal)
        spec.worldbody.add_geom(name=f"clic_wall_{k}", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0, 0, 0.01],
                                pos=np.asarray(wall.point, dtype=float) - PROBE_RADIUS * normal,
                                quat=_quat_from_z(normal), contype=0, conaffinity=0)
        # an explicit pair: the probe and this wall only, with the wall's own parameters
        spec.add_pair(name=f"clic_contact_{k}", geomname1="clic_probe",
                      geomname2=f"clic_wall_{k}", condim=3 if wall.mu > 0 else 1,
                      friction=[wall.mu, wall.mu, 0.005, 0.0001, 0.0001])
    mjmodel = spec.compile()
    if walls:
        # the direct solref in N/m through the probe body's inverse weight (module docstring)
        w = float(mjmodel.body_invweight0[mjmodel.body(probe_link).id, 0])
        d = CONTACT_IMPEDANCE
        for k, wall in enumerate(walls):
            pid = mjmodel.pair(f"clic_contact_{k}").id
            stiffness, damping = wall.linearised(secant=True)
            mjmodel.pair_solref[pid] = [-stiffness * w, -damping * w]
            mjmodel.pair_solimp[pid] = [d, d, 0.001, 0.5, 2.0]
            if options.friction_damping is not None:  # else MuJoCo's default: solref's
                mjmodel.pair_solreffriction[pid] = [-1.0, -options.friction_damping * w]
    joint_ids = {mjmodel.joint(i).name: i for i in range(mjmodel.njnt)}
    tree = [names[pm.names[j]] for j in range(1, pm.njoints)]
    independent_names = [names[nm] for nm in robot.joint_names]
    qpos = np.array([mjmodel.jnt_qposadr[joint_ids[nm]] for nm in tree], dtype=np.intp)
    dof = np.array([mjmodel.jnt_dofadr[joint_ids[nm]] for nm in tree], dtype=np.intp)
    independent = np.array([mjmodel.jnt_dofadr[joint_ids[nm]] for nm in independent_names],
                           dtype=np.intp)
    independent_qpos = np.array([mjmodel.jnt_qposadr[joint_ids[nm]] for nm in independent_names],
                                dtype=np.intp)
    return BuiltModel(
        model=mjmodel, xml=spec.to_xml(), qpos=qpos, dof=dof, independent=independent,
        independent_qpos=independent_qpos,
        probe_body=mjmodel.body(probe_link).id if probe_link is not None else -1,
        probe_site=mjmodel.site(PROBE_BODY).id if probe_link is not None else -1,
        probe_geom=mjmodel.geom("clic_probe").id if walls else -1,
        wall_geoms=tuple(mjmodel.geom(f"clic_wall_{k}").id for k in range(len(walls))),
        prescribed=tuple(prescribed))


def relative_gap(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """The validation rows' measure: max |a - b| / max(1, max |b|)."""
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))

