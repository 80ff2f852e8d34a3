"""Load-time checks: the URDF describes a possible robot, and Pinocchio read what it says.

Two kinds of defects load silently otherwise:

* **Physically impossible bodies.** A negative mass, an inertia that is not positive
  semidefinite or violates the triangle inequality of principal moments (I1 + I2 >= I3: every
  real body satisfies it), rotational inertia without mass, a zero joint axis, or a chain whose
  joints move no mass (a singular M). Pinocchio accepts them and computes with them (a negative
  mass gave M[0, 0] = -1e93). :func:`check_physical` refuses them, naming the link or joint
  and the fix; ``load_robot(..., check_inertia=False)`` skips the inertia checks for users who
  know what they do (a zero axis, a negative mass, which Pinocchio cannot even represent, and
  non-finite numbers are always refused).
* **A parse that disagrees with the file.** urdfdom (inside Pinocchio) prints "Could not parse
  inertial element" for a NaN or inf and drops that link's inertia, then goes on. yourdfpy is
  an independent reader of the same text: :func:`compare_readers` rebuilds from its reading
  every joint's placement and axis, every link frame and every joint body's spatial inertia
  (the links fixed to it merged, as Pinocchio merges them) and compares them with Pinocchio's
  model; :func:`check_readers` refuses a model that differs.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import UrdfError
from .urdf import UrdfDocument

__all__ = ["READER_TOL", "ReaderComparison", "check_body", "check_massless", "check_physical",
           "check_readers", "compare_readers", "read_reference"]

#: relative disagreement between two readers of the same decimal numbers (rounding only)
READER_TOL = 1e-9
#: relative tolerance of the inertia checks (rounding of the URDF's decimals)
INERTIA_RTOL = 1e-9
#: M(q) is singular when lambda_min < this x lambda_max
SINGULAR_MASS_RTOL = 1e-12

_FIX = "fix the URDF, or load it with load_robot(..., check_inertia=False) if you know better"


def read_reference(doc: UrdfDocument):  # type: ignore[no-untyped-def]
    """The robot as yourdfpy reads the same XML text (no meshes, no scene graph)."""
    import yourdfpy

    try:
        return yourdfpy.URDF.load(io.StringIO(doc.xml), build_scene_graph=False,
                                  load_meshes=False, build_collision_scene_graph=False,
                                  load_collision_meshes=False).robot
    except Exception as exc:  # yourdfpy raises whatever its parser meets
        raise UrdfError(f"{doc.path or doc.name}: the URDF cannot be read by yourdfpy, the "
                        f"independent reader clic checks Pinocchio against ({exc})") from None


def _label(doc: UrdfDocument) -> str:
    return str(doc.path or doc.name)


def check_physical(doc: UrdfDocument, reference, check_inertia: bool = True) -> None:  # type: ignore[no-untyped-def]
    """Refuse non-finite numbers, zero joint axes and (``check_inertia``) impossible bodies.

    Args:
        doc: the parsed URDF.
        reference: :func:`read_reference` of ``doc``.
        check_inertia: also refuse physically impossible inertias.

    Raises:
        UrdfError: naming the link or joint, what is wrong and the fix.

    """
    robot = reference
    where = _label(doc)
    for joint in robot.joints:
        numbers = [np.eye(4) if joint.origin is None else joint.origin,
                   np.zeros(3) if joint.axis is None else joint.axis]
        if not all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in numbers):
            raise UrdfError(f"{where}: joint {joint.name!r} has a non-finite <origin> or <axis>; "
                            "give finite numbers")
        if joint.type in ("revolute", "continuous", "prismatic"):
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0, 0], dtype=float)
            if not np.linalg.norm(axis) > 1e-12:
                raise UrdfError(f"{where}: joint {joint.name!r} has the zero <axis xyz=\"0 0 0\">; "
                                "give its direction")
    for link in robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        mass = float(inertial.mass if inertial.mass is not None else 0.0)
        inertia = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)),
                             dtype=float)
        origin = np.asarray(inertial.origin if inertial.origin is not None else np.eye(4), dtype=float)
        if not (np.isfinite(mass) and np.all(np.isfinite(inertia)) and np.all(np.isfinite(origin))):
            raise UrdfError(f"{where}: link {link.name!r} has non-finite numbers in <inertial> "
                            f"(mass {mass}, inertia {inertia.ravel().tolist()}); give finite "
                            "numbers (urdfdom would drop this link's inertia silently)")
        if mass < 0:  # always: Pinocchio's model garbles it (its centre of mass at 1e30 m)
            raise UrdfError(f"{where}: link {link.name!r} has a negative mass {mass:g} kg, which "
                            "Pinocchio cannot represent (check_inertia=False does not help); "
                            "fix the URDF")
        if check_inertia:
            check_body(where, link.name, mass, inertia)


def check_body(where: str, link: str, mass: float, inertia: NDArray[np.float64]) -> None:
    """Refuse a body no real body could be.

    That is an inertia about the centre of mass that is not positive semidefinite or violates
    the triangle inequality, or rotational inertia without mass.
    """
    moments = np.sort(np.linalg.eigvalsh(0.5 * (inertia + inertia.T)))
    scale = max(float(moments[-1]), 0.0)
    if moments[0] < -INERTIA_RTOL * scale or (scale == 0.0 and moments[0] < 0):
        raise UrdfError(f"{where}: link {link!r} has an inertia that is not positive "
                        f"semidefinite (principal moments {moments.tolist()}); {_FIX}")
    if moments[0] + moments[1] < moments[2] - INERTIA_RTOL * scale:
        raise UrdfError(f"{where}: link {link!r} violates the triangle inequality of its "
                        f"principal moments ({moments[0]:.4g} + {moments[1]:.4g} < "
                        f"{moments[2]:.4g}): no real body has this inertia; {_FIX}")
    if mass == 0 and scale > 0:
        raise UrdfError(f"{where}: link {link!r} has rotational inertia (principal moments "
                        f"{moments.tolist()}) but no mass; {_FIX}")


def check_massless(M: NDArray[np.float64], joint_names: list[str], name: str) -> None:
    """Refuse a robot whose inertia matrix M at its reference posture is singular.

    Raises:
        UrdfError: naming the joints that move no mass.

    """
    eig, vec = np.linalg.eigh(0.5 * (M + M.T))
    top = max(float(eig[-1]), 0.0)
    if eig[0] > SINGULAR_MASS_RTOL * top and top > 0:
        return
    weak = np.abs(vec[:, 0])
    idle = (np.diag(M) <= SINGULAR_MASS_RTOL * top) | (weak > 0.1 * np.max(weak))
    joints = [joint_names[i] for i in np.flatnonzero(idle)]
    raise UrdfError(
        f"{name}: the inertia matrix is singular (eigenvalues {eig[0]:.3g} ... {top:.3g}): joints "
        f"{joints} move no mass or inertia (their links have no <inertial>); add the links' "
        "inertias, lock those joints, or load with check_inertia=False")


@dataclass(frozen=True)
class ReaderComparison:
    """The largest disagreement between Pinocchio's model and yourdfpy's reading."""

    error: float  # relative
    what: str  # where it is largest

    @property
    def agrees(self) -> bool:
        """Within :data:`READER_TOL`."""
        return bool(self.error <= READER_TOL)


def _world_links(robot) -> dict[str, NDArray[np.float64]]:  # type: ignore[no-untyped-def]
    """World pose of every link with every joint at zero (the tree from its root)."""
    children: dict[str, list] = {}
    child_links = set()
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
        child_links.add(joint.child)
    roots = [link.name for link in robot.links if link.name not in child_links]
    poses = {root: np.eye(4) for root in roots}
    stack = list(roots)
    while stack:
        parent = stack.pop()
        for joint in children.get(parent, []):
            origin = np.asarray(joint.origin if joint.origin is not None else np.eye(4), dtype=float)
            poses[joint.child] = poses[parent] @ origin
            stack.append(joint.child)
    return poses


def compare_readers(reference, model: pin.Model) -> ReaderComparison:  # type: ignore[no-untyped-def]
    """Compare Pinocchio's tree (before joints are locked) with yourdfpy's reading of the URDF.

    Compared at the zero configuration: every link frame's pose, every movable joint's pose
    and world axis, and every joint body's spatial inertia (mass, first moment, rotational
    inertia, relative to the largest of each).
    """
    robot = reference
    data = model.createData()
    x0 = pin.neutral(model)
    pin.forwardKinematics(model, data, x0)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, x0)
    poses = _world_links(robot)
    worst = ReaderComparison(0.0, "nothing")

    def note(err: float, what: str) -> None:
        nonlocal worst
        if not err <= worst.error:  # NaN counts as the worst
            worst = ReaderComparison(float(err), what)

    size = max(1.0, max(float(np.max(np.abs(p[:3, 3]))) for p in poses.values()))
    body_of: dict[str, int] = {}
    for fid, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.BODY and frame.name in poses:
            body_of[frame.name] = int(frame.parentJoint)
            T = data.oMf[fid].homogeneous
            note(float(np.max(np.abs(T - poses[frame.name]) / np.array([1, 1, 1, size]))),
                 f"pose of link {frame.name!r}")
    joints = {j.name: j for j in robot.joints}
    for jid in range(1, model.njoints):
        joint = joints.get(model.names[jid])
        if joint is None:
            note(np.inf, f"joint {model.names[jid]!r} (not in yourdfpy's reading)")
            continue
        T = poses[joint.parent] @ np.asarray(np.eye(4) if joint.origin is None else joint.origin,
                                             dtype=float)
        note(float(np.max(np.abs(data.oMi[jid].homogeneous - T) / np.array([1, 1, 1, size]))),
             f"placement of joint {joint.name!r}")
        axis = T[:3, :3] @ np.asarray([1.0, 0, 0] if joint.axis is None else joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        col = np.reshape(data.J, (6, model.nv))[:, model.joints[jid].idx_v]  # (6,) when nv = 1
        got = col[3:] if joint.type in ("revolute", "continuous") else col[:3]
        note(float(np.max(np.abs(got - axis))), f"axis of joint {joint.name!r}")
    # each joint body's mass m, first moment h = m c and rotational inertia about the joint
    # origin I_o, summed over the links fixed to it (linear in the links' values, so no
    # validity check can get in the way of comparing what was read)
    want = {jid: [0.0, np.zeros(3), np.zeros((3, 3))] for jid in range(1, model.njoints)}
    for link in robot.links:
        jid = body_of.get(link.name, 0)
        if jid == 0 or link.inertial is None:
            continue  # the fixed base's inertia plays no part
        inertial = link.inertial
        mass = float(inertial.mass if inertial.mass is not None else 0.0)
        inertia = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)),
                             dtype=float)
        origin = np.asarray(inertial.origin if inertial.origin is not None else np.eye(4), dtype=float)
        T = data.oMi[jid].inverse().homogeneous @ poses[link.name] @ origin
        R, c = T[:3, :3], T[:3, 3]
        acc = want[jid]
        acc[0] += mass
        acc[1] = acc[1] + mass * c
        shift = mass * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axes
        acc[2] = acc[2] + R @ (0.5 * (inertia + inertia.T)) @ R.T + shift
    for jid, (m, h, I_o) in want.items():
        got = model.inertias[jid]
        lever = np.asarray(got.lever)
        got_h = got.mass * lever
        got_I = np.asarray(got.inertia) + got.mass * (lever @ lever * np.eye(3) - np.outer(lever, lever))
        scale = max(abs(m), 1e-12)
        errs = [abs(got.mass - m) / scale, float(np.max(np.abs(got_h - h))) / (scale * size),
                float(np.max(np.abs(got_I - I_o))) / max(float(np.max(np.abs(I_o))), scale * size**2)]
        note(max(errs), f"inertia of the body of joint {model.names[jid]!r} "
                        f"(mass {got.mass:.6g} read by Pinocchio, {m:.6g} by yourdfpy)")
    return worst


def check_readers(doc: UrdfDocument, reference, model: pin.Model) -> None:  # type: ignore[no-untyped-def]
    """Refuse a Pinocchio model that differs from yourdfpy's reading of the same URDF.

    Raises:
        UrdfError: naming the largest difference.

    """
    cmp = compare_readers(reference, model)
    if not cmp.agrees:
        raise UrdfError(
            f"{_label(doc)}: Pinocchio's model differs from the file (as read by yourdfpy) in the "
            f"{cmp.what}: relative difference {cmp.error:.3g} > {READER_TOL:g}. urdfdom drops "
            "elements it cannot parse (see its messages above); fix the URDF")
