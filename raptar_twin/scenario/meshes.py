"""Triangle meshes a scenario names (STL binary/ASCII, Wavefront OBJ): read, scale, sanity-check.

The scenario layer reads a mesh once when the scenario is loaded, so a missing, unreadable or
flat file is an input error before anything runs. The same vertices and faces are what the MuJoCo
scene compiles (``cell.scene`` passes them inline), so the collision model is the file's
geometry. numpy only (no MuJoCo here).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptar_twin.errors import MeshFileError
from raptar_twin.input_files import read_input_bytes

MESH_SUFFIXES = (".stl", ".obj")
#: A mesh whose vertices lie within this of one plane has no volume (MuJoCo's convex hull and
#: inertia need a solid).
MIN_THICKNESS_M = 1e-4
#: Larger meshes are no cell fixture (and would slow every collision query).
MAX_MESH_BYTES = 20_000_000
MAX_VERTICES = 200_000


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """Vertices (n, 3) in metres (already scaled) and triangles (m, 3) of vertex indices."""

    vertices_m: np.ndarray
    faces: np.ndarray

    @property
    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)

    def principal_axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centre, axes as rows from the longest to the thinnest, half-extents along them)."""
        centre = 0.5 * (self.vertices_m.min(axis=0) + self.vertices_m.max(axis=0))
        centred = self.vertices_m - self.vertices_m.mean(axis=0)
        _, _, axes = np.linalg.svd(centred, full_matrices=False)
        proj = (self.vertices_m - centre) @ axes.T
        half = 0.5 * (proj.max(axis=0) - proj.min(axis=0))
        centre = centre + axes.T @ (0.5 * (proj.max(axis=0) + proj.min(axis=0)))
        return centre, axes, half

    def thickness_m(self) -> float:
        """Extent along the thinnest principal axis (0 for a flat mesh)."""
        if len(self.vertices_m) < 4:
            return 0.0
        return float(2.0 * self.principal_axes()[2][2])


def read_mesh_bytes(path: Path) -> bytes:
    """The bytes of a mesh file: a regular file (a FIFO or a device is refused before it is
    read, ScenarioError naming it) of at most :data:`MAX_MESH_BYTES`."""
    return read_input_bytes(path, MAX_MESH_BYTES, what="mesh file")


def read_mesh(path: Path, scale: float = 1.0, data: bytes | None = None) -> TriangleMesh:
    """Read ``path`` (by its suffix; ``data``: its bytes, already read with
    :func:`read_mesh_bytes`) and scale its coordinates by ``scale`` (e.g. 0.001 for a file in
    millimetres). MeshFileError (a ValueError) / ScenarioError / OSError say what is wrong with
    the file."""
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshFileError(f"{path.name}: unknown mesh format {suffix or '(no suffix)'!r}; valid: "
                            + ", ".join(MESH_SUFFIXES))
    data = read_mesh_bytes(path) if data is None else data
    vertices, faces = _read_obj(data) if suffix == ".obj" else _read_stl(data)
    if len(faces) == 0:
        raise MeshFileError(f"{path.name}: no triangles")
    if len(vertices) > MAX_VERTICES:
        raise MeshFileError(f"{path.name}: {len(vertices)} vertices; at most {MAX_VERTICES}")
    if not np.all(np.isfinite(vertices)):
        raise MeshFileError(f"{path.name}: non-finite vertex coordinates")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshFileError(f"{path.name}: a face names a vertex that does not exist")
    return TriangleMesh(vertices * float(scale), faces)


def _read_stl(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * count == len(data):  # binary: the size matches the triangle count exactly
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)),
                                                      ("a", "<u2")]), count=count, offset=84)
            return _merge(rec["v"].reshape(-1, 3).astype(float))
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise MeshFileError("neither binary STL (size does not match its triangle count) nor "
                            "ASCII STL") from None
    if not text.lstrip().lower().startswith("solid"):
        raise MeshFileError("not an STL file (ASCII STL starts with 'solid')")
    coords = []
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0].lower() == "vertex":
            try:
                coords.append([float(p) for p in parts[1:4]])
            except ValueError:
                raise MeshFileError(f"bad vertex line {line.strip()!r}") from None
    if len(coords) % 3:
        raise MeshFileError("ASCII STL vertex count is not a multiple of 3")
    return _merge(np.array(coords, dtype=float).reshape(-1, 3))


def _merge(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """STL lists three corners per triangle: shared vertices become one."""
    if len(corners) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=int)
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    return vertices, inverse.reshape(-1, 3)


def _read_obj(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshFileError(f"OBJ is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    vertices, faces = [], []
    for number, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                vertices.append([float(p) for p in parts[1:4]])
            elif parts[0] == "f":
                # "f a b c d": a fan of triangles; "a/t/n" keeps the vertex index only; 1-based,
                # negative indices count from the end.
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
        except (ValueError, IndexError):
            raise MeshFileError(f"line {number}: cannot read {line.strip()!r}") from None
    return np.array(vertices, dtype=float).reshape(-1, 3), np.array(faces, dtype=int).reshape(-1, 3)
