"""Runs end to end: outputs written, resolved protocol reproduces the run bit for bit,
every shipped protocol validates and runs (shortened), the PID baseline tracks.

References: the protocol-system issue, bars 1, 3 and 4; output contract in docs/outputs.md.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fes_bench.cli import main
from fes_bench.run.load import load_protocol
from fes_bench.run.results import write_run
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = sorted(p for p in (ROOT / "protocols").rglob("*.yaml") if not p.name.startswith("study_"))


def test_resolved_protocol_reproduces_the_run(tmp_path):
    src = ROOT / "protocols" / "pid_elbow_sine.yaml"
    sets = ["simulation.duration=1.0", "sensors.noise_std=0.2", "simulation.seed=7"]
    assert main(["run", str(src), "--out", str(tmp_path / "a"), "--quiet"] + [f"--set={s}" for s in sets]) == 0
    assert main(["run", str(tmp_path / "a" / "protocol.resolved.yaml"), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    a = pd.read_parquet(tmp_path / "a" / "timeseries.parquet")
    b = pd.read_parquet(tmp_path / "b" / "timeseries.parquet")
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    # noise really was on (the seed matters): measured differs from the true angle
    assert np.abs(a["measured.r_elbow_flex"] - a["q.r_elbow_flex"]).max() > 0
    for name in ("metrics.json", "run.json", "protocol.resolved.yaml"):
        assert (tmp_path / "a" / name).exists()
    info = json.loads((tmp_path / "a" / "run.json").read_text())
    assert info["seed"] == 7 and info["real_time_factor"] > 0 and "mujoco" in info["versions"]


def test_metrics_contract(tmp_path):
    p = load_protocol(ROOT / "protocols" / "pid_elbow_sine.yaml", ["simulation.duration=2.0"])
    res = run_protocol(p)
    m = res.metrics
    j = m["r_elbow_flex"]
    for block in ("all", "settled"):
        assert set(j[block]) == {"rms_error_deg", "mean_abs_error_deg", "std_abs_error_deg", "max_abs_error_deg",
                                 "overshoot_deg"}
    assert "settling_time_s" in j
    assert set(m["effort"]["BRA"]) == {"mean_excitation", "peak_excitation", "saturated_fraction"}
    assert "r_elbow_flex" in m["smoothness"]


def test_pid_baseline_tracks_the_sine():
    """Bar 4: the PID baseline on 25 sin(t) + 90 deg; an honest figure, loosely bounded here."""
    p = load_protocol(ROOT / "protocols" / "pid_elbow_sine.yaml")
    res = run_protocol(p)
    settled = res.metrics["r_elbow_flex"]["settled"]
    print("PID settled RMS error (deg):", settled["rms_error_deg"], "max:", settled["max_abs_error_deg"])
    assert settled["rms_error_deg"] < 2.0
    for m in ("BRA", "TRIlat", "TRImed"):
        assert 0.0 <= res.timeseries[f"excitation.{m}"].min() and res.timeseries[f"excitation.{m}"].max() <= 1.0


@pytest.mark.parametrize("path", PROTOCOLS, ids=[str(p.relative_to(ROOT)) for p in PROTOCOLS])
def test_shipped_protocol_runs(path, tmp_path):
    """Bar 1: every shipped protocol validates and runs, shortened to about 1 s."""
    assert main(["validate", str(path)]) == 0
    proto = load_protocol(path, ["simulation.duration=1.0"])
    res = run_protocol(proto)
    folder = write_run(res, tmp_path / path.stem)
    df = pd.read_parquet(folder / "timeseries.parquet")
    assert df["time"].iloc[-1] == pytest.approx(1.0)
    assert np.isfinite(df.select_dtypes("number").to_numpy()).all()


def test_list_shows_registries_and_protocols(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for needle in ("thelen", "millard", "open_loop", "pid", "sine", "tanh", "pid_elbow_sine.yaml", "stimulation models",
                   "ding2007", "veltink1992", "tremor_canceller", "tremor_postural_elbow_stim.yaml"):
        assert needle in out


def test_compare_and_plot(tmp_path, capsys):
    proto = ROOT / "protocols" / "validation" / "opensim_elbow_slow_thelen.yaml"
    assert main(["run", str(proto), "--out", str(tmp_path / "r"), "--quiet", "--set", "simulation.duration=1"]) == 0
    ref = ROOT / "tests" / "data" / "forward_elbow_slow_thelen_opensim.csv"
    assert main(["compare", str(tmp_path / "r"), str(ref), "--plot", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr().out
    assert "q.r_elbow_flex" in out and "tendon_force.BRA" in out
    assert (tmp_path / "c.png").stat().st_size > 10000
    assert main(["plot", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "joints.png").exists() and (tmp_path / "r" / "forces.png").exists()


@pytest.mark.parametrize("name, variant, sets", [
    ("predictor_elbow_sine", None, ["simulation.duration=1.5"]),
    ("predictor_elbow_sine", "tuned", ["simulation.duration=1.5", "model.muscle_model=millard"]),
    ("predictor_elbow_sine", None, ["simulation.duration=1.5", "controller.rate_hz=500.0"]),
    ("predictor_arm26_mimo", None, ["simulation.duration=1.5"]),
])
def test_compiled_loop_is_the_python_loop(monkeypatch, name, variant, sets):
    """The runner's compiled loop (controllers with a ``compiled_step``) takes exactly the steps
    of its Python loop: identical time series and metrics, bit for bit (reference: the Python
    loop of the same runner, the controller's ``compute`` every period)."""
    from fes_bench.controllers.predictor import _PredictorBase

    protocol = load_protocol(ROOT / "protocols" / f"{name}.yaml", sets, variant)
    compiled = run_protocol(protocol)
    monkeypatch.setattr(_PredictorBase, "compiled_step", lambda self: None)
    python = run_protocol(protocol)
    pd.testing.assert_frame_equal(compiled.timeseries, python.timeseries, check_exact=True)
    assert compiled.metrics == python.metrics


def test_compiled_loop_in_chunks_for_observers_and_progress():
    """With a live observer or a progress callback the compiled loop runs in chunks: the rows an
    observer is told about only grow, every row it is told about is final (as recorded at the
    end), and the run is the one without observers, bit for bit."""
    from fes_bench.run.runner import RunObserver

    protocol = load_protocol(ROOT / "protocols" / "predictor_elbow_sine.yaml", ["simulation.duration=1.0"])
    plain = run_protocol(protocol)

    class Watcher(RunObserver):
        def __init__(self) -> None:
            self.done: list[int] = []
            self.seen: list[np.ndarray] = []

        def update(self, record) -> None:
            self.done.append(record.rows_done)
            self.seen.append(record.columns(0, record.rows_done)["q.r_elbow_flex"].copy())

    watcher, fractions = Watcher(), []
    watched = run_protocol(protocol, progress=fractions.append, observer=watcher)
    pd.testing.assert_frame_equal(watched.timeseries, plain.timeseries, check_exact=True)
    steps = protocol.simulation.steps
    assert watcher.done == sorted(watcher.done) and watcher.done[-1] == steps + 1
    assert len(watcher.done) >= 10  # chunks, not one call for the whole run
    final = plain.timeseries["q.r_elbow_flex"].to_numpy()
    for seen in watcher.seen:
        np.testing.assert_array_equal(seen, final[: len(seen)])
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
