"""How tightly the Panda's collision primitives wrap the reference link meshes.

For every link of ``assets/panda/panda.xml`` this compares the union of its collision primitives
(geoms ``link<i>_c*``) with the reference mesh ``../shared/panda_reference/link<i>.obj`` (same
link frame):

(a) containment: the largest distance of any mesh vertex (and of any point sampled on the mesh
    triangles) OUTSIDE the union of primitives; ~0 means the primitives cover the link.
(b) gap: points sampled on the union's outer surface (primitive surfaces not buried inside a
    sibling primitive or inside a sealed cavity of the union), each scored by its distance to the
    nearest point of the mesh surface; max, 95th percentile and mean per link.

Oversized primitives cost scan coverage at small radii, so (b) is the number to keep small; the
largest gaps sit in concave crevices (joint waists, fillets) where a convex primitive must bridge.

Usage: /work/venv/bin/python bench/collision_fit.py [--spacing-mm 1.5] [--seed 0]
Writes bench/results/collision_fit.json and prints a table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO_ROOT, write_result  # noqa: E402

from raptar_twin.arm import PANDA_MJCF_PATH  # noqa: E402

REFERENCE_DIR = REPO_ROOT.parent / "shared" / "panda_reference"
N_LINKS = 8
MESH_SAMPLE_SPACING_M = 0.5e-3  # dense mesh-surface samples for the nearest-surface query
BURIED_TOL_M = 2e-4  # a primitive-surface point this deep inside a sibling is not on the union surface
VOXEL_M = 2e-3  # flood-fill grid that tells the union's outside from sealed cavities
PROBE_OUT_M = 3e-3  # step along the outward normal before asking "is this outside?"


def load_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of a Wavefront OBJ (polygons fanned into triangles)."""
    vertices, faces = [], []
    with path.open() as fh:
        for line in fh:
            if line.startswith("v "):
                vertices.append([float(v) for v in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.array(vertices), np.array(faces)


def sample_triangles(v: np.ndarray, f: np.ndarray, spacing_m: float, rng: np.random.Generator) -> np.ndarray:
    """Area-uniform points on a triangle mesh, about one per spacing_m^2."""
    a, b = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    area = 0.5 * np.linalg.norm(np.cross(a, b), axis=1)
    n = max(1, int(area.sum() / spacing_m**2))
    tri = rng.choice(len(f), n, p=area / area.sum())
    u, w = rng.random(n), rng.random(n)
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    return v[f[tri, 0]] + u[:, None] * a[tri] + w[:, None] * b[tri]


class Primitive:
    """One MuJoCo primitive geom in its body frame: signed distance, surface samples, normals."""

    def __init__(self, m: mujoco.MjModel, geom_id: int) -> None:
        self.name = m.geom(geom_id).name
        self.kind = int(m.geom_type[geom_id])
        self.size = m.geom_size[geom_id].copy()
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[geom_id])
        self.R = R.reshape(3, 3)
        self.pos = m.geom_pos[geom_id].copy()

    def sdf(self, x_body: np.ndarray) -> np.ndarray:
        x = (x_body - self.pos) @ self.R
        s = self.size
        if self.kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            return np.linalg.norm(x, axis=1) - s[0]
        if self.kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = np.clip(x[:, 2], -s[1], s[1])
            return np.linalg.norm(x - np.c_[np.zeros((len(x), 2)), z], axis=1) - s[0]
        if self.kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            d = np.c_[np.hypot(x[:, 0], x[:, 1]) - s[0], np.abs(x[:, 2]) - s[1]]
            return np.minimum(d.max(axis=1), 0) + np.linalg.norm(np.maximum(d, 0), axis=1)
        if self.kind == mujoco.mjtGeom.mjGEOM_BOX:
            q = np.abs(x) - s
            return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        raise ValueError(f"{self.name}: not a primitive (type {self.kind})")

    def surface(self, spacing_m: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Area-uniform surface points and outward normals, in the body frame."""
        s = self.size

        def count(area: float) -> int:
            return max(20, int(area / spacing_m**2))

        def sphere_dirs(n: int) -> np.ndarray:
            d = rng.normal(size=(n, 3))
            return d / np.linalg.norm(d, axis=1)[:, None]

        if self.kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            n = sphere_dirs(count(4 * np.pi * s[0] ** 2))
            p = s[0] * n
        elif self.kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            r, h = s[0], s[1]
            k = count(2 * np.pi * r * 2 * h)
            phi, z = rng.random(k) * 2 * np.pi, (rng.random(k) * 2 - 1) * h
            n_side = np.c_[np.cos(phi), np.sin(phi), np.zeros(k)]
            p_side = np.c_[r * n_side[:, :2], z]
            if self.kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                n_cap = sphere_dirs(count(4 * np.pi * r**2))
                p_cap = r * n_cap + np.c_[np.zeros((len(n_cap), 2)), np.sign(n_cap[:, 2]) * h]
            else:
                kc = count(np.pi * r**2)
                rho, ang = r * np.sqrt(rng.random(2 * kc)), rng.random(2 * kc) * 2 * np.pi
                sign = np.repeat([-1.0, 1.0], kc)
                p_cap = np.c_[rho * np.cos(ang), rho * np.sin(ang), sign * h]
                n_cap = np.c_[np.zeros((2 * kc, 2)), sign]
            p, n = np.vstack([p_side, p_cap]), np.vstack([n_side, n_cap])
        else:  # box: six faces
            ps, ns = [], []
            for axis in range(3):
                o = [a for a in range(3) if a != axis]
                k = count(4 * s[o[0]] * s[o[1]])
                for sign in (-1.0, 1.0):
                    face = np.zeros((k, 3))
                    face[:, axis] = sign * s[axis]
                    face[:, o[0]] = (rng.random(k) * 2 - 1) * s[o[0]]
                    face[:, o[1]] = (rng.random(k) * 2 - 1) * s[o[1]]
                    normal = np.zeros((k, 3))
                    normal[:, axis] = sign
                    ps.append(face)
                    ns.append(normal)
            p, n = np.vstack(ps), np.vstack(ns)
        return p @ self.R.T + self.pos, n @ self.R.T


def union_sdf(prims: list[Primitive], x: np.ndarray) -> np.ndarray:
    return np.min([p.sdf(x) for p in prims], axis=0)


def exterior_test(prims: list[Primitive], lo: np.ndarray, hi: np.ndarray):
    """Return f(points) -> bool: the point lies in the unbounded outside of the union (not a cavity)."""
    lo, hi = lo - 3 * VOXEL_M, hi + 3 * VOXEL_M
    shape = np.ceil((hi - lo) / VOXEL_M).astype(int) + 1
    axes = [lo[k] + VOXEL_M * np.arange(shape[k]) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    free = (union_sdf(prims, grid) > 0).reshape(shape)
    labels, _ = ndimage.label(free)
    outside_label = labels[0, 0, 0]  # the grid corner is outside by construction
    exterior = labels == outside_label

    def test(x: np.ndarray) -> np.ndarray:
        idx = np.clip(np.round((x - lo) / VOXEL_M).astype(int), 0, shape - 1)
        return exterior[idx[:, 0], idx[:, 1], idx[:, 2]]

    return test


def link_fit(m: mujoco.MjModel, link: int, spacing_m: float, rng: np.random.Generator) -> dict:
    body_id = m.body(f"link{link}").id
    prims = [Primitive(m, g) for g in range(m.ngeom)
             if m.geom_bodyid[g] == body_id and m.geom(g).name.startswith(f"link{link}_c")]
    v, f = load_obj(REFERENCE_DIR / f"link{link}.obj")
    mesh_pts = np.vstack([v, sample_triangles(v, f, MESH_SAMPLE_SPACING_M, rng)])

    # (a) containment
    vertex_out = float(max(0.0, union_sdf(prims, v).max()))
    surface_out = float(max(0.0, union_sdf(prims, mesh_pts).max()))

    # (b) gap from the union's outer surface to the mesh surface
    tree = cKDTree(mesh_pts)
    lo = np.minimum(v.min(0), np.min([p.pos for p in prims], axis=0)) - 0.1
    hi = np.maximum(v.max(0), np.max([p.pos for p in prims], axis=0)) + 0.1
    is_exterior = exterior_test(prims, lo, hi)
    gaps = []
    for i, prim in enumerate(prims):
        pts, normals = prim.surface(spacing_m, rng)
        others = [p for k, p in enumerate(prims) if k != i]
        keep = union_sdf(others, pts) > BURIED_TOL_M if others else np.ones(len(pts), bool)
        pts, normals = pts[keep], normals[keep]
        pts = pts[is_exterior(pts + PROBE_OUT_M * normals)]
        if len(pts):
            gaps.append(tree.query(pts)[0])
    gap = np.concatenate(gaps)
    return {
        "link": f"link{link}",
        "n_primitives": len(prims),
        "vertex_outside_max_mm": round(vertex_out * 1e3, 3),
        "surface_outside_max_mm": round(surface_out * 1e3, 3),
        "gap_max_mm": round(float(gap.max()) * 1e3, 1),
        "gap_p95_mm": round(float(np.percentile(gap, 95)) * 1e3, 1),
        "gap_mean_mm": round(float(gap.mean()) * 1e3, 1),
        "n_surface_samples": int(len(gap)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacing-mm", type=float, default=1.5, help="primitive-surface sample spacing")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if not REFERENCE_DIR.is_dir():
        print(f"reference meshes not found at {REFERENCE_DIR}; nothing to compare", file=sys.stderr)
        return 2
    m = mujoco.MjModel.from_xml_path(str(PANDA_MJCF_PATH))
    rng = np.random.default_rng(args.seed)
    rows = [link_fit(m, link, args.spacing_mm * 1e-3, rng) for link in range(N_LINKS)]

    header = f"{'link':<6} {'prims':>5} {'vert out mm':>11} {'surf out mm':>11} {'gap max mm':>10} {'gap p95 mm':>10} {'gap mean mm':>11}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['link']:<6} {r['n_primitives']:>5} {r['vertex_outside_max_mm']:>11.3f} "
              f"{r['surface_outside_max_mm']:>11.3f} {r['gap_max_mm']:>10.1f} {r['gap_p95_mm']:>10.1f} "
              f"{r['gap_mean_mm']:>11.1f}")
    write_result("collision_fit", {
        "model": str(PANDA_MJCF_PATH.relative_to(REPO_ROOT)) if PANDA_MJCF_PATH.is_relative_to(REPO_ROOT)
        else str(PANDA_MJCF_PATH),
        "reference": "../shared/panda_reference/link*.obj",
        "primitive_spacing_mm": args.spacing_mm,
        "mesh_sample_spacing_mm": MESH_SAMPLE_SPACING_M * 1e3,
        "seed": args.seed,
        "links": rows,
    })
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
