"""Rerun sink: a recorded ``.rrd`` read back with Rerun's own reader matches the run's files.

References: issue 7 (Rerun sink), bar 1 -- a short shipped protocol recorded through the CLI,
read back with ``rerun.chunk.RrdReader``: entity paths, rows per signal and values against
``timeseries.parquet``; tendon strips against MuJoCo's ``ten_length`` (the recorded
``mtu_length``); the default blueprint in the file. Band power against the closed form of a
sine through the band-pass's gain (``scipy.signal.sosfreqz``). Bad ``--rerun`` modes exit 2.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader
from scipy import signal

from arm_models.arm26 import ARM26_MUSCLES, compile_model, default_spec
from fes_bench.cli import main
from fes_bench.analysis.metrics import TrailingBandPower
from fes_bench.run.load import load_protocol
from fes_bench.run.runner import RunResult
from fes_bench.run.protocol_run import run_protocol
from fes_bench.sinks.rerun import (
    RerunMode,
    RerunSink,
    ArmScene,
    DEFAULT_GRPC_URL,
    parse_mode,
    record_result,
)

ROOT = Path(__file__).resolve().parents[3]
PID = ROOT / "protocols" / "pid_elbow_sine.yaml"
SHORT = ["--set", "simulation.duration=0.5"]
DEG = 180.0 / math.pi


def read_rrd(path: Path) -> dict[str, dict[str, np.ndarray | list]]:
    """Temporal rows of every entity: ``{path: {"time": ns int64, component: values}}``, by time."""
    batches: dict[str, list[pa.RecordBatch]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            batches.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    out: dict[str, dict[str, np.ndarray | list]] = {}
    for entity, parts in batches.items():
        table = pa.Table.from_batches([b.select([n for n in b.schema.names if n != "rerun.controls.RowId"])
                                       for b in parts])
        time = table.column("time").cast(pa.int64()).to_numpy()
        order = np.argsort(time, kind="stable")
        cols: dict[str, np.ndarray | list] = {"time": time[order]}
        for name in table.column_names:
            if name != "time":
                values = table.column(name).to_pylist()
                cols[name] = [values[i] for i in order]
        out[entity] = cols
    return out


def scalars(entity: dict) -> np.ndarray:
    return np.array(entity["Scalars:scalars"], dtype=float)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> tuple[Path, pd.DataFrame, dict]:
    out = tmp_path_factory.mktemp("pid")
    rrd = out / "pid.rrd"
    assert main(["run", str(PID), *SHORT, "--rerun", f"save={rrd}", "--out", str(out), "--quiet"]) == 0
    return rrd, pd.read_parquet(out / "timeseries.parquet"), read_rrd(rrd)


def test_recording_matches_timeseries(cli_run):
    rrd, df, data = cli_run
    n = len(df)
    assert n == 501  # 0.5 s at 1 kHz, both ends
    expected = {
        "/signals/joints/r_elbow_flex/angle", "/signals/joint_velocity",
        "/signals/excitation/total", "/signals/excitation/fes", "/signals/activation", "/signals/tendon_force",
        "/signals/command", "/signals/controller/integral", "/signals/controller/error",
        "/signals/tremor_band_power/run",
        "/world/arm/r_humerus", "/world/arm/r_ulna_radius_hand",
        "/world/reference/r_humerus", "/world/reference/r_ulna_radius_hand",
        *(f"/world/arm/muscles/{m}" for m in ARM26_MUSCLES),
    }
    assert set(data) == expected  # the panels' signals (PANEL_SIGNALS); the locked shoulder left out
    t_ns = np.rint(df["time"].to_numpy() * 1e9).astype(np.int64)
    for entity, cols in data.items():
        if entity.startswith("/signals/"):
            assert len(cols["time"]) == n, entity  # every row of the parquet, once
            np.testing.assert_array_equal(cols["time"], t_ns)

    # values: the recorded float64 columns, angles in degrees (one rounding of x * 180/pi)
    angle = scalars(data["/signals/joints/r_elbow_flex/angle"])
    assert angle.shape == (n, 3)  # q, reference, measured
    for k, prefix in enumerate(("q", "reference", "measured")):
        np.testing.assert_allclose(angle[:, k], df[f"{prefix}.r_elbow_flex"] * DEG, rtol=1e-15, atol=0)
    for entity, prefix in (("/signals/excitation/total", "excitation"), ("/signals/excitation/fes", "excitation_fes"),
                           ("/signals/tendon_force", "tendon_force"), ("/signals/activation", "activation")):
        np.testing.assert_array_equal(scalars(data[entity]), df[[f"{prefix}.{m}" for m in ARM26_MUSCLES]].to_numpy())
    np.testing.assert_array_equal(scalars(data["/signals/controller/integral"])[:, 0],
                                  df["controller.pid.integral.r_elbow_flex"])
    assert np.ptp(df["excitation.BRA"]) > 0.01  # the compared signals do move

    # 3D at ~60 Hz: every 17th physics step (1 kHz / 60 Hz rounded)
    frames = np.arange(0, n, 17)
    forearm = data["/world/arm/r_ulna_radius_hand"]
    np.testing.assert_array_equal(forearm["time"], t_ns[frames])
    for m in ARM26_MUSCLES:
        strips = data[f"/world/arm/muscles/{m}"]
        np.testing.assert_array_equal(strips["time"], t_ns[frames])
        length = np.array([np.linalg.norm(np.diff(np.array(row[0]), axis=0), axis=1).sum()
                           for row in strips["LineStrips3D:strips"]])
        # the drawn path is MuJoCo's tendon path: 0.2 mm covers the chords drawn along wrap
        # arcs (8 pieces, < 0.1 mm on Arm26) and float32 points (~1e-8 m)
        np.testing.assert_allclose(length, df[f"mtu_length.{m}"].to_numpy()[frames], rtol=0, atol=2e-4)
    # the ghost is posed at the reference: its forearm is turned from the arm's by |reference - q|
    ghost = np.array(data["/world/reference/r_ulna_radius_hand"]["Transform3D:quaternion"], dtype=float).reshape(-1, 4)
    arm = np.array(forearm["Transform3D:quaternion"], dtype=float).reshape(-1, 4)
    # vector part of ghost * conj(arm) (xyzw) is sin(angle / 2) times the turning axis
    rel = -ghost[:, 3:] * arm[:, :3] + arm[:, 3:] * ghost[:, :3] - np.cross(ghost[:, :3], arm[:, :3])
    turned = 2.0 * np.arcsin(np.linalg.norm(rel, axis=1))
    error = np.abs(df["reference.r_elbow_flex"] - df["q.r_elbow_flex"]).to_numpy()[frames]
    assert error.max() > 0.01
    np.testing.assert_allclose(turned, error, rtol=0, atol=1e-5)  # float32 quaternions in the file


def test_default_blueprint_is_in_the_file(cli_run):
    rrd = cli_run[0]
    reader = RrdReader(rrd)
    (bp,) = reader.blueprints()
    views = set()
    for chunk in reader.stream(store=bp).to_chunks():
        rb = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            views.add((rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0],
                       rb.column("ViewBlueprint:space_origin").to_pylist()[0][0]))
    assert ("3D", "/world") in views
    for origin in ("/signals/joints/r_elbow_flex", "/signals/excitation/total", "/signals/activation",
                   "/signals/tendon_force", "/signals/controller/integral", "/signals/tremor_band_power"):
        assert ("TimeSeries", origin) in views


def test_chunking_and_record_result_give_the_same_recording(cli_run, tmp_path):
    """Tiny flush intervals (many live chunks) and a finished run's DataFrame record the
    same rows and values as the CLI's recording."""
    _, df, data = cli_run
    proto = load_protocol(PID, ["simulation.duration=0.5"])
    sink = RerunSink(RerunMode("save", path=tmp_path / "live.rrd"), flush_interval=1e-9)
    sends = []
    send = sink._send
    sink._send = lambda record: (sends.append(record.rows_done), send(record))  # type: ignore[method-assign]
    result = run_protocol(proto, observer=sink)
    assert len(sends) > 100  # one send per controller period: chunk boundaries everywhere
    record_result(result, tmp_path / "after.rrd")
    for name in ("live.rrd", "after.rrd"):
        other = read_rrd(tmp_path / name)
        assert set(other) == set(data), name
        for entity in ("/signals/joints/r_elbow_flex/angle", "/signals/excitation/total",
                       "/signals/tremor_band_power/run"):
            np.testing.assert_array_equal(other[entity]["time"], data[entity]["time"])
            np.testing.assert_array_equal(scalars(other[entity]), scalars(data[entity]))
        np.testing.assert_array_equal(np.array(other["/world/arm/muscles/BRA"]["LineStrips3D:radii"]),
                                      np.array(data["/world/arm/muscles/BRA"]["LineStrips3D:radii"]))
    # every column on request: those outside the panels too, at every row
    record_result(result, tmp_path / "all.rrd", signals=("*",))
    everything = read_rrd(tmp_path / "all.rrd")
    assert set(everything) - set(data) == {
        "/signals/excitation/baseline", "/signals/excitation/requested", "/signals/excitation/clipped",
        "/signals/fiber_length", "/signals/mtu_length", "/signals/mtu_velocity"}
    np.testing.assert_array_equal(scalars(everything["/signals/fiber_length"]),
                                  df[[f"fiber_length.{m}" for m in ARM26_MUSCLES]].to_numpy())


def test_a_column_that_appears_later_is_recorded_in_full(cli_run, tmp_path):
    """A controller internal first set mid-run (e.g. ASMC's ``grg.iterations``) gets its own
    entity with every row, the earlier ones sent when it appears."""
    _, df, _ = cli_run
    df = df.assign(**{"controller.pid.late": np.arange(len(df), dtype=float)})

    class Growing:  # a record whose columns gain one after the first chunk
        rows_done = 100
        def columns(self, start=0, stop=None):
            stop = self.rows_done if stop is None else min(stop, self.rows_done)
            hidden = [] if self.rows_done > 100 else ["controller.pid.late"]
            return {c: df[c].to_numpy()[start:stop] for c in df.columns if c not in hidden}

    proto = load_protocol(PID, ["simulation.duration=0.5"])
    sink = RerunSink(RerunMode("save", path=tmp_path / "late.rrd"), flush_interval=1e-9)
    record = Growing()
    sink.start(proto, None, record)
    sink.update(record)
    record.rows_done = len(df)
    sink.update(record)
    sink.finish(RunResult(proto, df, {}, {}))
    late = read_rrd(tmp_path / "late.rrd")["/signals/controller/late"]
    np.testing.assert_array_equal(scalars(late)[:, 0], np.arange(len(df)))


def test_live_sends_at_least_every_flush_interval(monkeypatch):
    """Against a fake wall clock: a send whenever the interval has passed, never a longer gap."""
    import fes_bench.sinks.rerun as sink_module

    now = [0.0]
    monkeypatch.setattr(sink_module.time, "perf_counter", lambda: now[0])
    sink = RerunSink(RerunMode("connect", url=DEFAULT_GRPC_URL))
    assert sink.flush_interval <= 0.25
    sent: list[float] = []
    sink._send = lambda record: sent.append(now[0])  # type: ignore[method-assign]
    for _ in range(400):  # controller periods of 7 ms of wall time
        sink.update(None)
        now[0] += 0.007
    gaps = np.diff(sent)
    assert sent[0] == 0.0 and gaps.max() <= sink.flush_interval + 0.007 and gaps.min() >= sink.flush_interval


def test_tendon_paths_follow_mujoco_over_the_workspace():
    """Strip lengths equal ``ten_length`` with both joints free, wraps on and off."""
    model = compile_model(dataclasses.replace(default_spec(), locked_joints={}))
    scene = ArmScene(model, ARM26_MUSCLES)
    q = np.random.default_rng(0).uniform([-1.5, 0.0], [3.0, 2.6], (200, 2))
    frames = scene.frames(q)
    data = mujoco.MjData(model)
    wrapped = 0
    for f, qf in enumerate(q):
        data.qpos[:] = qf
        mujoco.mj_fwdPosition(model, data)
        for m, path in scene.tendons.items():
            length = np.linalg.norm(np.diff(frames.strips[m][f], axis=0), axis=1).sum()
            assert abs(length - data.ten_length[path.tendon_id]) < 2e-4  # chords along arcs, as above
            wrapped += int(data.ten_wrapnum[path.tendon_id] > sum(isinstance(e, int) for e in path.elements))
    assert wrapped > 100  # the wrapping branch was exercised


def test_scene_kernel_is_mujocos_python_api():
    """The compiled per-frame loop (``scene_frames``) gives exactly what the bindings give:
    body poses from ``mj_kinematics`` and wrap points from ``mj_tendon``, frame by frame."""
    model = compile_model(dataclasses.replace(default_spec(), locked_joints={}))
    scene = ArmScene(model, ARM26_MUSCLES)
    q = np.random.default_rng(1).uniform([-1.5, 0.0], [3.0, 2.6], (50, 2))
    pos, quat = scene.body_poses(q)
    raw = scene._evaluate(q, tendons=True)
    data = mujoco.MjData(model)
    for f, qf in enumerate(q):
        data.qpos[scene.qpos_adr] = qf
        mujoco.mj_kinematics(model, data)
        mujoco.mj_tendon(model, data)
        np.testing.assert_array_equal(pos[f], data.xpos[scene.body_ids])
        np.testing.assert_array_equal(quat[f], data.xquat[scene.body_ids][:, [1, 2, 3, 0]])
        np.testing.assert_array_equal(raw[2][f], data.site_xpos)
        np.testing.assert_array_equal(raw[5][f], data.wrap_xpos)
        np.testing.assert_array_equal(raw[7][f], data.ten_wrapadr)
        np.testing.assert_array_equal(raw[8][f], data.ten_wrapnum)


def test_band_power_of_a_sine():
    fs, amp = 1000.0, 2.0
    t = np.arange(0, 4.0, 1 / fs)
    x = np.column_stack([amp * np.sin(2 * np.pi * 5.0 * t) + 90.0, amp * np.sin(2 * np.pi * 0.5 * t)])
    whole = TrailingBandPower(fs, 2, (3.0, 12.0)).push(x)
    chunks = TrailingBandPower(fs, 2, (3.0, 12.0))
    pieces = np.concatenate([chunks.push(p) for p in np.array_split(x, 37)])
    np.testing.assert_allclose(pieces, whole, rtol=1e-12, atol=1e-12)  # state carried across chunks
    _, h = signal.sosfreqz(TrailingBandPower(fs, 1, (3.0, 12.0)).sos, worN=[5.0, 0.5], fs=fs)
    late = t >= 2.0  # window full and filter transient gone (poles decay in < 0.5 s)
    # 1 s windows hold whole 5 Hz cycles: mean of sin^2 is 1/2 up to the leftover transient
    np.testing.assert_allclose(whole[late, 0], amp**2 / 2 * abs(h[0]) ** 2, rtol=2e-3)
    assert whole[late, 1].max() < 0.02 * amp**2 / 2  # 0.5 Hz is outside the band
    assert abs(h[0]) ** 2 > 0.9


@pytest.mark.parametrize("mode, message", [
    ("bogus", "unknown mode"),
    ("spawn=1", "takes no value"),
    ("save=run.txt", "must end in .rrd"),
    ("connect=http://127.0.0.1:9876/proxy", "scheme"),
    ("connect=host:notaport", "expected PORT"),
])
def test_bad_modes_exit_2(mode, message, tmp_path, capsys):
    assert main(["run", str(PID), *SHORT, "--rerun", mode, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "fes-bench run" in err
    assert not (tmp_path / "timeseries.parquet").exists()  # refused before running


def test_parse_mode():
    assert parse_mode("off").kind == "off"
    assert parse_mode("save", "runs/x").path == Path("runs/x/run.rrd")
    assert parse_mode("save=a/b.rrd", "runs/x").path == Path("a/b.rrd")
    assert parse_mode("connect").url == DEFAULT_GRPC_URL
    assert parse_mode("connect=9000").url == "rerun+http://127.0.0.1:9000/proxy"
    assert parse_mode("connect=10.0.0.2:9000").url == "rerun+http://10.0.0.2:9000/proxy"
    assert parse_mode("connect=rerun+https://h:1/proxy").url == "rerun+https://h:1/proxy"
    with pytest.raises(ValueError, match="save needs a file"):
        parse_mode("save")


def test_the_stimulator_has_its_own_panels() -> None:
    """Issue 16: Rerun shows pulses and intensities per channel next to the muscles."""
    from fes_bench.sinks.blueprint import Camera, default_blueprint, signal_layout

    cols = ["time", "q.r_elbow_flex", "activation.BRA", "fes_activation.BRA", "fatigue.BRA",
            "stim.biceps.pulse", "stim.biceps.pulse_width_us", "stim.triceps.pulse", "stim.triceps.pulse_width_us"]
    groups = {g.path: g for g in signal_layout(cols, "pid")}
    assert groups["signals/stimulation/pulse_width_us"].names == ("biceps", "triceps")
    assert groups["signals/stimulation/pulse_width_us"].unit == "us"
    assert groups["signals/stimulation/pulse"].columns == ("stim.biceps.pulse", "stim.triceps.pulse")
    assert groups["signals/fes_activation"].names == ("BRA",)
    assert groups["signals/stimulation/fatigue"].names == ("BRA",)
    assert not any(p.startswith("signals/other/") for p in groups)  # nothing falls into "other"
    blueprint = default_blueprint(tuple(groups.values()), ["r_elbow_flex"], Camera((1.0, 1.0, 1.0), (0.0, 0.0, 0.0)))
    names: list[str] = []

    def walk(node) -> None:
        names.append(str(getattr(node, "name", "")))
        for child in getattr(node, "contents", None) or []:
            walk(child)

    walk(blueprint.root_container)
    assert {"stimulator", "pulse width (us)", "pulses", "force capacity left", "stimulated activation"} <= set(names), names


def test_whole_arm_recording_shows_both_joints_band_power_and_the_twins(tmp_path):
    """Issue 18: on the whole-arm protocol the band-power panel carries both free joints, for the
    run and for its no-FES twin, and each series is the trailing band power of that run's angle
    (``TrailingBandPower`` of the recorded columns)."""
    proto = load_protocol(ROOT / "protocols" / "tremor_postural_arm26.yaml", ["simulation.duration=1.5"])
    result = run_protocol(proto)
    record_result(result, tmp_path / "arm.rrd")
    data = read_rrd(tmp_path / "arm.rrd")
    joints = ("r_shoulder_elev", "r_elbow_flex")
    for name, run in (("run", result), ("no_fes", result.companions["no_fes"])):
        entity = data[f"/signals/tremor_band_power/{name}"]
        values = scalars(entity)
        assert values.shape == (len(run.timeseries), 2), name
        ts = run.timeseries
        fs = 1.0 / float(ts["time"].iloc[1] - ts["time"].iloc[0])
        expected = TrailingBandPower(fs, 2, proto.metrics.tremor_band_hz).push(
            np.degrees(np.column_stack([ts[f"q.{j}"].to_numpy() for j in joints])))
        np.testing.assert_allclose(values, expected, rtol=1e-6, atol=1e-12)
    # FES differs from no FES at the shoulder: the two runs' shoulder series are not the same
    assert not np.allclose(scalars(data["/signals/tremor_band_power/run"])[:, 0],
                           scalars(data["/signals/tremor_band_power/no_fes"])[:, 0])
