"""The ``[rig]`` section: the nominal rig (riser, DUT fixture, antenna reference, bracket,
absorbers), the DUT body (``[rig.dut]``) and the extra objects (``[[rig.objects]]``), and the
reach and clearance checks that keep the probe where it can and may go."""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from raptar_twin.errors import ScenarioError
from raptar_twin.rf.emission import Emission
from raptar_twin.scenario.emission_spec import read_emission
from raptar_twin.scenario.grid_spec import GridSpec
from raptar_twin.scenario.probe_spec import ProbeSpec
from raptar_twin.toml_table import REQUIRED, Table


#: Cell geometry bounds (robot base frame, m): Panda's published 855 mm reach from the shoulder
#: (joint 2, 0.333 m above the base), plus bracket and horn; no point of the cell beyond 2 m.
SHOULDER_M = (0.0, 0.0, 0.333)
PANDA_REACH_M = 0.855
TOOL_REACH_M = 0.25
CELL_EXTENT_M = 2.0


# Released lab script facts (robot base frame, metres).
# The sphere centre is the home flange (x, y) at z = 0.125 m (DUT on the table).
HOME_FLANGE_XY_M = (0.43712, 0.17257)
DUT_FIXTURE_CENTER_M = (0.44, 0.17, 0.07)


OBJECT_SHAPES = ("box", "cylinder", "sphere", "mesh")
#: Where an object's position and roll-pitch-yaw are given: the robot base frame, or the DUT
#: antenna frame (the sphere centre, axes parallel to the base; such an object moves with the DUT).
OBJECT_FRAMES = ("base", "dut")
#: What an object is to the RF model: nothing, an absorber (a low reflection coefficient) or a
#: reflector with its own coefficient.
RF_ROLES = ("none", "absorber", "reflector")
#: A typical 60-110 GHz pyramidal absorber reflects -26 dB (the cell's own sheets use it too).
ABSORBER_REFLECTION_COEFFICIENT = -0.05
DUT_SHAPES = ("box", "mesh")
#: How the DUT is held: on the table, on the riser (any height), or by a declared rig object.
DUT_MOUNTS = ("table", "riser", "object")
DUT_SIZE_M = (0.04, 0.035, 0.105)  # released lab script: the DUT fixture box


@dataclass(frozen=True)
class MeshRef:
    """A mesh file a scenario names: resolved path, unit scale and content hash (the hash keys the
    compiled-scene cache, so an edited file is never served stale)."""

    path: str
    scale: float = 1.0
    sha256: str = ""
    name: str = ""  # as the scenario writes it (a run directory copies relative ones beside it)

    def load(self):
        from raptar_twin.scenario.meshes import read_mesh

        return read_mesh(Path(self.path), self.scale)


@dataclass(frozen=True)
class RigObject:
    """One ``[[rig.objects]]`` entry: extra collision geometry of the cell (a bumper fascia, a
    drone arm, a cable tray, a second fixture).

    Sizes are full extents (box ``size_m``), cylinder ``radius_m`` and ``length_m`` along its own
    z, sphere ``radius_m``; a mesh is ``mesh`` (STL or OBJ) scaled by ``mesh_scale`` (0.001 for a
    file in mm) with its own origin at ``position_m``. ``as_built_only``: the object exists in the
    twin's as-built world only (something the lab did not know about): the planner does not see
    it, the twin's physics does.
    """

    name: str
    shape: str
    size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    length_m: float = 0.0
    mesh: MeshRef | None = None
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll (x), pitch (y), yaw (z)
    frame: str = "base"
    as_built_only: bool = False
    rf_role: str = "none"
    reflection_coefficient: float = 0.0

    @property
    def geom_name(self) -> str:
        """The geom's name in the compiled cell (collision messages name it)."""
        return f"objects/{self.name}"


@dataclass(frozen=True)
class DutSpec:
    """The DUT's body (``[rig.dut]``): a box of ``size_m`` (full extents) or a mesh, centred on the
    rig's ``dut_fixture_center_m``; ``mount`` says what holds it (``object``: the rig object
    named ``mount_object``); ``emission`` is what it transmits (``[rig.dut.emission]``)."""

    shape: str = "box"
    size_m: tuple[float, float, float] = DUT_SIZE_M
    mesh: MeshRef | None = None
    mount: str = "table"
    mount_object: str = ""
    emission: Emission = Emission()


@dataclass(frozen=True)
class RigSpec:
    """Nominal rig: what the lab believes was built."""

    riser: bool = False
    riser_height_m: float = 0.1
    dut_fixture_center_m: tuple[float, float, float] = DUT_FIXTURE_CENTER_M
    # Antenna reference point (sphere centre) with the DUT on the table; the riser lifts it.
    antenna_reference_m: tuple[float, float, float] = (*HOME_FLANGE_XY_M, 0.125)
    bracket_euler_deg: tuple[float, float, float] = (-100.0, 0.0, 0.0)  # gamma, beta, alpha (Z-Y-X)
    bracket_translation_m: tuple[float, float, float] = (0.035, -0.035, 0.05)
    absorbers: bool = True
    corner_reflector: bool = False
    dut: DutSpec = DutSpec()
    objects: tuple[RigObject, ...] = ()
    probe: ProbeSpec = field(default_factory=lambda: ProbeSpec())  # the [probe] table

    @property
    def lift_m(self) -> float:
        return self.riser_height_m if self.riser else 0.0

    @property
    def sphere_centre_m(self) -> tuple[float, float, float]:
        x, y, z = self.antenna_reference_m
        return (x, y, z + self.lift_m)


_DUT_PLACEMENT_KEYS = ("riser", "riser_height_m", "dut_fixture_center_m", "antenna_reference_m")
#: An object's name becomes part of a geom name (``objects/<name>``) and of rerun entity paths.
OBJECT_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
#: The antenna reference sits this far above the top of a DUT body by default (the lab's board).
ANTENNA_ABOVE_TOP_M = 0.0025


def read_rig(t: Table) -> RigSpec:
    d = RigSpec()
    euler = t.numbers("bracket_euler_deg", d.bracket_euler_deg, length=3, ge=-360.0, le=360.0)
    objects = _objects(t) if t.has("objects") else ()
    if t.has("dut"):
        given = next((k for k in _DUT_PLACEMENT_KEYS if t.has(k)), None)
        if given is not None:
            raise t.error(given, "this scenario has a [rig.dut] table: the DUT's position, "
                          "mounting and antenna reference are set there (center_m, mount, "
                          "riser_height_m, antenna_m)")
        t.mark_read(_DUT_PLACEMENT_KEYS)
        dut, riser, riser_height_m, centre, antenna = _dut(t.table("dut"), objects)
    else:
        dut = d.dut
        riser = t.boolean("riser", d.riser)
        riser_height_m = t.number("riser_height_m", d.riser_height_m, gt=0.0, le=0.5)
        centre = _within_reach(t, "dut_fixture_center_m", d.dut_fixture_center_m)
        antenna = _within_reach(t, "antenna_reference_m", d.antenna_reference_m)
    return t.finished(RigSpec(
        riser=riser,
        riser_height_m=riser_height_m,
        dut_fixture_center_m=centre,
        antenna_reference_m=antenna,
        bracket_euler_deg=euler,
        bracket_translation_m=t.numbers("bracket_translation_m", d.bracket_translation_m,
                                        length=3, ge=-0.2, le=0.2),
        absorbers=t.boolean("absorbers", d.absorbers),
        corner_reflector=t.boolean("corner_reflector", d.corner_reflector),
        dut=dut,
        objects=objects,
    ))


def _mesh_ref(t: Table, what: str) -> MeshRef:
    """``mesh`` (a path relative to the scenario file) and ``mesh_scale``, read and checked now:
    a missing, unreadable or flat mesh is an input error before anything is built."""
    from raptar_twin.scenario.meshes import MIN_THICKNESS_M, read_mesh, read_mesh_bytes

    name = t.string("mesh")
    scale = t.number("mesh_scale", 1.0, gt=0.0, le=10.0)
    path = Path(name) if Path(name).is_absolute() else Path(t.file).parent / name
    try:
        data = read_mesh_bytes(path)
        mesh = read_mesh(path, scale, data)
    except ScenarioError as exc:  # not a regular file, or too large
        raise t.error("mesh", f"{what}: {str(path)!r} {exc.problem}") from None
    except FileNotFoundError:
        raise t.error("mesh", f"{what}: no such mesh file {str(path)!r}") from None
    except IsADirectoryError:
        raise t.error("mesh", f"{what}: {str(path)!r} is a directory, not a mesh file") from None
    except OSError as exc:
        raise t.error("mesh", f"{what}: cannot read {str(path)!r}: "
                      f"{exc.strerror or exc}") from None
    except ValueError as exc:
        raise t.error("mesh", f"{what}: {str(path)!r} is not a usable mesh: {exc}") from None
    thickness = mesh.thickness_m()
    if thickness < MIN_THICKNESS_M:
        raise t.error("mesh", f"{what}: {str(path)!r} has no volume (its vertices lie in one "
                      f"plane, {thickness * 1000:.3f} mm thick after mesh_scale {scale:g}); "
                      "give the part its thickness")
    return MeshRef(str(path.resolve()), scale, hashlib.sha256(data).hexdigest(), name)


def _objects(t: Table) -> tuple[RigObject, ...]:
    out: list[RigObject] = []
    for o in t.tables("objects"):
        name = o.string("name")
        if not OBJECT_NAME_RE.fullmatch(name):
            raise o.error("name", f"{name!r} is not a usable object name: 1-40 letters, digits, "
                          "'_' or '-', starting with a letter")
        if any(prev.name == name for prev in out):
            raise o.error("name", f"a second object named {name!r}; object names are unique")
        what = f"object {name!r}"
        shape = o.string("shape", choices=OBJECT_SHAPES)
        size, radius, length, mesh = (0.0, 0.0, 0.0), 0.0, 0.0, None
        if shape == "box":
            size = o.numbers("size_m", length=3, gt=0.0, le=CELL_EXTENT_M)
        elif shape in ("cylinder", "sphere"):
            radius = o.number("radius_m", gt=0.0, le=CELL_EXTENT_M / 2)
            if shape == "cylinder":
                length = o.number("length_m", gt=0.0, le=CELL_EXTENT_M)
        else:
            mesh = _mesh_ref(o, what)
        role = o.string("rf_role", "none", choices=RF_ROLES)
        if role == "none":
            if o.has("reflection_coefficient"):
                raise o.error("reflection_coefficient", f"{what} has rf_role \"none\"; a "
                              "reflection coefficient needs rf_role \"reflector\" or \"absorber\"")
            gamma = 0.0
        else:
            gamma = o.number("reflection_coefficient",
                             ABSORBER_REFLECTION_COEFFICIENT if role == "absorber" else REQUIRED,
                             ge=-1.0, le=1.0)
        out.append(RigObject(
            name=name, shape=shape, size_m=size, radius_m=radius, length_m=length, mesh=mesh,
            position_m=o.numbers("position_m", length=3, ge=-CELL_EXTENT_M, le=CELL_EXTENT_M),
            rpy_deg=o.numbers("rpy_deg", (0.0, 0.0, 0.0), length=3, ge=-360.0, le=360.0),
            frame=o.string("frame", "base", choices=OBJECT_FRAMES),
            as_built_only=o.boolean("as_built_only", False),
            rf_role=role, reflection_coefficient=gamma))
        o.finish()
    return tuple(out)


def _dut(t: Table, objects: tuple[RigObject, ...]):
    """(DutSpec, riser, riser_height_m, fixture centre, antenna reference) from ``[rig.dut]``."""
    shape = t.string("shape", "box", choices=DUT_SHAPES)
    size, mesh = DUT_SIZE_M, None
    if shape == "box":
        size = t.numbers("size_m", DUT_SIZE_M, length=3, gt=0.0, le=1.0)
        top_m = size[2] / 2.0
    else:
        mesh = _mesh_ref(t, "the DUT")
        top_m = float(mesh.load().bounds_m[1][2])
    mount = t.string("mount", "table", choices=DUT_MOUNTS)
    riser_height_m, mount_object = RigSpec().riser_height_m, ""
    if mount == "riser":
        riser_height_m = t.number("riser_height_m", riser_height_m, gt=0.0, le=0.5)
    elif mount == "object":
        mount_object = t.string("object", choices=tuple(o.name for o in objects) or ("(none)",))
    centre = _within_reach(t, "center_m", DUT_FIXTURE_CENTER_M)
    antenna_local = t.numbers("antenna_m", (0.0, 0.0, top_m + ANTENNA_ABOVE_TOP_M), length=3,
                              ge=-0.5, le=0.5)
    antenna = tuple(c + a for c, a in zip(centre, antenna_local))
    lift = riser_height_m if mount == "riser" else 0.0
    distance = math.dist((antenna[0], antenna[1], antenna[2] + lift), SHOULDER_M)
    if distance > PANDA_REACH_M + TOOL_REACH_M:
        raise t.error("antenna_m" if t.has("antenna_m") else "center_m",
                      f"the DUT's antenna reference is {distance:.2f} m from the robot's "
                      f"shoulder; the probe reaches at most {PANDA_REACH_M + TOOL_REACH_M:.2f} m")
    emission = read_emission(t.table("emission"))
    t.finish()
    return DutSpec(shape, size, mesh, mount, mount_object, emission), mount == "riser", \
        riser_height_m, centre, antenna


def dut_body_points_m(rig: RigSpec) -> list[tuple[float, float, float]]:
    """The DUT body's box corners or mesh vertices relative to the antenna reference point."""
    centre, antenna = rig.dut_fixture_center_m, rig.antenna_reference_m
    if rig.dut.shape == "mesh":
        points = rig.dut.mesh.load().vertices_m
    else:
        hx, hy, hz = (s / 2.0 for s in rig.dut.size_m)
        points = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    offset = [c - a for c, a in zip(centre, antenna)]
    return [(float(px) + offset[0], float(py) + offset[1], float(pz) + offset[2])
            for px, py, pz in points]


def dut_clearance_radius_m(rig: RigSpec) -> float:
    """The smallest scan radius that keeps the probe aperture outside the DUT body: the farthest
    point of the body above the antenna reference's horizontal plane (0 when, as in the lab, the
    whole body lies below it)."""
    reach = [math.dist((0.0, 0.0, 0.0), p) for p in dut_body_points_m(rig) if p[2] > 0.0]
    return max(reach, default=0.0)


def _within_reach(t: Table, key: str, default: tuple[float, float, float]) -> tuple[float, ...]:
    """A point of the cell (robot base frame) the probe can get near: within the Panda's reach
    from its shoulder plus the bracket and horn, and above the floor."""
    point = t.numbers(key, default, length=3, ge=-CELL_EXTENT_M, le=CELL_EXTENT_M)
    distance = math.dist(point, SHOULDER_M)
    if distance > PANDA_REACH_M + TOOL_REACH_M:
        raise t.error(key, f"{list(point)} is {distance:.2f} m from the robot's shoulder; the "
                      f"probe reaches at most {PANDA_REACH_M + TOOL_REACH_M:.2f} m")
    return point


def check_clear_of_dut(source: str, grid: GridSpec, rig: RigSpec) -> None:
    floor_m = dut_clearance_radius_m(rig)
    for i, shell in enumerate(grid.shells):
        if shell.radius_m <= floor_m:
            raise ScenarioError(source, f"grid.shells[{i}].radius_m",
                                f"{shell.radius_m} m would put the probe inside the DUT body: "
                                f"the scan radius must exceed {floor_m:.3f} m (the body's "
                                "farthest point above the antenna reference)")
