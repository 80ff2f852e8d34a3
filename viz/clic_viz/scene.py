"""Meshcat scene objects: a robot's visual geometry, ghosts, force arrows, walls, paths.

A Meshcat animation frame keeps position and rotation but drops scale, so nothing here is
scaled over time: an arrow of varying length is a head cone plus ``K`` equal shaft segments
spread evenly between the tail and the head (they overlap for short arrows), and a hidden
object is moved far below the scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree
from numpy.typing import NDArray

from clic.model.state import Robot
from clic.model.urdf import mesh_roots, resolve_mesh

from ._deps import require
from .meshes import binary_mesh, mesh_arrays, simplified

__all__ = ["Arrow", "HIDDEN", "RobotGeometry", "WALL_RGB", "check_meshes", "draw_wall",
           "resolved_urdf", "wall_pose"]

#: pose that puts an object out of sight (animation frames cannot toggle visibility reliably)
HIDDEN = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, -100.0], [0, 0, 0, 1.0]])


def _mesh_roots(robot: Robot) -> list[Path]:
    return mesh_roots(robot.source.package_dirs, robot.doc.path)


def _resolve_mesh(name: str, robot: Robot, roots: list[Path], link: str) -> Path:
    return resolve_mesh(name, robot.source.package_dirs, robot.doc.path, link, roots)


def resolved_urdf(robot: Robot) -> str:
    """The robot's URDF text with every visual mesh checked and named by its absolute path.

    Pinocchio then reads exactly the files checked here, and nothing outside the URDF's
    folder and the package folders (``../../../etc/...`` or a symlink out is refused).

    Raises:
        UrdfError: for a mesh that does not exist or lies outside those folders.

    """
    root = etree.fromstring(robot.doc.xml.encode())
    roots = _mesh_roots(robot)
    for link in root.findall("link"):
        for mesh in link.findall("visual/geometry/mesh"):
            name = mesh.get("filename", "")
            mesh.set("filename", str(_resolve_mesh(name, robot, roots, link.get("name", "?"))))
    return etree.tostring(root, encoding="unicode")


def check_meshes(robot: Robot) -> None:
    """Check every visual mesh of ``robot`` before any work (see :func:`resolved_urdf`)."""
    resolved_urdf(robot)


def _rgb(color: NDArray) -> int:
    r, g, b = (np.clip(np.asarray(color[:3], float), 0, 1) * 255).astype(int)
    return int(r) << 16 | int(g) << 8 | int(b)


@dataclass
class _Visual:
    name: str
    parent_frame: int
    placement: pin.SE3


class RobotGeometry:
    """A robot's URDF visual geometry in Meshcat, posed from full tree configurations.

    Args:
        robot: the robot (its URDF visuals, package dirs for ``package://`` meshes).
        vis: the Meshcat visualizer node under which to draw (e.g. ``vis["robot"]``).
        opacity: 1 for the robot, < 1 for a translucent ghost.
        color: RGB in [0, 1] overriding the URDF colours (ghosts), or None.
        detail: ``"full"`` (the meshes as loaded) or ``"ghost"`` (simplified, for translucent
            copies: see :mod:`clic_viz.meshes`).

    """

    def __init__(self, robot: Robot, vis, opacity: float = 1.0,  # type: ignore[no-untyped-def]
                 color: tuple[float, float, float] | None = None, detail: str = "full") -> None:
        g = require("meshcat.geometry")
        self.robot, self.vis = robot, vis
        gm = pin.buildGeomFromUrdfString(robot.model, resolved_urdf(robot), pin.GeometryType.VISUAL,
                                         package_dirs=list(robot.source.package_dirs))
        self.data = robot.model.createData()
        self.items: list[_Visual] = []
        for obj in gm.geometryObjects:
            shape = obj.geometry
            kind = type(shape).__name__
            offset = pin.SE3.Identity()
            if kind == "Box":
                geom = g.Box(2 * np.asarray(shape.halfSide))
            elif kind == "Cylinder":
                geom = g.Cylinder(2 * shape.halfLength, shape.radius)
                offset = pin.SE3(pin.utils.rotate("x", np.pi / 2), np.zeros(3))  # y-axis -> z
            elif kind == "Sphere":
                geom = g.Sphere(shape.radius)
            elif obj.meshPath and hasattr(shape, "tri_indices"):
                # the triangles Pinocchio loaded (scale applied), as binary arrays
                mesh = mesh_arrays(shape, (obj.meshPath, tuple(np.asarray(obj.meshScale))))
                geom = binary_mesh(mesh if detail == "full" else simplified(mesh))
            else:
                continue
            rgba = np.asarray(obj.meshColor) if color is None else np.array([*color, 1.0])
            mat = g.MeshLambertMaterial(color=_rgb(rgba), opacity=opacity * float(rgba[3]),
                                        transparent=bool(opacity < 1.0 or rgba[3] < 1.0))
            vis[obj.name].set_object(geom, mat)
            self.items.append(_Visual(obj.name, obj.parentJoint, obj.placement * offset))

    def poses(self, x: NDArray[np.float64]) -> list[tuple[str, NDArray[np.float64]]]:
        """(node name, 4x4 world pose) of every visual at tree configuration x."""
        pin.forwardKinematics(self.robot.model, self.data, x)
        return [(it.name, (self.data.oMi[it.parent_frame] * it.placement).homogeneous)
                for it in self.items]

    def set(self, node, x: NDArray[np.float64]) -> None:  # type: ignore[no-untyped-def]
        """Pose every visual under ``node`` (the visualizer or an animation frame)."""
        for name, T in self.poses(x):
            node[name].set_transform(T)


class Arrow:
    """A force arrow of variable length built from re-posed pieces.

    Args:
        vis: node to draw under.
        color: RGB int.
        max_length: [m] longest arrow drawn without gaps.
        radius: [m] shaft radius; the head is a cone of 2.5x the radius.

    """

    def __init__(self, vis, color: int, max_length: float, radius: float = 0.01) -> None:  # type: ignore[no-untyped-def]
        g = require("meshcat.geometry")
        self.head_len = 6 * radius
        self.seg = max(self.head_len, 0.02)
        self.k = max(2, int(np.ceil(max_length / self.seg)))
        self.vis = vis
        mat = g.MeshLambertMaterial(color=color)
        for j in range(self.k):
            vis[f"shaft{j}"].set_object(g.Cylinder(self.seg, radius), mat)
        vis["head"].set_object(g.Cylinder(self.head_len, 0.0, radiusTop=0.0,
                                          radiusBottom=2.5 * radius), mat)

    def poses(self, origin: NDArray, vector: NDArray) -> list[tuple[str, NDArray[np.float64]]]:
        """(node, pose) of each piece for an arrow from ``origin`` along ``vector`` [m]."""
        length = float(np.linalg.norm(vector))
        if length < 1e-9:
            return [(f"shaft{j}", HIDDEN) for j in range(self.k)] + [("head", HIDDEN)]
        d = vector / length
        # rotation taking the cylinder axis (y) to d
        y = np.array([0.0, 1.0, 0.0])
        axis = np.cross(y, d)
        s, c = np.linalg.norm(axis), float(y @ d)
        R = np.eye(3) if s < 1e-12 else pin.exp3(axis / s * np.arctan2(s, c))
        if s < 1e-12 and c < 0:
            R = np.diag([1.0, -1.0, -1.0])
        shaft = max(length - self.head_len, 1e-6)
        out = []
        for j in range(self.k):
            # centres spread so that the segments cover [0, shaft] (overlapping when short)
            lo = 0.0 if self.k == 1 else j * max(shaft - self.seg, 0.0) / (self.k - 1)
            centre = origin + d * (lo + min(self.seg, shaft) / 2)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, centre
            out.append((f"shaft{j}", T))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, origin + d * (shaft + self.head_len / 2)
        out.append(("head", T))
        return out

    def hidden(self) -> list[tuple[str, NDArray[np.float64]]]:
        """Poses that hide the arrow."""
        return [(f"shaft{j}", HIDDEN) for j in range(self.k)] + [("head", HIDDEN)]


#: colour of a wall (drawn translucent)
WALL_RGB = 0x8A8F99


def wall_pose(point: NDArray, normal: NDArray, thickness: float) -> NDArray[np.float64]:
    """4x4 pose of a wall box: local z along ``normal``, the +z face on the plane at ``point``.

    The box (thickness along its local z) is centred ``thickness / 2`` behind the surface, so
    its free-space face lies on the plane through ``point``; its local x lies in the plane and
    is horizontal (perpendicular to world z) unless the normal is vertical (then world x).
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(up, n)
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([u, w, n]) if abs(n[2]) < 0.9 else np.column_stack([w, -u, n])
    T[:3, 3] = np.asarray(point, dtype=float) - 0.5 * thickness * n
    return T


def draw_wall(vis, point: NDArray, normal: NDArray,  # type: ignore[no-untyped-def]
              size: tuple[float, float] = (0.6, 0.6), thickness: float = 0.02,
              color: int = WALL_RGB, opacity: float = 0.45) -> None:
    """A static translucent box of ``size[0]`` x ``size[1]`` x ``thickness`` [m] for a wall.

    ``point`` and the unit ``normal`` (out of the wall into free space) are the wall's; the
    box's free-space face lies on the wall's plane, centred at ``point``; ``size[1]`` runs
    along world z when the normal is horizontal (:func:`wall_pose`).
    """
    g = require("meshcat.geometry")
    vis.set_object(g.Box([size[0], size[1], thickness]),
                   g.MeshLambertMaterial(color=color, opacity=opacity, transparent=True))
    vis.set_transform(wall_pose(point, normal, thickness))
