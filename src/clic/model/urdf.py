"""Reading URDF files safely: the tree for Pinocchio, plus the elements urdfdom ignores.

URDF has no loop-closure element. clic reads the form proposed upstream (ros/urdfdom PR 264,
urdfdom_headers PR 108)::

    <constraint name="c" type="revolute">
      <parent link="link3"/> <parent_origin xyz="0.3 0 0" rpy="0 0 0"/> <parent_axis xyz="0 0 1"/>
      <child link="link4"/>  <child_origin xyz="0.6 0 0" rpy="0 0 0"/>  <child_axis xyz="0 0 1"/>
    </constraint>

and standard ``<transmission>`` elements, whose joints are the actuated (independent) ones.

The XML is parsed without DTDs, external entities or network access; a document that declares a
DTD or an entity is refused before anything is resolved.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree
from numpy.typing import NDArray

from ..errors import ClosureError, UrdfError, UrdfNotFoundError
from ..util.files import read_regular

__all__ = [
    "CONSTRAINT_TYPES",
    "ConstraintSpec",
    "SAFE_PARSER",
    "RobotSource",
    "UrdfDocument",
    "example_robot_data_dir",
    "known_robots",
    "mesh_roots",
    "parse_urdf",
    "resolve_mesh",
    "resolve_robot",
]

CONSTRAINT_TYPES = ("revolute", "spherical", "fixed")
#: [bytes] larger files are refused before they are read (a humanoid's URDF is ~100 kB)
MAX_URDF_BYTES = 64 << 20


@dataclass(frozen=True)
class ConstraintSpec:
    """A loop-closure ``<constraint>``: a frame on ``parent`` must meet a frame on ``child``.

    Attributes:
        name: constraint name.
        type: ``"revolute"`` (points coincide, axes aligned), ``"spherical"`` (points coincide)
            or ``"fixed"`` (frames coincide).
        parent: parent link name.
        parent_xyz: [m] point on the parent link, in the link frame.
        parent_rpy: [rad] orientation of the parent cut frame.
        parent_axis: unit axis of a revolute cut, in the parent link frame.
        child: child link name; ``child_*`` as for the parent.

    """

    name: str
    type: str
    parent: str
    parent_xyz: NDArray[np.float64]
    parent_rpy: NDArray[np.float64]
    parent_axis: NDArray[np.float64]
    child: str
    child_xyz: NDArray[np.float64]
    child_rpy: NDArray[np.float64]
    child_axis: NDArray[np.float64]


@dataclass
class UrdfDocument:
    """A parsed URDF: the XML text for Pinocchio and what clic reads itself."""

    xml: str
    name: str
    path: Path | None
    links: list[str]
    joints: dict[str, str]  # joint name -> URDF joint type
    constraints: list[ConstraintSpec] = field(default_factory=list)
    actuated: list[str] = field(default_factory=list)
    #: the ``<constraint>`` elements as written (``xml`` has none: urdfdom does not know them)
    constraint_xml: list[str] = field(default_factory=list)
    floating: str | None = None  # why the robot looks floating-base (None: it does not)


@dataclass(frozen=True)
class RobotSource:
    """Where a robot comes from: its URDF path, mesh package dirs and default locked joints."""

    name: str
    path: Path
    package_dirs: tuple[str, ...] = ()
    locked_joints: tuple[str, ...] = ()


# example-robot-data names: URDF path relative to the robots/ folder, joints locked by default
# (grippers are not part of the arm's dynamics).
_ERD_ROBOTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "panda": ("panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", ()),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", ()),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", ()),
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", ()),
    "z1": ("z1_description/urdf/z1.urdf", ("jointGripper",)),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", ()),
    "kinova": ("kinova_description/robots/kinova.urdf", ()),
    # (their gripper joints share the name of a link: Pinocchio cannot lock them)
    "so100": ("so_arm_description/urdf/so100.urdf", ()),
    "so101": ("so_arm_description/urdf/so101.urdf", ()),
    "finger_edu": ("finger_edu_description/robots/finger_edu.urdf", ()),
}

# Robots shipped with clic in urdf/.
_BUNDLED = {"five_bar": "five_bar.urdf", "five_bar_nonparallel": "five_bar_nonparallel.urdf",
            "five_bar_heavy": "five_bar_heavy.urdf", "four_bar": "four_bar.urdf"}


def bundled_urdf_dir() -> Path:
    """Folder holding clic's own URDF files, from an installed wheel or from a checkout."""
    installed = Path(__file__).resolve().parents[1] / "urdf"
    if installed.is_dir():
        return installed
    checkout = Path(__file__).resolve().parents[3] / "urdf"
    if checkout.is_dir():
        return checkout
    raise UrdfNotFoundError(
        f"clic's urdf/ folder is missing (looked in {installed} and {checkout}): reinstall clic"
    )


def example_robot_data_dir() -> Path:
    """The ``share`` folder of example-robot-data (its ``package://`` root)."""
    for entry in [*sys.path, sys.prefix]:
        cand = Path(entry) / "cmeel.prefix" / "share"
        if (cand / "example-robot-data" / "robots").is_dir():
            return cand
    for prefix in {sys.prefix, os.environ.get("CMAKE_PREFIX_PATH", "")} - {""}:
        cand = Path(prefix) / "share"
        if (cand / "example-robot-data" / "robots").is_dir():
            return cand
    raise UrdfNotFoundError(
        "example-robot-data is not installed: run `pip install example-robot-data`"
    )


def known_robots() -> list[str]:
    """Names accepted by :func:`clic.load_robot` besides URDF paths."""
    return sorted([*_BUNDLED, *_ERD_ROBOTS])


def resolve_robot(name_or_path: str | os.PathLike[str]) -> RobotSource:
    """Turn a robot name or a URDF path into a :class:`RobotSource`.

    Raises:
        UrdfNotFoundError: for an unknown name or a missing file (lists the known names).

    """
    text = os.fspath(name_or_path)
    if text in _BUNDLED:
        return RobotSource(text, bundled_urdf_dir() / _BUNDLED[text])
    if text in _ERD_ROBOTS:
        share = example_robot_data_dir()
        rel, locked = _ERD_ROBOTS[text]
        return RobotSource(
            text, share / "example-robot-data" / "robots" / rel, (str(share),), locked
        )
    path = Path(text).expanduser()
    if path.exists() and not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file (a device, a FIFO, ...)"
        raise UrdfNotFoundError(f"URDF path {text!r} is {kind}: give a URDF file")
    if path.is_file():
        dirs = [str(path.resolve().parent)]
        try:
            dirs.append(str(example_robot_data_dir()))
        except UrdfNotFoundError:
            pass
        return RobotSource(path.stem, path, tuple(dirs))
    if path.suffix.lower() in (".urdf", ".xml") or os.sep in text:
        raise UrdfNotFoundError(f"URDF file {text!r} does not exist: check the path")
    raise UrdfNotFoundError(
        f"unknown robot {text!r}: use a URDF path or one of {', '.join(known_robots())}"
    )


#: the parser of every URDF text: no DTD, no entities, no network
SAFE_PARSER = etree.XMLParser(
    resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False, huge_tree=False
)


def _floats(elem: etree._Element | None, attr: str, default: str, where: str) -> NDArray:
    text = default if elem is None else elem.get(attr, default)
    try:
        vals = np.array([float(t) for t in text.split()], dtype=float)
    except ValueError:
        raise UrdfError(f"{where}: {attr}={text!r} is not three numbers") from None
    if vals.shape != (3,) or not np.all(np.isfinite(vals)):
        raise UrdfError(f"{where}: {attr}={text!r} must be three finite numbers")
    return vals


def _parse_constraint(elem: etree._Element, links: set[str]) -> ConstraintSpec:
    name = elem.get("name", "")
    where = f"<constraint name={name!r}>"
    if not name:
        raise ClosureError("a <constraint> element has no name attribute: add name=\"...\"")
    ctype = elem.get("type", "")
    if ctype not in CONSTRAINT_TYPES:
        raise ClosureError(
            f"{where} has type={ctype!r}; supported types are {', '.join(CONSTRAINT_TYPES)}"
        )
    sides = {}
    for side in ("parent", "child"):
        link_el = elem.find(side)
        link = None if link_el is None else link_el.get("link")
        if not link:
            raise ClosureError(f"{where} needs <{side} link=\"...\"/>")
        if link not in links:
            raise ClosureError(
                f"{where} names unknown {side} link {link!r}; known links: {', '.join(sorted(links))}"
            )
        origin = elem.find(f"{side}_origin")
        axis = _floats(elem.find(f"{side}_axis"), "xyz", "0 0 1", where)
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            raise ClosureError(f"{where}: <{side}_axis> is the zero vector; give a direction")
        sides[side] = (
            link,
            _floats(origin, "xyz", "0 0 0", where),
            _floats(origin, "rpy", "0 0 0", where),
            axis / norm,
        )
    return ConstraintSpec(name, ctype, *sides["parent"], *sides["child"])


def parse_urdf(source: str | os.PathLike[str], *, is_xml: bool = False) -> UrdfDocument:
    """Parse a URDF file (or XML text) safely and read its joints, constraints, transmissions.

    Continuous joints are rewritten as revolute joints with unbounded limits, so that every
    1-DoF joint has one configuration coordinate (Pinocchio gives continuous joints two).

    Raises:
        UrdfNotFoundError: if the file does not exist.
        UrdfError: if the XML is malformed, declares a DTD or entity, or is not a URDF robot.
        ClosureError: if a ``<constraint>`` is ill-formed or names an unknown link.

    """
    path: Path | None = None
    if is_xml:
        raw = source.encode() if isinstance(source, str) else bytes(source)  # type: ignore[arg-type]
        label = "<xml text>"
    else:
        path = Path(os.fspath(source))
        if not path.exists():
            raise UrdfNotFoundError(f"URDF file {str(path)!r} does not exist: check the path")
        size = path.stat().st_size
        if path.is_file() and size > MAX_URDF_BYTES:
            raise UrdfError(f"{path}: {size / 2**20:.0f} MB is not a URDF (clic reads files up to "
                            f"{MAX_URDF_BYTES >> 20} MB; meshes live in files of their own)")
        raw = read_regular(path, "URDF file", MAX_URDF_BYTES, UrdfError)  # no device or FIFO
        label = str(path)
    dtd = (f"{label}: DTDs and entity declarations are not allowed in URDF files (they can "
           "read local files); remove the <!DOCTYPE ...> block")
    # Refuse DTDs before parsing: entities are how XML reads local files or the network.
    upper = raw.upper()
    if b"<!DOCTYPE" in upper or b"<!ENTITY" in upper:
        raise UrdfError(dtd)
    try:
        root = etree.fromstring(raw, SAFE_PARSER)
    except etree.XMLSyntaxError as exc:
        raise UrdfError(f"{label}: malformed XML ({exc}); fix the file") from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None:  # a DTD in another encoding (UTF-16, ...)
        raise UrdfError(dtd)
    if root.tag != "robot":
        raise UrdfError(f"{label}: root element is <{root.tag}>, a URDF needs <robot>")
    links = [el.get("name", "") for el in root.findall("link")]
    if not links:
        raise UrdfError(f"{label}: the robot has no <link>")
    joints: dict[str, str] = {}
    for el in root.findall("joint"):
        jtype = el.get("type", "")
        if jtype == "continuous":
            el.set("type", "revolute")
            limit = el.find("limit")
            if limit is None:
                limit = etree.SubElement(el, "limit", effort="1e6", velocity="1e6")
            limit.set("lower", "-1e6")
            limit.set("upper", "1e6")
            jtype = "revolute"
        joints[el.get("name", "")] = jtype
    link_set = set(links)
    constraints = [_parse_constraint(el, link_set) for el in root.findall("constraint")]
    names = [c.name for c in constraints]
    if len(set(names)) != len(names):
        raise ClosureError(f"{label}: constraint names must be unique, got {names}")
    actuated: list[str] = []
    for tr in root.findall("transmission"):
        for jel in tr.findall("joint"):
            jname = jel.get("name", "")
            if jname not in joints:
                raise UrdfError(
                    f"{label}: <transmission name={tr.get('name')!r}> names unknown joint "
                    f"{jname!r}; known joints: {', '.join(joints)}"
                )
            if jname not in actuated:
                actuated.append(jname)
    floating = floating_base_reason(root, path, closed=bool(constraints))
    # urdfdom does not know <constraint>; drop it from the text handed to Pinocchio.
    constraint_xml = []
    for el in root.findall("constraint"):
        el.tail = None
        constraint_xml.append(etree.tostring(el, encoding="unicode"))
        root.remove(el)
    xml = etree.tostring(root, encoding="unicode")
    return UrdfDocument(
        xml=xml,
        name=root.get("name", path.stem if path else "robot"),
        path=path,
        links=links,
        joints=joints,
        constraints=constraints,
        actuated=actuated,
        constraint_xml=constraint_xml,
        floating=floating,
    )


def without_links(doc: UrdfDocument, links: list[str] | tuple[str, ...]) -> UrdfDocument:
    """``doc`` without ``links``, every link below them, and the joints into them.

    What a robot is without a tool or hand that was not mounted (``load_robot(...,
    without=["panda_hand"])``): the removed links' inertia leaves the model with them.

    Raises:
        UrdfError: for a link that is not in the URDF (lists them), the root link, or a link a
            ``<constraint>`` closes a loop on.

    """
    if not links:
        return doc
    label = str(doc.path or doc.name)
    unknown = [link for link in links if link not in doc.links]
    if unknown:
        raise UrdfError(f"{label}: without={list(links)}: no link {unknown}; the links are "
                        f"{', '.join(doc.links)}")
    root = etree.fromstring(doc.xml.encode(), SAFE_PARSER)
    below: dict[str, list[str]] = {}
    for el in root.findall("joint"):
        parent, child = el.find("parent"), el.find("child")
        if parent is not None and child is not None:
            below.setdefault(parent.get("link", ""), []).append(child.get("link", ""))
    children = {c for cs in below.values() for c in cs}
    removed: set[str] = set()
    stack = list(links)
    while stack:
        link = stack.pop()
        if link not in removed:
            removed.add(link)
            stack.extend(below.get(link, []))
    roots = [link for link in doc.links if link not in children]
    if any(r in removed for r in roots):
        raise UrdfError(f"{label}: without={list(links)} removes the root link {roots[0]!r}: "
                        "name the tool's links, not the robot's")
    looped = [c.name for c in doc.constraints if {c.parent, c.child} & removed]
    if looped:
        raise UrdfError(f"{label}: without={list(links)} removes links that constraints "
                        f"{looped} close loops on")
    gone_joints = set()
    for el in root.findall("joint"):
        child = el.find("child")
        if child is not None and child.get("link", "") in removed:
            gone_joints.add(el.get("name", ""))
            root.remove(el)
    for el in root.findall("link"):
        if el.get("name", "") in removed:
            root.remove(el)
    for tr in root.findall("transmission"):
        if any(j.get("name", "") in gone_joints for j in tr.findall("joint")):
            root.remove(tr)
    return dataclasses.replace(
        doc, xml=etree.tostring(root, encoding="unicode"),
        links=[link for link in doc.links if link not in removed],
        joints={j: kind for j, kind in doc.joints.items() if j not in gone_joints},
        actuated=[j for j in doc.actuated if j not in gone_joints])


#: movable joints a chain from the root body needs to count as a limb (a leg, an arm)
LIMB_JOINTS = 2


def mesh_roots(package_dirs: tuple[str, ...] | list[str], urdf_path: Path | None) -> list[Path]:
    """The folders meshes may come from: the URDF's own folder and the package folders."""
    roots = [Path(d).resolve() for d in package_dirs]
    if urdf_path is not None:
        roots.insert(0, Path(urdf_path).resolve().parent)
    return roots


def resolve_mesh(name: str, package_dirs: tuple[str, ...] | list[str], urdf_path: Path | None,
                 link: str, roots: list[Path] | None = None) -> Path:
    """The file a ``<mesh filename>`` names, inside the allowed folders, or a UrdfError.

    ``package://`` names are looked for in ``package_dirs``, relative names beside the URDF
    (``urdf_path``); the file found must lie in :func:`mesh_roots` (or ``roots``): a
    ``../../../etc/...`` or a symlink out is refused.
    """
    roots = mesh_roots(package_dirs, urdf_path) if roots is None else roots
    base = Path(urdf_path).resolve().parent if urdf_path is not None else None
    if name.startswith("package://"):
        rest = name[len("package://"):]
        candidates = [Path(d) / rest for d in package_dirs]
    elif name.startswith("file://"):
        candidates = [Path(name[len("file://"):])]
    elif Path(name).is_absolute() or base is None:
        candidates = [Path(name)]
    else:
        candidates = [base / name]
    found = [c.resolve() for c in candidates if c.is_file()]
    if not found:
        looked = ", ".join(str(c) for c in candidates) or "no package folder"
        raise UrdfError(f"link {link!r}: mesh {name!r} does not exist (looked for {looked}); fix "
                        "the path or install the package that holds it")
    for real in found:
        if any(real.is_relative_to(root) for root in roots):
            return real
    raise UrdfError(
        f"link {link!r}: mesh {name!r} resolves to {found[0]}, outside the URDF's folder and the "
        f"package folders ({', '.join(map(str, roots)) or 'none'}); clic reads meshes only from "
        "there (a saved page would embed the file)")


def floating_base_reason(root: etree._Element, path: Path | None, closed: bool = False
                         ) -> str | None:
    """Why a URDF looks like a floating-base robot (legged, mobile), or None.

    URDF does not say whether a robot's root is bolted to the world; clic always bolts it
    (fixed base). Two signs that it should not be: an SRDF beside the URDF (``../srdf/*.srdf``
    or the URDF's folder, the one named as the URDF if there is one) declaring a floating or
    planar ``<virtual_joint>``, or (for a tree; the chains of a ``closed`` mechanism meet
    again; a fixed dual-arm robot or a hand rooted at its palm also looks so, and is warned
    about too) a root body
    from which several limbs (chains of LIMB_JOINTS or more movable joints) branch, as the legs
    of a quadruped or a humanoid do.
    """
    if path is not None:
        for folder in (path.parent.parent / "srdf", path.parent):
            found = sorted(folder.glob("*.srdf"))[:20]
            for srdf in [s for s in found if s.stem == path.stem] or found:
                try:
                    text = srdf.read_text(errors="replace")[: 1 << 20]
                except OSError:
                    continue
                match = re.search(r'<virtual_joint[^>]*type\s*=\s*"(floating|planar)"', text)
                if match:
                    return f"its SRDF {srdf.name} declares a {match.group(1)} virtual joint"
    if closed:
        return None
    children: dict[str, list[tuple[str, str]]] = {}
    has_parent = set()
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            continue
        children.setdefault(parent.get("link", ""), []).append((child.get("link", ""),
                                                                 j.get("type", "")))
        has_parent.add(child.get("link", ""))
    roots = [el.get("name", "") for el in root.findall("link") if el.get("name") not in has_parent]
    if len(roots) != 1:
        return None

    def depth(link: str) -> int:
        """Movable joints on the longest chain below ``link`` (iteratively: chains are long)."""
        best, stack, seen = 0, [(link, 0)], {link}
        while stack:
            here, count = stack.pop()
            best = max(best, count)
            for child, jtype in children.get(here, []):
                if child not in seen:
                    seen.add(child)
                    stack.append((child, count + (jtype != "fixed")))
        return best

    body, stack, limbs = {roots[0]}, [roots[0]], 0
    while stack:  # the root body: the links welded to the root link
        link = stack.pop()
        for child, jtype in children.get(link, []):
            if jtype == "fixed" and child not in body:
                body.add(child)
                stack.append(child)
            elif jtype != "fixed" and 1 + depth(child) >= LIMB_JOINTS:
                limbs += 1
    if limbs >= 2:
        return (f"{limbs} limbs branch from its root link {roots[0]!r}, as from a legged or "
                "mobile robot's base")
    return None
