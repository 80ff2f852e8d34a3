"""Visual meshes as compact binary triangle arrays for Meshcat (and simplified for ghosts).

Meshcat's own mesh geometries embed the mesh file as text (a Collada file is ~10x the size of
its triangles), once per object: the Panda animation with its two ghosts was a 44 MB page.
Here every mesh is sent as float32 vertices and normals and uint32 triangles taken from the
geometry Pinocchio loaded (the same triangles, the same look), read once per file; the
translucent ghosts use a vertex-clustered simplification of the same mesh.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._deps import require

__all__ = ["GHOST_CELLS", "MeshArrays", "binary_mesh", "mesh_arrays", "simplified"]

#: grid cells along a mesh's bounding-box diagonal when it is simplified for a ghost
GHOST_CELLS = 48
#: [deg] edges sharper than this keep their edge in the shading
CREASE_DEG = 40.0


class MeshArrays(NamedTuple):
    """A triangle mesh: (N, 3) float32 vertices and unit normals, (M, 3) uint32 triangles."""

    vertices: NDArray[np.float32]
    normals: NDArray[np.float32]
    faces: NDArray[np.uint32]


def _smooth_within_crease(vertices: NDArray, faces: NDArray) -> MeshArrays:
    """Vertex normals smoothed only across edges flatter than CREASE_DEG; sharper edges split.

    Averaging the normals of all faces at a shared vertex rounds hard edges (a box looks
    crumpled); here each corner averages only the faces at its vertex within the crease angle
    of its own face, and corners with different normals get vertices of their own.
    """
    v = vertices.astype(np.float64)
    f = faces.astype(np.int64)
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1)
    unit = cross / np.where(area > 0, area, 1.0)[:, None]
    corner_vertex = f.reshape(-1)              # corner c = 3 * face + k
    corner_face = np.repeat(np.arange(f.shape[0]), 3)
    order = np.argsort(corner_vertex, kind="stable")
    counts = np.bincount(corner_vertex, minlength=v.shape[0])
    starts = np.concatenate([[0], np.cumsum(counts)])
    # every pair (c, d) of corners at one vertex, as indices into `order`
    k = counts[corner_vertex[order]]           # group size of each sorted corner
    first = starts[corner_vertex[order]]
    a = np.repeat(np.arange(order.size), k)
    b = first[a] + (np.arange(a.size) - np.repeat(np.cumsum(k) - k, k))
    ca, cb = order[a], order[b]
    fa, fb = corner_face[ca], corner_face[cb]
    near = np.einsum("ij,ij->i", unit[fa], unit[fb]) >= np.cos(np.radians(CREASE_DEG))
    normals = np.zeros((corner_vertex.size, 3))
    np.add.at(normals, ca[near], cross[fb[near]])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = normals / np.where(length > 0, length, 1.0)
    # corners of one vertex with the same normal (to 1e-3) share a new vertex
    key = np.column_stack([corner_vertex, np.round(normals * 1e3).astype(np.int64)])
    _, first_corner, new_index = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return MeshArrays(v[corner_vertex[first_corner]].astype(np.float32),
                      normals[first_corner].astype(np.float32),
                      new_index.reshape(-1, 3).astype(np.uint32))


_READ: dict[tuple, MeshArrays] = {}  # (file, scale) -> its triangles


def mesh_arrays(geometry, key: tuple) -> MeshArrays:  # type: ignore[no-untyped-def]
    """The triangles of a Pinocchio (coal) mesh geometry, read once per ``key`` (file, scale)."""
    mesh = _READ.get(key)
    if mesh is None:
        vertices = np.asarray(geometry.vertices(), dtype=np.float32).reshape(-1, 3)
        tris = map(geometry.tri_indices, range(geometry.num_tris))
        faces = np.array([[t[0], t[1], t[2]] for t in tris], dtype=np.uint32).reshape(-1, 3)
        mesh = _READ[key] = _smooth_within_crease(vertices, faces)
    return mesh


def simplified(mesh: MeshArrays, cells: int = GHOST_CELLS) -> MeshArrays:
    """Vertex clustering: vertices in one cell of a grid merge, collapsed triangles go.

    A cell is 1/cells of the bounding-box diagonal; the result keeps the outline (a ghost at
    30 % opacity looks the same) with a fraction of the triangles.
    """
    v = mesh.vertices.astype(np.float64)
    if v.shape[0] < 4:
        return mesh
    # corners split at creases share a position: merge them first (the clustering would)
    lo = v.min(axis=0)
    size = float(np.linalg.norm(v.max(axis=0) - lo)) / cells or 1.0
    keys = np.floor((v - lo) / size).astype(np.int64)
    _, cluster, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    merged = np.zeros((counts.size, 3))
    np.add.at(merged, cluster, v)
    merged /= counts[:, None]
    faces = cluster[mesh.faces.astype(np.int64)]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces = faces[keep]
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return _smooth_within_crease(merged, faces[np.sort(first)])


def binary_mesh(mesh: MeshArrays):  # type: ignore[no-untyped-def]
    """A Meshcat geometry sending ``mesh`` as binary arrays (positions, normals, index)."""
    g = require("meshcat.geometry")

    class _BinaryMesh(g.Geometry):  # type: ignore[misc, name-defined]
        def lower(self, object_data):  # type: ignore[no-untyped-def]
            return {"uuid": self.uuid, "type": "BufferGeometry", "data": {
                "attributes": {"position": g.pack_numpy_array(mesh.vertices.T),
                               "normal": g.pack_numpy_array(mesh.normals.T)},
                "index": g.pack_numpy_array(mesh.faces.T)}}

    return _BinaryMesh()
