"""A URDF with a robot's own parameters: the identified inertials, damping and friction.

A body of the model is the merge of a movable joint's child link with every link fixed (or
locked) to it, so its identified inertia does not split back onto the URDF's links. The
written URDF puts each body's whole inertia on the joint's child link, in that link's frame,
and leaves the other links merged into it without an ``<inertial>``. A locked joint (the
Panda's fingers) becomes a ``fixed`` joint at the position it was locked at (zero), so that
the written file loads by its path as the same model. The viscous and Coulomb coefficients go
into each joint's ``<dynamics damping friction>``. A URDF has no element for a torque offset
or for armature: a robot with either is refused unless ``drop=True``, and
``load_robot(..., parameters=)`` keeps them. The rest of the file (geometry, limits,
``<constraint>``, ``<transmission>``) is the source's, without the links
``load_robot(..., without=)`` removed; a continuous joint is written as the revolute joint with
unbounded limits that clic reads it as.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import InvalidArgumentError
from ..util.files import write_text
from .description import RobotModel
from .urdf import SAFE_PARSER

__all__ = ["identified_urdf", "write_urdf"]


def _fmt(x: float) -> str:
    return repr(float(x))


def _inertial(link: etree._Element, inertia: pin.Inertia) -> None:
    for old in link.findall("inertial"):
        link.remove(old)
    el = etree.SubElement(link, "inertial")
    c = np.asarray(inertia.lever)
    etree.SubElement(el, "origin", xyz=" ".join(map(_fmt, c)), rpy="0 0 0")
    etree.SubElement(el, "mass", value=_fmt(inertia.mass))
    I = np.asarray(inertia.inertia)  # noqa: E741 (the inertia tensor's usual name)
    etree.SubElement(el, "inertia", ixx=_fmt(I[0, 0]), ixy=_fmt(I[0, 1]), ixz=_fmt(I[0, 2]),
                     iyy=_fmt(I[1, 1]), iyz=_fmt(I[1, 2]), izz=_fmt(I[2, 2]))


def identified_urdf(description: RobotModel, drop: bool = False) -> str:
    """The URDF text of ``description`` with its own parameters (module docstring).

    Args:
        description: the robot (``load_robot(..., parameters=...).description``).
        drop: write even if the robot has a torque offset or armature, which a URDF cannot
            hold (they are then lost).

    Raises:
        InvalidArgumentError: for an offset or armature without ``drop``.

    """
    lost = [name for name, values in (("a torque offset", description.offset),
                                      ("armature", description.armature))
            if np.any(np.asarray(values) != 0)]
    if lost and not drop:
        raise InvalidArgumentError(
            f"{description.name} has {' and '.join(lost)}, which a URDF has no element for: "
            "pass drop=True (clic-identify --urdf drops them and says so), or keep the robot's "
            "parameters with load_robot(..., parameters=)")
    model = description.model
    root = etree.fromstring(description.doc.xml.encode(), SAFE_PARSER)
    for text in description.doc.constraint_xml:  # the loops, as the source wrote them
        root.append(etree.fromstring(text.encode(), SAFE_PARSER))
    links = {el.get("name"): el for el in root.findall("link")}
    for j in range(1, model.njoints):
        bodies = [f for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == j]
        if not bodies or bodies[0].name not in links:
            raise InvalidArgumentError(f"{description.name}: joint {model.names[j]!r} has no "
                                       "URDF link to carry its body")
        # the body's inertia, expressed in its first link's frame (the joint's child link)
        _inertial(links[bodies[0].name], bodies[0].placement.actInv(model.inertias[j]))
        for merged in bodies[1:]:
            for old in links[merged.name].findall("inertial") if merged.name in links else []:
                links[merged.name].remove(old)
    locked = {*description.source.locked_joints, *description.locked_joints}
    for el in root.findall("joint"):
        if el.get("name") in locked:  # locked at zero: the origin is the fixed joint's
            el.set("type", "fixed")
            for tag in ("axis", "limit", "dynamics", "mimic", "safety_controller",
                        "calibration"):
                for old in el.findall(tag):
                    el.remove(old)
        for mimic in el.findall("mimic"):
            if mimic.get("joint") in locked:
                el.remove(mimic)
    for tr in root.findall("transmission"):
        if any(j.get("name") in locked for j in tr.findall("joint")):
            root.remove(tr)
    index = {model.names[j]: model.joints[j].idx_v for j in range(1, model.njoints)}
    for el in root.findall("joint"):
        v = index.get(el.get("name", ""))
        if v is None:
            continue
        damping, friction = float(description.damping[v]), float(description.coulomb[v])
        for old in el.findall("dynamics"):
            el.remove(old)
        if damping or friction:
            etree.SubElement(el, "dynamics", damping=_fmt(damping), friction=_fmt(friction))
    etree.indent(root, space="  ")
    note = etree.Comment(f" written by clic with {description.name}'s own parameters "
                         "(clic.model.urdf_export) ")
    root.insert(0, note)
    return etree.tostring(root, encoding="unicode", xml_declaration=False) + "\n"


def write_urdf(description: RobotModel, path: str | os.PathLike[str], drop: bool = False) -> Path:
    """Write :func:`identified_urdf` to ``path`` (atomically); returns the path."""
    return write_text(path, '<?xml version="1.0"?>\n' + identified_urdf(description, drop))
