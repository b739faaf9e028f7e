"""Rerun recording of a scan: the only module that imports ``rerun``; it only observes.

:class:`RerunRecorder` writes ``run.rrd`` (and with ``spawn_viewer`` also streams to a live viewer)
through its *own* :class:`rerun.RecordingStream`, never the process-global one, so two recorders
(or a test and a run) can never mix data.

Entity layout (every MuJoCo name sanitized: leading/trailing "/" dropped, other "/" and
characters rerun treats specially become "_", e.g. body ``panda/link1`` -> ``panda_link1``,
attachment body ``panda/`` -> ``panda``; unnamed bodies/geoms are ``body<id>`` / ``geom<id>``;
in the cell: ``world/panda/panda_link0/panda_link1/.../panda_link7/panda_flange/panda_horn``):

- ``world/<body>/<child body>/...`` mirrors the MuJoCo body tree. Each body entity holds its
  pose relative to its parent body: static for bodies without joints, on the ``sim_time``
  timeline for moving ones (:meth:`RerunRecorder.log_state`).
- ``<body path>/geoms/<geom>``: static geometry, once; the geom's local pose in its body as a
  static Transform3D, the primitive at the entity origin (Boxes3D / Capsules3D / Cylinders3D /
  Ellipsoids3D / Mesh3D; planes as thin boxes).
- ``<body path>/sites/<site>``: static site frames (axes), e.g. the probe aperture.
- ``world/probe_path``: LineStrips3D through every true probe position so far.
- ``world/scan/points``: every grid point so far, coloured by P_rx on a fixed colormap
  (:data:`POWER_RANGE_DBM`), invalid / unreachable / fault points in status colours.
- ``plots/p_rx_dbm``, ``plots/reference_dbm``, ``plots/error_db``: Scalars per measured point.
- ``log``: one TextLog line per point.

Timelines: ``sim_time`` (duration, seconds; the twin's simulated clock == the journal's
``lab_time_s``) for everything, plus ``point`` (sequence = grid index) on the per-point data.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import mujoco
import numpy as np
import rerun as rr

from raptar_twin.backends.protocols import ScanObserverBase
from raptar_twin.campaign.recording_file import RecordingRelay
from raptar_twin.errors import RaptarError
from raptar_twin.records import CO_POLARIZATION, PointRecord

if TYPE_CHECKING:  # motion pulls in planning (OMPL); the recorder only reads T_world_probe
    from raptar_twin.motion.point_motion import PointMotion

#: Fixed P_rx colour scale (dBm): covers the paper's maxima (-26 .. -30 dBm) down to ~40 dB SNR,
#: fixed so a point's colour never changes as the run proceeds. Values outside are clipped.
POWER_RANGE_DBM: tuple[float, float] = (-70.0, -20.0)
#: Viridis sampled at 9 equidistant anchors (linear interpolation in between).
_VIRIDIS_RGB = np.array([
    (68, 1, 84), (71, 45, 123), (59, 82, 139), (44, 114, 142), (33, 145, 140),
    (40, 174, 128), (94, 201, 98), (173, 220, 48), (253, 231, 37)], dtype=float)
#: Colours of points that carry no valid power.
STATUS_RGB: dict[str, tuple[int, int, int]] = {
    "invalid": (255, 140, 0),      # orange: acquired but outside the link-budget bounds
    "unreachable": (220, 20, 60),  # red: IK / planning failed
    "fault": (255, 0, 255),        # magenta: robot or instrument stopped here
}
PROBE_PATH_COLOR = (200, 200, 200)
POINT_RADIUS_M = 0.002
PATH_RADIUS_M = 0.0005
SITE_AXIS_LENGTH_M = 0.02
#: Planes are infinite when a size is 0; draw them this large (half extent) and this thin.
PLANE_DEFAULT_HALF_M = 1.0
PLANE_HALF_THICKNESS_M = 1e-4
#: Moving-body transforms are buffered and sent as columns every this many states.
STATE_FLUSH_EVERY = 256
DEFAULT_VIEWER_PORT = 9876
DEFAULT_WEB_VIEWER_PORT = 9090
VIEWER_START_TIMEOUT_S = 10.0
#: The longest the final flush may take (rerun encodes; the relay drains it as it comes).
FLUSH_TIMEOUT_S = 60.0
SIM_TIME = "sim_time"
POINT_TIMELINE = "point"

_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-]")
# MuJoCo's default geom rgba: when a geom still has it, its material's colour applies.
_DEFAULT_GEOM_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


def sanitize(name: str) -> str:
    """One entity-path part from a MuJoCo name: "panda/link1" -> "panda_link1"; the trailing
    "/" of an attachment prefix goes ("panda/" -> "panda", "table/" -> "table")."""
    return _UNSAFE.sub("_", name.strip("/"))


def power_color(power_dbm: float, power_range_dbm: tuple[float, float] = POWER_RANGE_DBM
                ) -> tuple[int, int, int]:
    """RGB of ``power_dbm`` on the fixed viridis scale (clipped to ``power_range_dbm``)."""
    lo, hi = power_range_dbm
    x = float(np.clip((power_dbm - lo) / (hi - lo), 0.0, 1.0)) * (len(_VIRIDIS_RGB) - 1)
    i = min(int(x), len(_VIRIDIS_RGB) - 2)
    rgb = _VIRIDIS_RGB[i] + (x - i) * (_VIRIDIS_RGB[i + 1] - _VIRIDIS_RGB[i])
    return tuple(int(round(c)) for c in rgb)  # type: ignore[return-value]


def _xyzw(quat_wxyz: np.ndarray) -> list[float]:
    w, x, y, z = (float(v) for v in quat_wxyz)
    return [x, y, z, w]


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (rerun shades a mesh without normals flat-black)."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    face_n = np.cross(v1 - v0, v2 - v0)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0.0, length, 1.0)


def _has_display() -> bool:
    if sys.platform != "linux":
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


def _viewer_executable() -> str | None:
    """The rerun viewer binary: on PATH, else next to this interpreter (an unactivated venv)."""
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() and os.access(beside, os.X_OK) else None


def _free_port(preferred: int) -> int:
    """``preferred`` when nothing listens there on any interface, else a free ephemeral port."""
    for port in (preferred, 0):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind(("0.0.0.0", port))
            except OSError:
                continue
            return int(sock.getsockname()[1])
    raise RaptarError("cannot serve the rerun viewer (--serve-viewer): no free TCP port")


def _port_open(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.settimeout(0.2)
        return sock.connect_ex(("127.0.0.1", port)) == 0


class DecimatedStateLogger:
    """``callback(t_s, data)`` that forwards to :meth:`RerunRecorder.log_state` at most once per
    ``decimation_s`` of sim time.

    The first call always logs; time running backwards (a re-initialized twin) restarts the
    decimation. The last *skipped* state is kept and logged at its own time when the next call
    comes after a gap longer than ``decimation_s`` and whenever the recorder flushes (every
    point, close), so the end pose of a motion is in the recording even when it falls between
    two ticks. ``force=True`` logs immediately.
    """

    def __init__(self, recorder: RerunRecorder, decimation_s: float) -> None:
        if not decimation_s >= 0.0:
            raise ValueError(f"decimation_s: must be >= 0, got {decimation_s}")
        self.recorder = recorder
        self.decimation_s = float(decimation_s)
        self._last_t_s: float | None = None
        self._pending: tuple[float, np.ndarray, Any, Any] | None = None
        self._has_mocap = recorder.model.nmocap > 0
        # Tolerates float drift of accumulated k*dt so a 50 ms grid is hit at 50 ms, not 51.
        self._eps_s = 1e-9 + 1e-6 * self.decimation_s

    def __call__(self, t_s: float, data: mujoco.MjData, force: bool = False) -> None:
        t_s = float(t_s)
        last = self._last_t_s
        if (force or last is None or t_s < last
                or t_s - last >= self.decimation_s - self._eps_s):
            pending = self._pending
            if pending is not None and not 0.0 <= t_s - pending[0] <= self.decimation_s:
                # A gap (the motion ended, the clock moved on): the pending state was the end
                # pose. Without a gap this tick supersedes it; backwards, it is abandoned.
                if t_s > pending[0]:
                    self.flush_pending()
            self._pending = None
            self.recorder.log_state(t_s, data)
            self._last_t_s = t_s
        else:
            mocap = self._has_mocap
            self._pending = (t_s, data.qpos.copy(), data.mocap_pos.copy() if mocap else None,
                             data.mocap_quat.copy() if mocap else None)

    def flush_pending(self) -> None:
        """Log the last skipped state, if any (called by the recorder before each point)."""
        if self._pending is not None:
            t_s, qpos, mocap_pos, mocap_quat = self._pending
            self._pending = None
            self.recorder._log_qpos(t_s, qpos, mocap_pos, mocap_quat)
            self._last_t_s = t_s


class RerunRecorder(ScanObserverBase):
    """Scan observer that records the cell, the arm's motion and the measurements to rerun.

    ``model`` should be the model the robot's MjData belongs to (on the twin: the as-built
    world's model), so the geometry shown is the geometry simulated. ``rrd_path`` is where the
    recording is saved (``run.rrd`` in the run directory); ``spawn_viewer`` additionally streams
    to a live viewer (``--view``). ``reference`` maps grid index -> reference power (dBm) and
    enables ``plots/error_db``.
    """

    def __init__(self, model: mujoco.MjModel, rrd_path: Path | None, *,
                 spawn_viewer: bool = False, serve_viewer: bool = False,
                 app_id: str = "raptar_twin",
                 reference: Mapping[int, float] | None = None,
                 power_range_dbm: tuple[float, float] = POWER_RANGE_DBM,
                 viewer_port: int = DEFAULT_VIEWER_PORT) -> None:
        if rrd_path is None and not (spawn_viewer or serve_viewer):
            raise RaptarError("rerun recording needs an .rrd path or a viewer (--view, "
                              "--serve-viewer)")
        if not power_range_dbm[0] < power_range_dbm[1]:
            raise ValueError(f"power_range_dbm: low must be < high, got {power_range_dbm}")
        self.model = model
        self.rrd_path = None if rrd_path is None else Path(rrd_path)
        self.reference = {int(k): float(v) for k, v in (reference or {}).items()}
        self.power_range_dbm = (float(power_range_dbm[0]), float(power_range_dbm[1]))
        self._data = mujoco.MjData(model)  # private: log_state never touches the caller's data
        self._closed = False

        self.body_paths = self._body_paths(model)
        self.geom_paths: dict[int, str] = {}
        self.skipped_geoms: list[str] = []
        # Bodies whose pose relative to the parent changes: jointed or mocap (not the world).
        self.moving_bodies = np.array(
            [b for b in range(1, model.nbody)
             if model.body_jntnum[b] > 0 or model.body_mocapid[b] >= 0], dtype=int)
        self._moving_parents = model.body_parentid[self.moving_bodies]
        self._state_loggers: list[DecimatedStateLogger] = []
        self._state_t: list[float] = []
        self._state_pos: list[np.ndarray] = []
        self._state_quat: list[np.ndarray] = []
        self._path_m: list[tuple[float, float, float]] = []
        self._point_pos_m: list[tuple[float, float, float]] = []
        self._point_rgb: list[tuple[int, int, int]] = []

        self._rec = rr.RecordingStream(app_id)  # dedicated stream, never the global one
        sinks: list[Any] = []
        #: (gRPC URL for ``rerun --connect``, web-viewer URL for a browser) with serve_viewer.
        self.served_urls: tuple[str, str] | None = None
        if spawn_viewer:
            sinks.append(rr.GrpcSink(self._spawn_viewer(viewer_port)))
        if serve_viewer:
            grpc_port = _free_port(viewer_port)
            sinks.append(rr.GrpcServerSink(bind_ip="0.0.0.0", port=grpc_port))
        # run.rrd is written by the relay, not by rerun's native thread (recording_file).
        self._relay = None if self.rrd_path is None else RecordingRelay(self.rrd_path)
        if self._relay is not None:
            sinks.append(rr.FileSink(self._relay.sink_path))
        self._rec.set_sinks(*sinks)
        try:
            if serve_viewer:
                self.served_urls = self._serve_web_viewer(grpc_port)
            self._log_static_scene()
        except BaseException:  # no recorder: its stream and relay thread go with it
            self._rec.disconnect()
            if self._relay is not None:
                self._relay.close()
            raise

    # --- viewer --------------------------------------------------------------------------
    def _spawn_viewer(self, port: int) -> str:
        """Start (or reuse) a viewer on ``port``; returns its gRPC URL or raises RaptarError."""
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        if _port_open(port):  # a viewer is already listening: stream to it
            return url
        if not _has_display():
            raise RaptarError("cannot open the rerun viewer (--view): no display (DISPLAY / "
                              "WAYLAND_DISPLAY unset); run without --view and open run.rrd "
                              "later with `rerun run.rrd`")
        exe = _viewer_executable()
        if exe is None:
            raise RaptarError("cannot open the rerun viewer (--view): the `rerun` executable "
                              "was not found on PATH nor next to the Python interpreter")
        try:
            rr.spawn(port=port, connect=False, executable_path=exe, recording=self._rec)
        except Exception as exc:  # rerun raises RuntimeError with a multi-line text
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RaptarError(f"cannot open the rerun viewer (--view): {first}") from None
        deadline = time.monotonic() + VIEWER_START_TIMEOUT_S
        while not _port_open(port):  # rr.spawn returns even when the viewer died at once
            if time.monotonic() > deadline:
                raise RaptarError(f"cannot open the rerun viewer (--view): it did not listen "
                                  f"on port {port} within {VIEWER_START_TIMEOUT_S:g} s")
            time.sleep(0.1)
        return url

    @staticmethod
    def _serve_web_viewer(grpc_port: int) -> tuple[str, str]:
        """A web viewer for a lab PC without a display: any browser on the network opens it and
        it reads the recording from this process's gRPC server. Returns both URLs."""
        host = socket.gethostname()
        grpc_url = f"rerun+http://{host}:{grpc_port}/proxy"
        web_port = _free_port(DEFAULT_WEB_VIEWER_PORT)
        try:
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
        except Exception as exc:  # rerun raises RuntimeError with a multi-line text
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RaptarError(f"cannot serve the rerun web viewer (--serve-viewer): {first}") \
                from None
        return grpc_url, f"http://{host}:{web_port}/?url={quote(grpc_url, safe='')}"

    # --- static scene --------------------------------------------------------------------
    @staticmethod
    def _body_paths(model: mujoco.MjModel) -> list[str]:
        paths = ["world"]
        used = {"world"}
        for b in range(1, model.nbody):  # MuJoCo orders bodies parents-first
            name = sanitize(model.body(b).name) or f"body{b}"
            path = f"{paths[model.body_parentid[b]]}/{name}"
            if path in used:
                path = f"{path}_{b}"
            used.add(path)
            paths.append(path)
        return paths

    def _log_static_scene(self) -> None:
        m, rec = self.model, self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        moving = set(self.moving_bodies.tolist())
        for b in range(1, m.nbody):
            if b not in moving:
                rec.log(self.body_paths[b],
                        rr.Transform3D(translation=m.body_pos[b], quaternion=_xyzw(m.body_quat[b])),
                        static=True)
        used: set[str] = set()
        for g in range(m.ngeom):
            primitive = self._geom_primitive(g)
            name = sanitize(m.geom(g).name) or f"geom{g}"
            if primitive is None:
                self.skipped_geoms.append(name)
                continue
            path = f"{self.body_paths[m.geom_bodyid[g]]}/geoms/{name}"
            if path in used:
                path = f"{path}_{g}"
            used.add(path)
            self.geom_paths[g] = path
            rec.log(path, rr.Transform3D(translation=m.geom_pos[g],
                                         quaternion=_xyzw(m.geom_quat[g])), primitive, static=True)
        for s in range(m.nsite):
            name = sanitize(m.site(s).name) or f"site{s}"
            rec.log(f"{self.body_paths[m.site_bodyid[s]]}/sites/{name}",
                    rr.Transform3D(translation=m.site_pos[s], quaternion=_xyzw(m.site_quat[s])),
                    rr.TransformAxes3D(SITE_AXIS_LENGTH_M), static=True)
        if self.skipped_geoms:
            rec.log("log", rr.TextLog("geoms not drawn (hfield/sdf): "
                                      + ", ".join(self.skipped_geoms), level="WARN"), static=True)
        lo, hi = self.power_range_dbm
        rec.log("legend", rr.TextDocument(
            f"Points: P_rx on viridis from {lo:g} dBm (dark) to {hi:g} dBm (yellow). "
            "Orange: invalid, red: unreachable, magenta: fault."), static=True)
        rec.log("plots/p_rx_dbm", rr.SeriesPoints(names="P_rx (dBm)", marker_sizes=3.0),
                static=True)
        rec.log("plots/reference_dbm", rr.SeriesLines(names="reference (dBm)"), static=True)
        rec.log("plots/error_db", rr.SeriesPoints(names="P_rx - reference (dB)",
                                                  marker_sizes=3.0), static=True)

    def _geom_rgba(self, g: int) -> np.ndarray:
        m = self.model
        rgba = m.geom_rgba[g]
        if m.geom_matid[g] >= 0 and np.allclose(rgba, _DEFAULT_GEOM_RGBA):
            rgba = m.mat_rgba[m.geom_matid[g]]
        return np.clip(np.round(np.asarray(rgba) * 255.0), 0, 255).astype(np.uint8)

    def _geom_primitive(self, g: int) -> Any | None:
        m, T = self.model, mujoco.mjtGeom
        kind, size = int(m.geom_type[g]), m.geom_size[g]
        color = self._geom_rgba(g)
        solid = rr.components.FillMode.Solid
        if kind == T.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode=solid)
        if kind == T.mjGEOM_PLANE:
            half = [size[0] or PLANE_DEFAULT_HALF_M, size[1] or PLANE_DEFAULT_HALF_M,
                    PLANE_HALF_THICKNESS_M]
            return rr.Boxes3D(half_sizes=[half], colors=[color], fill_mode=solid)
        if kind == T.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode=solid)
        if kind == T.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode=solid)
        if kind == T.mjGEOM_CAPSULE:
            # MuJoCo: centred, half-length size[1]; rerun: from the origin along +z.
            return rr.Capsules3D(lengths=[2.0 * size[1]], radii=[size[0]],
                                 translations=[[0.0, 0.0, -size[1]]], colors=[color],
                                 fill_mode=solid)
        if kind == T.mjGEOM_CYLINDER:
            return rr.Cylinders3D(lengths=[2.0 * size[1]], radii=[size[0]],
                                  centers=[[0.0, 0.0, 0.0]], colors=[color], fill_mode=solid)
        if kind == T.mjGEOM_MESH:
            mesh = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
            f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
            vertices = np.asarray(m.mesh_vert[v0:v0 + nv], dtype=np.float32)
            faces = np.asarray(m.mesh_face[f0:f0 + nf], dtype=np.uint32)
            return rr.Mesh3D(vertex_positions=vertices, triangle_indices=faces,
                             vertex_normals=_vertex_normals(vertices, faces.astype(np.int64)),
                             albedo_factor=color)
        return None  # hfield, sdf: not drawn (listed in the log)

    # --- dynamic state -------------------------------------------------------------------
    def log_state(self, t_s: float, data: mujoco.MjData) -> None:
        """Record every moving body's pose relative to its parent at sim time ``t_s``.

        Kinematics are recomputed from ``data.qpos`` (and mocap) on a private MjData, so the
        caller's data is not modified and need not be forward-computed (after ``mj_step`` its
        ``xpos`` lags ``qpos`` by one step).
        """
        self._check_open()
        if data.qpos.shape != self._data.qpos.shape:
            raise ValueError(f"data has {data.qpos.shape[0]} qpos but the recorder's model has "
                             f"{self._data.qpos.shape[0]}: pass the model the data belongs to")
        self._log_qpos(t_s, data.qpos, data.mocap_pos, data.mocap_quat)

    def _log_qpos(self, t_s: float, qpos: np.ndarray, mocap_pos: np.ndarray,
                  mocap_quat: np.ndarray) -> None:
        d = self._data
        d.qpos[:] = qpos
        if self.model.nmocap:
            d.mocap_pos[:] = mocap_pos
            d.mocap_quat[:] = mocap_quat
        self._log_kinematics(t_s)

    def log_joint_positions(self, t_s: float, q_rad, qpos_adr) -> None:
        """:meth:`log_state` from measured joint angles alone (hardware runs have no MjData):
        ``q_rad[i]`` goes to ``qpos[qpos_adr[i]]``, the other coordinates keep their last value
        (initially the model's qpos0)."""
        self._check_open()
        q = np.asarray(q_rad, dtype=float)
        adr = np.asarray(qpos_adr, dtype=int)
        if q.shape != adr.shape:
            raise ValueError(f"q_rad has {q.size} values but qpos_adr {adr.size} addresses")
        self._data.qpos[adr] = q
        self._log_kinematics(t_s)

    def _log_kinematics(self, t_s: float) -> None:
        if len(self.moving_bodies) == 0:
            return
        d = self._data
        mujoco.mj_kinematics(self.model, d)
        b, p = self.moving_bodies, self._moving_parents
        R_p = d.xmat[p].reshape(-1, 3, 3)
        pos = np.einsum("nji,nj->ni", R_p, d.xpos[b] - d.xpos[p])  # R_p^T (x_b - x_p)
        quat = _quat_mul(_quat_conj(d.xquat[p]), d.xquat[b])  # wxyz
        self._state_t.append(float(t_s))
        self._state_pos.append(pos)
        self._state_quat.append(quat[:, [1, 2, 3, 0]])  # rerun wants xyzw
        if len(self._state_t) >= STATE_FLUSH_EVERY:
            self._flush_states()

    def state_callback(self, decimation_s: float = 0.05) -> DecimatedStateLogger:
        """A ``callback(t_s, data)`` for the twin robot that logs at most every ``decimation_s``
        of sim time; call it after every physics step (it is cheap when it skips)."""
        logger = DecimatedStateLogger(self, decimation_s)
        self._state_loggers.append(logger)
        return logger

    def _flush_states(self) -> None:
        for logger in self._state_loggers:
            logger.flush_pending()  # may itself flush a full buffer: harmless, pending is cleared
        if not self._state_t:
            return
        times = rr.TimeColumn(SIM_TIME, duration=np.array(self._state_t))
        pos = np.stack(self._state_pos, axis=1)    # (body, time, 3)
        quat = np.stack(self._state_quat, axis=1)  # (body, time, 4)
        for k, body in enumerate(self.moving_bodies):
            self._rec.send_columns(self.body_paths[body], indexes=[times],
                                   columns=rr.Transform3D.columns(translation=pos[k],
                                                                  quaternion=quat[k]))
        self._state_t.clear()
        self._state_pos.clear()
        self._state_quat.clear()

    # --- scan points ---------------------------------------------------------------------
    def on_point(self, record: PointRecord, motion: PointMotion | None) -> None:
        """Observer hook (controller): log one journaled point at ``record.lab_time_s``.

        ``motion`` (a PointMotion or None) supplies the nominal target position for points
        without a true probe position (unreachable ones), so they still show on the grid.
        """
        self._check_open()
        self._flush_states()  # keep the arm in step with the points in a live viewer
        rec = self._rec
        rec.reset_time()
        rec.set_time(SIM_TIME, duration=record.lab_time_s)
        rec.set_time(POINT_TIMELINE, sequence=record.index)

        position = record.probe_position_true_m
        if position is not None:
            self._path_m.append(tuple(position))
            rec.log("world/probe_path", rr.LineStrips3D([self._path_m], radii=PATH_RADIUS_M,
                                                        colors=[PROBE_PATH_COLOR]))
        elif motion is not None and getattr(motion, "T_world_probe", None) is not None:
            position = tuple(float(v) for v in np.asarray(motion.T_world_probe)[:3, 3])
        if position is not None:
            if record.status == "measured":
                rgb = power_color(record.power_dbm, self.power_range_dbm)  # type: ignore[arg-type]
            else:
                rgb = STATUS_RGB[record.status]
            self._point_pos_m.append(tuple(position))
            self._point_rgb.append(rgb)
            rec.log("world/scan/points", rr.Points3D(self._point_pos_m, colors=self._point_rgb,
                                                     radii=POINT_RADIUS_M))

        pol = "" if record.polarization == CO_POLARIZATION \
            else f" ({record.polarization}-polarized)"
        text = (f"#{record.index} phi {record.phi_deg:g} theta {record.theta_deg:g} deg "
                f"r {record.radius_m:g} m{pol}: {record.status}")
        if record.status == "measured":
            rec.log("plots/p_rx_dbm", rr.Scalars(record.power_dbm))
            text += f", P_rx {record.power_dbm:.2f} dBm"
            # The recorder's reference is the co-polar one.
            reference = self.reference.get(record.index) if not pol else None
            if reference is not None:
                error_db = record.power_dbm - reference  # type: ignore[operator]
                rec.log("plots/reference_dbm", rr.Scalars(reference))
                rec.log("plots/error_db", rr.Scalars(error_db))
                text += f", error {error_db:+.2f} dB"
        elif record.power_dbm is not None:
            text += f", P_rx {record.power_dbm:.2f} dBm"
        if record.reason:
            text += f" ({record.reason})"
        rec.log("log", rr.TextLog(text, level="INFO" if record.status == "measured" else "WARN"))
        rec.reset_time()

    # --- lifecycle -----------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise RaptarError("the rerun recording is already closed")
        if self._relay is not None:
            self._relay.check()  # a full disk stops the run at its next point

    def close(self) -> None:
        """Send buffered states, flush and close the stream (idempotent); StorageError when
        run.rrd could not be written."""
        if self._closed:
            return
        self._closed = True
        try:
            self._flush_states()
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:  # rerun's flush timed out: it says so in its own words
            raise RaptarError(f"{self.rrd_path or 'the rerun viewer'}: the recording did not "
                              f"finish: {exc}") from None
        finally:
            self._rec.disconnect()
            if self._relay is not None:
                self._relay.close()

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (n, 4) wxyz quaternion arrays."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=1)

