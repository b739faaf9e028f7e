"""Write the shipped example scenarios' meshes (scenarios/meshes/): reproducible, no CAD needed.

bumper_fascia.stl: a curved bumper fascia section in millimetres (mesh_scale = 0.001): a 3 mm
cylindrical shell of 300 mm radius (axis along y), 160 mm across the curve and 140 mm along y,
origin at the apex of its outer surface, convex side up (+z). Binary STL, closed solid.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "scenarios" / "meshes"
RADIUS_MM, THICKNESS_MM, HALF_CHORD_MM, HALF_WIDTH_MM, SEGMENTS = 300.0, 3.0, 80.0, 70.0, 16


def fascia_triangles() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    half_angle = math.asin(HALF_CHORD_MM / RADIUS_MM)
    angles = np.linspace(-half_angle, half_angle, SEGMENTS + 1)

    def point(radius: float, a: float, y: float) -> np.ndarray:
        return np.array([radius * math.sin(a), y, radius * math.cos(a) - RADIUS_MM])

    tris = []
    outer, inner = RADIUS_MM, RADIUS_MM - THICKNESS_MM
    for a0, a1 in zip(angles[:-1], angles[1:]):
        for r, up in ((outer, True), (inner, False)):
            p00, p10 = point(r, a0, -HALF_WIDTH_MM), point(r, a1, -HALF_WIDTH_MM)
            p01, p11 = point(r, a0, HALF_WIDTH_MM), point(r, a1, HALF_WIDTH_MM)
            quad = [(p00, p10, p11), (p00, p11, p01)]
            tris += quad if up else [(a, c, b) for a, b, c in quad]
        for y, sign in ((-HALF_WIDTH_MM, 1), (HALF_WIDTH_MM, -1)):  # the two end walls
            o0, o1 = point(outer, a0, y), point(outer, a1, y)
            i0, i1 = point(inner, a0, y), point(inner, a1, y)
            quad = [(o0, i0, i1), (o0, i1, o1)]
            tris += quad if sign > 0 else [(a, c, b) for a, b, c in quad]
    for a in (angles[0], angles[-1]):  # the two curved-edge walls
        o0, o1 = point(outer, a, -HALF_WIDTH_MM), point(outer, a, HALF_WIDTH_MM)
        i0, i1 = point(inner, a, -HALF_WIDTH_MM), point(inner, a, HALF_WIDTH_MM)
        tris += [(o0, o1, i1), (o0, i1, i0)]
    return tris


def write_binary_stl(path: Path, tris) -> None:
    with open(path, "wb") as fh:
        fh.write(b"raptar_twin example mesh".ljust(80, b" "))
        fh.write(struct.pack("<I", len(tris)))
        for a, b, c in tris:
            n = np.cross(b - a, c - a)
            n = n / (np.linalg.norm(n) or 1.0)
            fh.write(struct.pack("<12fH", *n, *a, *b, *c, 0))


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    write_binary_stl(OUT / "bumper_fascia.stl", fascia_triangles())
    print(f"wrote {OUT / 'bumper_fascia.stl'}")
