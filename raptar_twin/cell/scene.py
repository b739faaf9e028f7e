"""MJCF assembly of the measurement cell: one model for display and kinematics, and
the same cell without its visual-only geoms for physics and collision checks
(``Scene.collision_model``).

``assets/panda/panda.xml`` plus the small fixture files in ``assets/fixtures`` are composed with
dm_control's ``mjcf`` attachment. The rig parameters (bracket Euler offsets and translation, riser,
DUT position) come from the scenario's :class:`~raptar_twin.scenario.spec.RigSpec`; the twin builds the
*as-built* variant by passing the perturbed ``T_offset`` / DUT shift explicitly.

Names in the compiled model follow the attachment tree: robot geoms ``panda/<geom>``, tool geoms
``panda/bracket/plate``, ``panda/bracket/arm``, ``panda/mixer/body``, ``panda/horn/flare``;
static geoms ``table/top``, ``dut/fixture``, ``riser/block``, ``absorbers/table_sheet``,
``absorbers/overhead_sheet``; sites ``panda/flange``, ``panda/horn/aperture`` (the probe frame),
``dut/antenna`` (the sphere centre / DUT antenna frame).

MuJoCo's parent filter is disabled because it would also hide tool-vs-link6 contacts (the tool
is welded to link7, whose parent is link6); the allowed pairs are listed explicitly instead.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib import resources

import mujoco
import numpy as np

from raptar_twin.geometry import (
    invert,
    make_transform,
    offset_transform,
    quat_wxyz_from_matrix,
)
from raptar_twin.scenario.objects import object_pose
from raptar_twin.scenario.probe_spec import ProbeSpec
from raptar_twin.scenario.rig_spec import DutSpec, RigObject, RigSpec

# dm_control imports glfw for rendering, which warns on a headless machine; we never render.
os.environ.setdefault("MUJOCO_GL", "egl")

ASSETS = resources.files("raptar_twin.assets")
N_JOINTS = 7
CONTACT_SENSOR = "contacts"  # sensor: how many contacts the last forward pass generated
TABLE_TOP_Z_M = 0.02

# Adjacent links touch by construction at their joints: never a collision.
ADJACENT_LINK_PAIRS = tuple((f"link{i}", f"link{i + 1}") for i in range(7))
STATIC_BODIES = ("table/", "dut/", "riser/", "absorbers/", "corner_reflector/", "objects/")
# Scenario objects drawn by what they are: plain, absorber, reflector, as-built only (unplanned).
OBJECT_RGBA = {"none": (0.75, 0.55, 0.3, 0.8), "absorber": (0.15, 0.15, 0.4, 0.9),
               "reflector": (0.8, 0.8, 0.85, 0.9)}
AS_BUILT_ONLY_RGBA = (0.9, 0.1, 0.1, 0.6)
TOOL_GEOMS = ("panda/bracket/plate", "panda/bracket/arm", "panda/mixer/body", "panda/horn/flare")


@dataclass(frozen=True)
class Obstacle:
    """A box that exists only where it is added (e.g. only in the as-built world)."""

    name: str
    half_size_m: tuple[float, float, float]
    pos_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SceneConfig:
    """Everything that shapes one compiled cell model."""

    T_offset: tuple  # flange -> probe aperture, 4x4 as nested tuples (hashable)
    sphere_centre_m: tuple[float, float, float]
    dut_fixture_center_m: tuple[float, float, float]
    riser: bool
    riser_height_m: float
    absorbers: bool
    corner_reflector: bool
    obstacles: tuple[Obstacle, ...] = ()
    dut: DutSpec = DutSpec()
    probe: ProbeSpec = ProbeSpec()
    objects: tuple[RigObject, ...] = ()  # the scenario's [[rig.objects]] this world contains


def scene_config(rig: RigSpec, *, T_offset: np.ndarray | None = None,
                 dut_shift_m=(0.0, 0.0, 0.0), obstacles: tuple[Obstacle, ...] = (),
                 as_built: bool = False) -> SceneConfig:
    """Nominal scene for a rig; pass ``T_offset`` / ``dut_shift_m`` for an as-built variant and
    ``as_built`` to include the objects only the as-built world has."""
    if T_offset is None:
        T_offset = nominal_offset(rig)
    shift = np.asarray(dut_shift_m, dtype=float)
    lift = np.array([0.0, 0.0, rig.lift_m])
    return SceneConfig(
        T_offset=tuple(map(tuple, np.asarray(T_offset, dtype=float))),
        sphere_centre_m=tuple(np.asarray(rig.sphere_centre_m) + shift),
        dut_fixture_center_m=tuple(np.asarray(rig.dut_fixture_center_m) + lift + shift),
        riser=rig.riser,
        riser_height_m=rig.riser_height_m,
        absorbers=rig.absorbers,
        corner_reflector=rig.corner_reflector,
        obstacles=tuple(obstacles),
        dut=rig.dut,
        probe=rig.probe,
        objects=tuple(o for o in rig.objects if as_built or not o.as_built_only),
    )


def nominal_offset(rig: RigSpec) -> np.ndarray:
    gamma, beta, alpha = rig.bracket_euler_deg
    return offset_transform(gamma, beta, alpha, rig.bracket_translation_m)


def _mjcf():
    from dm_control import mjcf  # heavy import, only when a model is built

    return mjcf


def _fixture(name: str):
    return _mjcf().from_path(str(ASSETS / "fixtures" / f"{name}.xml"))


def _pose_attrs(T: np.ndarray) -> dict:
    return {"pos": T[:3, 3].tolist(), "quat": quat_wxyz_from_matrix(T[:3, :3]).tolist()}


def build_mjcf(config: SceneConfig):
    """The composed ``mjcf.RootElement`` (kept separate so viz can read the geometry)."""
    mjcf = _mjcf()
    root = mjcf.RootElement(model="raptar_cell")
    root.option.timestep = 0.002
    root.option.integrator = "implicitfast"
    root.option.flag.filterparent = "disable"
    panda = _arm_with_probe(mjcf, config)
    root.worldbody.attach(panda)
    _add_cell(root, config)
    for a, b in ADJACENT_LINK_PAIRS:
        root.contact.add("exclude", body1=panda.find("body", a), body2=panda.find("body", b))
    # The number of contacts MuJoCo generated (every pair, no filter): the twin reads it per
    # step from a whole motion rolled out in C (``CONTACT_SENSOR``).
    root.sensor.add("contact", name=CONTACT_SENSOR, data="found")
    return root


def _arm_with_probe(mjcf, config: SceneConfig):
    """The Panda with the bracket and mixer on its flange and the horn at ``T_offset``."""
    panda = mjcf.from_path(str(ASSETS / "panda" / "panda.xml"))
    flange = panda.find("body", "flange")
    tool_root = flange.add("site", name="tool_root")
    probe = config.probe
    bracket = _fixture("bracket")
    for part in ("plate", "arm"):
        geom = bracket.find("geom", part)
        geom.size = [s / 2.0 for s in getattr(probe, f"bracket_{part}_size_m")]
        geom.pos = list(getattr(probe, f"bracket_{part}_position_m"))
    tool_root.attach(bracket)
    mixer = _fixture("mixer")
    mixer_body = mixer.find("geom", "body")
    mixer_body.size = [s / 2.0 for s in probe.mixer_size_m]
    mixer_body.pos = list(probe.mixer_position_m)
    tool_root.attach(mixer)
    T_offset = np.array(config.T_offset)
    horn = _fixture("horn")
    horn.find("mesh", "flare").vertex = horn_vertices_m(probe).ravel().tolist()
    flange.add("site", name="probe_mount", **_pose_attrs(T_offset)).attach(horn)
    return panda


def _add_cell(root, config: SceneConfig) -> None:
    """Everything around the arm: table, DUT (on its riser), objects, absorbers, the corner
    reflector and the extra obstacles, in the order the model has always listed them."""
    root.worldbody.attach(_fixture("table"))
    dut_center = np.array(config.dut_fixture_center_m)
    dut = _fixture("dut")
    _shape_dut(dut, config.dut)
    dut.find("site", "antenna").pos = (np.array(config.sphere_centre_m) - dut_center).tolist()
    root.worldbody.add("site", name="dut_mount", pos=dut_center.tolist()).attach(dut)
    if config.riser:
        base = [dut_center[0], dut_center[1], TABLE_TOP_Z_M]
        riser = _fixture("riser")
        block = riser.find("geom", "block")
        block.size = [block.size[0], block.size[1], config.riser_height_m / 2.0]
        block.pos = [0.0, 0.0, config.riser_height_m / 2.0]
        root.worldbody.add("site", name="riser_mount", pos=base).attach(riser)
    if config.objects:
        root.worldbody.attach(_objects_model(config))
    if config.absorbers:
        root.worldbody.attach(_fixture("absorbers"))
    if config.corner_reflector:
        apex = np.array(config.sphere_centre_m)
        root.worldbody.add("site", name="reflector_mount", pos=apex.tolist()).attach(
            _fixture("corner_reflector"))
    for ob in config.obstacles:
        root.worldbody.add("geom", name=ob.name, type="box", size=list(ob.half_size_m),
                           pos=list(ob.pos_m), quat=list(ob.quat_wxyz), contype=1,
                           conaffinity=1, group=1,
                           rgba=[0.9, 0.1, 0.1, 0.6])


def horn_vertices_m(probe: ProbeSpec) -> np.ndarray:
    """The horn's convex frustum (aperture frame): the aperture rectangle at z = 0 (E along x, H
    along y) and the square waveguide throat ``length_m`` behind it."""
    e, h, t = probe.aperture_e_m / 2.0, probe.aperture_h_m / 2.0, probe.throat_m / 2.0
    z = -probe.length_m
    return np.array([[-e, -h, 0.0], [e, -h, 0.0], [e, h, 0.0], [-e, h, 0.0],
                     [-t, -t, z], [t, -t, z], [t, t, z], [-t, t, z]])


def _shape_dut(dut, spec: DutSpec) -> None:
    """The DUT body from ``[rig.dut]``: the fixture box resized, or the mesh in its place."""
    fixture = dut.find("geom", "fixture")
    if spec.shape == "box":
        fixture.size = [s / 2.0 for s in spec.size_m]
        return
    mesh = spec.mesh.load()
    dut.asset.add("mesh", name="body", vertex=mesh.vertices_m.ravel().tolist(),
                  face=mesh.faces.ravel().tolist(), inertia="convex")
    rgba = fixture.rgba
    fixture.remove()
    dut.worldbody.add("geom", name="fixture", type="mesh", mesh="body", rgba=rgba, group=1,
                      contype=1, conaffinity=1)


def _objects_model(config: SceneConfig):
    """The scenario's objects as one static sub-model: geoms ``objects/<name>``."""
    mjcf = _mjcf()
    model = mjcf.RootElement(model="objects")
    for obj in config.objects:
        rgba = AS_BUILT_ONLY_RGBA if obj.as_built_only else OBJECT_RGBA[obj.rf_role]
        attrs = dict(name=obj.name, rgba=list(rgba), group=1, contype=1, conaffinity=1,
                     **_pose_attrs(object_pose(obj, config.sphere_centre_m)))
        if obj.shape == "box":
            model.worldbody.add("geom", type="box", size=[s / 2.0 for s in obj.size_m], **attrs)
        elif obj.shape == "cylinder":
            model.worldbody.add("geom", type="cylinder", size=[obj.radius_m, obj.length_m / 2.0],
                                **attrs)
        elif obj.shape == "sphere":
            model.worldbody.add("geom", type="sphere", size=[obj.radius_m], **attrs)
        else:
            mesh = obj.mesh.load()
            model.asset.add("mesh", name=obj.name, vertex=mesh.vertices_m.ravel().tolist(),
                            face=mesh.faces.ravel().tolist(), inertia="convex")
            model.worldbody.add("geom", type="mesh", mesh=obj.name, **attrs)
    return model


class Scene:
    """A compiled cell model plus the indices every consumer needs."""

    def __init__(self, config: SceneConfig) -> None:
        root = build_mjcf(config)
        self.config = config
        self._mjcf = (root.to_xml_string(), root.get_assets())
        self.model = m = mujoco.MjModel.from_xml_string(*self._mjcf)
        _compensate_gravity(m)
        self.T_offset = np.array(config.T_offset)
        self.joint_ids = np.array([m.joint(f"panda/joint{i + 1}").id for i in range(N_JOINTS)])
        self.qpos_adr = m.jnt_qposadr[self.joint_ids].copy()
        self.dof_adr = m.jnt_dofadr[self.joint_ids].copy()
        self.flange_site = m.site("panda/flange").id
        self.probe_site = m.site("panda/horn/aperture").id
        self.dut_site = m.site("dut/antenna").id
        self.q_min_rad = m.jnt_range[self.joint_ids, 0].copy()
        self.q_max_rad = m.jnt_range[self.joint_ids, 1].copy()
        self.geom_names = tuple(m.geom(i).name for i in range(m.ngeom))
        self._data = mujoco.MjData(m)
        self._excluding: dict[tuple, mujoco.MjModel] = {}  # collision_model_excluding's models
        mujoco.mj_kinematics(m, self._data)
        self._T_world_dut = self.site_pose(self._data, self.dut_site)  # static: compute once

    @cached_property
    def collision_model(self) -> mujoco.MjModel:
        """The cell without its visual-only geoms (no contype, no conaffinity): the same bodies,
        inertias, joints, sites and collision geoms, so the same dynamics and contacts to the
        bit, with less kinematics per physics step or collision check (the twin and
        ``CollisionChecker`` use it). Geom ids differ from :attr:`model`'s; names do not."""
        m = self.collision_spec().compile()
        _compensate_gravity(m)
        return m

    @cached_property
    def collision_geom_names(self) -> tuple[str, ...]:
        """Geom names of :attr:`collision_model`, by its geom ids."""
        m = self.collision_model
        return tuple(m.geom(i).name for i in range(m.ngeom))

    def collision_model_excluding(self, body_pairs) -> mujoco.MjModel:
        """:attr:`collision_model` compiled with these body pairs (names) excluded from
        collision as well: the same geoms in the same order (compiled once per set of pairs;
        copy it before changing it)."""
        key = tuple(sorted(tuple(sorted(pair)) for pair in body_pairs))
        cache = self._excluding
        if key not in cache:
            spec = self.collision_spec()
            for a, b in key:
                spec.add_exclude(bodyname1=a, bodyname2=b)
            m = spec.compile()
            _compensate_gravity(m)
            base = self.collision_model
            if m.ngeom != base.ngeom or m.nq != base.nq:
                raise RuntimeError("a collision model with excluded pairs lost geoms or joints")
            cache[key] = m
        return cache[key]

    def collision_spec(self) -> mujoco.MjSpec:
        """A fresh, editable spec of :attr:`collision_model` (for variants compiled with more
        collision rules, such as excluded body pairs)."""
        spec = mujoco.MjSpec.from_string(self._mjcf[0], assets=self._mjcf[1])
        for geom in list(spec.geoms):
            if geom.contype == 0 and geom.conaffinity == 0:
                spec.delete(geom)
        return spec

    @property
    def sphere_centre_m(self) -> np.ndarray:
        return np.array(self.config.sphere_centre_m)

    def site_pose(self, data: mujoco.MjData, site_id: int) -> np.ndarray:
        return make_transform(data.site_xmat[site_id].reshape(3, 3), data.site_xpos[site_id])

    def fk(self, q_rad) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_flange, T_world_probe) for a joint configuration (kinematics only)."""
        d = self._data
        d.qpos[self.qpos_adr] = q_rad
        mujoco.mj_kinematics(self.model, d)
        return self.site_pose(d, self.flange_site), self.site_pose(d, self.probe_site)

    def dut_pose(self) -> np.ndarray:
        """T_world_dut: the DUT antenna site (axes parallel to the base frame; sphere centre)."""
        return self._T_world_dut.copy()

    def flange_from_probe(self, T_world_probe: np.ndarray) -> np.ndarray:
        return T_world_probe @ invert(self.T_offset)


def _compensate_gravity(m: mujoco.MjModel) -> None:
    """Franka's controller compensates gravity including the configured tool payload; the twin's
    position actuators get the same help (static bodies are unaffected)."""
    m.body_gravcomp[:] = 1.0


@lru_cache(maxsize=16)
def compiled_scene(config: SceneConfig) -> Scene:
    """Compiling costs ~0.1 s; configurations repeat (nominal rig per scenario), so cache them."""
    return Scene(config)


def nominal_scene(rig: RigSpec) -> Scene:
    return compiled_scene(scene_config(rig))
