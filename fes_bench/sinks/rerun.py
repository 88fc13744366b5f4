"""Rerun sink: a run's signals and the moving arm in the Rerun viewer, live or as ``.rrd``.

The sink reads only what the runner recorded (a ``LiveRecord`` during the run, or a finished
run's DataFrame); physics and controllers know nothing of it. Time series go out in columnar
chunks (``send_columns``, one multi-series ``Scalars`` entity per plot group, see
``fes_bench.sinks.blueprint``) at the rows ``timeseries.parquet`` holds (``outputs.signals``
and ``outputs.decimation`` apply; by default the columns the panels show, ``PANEL_SIGNALS``).
The 3D scene is MuJoCo's kinematics of the recorded
``q.<joint>`` recomputed on the sink's own ``MjData`` at a decimated rate (60 Hz): bone
capsules posed by ``Transform3D``, joint axes, each tendon's path through its sites and
wrap tangent points (``ten_wrapadr``/``ten_wrapnum``/``wrap_xpos``, the arc on the wrapping
sphere or cylinder drawn in between) coloured by activation with a radius growing with
tendon force, and the reference posture as a wireframe ghost arm. The sink also derives a
tremor band power (``metrics.tremor_band_hz``, 3-12 Hz by default) of every free joint angle. ``docs/rerun.md`` describes it all.

Modes (``fes-bench run --rerun MODE``): ``spawn`` (start a viewer, stream live),
``connect[=ADDRESS]`` (stream live to a running viewer), ``save[=RUN.rrd]`` (file; default
``run.rrd`` in the run folder) and ``off``.
"""

from __future__ import annotations

import fnmatch
import json
import math
import shutil
import socket
import sys
import time
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import mujoco
import numpy as np
import pandas as pd
import rerun as rr

from arm_models.arm26 import ARM26_JOINTS, CompiledArm, compile_model

from fes_bench.analysis.metrics import TrailingBandPower
from fes_bench.protocol.spec import Protocol, dump_protocol
from fes_bench.run.runner import LiveRecord, RunObserver, RunResult
from fes_bench.sinks._scene_kernel import scene_frames
from fes_bench.sinks.blueprint import COMPANION_COLOR, Camera, SeriesGroup, default_blueprint, signal_layout

APPLICATION_ID = "fes-bench"
TIMELINE = "time"
DEFAULT_GRPC_URL = "rerun+http://127.0.0.1:9876/proxy"
MODES_HELP = "spawn, connect[=ADDRESS], save[=RUN.rrd], off"

#: Rate of the 3D scene (Hz); rows are taken every round(row_rate / FPS) rows.
FPS = 60.0
#: Live modes send what was recorded at least this often (s of wall time); ``save`` sends
#: bigger chunks (fewer calls; nobody waits for them).
FLUSH_INTERVAL_S = 0.2
SAVE_INTERVAL_S = 1.0
#: Straight pieces drawn along a tendon's arc over a wrapping surface.
ARC_SEGMENTS = 8
#: How long ``close`` waits for a live viewer to take the last chunks (s).
LIVE_FLUSH_TIMEOUT_S = 10.0
#: Tendon line radius: BASE + PER_FMAX * min(F / F_max, 1.5) (m).
TENDON_RADIUS_BASE = 0.0015
TENDON_RADIUS_PER_FMAX = 0.005
GHOST_COLOR = (90, 230, 120, 70)
#: Time-series columns a recording holds by default: what the default panels show (the rest
#: stays in ``timeseries.parquet``; ``signals=("*",)`` records every column).
PANEL_SIGNALS: tuple[str, ...] = (
    "q.*", "reference.*", "measured.*", "reference_model.*", "prediction.*", "qdot.*", "command.*", "torque.*",
    "controller.*", "excitation.*", "excitation_fes.*", "excitation_voluntary.*", "excitation_tremor.*",
    "activation.*", "tendon_force.*", "stim.*", "fes_activation.*", "fatigue.*",
)
BAND_POWER_PATH = "signals/tremor_band_power"


# ---------------------------------------------------------------------------------- modes
@dataclass(frozen=True)
class RerunMode:
    """Where a recording goes: ``spawn``/``connect`` (live, ``url``), ``save`` (``path``) or ``off``."""

    kind: Literal["off", "spawn", "connect", "save"]
    url: str | None = None
    path: Path | None = None

    @property
    def live(self) -> bool:
        return self.kind in ("spawn", "connect")


def grpc_url(address: str) -> str:
    """A viewer address as a gRPC URL: ``PORT``, ``HOST:PORT`` or a full ``rerun+http://.../proxy``."""
    a = address.strip()
    if a.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        if not a.rstrip("/").endswith("/proxy"):
            raise ValueError(f"rerun mode connect={address!r}: a viewer URL ends with /proxy, "
                             f"e.g. {DEFAULT_GRPC_URL}")
        return a
    if "://" in a:
        raise ValueError(f"rerun mode connect={address!r}: the scheme must be rerun://, rerun+http:// or "
                         "rerun+https://")
    host, _, port = a.rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"rerun mode connect={address!r}: expected PORT, HOST:PORT or a URL like {DEFAULT_GRPC_URL}")
    return f"rerun+http://{host or '127.0.0.1'}:{int(port)}/proxy"


def parse_mode(text: str, folder: str | Path | None = None) -> RerunMode:
    """Parse ``--rerun MODE``; ``save`` without a path means ``<folder>/run.rrd``.

    Raises:
        ValueError: unknown mode, a value where none is allowed, a bad address, or a file
            that does not end in ``.rrd`` (the message lists the allowed modes).
    """
    kind, sep, arg = text.strip().partition("=")
    kind = kind.strip().lower()
    if kind in ("off", "spawn"):
        if sep:
            raise ValueError(f"rerun mode {text!r}: {kind} takes no value; allowed: {MODES_HELP}")
        return RerunMode(kind)  # type: ignore[arg-type]
    if kind == "connect":
        return RerunMode("connect", url=grpc_url(arg) if arg.strip() else DEFAULT_GRPC_URL)
    if kind == "save":
        if arg.strip():
            path = Path(arg.strip())
        elif folder is not None:
            path = Path(folder) / "run.rrd"
        else:
            raise ValueError(f"rerun mode {text!r}: save needs a file here (save=RUN.rrd)")
        if path.suffix != ".rrd":
            raise ValueError(f"rerun mode {text!r}: the recording file must end in .rrd, got {str(path)!r}")
        return RerunMode("save", path=path)
    raise ValueError(f"rerun mode {text!r}: unknown mode; allowed: {MODES_HELP}")


# ---------------------------------------------------------------------------------- scene
@dataclass(frozen=True)
class _Bone:
    body: str
    geom: str
    translation: np.ndarray  # capsule end in the body frame (m)
    quaternion: np.ndarray  # xyzw, capsule +Z along the bone
    length: float
    radius: float
    rgba: tuple[int, int, int, int]


@dataclass(frozen=True)
class _JointAxis:
    joint: str
    body: str
    origin: np.ndarray  # body frame (m)
    axis: np.ndarray  # unit, body frame


@dataclass(frozen=True)
class _Wrap:
    geom_slot: int  # index into ArmScene.wrap_geoms
    geom_id: int
    sphere: bool
    radius: float
    site_before: int
    site_after: int


@dataclass(frozen=True)
class _TendonPath:
    """A spatial tendon as MuJoCo defines it: sites, and wrapping geoms between two sites."""

    tendon_id: int
    elements: tuple[int | _Wrap, ...]  # site ids and wraps, in path order

    @property
    def points(self) -> int:
        return sum(1 if isinstance(e, int) else ARC_SEGMENTS + 1 for e in self.elements)


@dataclass(frozen=True)
class SceneFrames:
    """Poses over F frames: bodies (F, B, 3) m and (F, B, 4) xyzw; tendon strips (F, P, 3) m."""

    body_translation: np.ndarray
    body_quaternion: np.ndarray
    strips: Mapping[str, np.ndarray]


class ArmScene:
    """MuJoCo kinematics of recorded postures on the sink's own ``MjData``.

    ``model`` is the run's compiled arm (locked joints are welds at their angle), so the
    postures are the recorded angles of its free joints (``self.joints``). Each tendon strip
    has a fixed number of points: its sites, and ``ARC_SEGMENTS + 1`` points per wrapping
    geom -- the tangent points and the arc between them on the surface when the path wraps
    (MuJoCo's geodesic: great circle on a sphere, helix on a cylinder), points on the
    straight segment between the neighbouring sites when it does not.
    """

    def __init__(self, model: mujoco.MjModel, muscles: Sequence[str]):
        self.model = model
        self.data = mujoco.MjData(model)
        m = model
        self.joints: tuple[str, ...] = tuple(
            j for j in ARM26_JOINTS if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) >= 0)
        self.qpos_adr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                                  for j in self.joints], dtype=int)
        self.bones: tuple[_Bone, ...] = tuple(
            self._bone(g) for g in range(m.ngeom) if m.geom_group[g] == 1 and int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_CAPSULE)
        )
        self.axes: tuple[_JointAxis, ...] = tuple(
            _JointAxis(m.joint(j).name, m.body(m.jnt_bodyid[j]).name, m.jnt_pos[j].copy(), m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j]))
            for j in range(m.njnt)
        )
        names = list(dict.fromkeys([b.body for b in self.bones] + [a.body for a in self.axes]))
        self.bodies: tuple[str, ...] = tuple(names)
        self.body_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in self.bodies], dtype=int)
        wrap_geoms: list[int] = []
        self.tendons: dict[str, _TendonPath] = {}
        for name in muscles:
            tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, name)
            if tid < 0:
                continue
            kinds = m.wrap_type[m.tendon_adr[tid]: m.tendon_adr[tid] + m.tendon_num[tid]]
            objs = m.wrap_objid[m.tendon_adr[tid]: m.tendon_adr[tid] + m.tendon_num[tid]]
            elements: list[int | _Wrap] = []
            for k, (kind, obj) in enumerate(zip(kinds.tolist(), objs.tolist())):
                if kind == int(mujoco.mjtWrap.mjWRAP_SITE):
                    elements.append(int(obj))
                elif kind in (int(mujoco.mjtWrap.mjWRAP_SPHERE), int(mujoco.mjtWrap.mjWRAP_CYLINDER)):
                    if int(obj) not in wrap_geoms:
                        wrap_geoms.append(int(obj))
                    elements.append(_Wrap(wrap_geoms.index(int(obj)), int(obj), kind == int(mujoco.mjtWrap.mjWRAP_SPHERE),
                                          float(m.geom_size[obj, 0]), int(objs[k - 1]), int(objs[k + 1])))
                else:
                    raise ValueError(f"tendon {name!r}: only sites and sphere/cylinder wraps can be drawn")
            self.tendons[name] = _TendonPath(tid, tuple(elements))
        self.wrap_geoms = np.array(wrap_geoms, dtype=int)

    def _bone(self, g: int) -> _Bone:
        m = self.model
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.geom_quat[g])
        half = float(m.geom_size[g, 1])
        end = m.geom_pos[g] - half * rot.reshape(3, 3)[:, 2]
        w, x, y, z = m.geom_quat[g]
        rgba = tuple(int(round(255 * c)) for c in m.geom_rgba[g])
        return _Bone(m.body(m.geom_bodyid[g]).name, m.geom(g).name, end, np.array([x, y, z, w]), 2.0 * half,
                     float(m.geom_size[g, 0]), rgba)  # type: ignore[arg-type]

    def body_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body translations (F, B, 3) and xyzw quaternions (F, B, 4) at postures ``q`` (F, J) rad,
        joints ordered as ``self.joints``."""
        raw = self._evaluate(q, tendons=False)
        return raw[0], raw[1][..., [1, 2, 3, 0]]

    def _evaluate(self, q: np.ndarray, tendons: bool) -> tuple[np.ndarray, ...]:
        """``scene_frames`` at postures ``q`` (F, J): body poses (wxyz), sites, wrap geoms' poses
        and the wrap points and their bookkeeping per frame."""
        m, d = self.model, self.data
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float64)
        nf, nb, ng = len(q), len(self.body_ids), len(self.wrap_geoms)
        nt = nf if tendons else 0
        out = (np.empty((nf, nb, 3)), np.empty((nf, nb, 4)), np.empty((nt, m.nsite, 3)), np.empty((nt, ng, 3)),
               np.empty((nt, ng, 9)), np.empty((nt, m.nwrap, 6)), np.empty((nt, m.nwrap, 2), dtype=np.int32),
               np.empty((nt, m.ntendon), dtype=np.int32), np.empty((nt, m.ntendon), dtype=np.int32))
        scene_frames(m._address, d._address, d.qpos, self.qpos_adr, q, d.xpos, d.xquat, d.site_xpos, d.geom_xpos,
                     d.geom_xmat, d.wrap_xpos, d.wrap_obj, d.ten_wrapadr, d.ten_wrapnum, self.body_ids,
                     self.wrap_geoms, tendons, *out)
        return out

    def frames(self, q: np.ndarray) -> SceneFrames:
        """Bodies and tendon paths at postures ``q`` (F, J) rad, joints ordered as ``self.joints``."""
        m = self.model
        pos, quat, sites, gpos, gmat, wxpos, wobj, wadr, wnum = self._evaluate(q, tendons=True)
        nf = len(pos)
        quat = quat[..., [1, 2, 3, 0]]
        gmat = gmat.reshape(nf, len(self.wrap_geoms), 3, 3)
        wxpos = wxpos.reshape(nf, 2 * m.nwrap, 3)
        wobj = wobj.reshape(nf, 2 * m.nwrap)
        strips = {}
        slots = np.arange(2 * m.nwrap)
        rows = np.arange(nf)
        straight = np.linspace(0.0, 1.0, ARC_SEGMENTS + 3)[1:-1]
        for name, path in self.tendons.items():
            parts = []
            t = path.tendon_id
            for e in path.elements:
                if isinstance(e, int):
                    parts.append(sites[:, e][:, None])
                    continue
                on_path = ((slots >= wadr[:, t, None]) & (slots < (wadr[:, t] + wnum[:, t])[:, None])
                           & (wobj == e.geom_id))
                wrapped = on_path.any(axis=1)
                first = on_path.argmax(axis=1)
                a, b = sites[:, e.site_before], sites[:, e.site_after]
                line = a[:, None] + straight[None, :, None] * (b - a)[:, None]
                if wrapped.any():
                    arc = _arc(wxpos[rows, first], wxpos[rows, np.minimum(first + 1, 2 * m.nwrap - 1)],
                               gpos[:, e.geom_slot], gmat[:, e.geom_slot], e.sphere, e.radius)
                    line = np.where(wrapped[:, None, None], arc, line)
                parts.append(line)
            strips[name] = np.concatenate(parts, axis=1)
        return SceneFrames(pos, quat, strips)


def _arc(p0: np.ndarray, p1: np.ndarray, center: np.ndarray, rot: np.ndarray, sphere: bool,
         radius: float) -> np.ndarray:
    """``ARC_SEGMENTS + 1`` points (F, ., 3) from tangent point p0 to p1 over a wrapping surface.

    Sphere: the great circle (MuJoCo wraps in the plane of the centre and both points);
    cylinder (axis = local z): the helix, angle and height linear in the arc parameter. Both
    take the shorter way round, which matches ``ten_length`` on Arm26 (chord error < 0.1 mm).
    """
    s = np.linspace(0.0, 1.0, ARC_SEGMENTS + 1)
    a = np.matmul((p0 - center)[:, None, :], rot)[:, 0]  # R^T (p - c), geom frame
    b = np.matmul((p1 - center)[:, None, :], rot)[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        if sphere:
            ua = a / np.linalg.norm(a, axis=1, keepdims=True)
            ub = b / np.linalg.norm(b, axis=1, keepdims=True)
            theta = np.arccos(np.clip(np.sum(ua * ub, axis=1), -1.0, 1.0))[:, None]
            sin_t = np.sin(theta)
            small = sin_t < 1e-9
            w0 = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / np.where(small, 1.0, sin_t))
            w1 = np.where(small, s, np.sin(s * theta) / np.where(small, 1.0, sin_t))
            local = radius * (w0[..., None] * ua[:, None] + w1[..., None] * ub[:, None])
        else:
            f0 = np.arctan2(a[:, 1], a[:, 0])
            df = (np.arctan2(b[:, 1], b[:, 0]) - f0 + math.pi) % (2.0 * math.pi) - math.pi
            phi = f0[:, None] + s * df[:, None]
            z = a[:, 2, None] + s * (b[:, 2] - a[:, 2])[:, None]
            local = np.stack([radius * np.cos(phi), radius * np.sin(phi), z], axis=-1)
    out = center[:, None] + np.matmul(local, np.swapaxes(rot, 1, 2))
    out[:, 0], out[:, -1] = p0, p1
    return out


def activation_colors(activation: np.ndarray) -> np.ndarray:
    """RGBA (N, 4) uint8 from activation in [0, 1]: blue (0), magenta (0.25), red-orange (1).

    The colour follows sqrt(activation), so the 0-0.3 activations of typical FES runs are
    told apart at a glance.
    """
    stops = np.array([[70.0, 90.0, 170.0], [200.0, 70.0, 160.0], [255.0, 60.0, 30.0]])
    a = np.sqrt(np.clip(np.nan_to_num(activation, nan=0.0), 0.0, 1.0)) * 2.0
    lo = np.minimum(a.astype(int), 1)
    w = (a - lo)[:, None]
    rgb = stops[lo] * (1.0 - w) + stops[lo + 1] * w
    return np.column_stack([rgb, np.full(len(a), 255.0)]).round().astype(np.uint8)


# ---------------------------------------------------------------------------------- sink
class _FrameRecord:
    """A finished run's DataFrame seen as a record (``record_result``)."""

    def __init__(self, df: pd.DataFrame):
        self._arrays = {c: df[c].to_numpy() for c in df.columns}
        self.rows_done = len(df)

    def columns(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        stop = self.rows_done if stop is None else min(stop, self.rows_done)
        return {c: a[start:stop] for c, a in self._arrays.items()}


def _durations(t: np.ndarray) -> np.ndarray:
    # rounded to the nanosecond: TimeColumn truncates float seconds (3e-3 s -> 2999999 ns)
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _viewer_executable() -> str | None:
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else None


class RerunSink(RunObserver):
    """A run observer that streams a run to Rerun (live modes) or records it (``save``).

    Pass it to ``run_protocol(..., observer=sink)``; or use :func:`record_result` on a
    finished run. The time series recorded are the columns of ``timeseries.parquet`` that
    match ``signals`` (default ``PANEL_SIGNALS``; locked joints' constant angles left out),
    at its rows. Live modes send what was recorded at least every ``flush_interval`` s of
    wall time (default ``FLUSH_INTERVAL_S``; ``save``: ``SAVE_INTERVAL_S``); the file is
    complete after ``finish`` (or ``close``).
    """

    def __init__(self, mode: RerunMode, fps: float = FPS, flush_interval: float | None = None,
                 signals: Sequence[str] = PANEL_SIGNALS):
        if mode.kind == "off":
            raise ValueError("RerunSink: mode 'off' records nothing; do not create a sink")
        if flush_interval is None:
            flush_interval = FLUSH_INTERVAL_S if mode.live else SAVE_INTERVAL_S
        if not (fps > 0 and flush_interval > 0):
            raise ValueError(f"RerunSink: fps and flush_interval must be positive, got {fps!r}, {flush_interval!r}")
        self.mode = mode
        self.fps = fps
        self.flush_interval = flush_interval
        self.signals = tuple(signals)
        self.rec: rr.RecordingStream | None = None
        self.protocol: Protocol | None = None  # set by start
        self.blueprint: rr.blueprint.Blueprint | None = None  # made at the first chunk
        self.closed = False
        self.prepared = False
        self._attached = False
        self._record: Any = None
        self.seen: set[str] = set()
        self.last_send = -math.inf

    # -- RunObserver -------------------------------------------------------------------------
    def start(self, protocol: Protocol, arm: Any, record: Any) -> None:
        self.protocol = protocol
        self.live_record = isinstance(record, LiveRecord)
        out = protocol.outputs
        self.decimation = out.decimation if self.live_record else 1
        self.patterns = out.signals if self.live_record else ("*",)
        self.row_dt = protocol.simulation.timestep * (1 if self.live_record else out.decimation)
        self.stride = max(1, int(round(1.0 / (self.fps * self.row_dt))))
        self.next_row = 0
        self.last_send = -math.inf
        self.groups: tuple[SeriesGroup, ...] | None = None
        self.prepare()
        assert self.rec is not None
        if self.mode.live:
            self.rec.connect_grpc(self.mode.url or DEFAULT_GRPC_URL)
        self.rec.send_recording_name(protocol.name)
        if isinstance(arm, CompiledArm):
            spec, model = arm.spec, arm.model
        else:
            from fes_bench.plant.build import arm_spec

            spec = arm_spec(protocol.model, protocol.model.initial_posture.radians())
            model = compile_model(spec)
        self.muscles = tuple(spec.muscle_properties)
        self.max_force = np.array([float(spec.muscle_properties[m]["max_isometric_force"]) for m in self.muscles])
        self.scene = ArmScene(model, self.muscles)
        self.free_joints = self.scene.joints
        self.band: TrailingBandPower | None = None
        self.band_joints: tuple[str, ...] = ()
        lo, hi = protocol.metrics.tremor_band_hz
        self.band_hz: tuple[float, float] = (float(lo), float(hi))
        self._log_static(protocol)

    def update(self, record: Any) -> None:
        if time.perf_counter() - self.last_send >= self.flush_interval:
            self._send(record)
            self.last_send = time.perf_counter()

    def finish(self, result: RunResult) -> None:
        if self.rec is None or self.protocol is None:
            return
        if self._record is not None:
            self._send(self._record)
        rec = self.rec
        for name, comp in result.companions.items():
            self._log_companion(name, comp)
        from fes_bench.run.results import json_safe

        text = "```json\n" + json.dumps(json_safe(result.metrics), indent=2) + "\n```\n"
        rec.log("run/metrics", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
        self.close()

    # -- public helpers ----------------------------------------------------------------------
    def prepare(self) -> None:
        """Live modes: make sure a viewer listens (``spawn`` starts one first).

        Called by ``start``; call it earlier to fail before a run starts.

        Raises:
            ValueError: ``connect`` and nothing listens at the address.
            RuntimeError: ``spawn`` and the viewer did not start (e.g. no display).
        """
        if self.prepared:
            return
        if self.rec is None:
            self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        if not self.mode.live:
            self.prepared = True
            return
        url = self.mode.url or DEFAULT_GRPC_URL
        if self.mode.kind == "spawn" and not viewer_listening(url):
            port = int(url.split("://", 1)[1].split("/", 1)[0].rpartition(":")[2])
            rr.spawn(port=port, connect=False, executable_path=_viewer_executable(), recording=self.rec)
            if not viewer_listening(url):
                raise RuntimeError("the Rerun viewer did not start (see its message above; no display?); "
                                   "record with --rerun save=RUN.rrd and open the file with `rerun RUN.rrd`")
        elif not viewer_listening(url):
            raise ValueError(f"rerun mode connect: no Rerun viewer listens at {url}; start one (`rerun`), "
                             "or use --rerun spawn or --rerun save=RUN.rrd")
        self.prepared = True

    def close(self) -> None:
        """Send what is buffered and close the sinks (the ``.rrd`` is complete afterwards)."""
        if self.rec is None or self.closed:
            return
        self.closed = True
        if self.protocol is None:  # never started: nothing to record
            self.rec.disconnect()
            return
        self._attach()  # a run that ended before its first chunk still gets its file/viewer
        if self.mode.live:
            try:
                self.rec.flush(timeout_sec=LIVE_FLUSH_TIMEOUT_S)
            except RuntimeError as exc:  # the SDK's message names the URL and how long it tried
                warnings.warn(f"Rerun sink: the viewer did not take the recording: {exc}", stacklevel=2)
        else:
            self.rec.flush()
        self.rec.disconnect()

    # -- internals ---------------------------------------------------------------------------
    def _log_companion(self, name: str, comp: RunResult) -> None:
        """A companion run (e.g. the no-FES twin): its joint angles and band power beside ours."""
        rec = self.rec
        assert rec is not None
        ts = comp.timeseries
        tc = rr.TimeColumn(TIMELINE, duration=_durations(ts["time"].to_numpy()))
        part = rr.escape_entity_path_part(name)
        joints = [j for j in self.free_joints if f"q.{j}" in ts]
        for j in joints:
            path = f"signals/joints/{rr.escape_entity_path_part(j)}/{part}"
            rec.log(path, rr.SeriesLines(names=[f"q ({name})"], colors=[COMPANION_COLOR]), static=True)
            rec.send_columns(path, [tc], rr.Scalars.columns(scalars=np.degrees(ts[f"q.{j}"].to_numpy())))
        t = ts["time"].to_numpy()
        if self.band is not None and joints and len(t) > 1 and 1.0 / (t[1] - t[0]) > 2.0 * self.band_hz[1]:
            band = TrailingBandPower(1.0 / float(t[1] - t[0]), len(joints), self.band_hz)
            power = band.push(np.degrees(np.column_stack([ts[f"q.{j}"].to_numpy() for j in joints])))
            rec.log(f"{BAND_POWER_PATH}/{part}", rr.SeriesLines(names=[f"{j} ({name})" for j in joints],
                                                                colors=[COMPANION_COLOR] * len(joints)), static=True)
            rec.send_columns(f"{BAND_POWER_PATH}/{part}", [tc], rr.Scalars.columns(scalars=power))

    def _log_static(self, protocol: Protocol) -> None:
        rec = self.rec
        assert rec is not None
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        scene = self.scene
        for prefix in ("world/arm", "world/reference"):
            ghost = prefix == "world/reference"
            for body in scene.bodies:
                bones = [b for b in scene.bones if b.body == body]
                if bones:
                    rec.log(f"{prefix}/{body}/bone", rr.Capsules3D(
                        lengths=[b.length for b in bones],
                        radii=[b.radius * (1.15 if ghost else 1.0) for b in bones],
                        translations=[b.translation for b in bones],
                        quaternions=[b.quaternion for b in bones],
                        colors=[GHOST_COLOR if ghost else b.rgba for b in bones],
                        fill_mode=(rr.components.FillMode.TransparentFillMajorWireframe if ghost
                                   else rr.components.FillMode.Solid),
                        labels=None if ghost else [b.body for b in bones],
                    ), static=True)
        for ax in scene.axes:
            rec.log(f"world/arm/{ax.body}/axis_{ax.joint}", rr.Arrows3D(
                origins=[ax.origin - 0.06 * ax.axis], vectors=[0.12 * ax.axis], colors=[(250, 200, 40)],
                radii=[0.003], labels=[ax.joint], show_labels=False), static=True)
        for m in scene.tendons:
            rec.log(f"world/arm/muscles/{m}", rr.LineStrips3D.from_fields(labels=[m], show_labels=True), static=True)
        rec.log("run/protocol", rr.TextDocument(dump_protocol(protocol)), static=True)

    def _camera(self, q0: np.ndarray) -> Camera:
        """An eye on the lateral (+Z) side of the right arm, a little in front and above, that
        frames the bones and muscle paths at the initial posture."""
        frames = self.scene.frames(q0[None])
        pts = [frames.body_translation[0]] + [s[0] for s in frames.strips.values()]
        for bone in self.scene.bones:
            b = self.scene.bodies.index(bone.body)
            rot = np.zeros(9)
            x, y, z, w = frames.body_quaternion[0, b]
            mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
            rot = rot.reshape(3, 3)
            x, y, z, w = bone.quaternion
            axis = np.zeros(9)
            mujoco.mju_quat2Mat(axis, np.array([w, x, y, z]))
            ends = np.array([bone.translation, bone.translation + bone.length * axis.reshape(3, 3)[:, 2]])
            pts.append(frames.body_translation[0, b] + ends @ rot.T)
        allpts = np.concatenate(pts)
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
        center = 0.5 * (lo + hi)
        size = float(np.max(hi - lo))
        eye = center + np.array([0.4, 0.25, 1.5]) * size
        return Camera(tuple(float(v) for v in eye), tuple(float(v) for v in center))  # type: ignore[arg-type]

    def _layout(self, cols: Mapping[str, np.ndarray]) -> None:
        """Entities from the first recorded columns; the blueprint; then attach the sinks."""
        self.seen = set(cols)
        self.groups = signal_layout(["time"] + self._recorded(cols), self.protocol.controller.name)
        rec = self.rec
        assert rec is not None
        for g in self.groups:
            rec.log(g.path, rr.SeriesLines(names=list(g.names), colors=list(g.colors)), static=True)
        self.band_joints = tuple(j for j in self.free_joints if f"q.{j}" in cols)
        extra: list[tuple[str, str]] = []
        rate = 1.0 / (self.row_dt * self.decimation)
        if self.band_joints and rate > 2.0 * self.band_hz[1]:
            self.band = TrailingBandPower(rate, len(self.band_joints), self.band_hz)
            rec.log(f"{BAND_POWER_PATH}/run", rr.SeriesLines(names=list(self.band_joints)), static=True)
            lo, hi = self.band_hz
            extra.append((BAND_POWER_PATH, f"tremor band power {lo:g}-{hi:g} Hz (deg^2)"))
        extra += [("run/metrics", "metrics"), ("run/protocol", "protocol")]
        self.has_3d = all(f"q.{j}" in cols for j in self.free_joints)
        if not self.has_3d:
            warnings.warn("Rerun sink: q.<joint> columns missing, no 3D arm", stacklevel=3)
        self.ref_joints = tuple(j for j in self.free_joints if f"reference.{j}" in cols)
        q0 = np.array([self.protocol.model.initial_posture.radians().get(j, 0.0) for j in self.free_joints])
        ctrl = tuple(j for j in self.protocol.controlled_joints if j in self.free_joints)
        shown = ctrl + tuple(j for j in self.free_joints if j not in ctrl)
        self.blueprint = default_blueprint(self.groups, shown, self._camera(q0), extra)
        self._attach()

    def _recorded(self, columns: Sequence[str]) -> list[str]:
        """The columns to record: kept by ``outputs.signals`` and ``signals``, locked joints left out."""
        locked = {f"{k}.{j}" for j in ARM26_JOINTS if j not in self.free_joints for k in ("q", "qdot")}
        return [c for c in columns if c != "time" and c not in locked
                and any(_match(c, p) for p in self.patterns) and any(_match(c, p) for p in self.signals)]

    def _late_columns(self, cols: Mapping[str, np.ndarray], record: Any, start: int) -> None:
        """Columns that appear after the first chunk (a controller internal first set later):
        entities of their own (not in the blueprint), their earlier rows sent now."""
        new = [c for c in cols if c not in self.seen]
        if not new:
            return
        self.seen.update(new)
        assert self.groups is not None and self.rec is not None
        taken = {g.path for g in self.groups}
        added = []
        for g in signal_layout(["time"] + self._recorded(new), self.protocol.controller.name):
            path, k = g.path, 1
            while path in taken:
                k += 1
                path = f"{g.path}_{k}"
            added.append(SeriesGroup(path, g.columns, g.names, g.scale, g.unit, g.colors))
            self.rec.log(path, rr.SeriesLines(names=list(g.names), colors=list(g.colors)), static=True)
        if added and start > 0:
            self._send_scalars(record.columns(0, start), 0, added)
        self.groups = self.groups + tuple(added)

    def _attach(self) -> None:
        """Save mode: open the file with the blueprint as its default (after the first chunk,
        when the columns are known). Live modes are connected in ``start`` and get the
        blueprint sent as the active one (connecting with data already buffered can block
        while no viewer answers)."""
        if self._attached or self.rec is None:
            return
        self._attached = True
        bp = self.blueprint
        if self.mode.kind == "save":
            assert self.mode.path is not None
            self.mode.path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(self.mode.path, default_blueprint=bp)
        elif bp is not None:
            self.rec.send_blueprint(bp, make_active=True, make_default=True)

    def _send(self, record: Any) -> None:
        self._record = record
        start, stop = self.next_row, record.rows_done
        if stop <= start or self.rec is None:
            return
        cols = record.columns(start, stop)
        self.next_row = stop
        if self.groups is None:
            self._layout(cols)
        else:
            self._late_columns(cols, record, start)
        assert self.groups is not None and self.rec is not None
        self._send_scalars(cols, start, self.groups, band=True)
        if self.has_3d:
            self._send_scene(cols, start, stop)
        if self.mode.live:
            self.rec.flush(timeout_sec=0.0)

    def _send_scalars(self, cols: Mapping[str, np.ndarray], start: int, groups: Sequence[SeriesGroup],
                      band: bool = False) -> None:
        """Rows ``start + i`` of ``cols`` that the time series keeps (``outputs.decimation``)."""
        rec = self.rec
        assert rec is not None
        rows = slice((-start) % self.decimation, None, self.decimation)
        t = cols["time"][rows]
        if not len(t):
            return
        tc = rr.TimeColumn(TIMELINE, duration=_durations(t))
        for g in groups:
            values = np.column_stack([cols[c][rows] for c in g.columns]).astype(float) * g.scale
            rec.send_columns(g.path, [tc], rr.Scalars.columns(scalars=values))
        if band and self.band is not None:
            angles = np.degrees(np.column_stack([cols[f"q.{j}"][rows] for j in self.band_joints]))
            rec.send_columns(f"{BAND_POWER_PATH}/run", [tc], rr.Scalars.columns(scalars=self.band.push(angles)))

    def _send_scene(self, cols: Mapping[str, np.ndarray], start: int, stop: int) -> None:
        rec = self.rec
        assert rec is not None
        first = (-start) % self.stride
        idx = np.arange(first, stop - start, self.stride)
        if len(idx) == 0:
            return
        n = len(idx)
        q = np.array([cols[f"q.{j}"][idx] for j in self.free_joints]).T.reshape(n, len(self.free_joints))
        frames = self.scene.frames(q)
        tc = rr.TimeColumn(TIMELINE, duration=_durations(cols["time"][idx]))
        for b, body in enumerate(self.scene.bodies):
            rec.send_columns(f"world/arm/{body}", [tc], rr.Transform3D.columns(
                translation=frames.body_translation[:, b], quaternion=frames.body_quaternion[:, b]))
        for k, m in enumerate(self.muscles):
            strips = frames.strips.get(m)
            if strips is None:
                continue
            act = cols.get(f"activation.{m}")
            force = cols.get(f"tendon_force.{m}")
            colors = activation_colors(act[idx] if act is not None else np.zeros(n))
            load = np.clip(np.nan_to_num(force[idx] / self.max_force[k]), 0.0, 1.5) if force is not None else np.zeros(n)
            radii = (TENDON_RADIUS_BASE + TENDON_RADIUS_PER_FMAX * load).astype(np.float32)
            rec.send_columns(f"world/arm/muscles/{m}", [tc], rr.LineStrips3D.columns(
                strips=strips, colors=colors, radii=radii))
        if self.ref_joints:
            qr = q.copy()
            for j in self.ref_joints:
                qr[:, self.free_joints.index(j)] = cols[f"reference.{j}"][idx]
            pos, quat = self.scene.body_poses(qr)
            for b, body in enumerate(self.scene.bodies):
                rec.send_columns(f"world/reference/{body}", [tc], rr.Transform3D.columns(
                    translation=pos[:, b], quaternion=quat[:, b]))


def _match(column: str, pattern: str) -> bool:
    return fnmatch.fnmatchcase(column, pattern)


# ---------------------------------------------------------------------------------- entry points
def viewer_listening(url: str, timeout: float = 1.0) -> bool:
    """Whether something accepts TCP connections at a gRPC ``url``'s host and port."""
    rest = url.split("://", 1)[1].split("/", 1)[0]
    host, _, port = rest.rpartition(":")
    default = 443 if url.startswith("rerun+https://") else 80
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port) if port else default), timeout):
            return True
    except OSError:
        return False


def make_sink(mode: str | RerunMode, folder: str | Path | None = None) -> RerunSink | None:
    """A sink for ``--rerun MODE`` (``None`` for ``off``), its viewer ready (``prepare``).

    Raises:
        ValueError: a bad mode, or ``connect`` with no viewer listening at the address.
        RuntimeError: ``spawn`` could not start a viewer.
    """
    m = parse_mode(mode, folder) if isinstance(mode, str) else mode
    if m.kind == "off":
        return None
    sink = RerunSink(m)
    sink.prepare()
    return sink


def record_result(result: RunResult, path_or_mode: str | Path, fps: float = FPS,
                  signals: Sequence[str] = PANEL_SIGNALS) -> Path | None:
    """Record a finished run the way a live run is recorded (studies: e.g. the worst k runs).

    ``path_or_mode`` is an ``.rrd`` path, or a mode (``spawn``, ``connect[=ADDRESS]``,
    ``save=RUN.rrd``). Reads ``result.timeseries`` as written (outputs already applied), so
    the 3D scene needs its ``q.<joint>`` columns. Returns the file written, if any.
    """
    if isinstance(path_or_mode, Path) or (str(path_or_mode).endswith(".rrd") and "=" not in str(path_or_mode)):
        mode = RerunMode("save", path=Path(path_or_mode))
    else:
        mode = parse_mode(str(path_or_mode))
    if mode.kind == "off":
        return None
    sink = RerunSink(mode, fps=fps, signals=signals)
    record = _FrameRecord(result.timeseries)
    sink.start(result.protocol, None, record)
    sink.update(record)
    sink.finish(result)
    return mode.path


def log_run_to_rerun(result: RunResult, mode: str, folder: str | Path | None = None) -> Path | None:
    """``record_result`` for a ``--rerun MODE`` string (``save`` = ``<folder>/run.rrd``)."""
    m = parse_mode(mode, folder)
    if m.kind == "off":
        return None
    return record_result(result, m.path if m.kind == "save" else mode)
