"""Multipath: single-bounce image reflections off infinite planes of the rig.

Each plane is a mirror with a scalar, angle-independent field reflection coefficient Gamma of
the tangential E (Gamma = -1 for metal). A reflected ray leaves the DUT toward the specular point
and reaches the probe from it; its E-field is the mirrored transmit polarization times Gamma
(``E_r = Gamma (I - 2 n n^T) E_i``, which keeps E perpendicular to the reflected ray). The link
budget sums the direct and reflected fields as complex amplitudes, so the observed |E|^2 ripples
with the path-length difference.

The rig's planes (kept deliberately simple): the table top, the absorber sheet lying on it, and
an absorber sheet overhead parallel to the table. The riser top and the robot/bracket/horn
structure are not reflectors here. Only single bounces are modeled (a table-overhead double
bounce is two absorber/laminate reflections down, < -40 dB).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raptar_twin.rf.config import RfConfig

# Table top z in the robot base frame (released lab scripts: 1.0 x 1.0 x 0.02 box centred at z=0.01).
TABLE_TOP_Z_M = 0.02


@dataclass(frozen=True, eq=False)
class PlaneReflector:
    name: str
    point_m: np.ndarray  # any point on the plane (world)
    normal: np.ndarray  # unit normal pointing to the side the DUT and probe are on
    reflection_coefficient: float

    def __post_init__(self) -> None:
        p = np.asarray(self.point_m, dtype=float).reshape(3)
        n = np.asarray(self.normal, dtype=float).reshape(3)
        norm = np.linalg.norm(n)
        if not norm > 0:
            raise ValueError(f"reflector {self.name}: normal must be non-zero")
        if not -1.0 <= self.reflection_coefficient <= 1.0:
            raise ValueError(f"reflector {self.name}: reflection coefficient must be in [-1, 1]")
        object.__setattr__(self, "point_m", p)
        object.__setattr__(self, "normal", n / norm)

    def height_m(self, x: np.ndarray) -> float:
        """Signed distance of a point from the plane (positive on the normal's side)."""
        return float((np.asarray(x, float) - self.point_m) @ self.normal)

    def mirror_matrix(self) -> np.ndarray:
        return np.eye(3) - 2.0 * np.outer(self.normal, self.normal)


@dataclass(frozen=True)
class ImagePath:
    """Geometry of one reflected ray source -> plane -> receiver."""

    length_m: float
    specular_point_m: np.ndarray
    departure_dir: np.ndarray  # unit, from the source toward the specular point
    arrival_dir: np.ndarray  # unit, propagation direction arriving at the receiver


def image_path(plane: PlaneReflector, source_m: np.ndarray, receiver_m: np.ndarray) -> ImagePath | None:
    """The specular path, or None if source and receiver are not both in front of the plane."""
    hs, hr = plane.height_m(source_m), plane.height_m(receiver_m)
    if hs <= 0.0 or hr <= 0.0:
        return None
    image = np.asarray(source_m, float) - 2.0 * hs * plane.normal
    d = np.asarray(receiver_m, float) - image
    length = float(np.linalg.norm(d))
    spec = image + d * (hs / (hs + hr))
    dep = spec - source_m
    arr = receiver_m - spec
    return ImagePath(length, spec, dep / np.linalg.norm(dep), arr / np.linalg.norm(arr))


def rig_reflectors(config: RfConfig, table_top_z_m: float = TABLE_TOP_Z_M) -> tuple[PlaneReflector, ...]:
    """Table top, table absorber sheet (on the table) and overhead absorber (facing down)."""
    up, down = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
    z = float(table_top_z_m)
    return (
        PlaneReflector("table", np.array([0.0, 0.0, z]), up, config.table_reflection_coefficient),
        PlaneReflector("table_absorber", np.array([0.0, 0.0, z + config.table_absorber_thickness_m]), up,
                       config.table_absorber_reflection_coefficient),
        PlaneReflector("overhead_absorber", np.array([0.0, 0.0, z + config.overhead_absorber_height_m]), down,
                       config.overhead_absorber_reflection_coefficient),
    )
