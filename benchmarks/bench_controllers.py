"""Closed-loop speed of the controllers on the elbow (issue 5, bar 7), and the 300 s figures of bar 3.

Prints, in one run:

* closed-loop elbow runs (``pid_elbow_sine``, ``predictor_elbow_sine`` and its ``tuned`` variant,
  the predictor at 1, 2 and 10 implicit sub-steps), 20 s each on one thread: real-time factor of
  the simulation loop (simulated s / wall s; model compile, muscle equilibrium and kernel
  loading excluded), best of ``--repeats``, against the bar (>= 50x);
* where the time goes, per 1 ms step: the engine alone (open loop, same plant) and the rest of
  the compiled loop (the predictor's kernel); one ``compute`` call from Python for comparison,
  and the ratio of the compiled loop to the runner's Python loop (``compute`` every period);
* with ``--long``: ``predictor_elbow_fast`` over its 300 s (section 5.9 and ``tuned``): mean and
  std of |y_m - y| (the dissertation's 1.81 / 2.48 deg) and of |r - y|, and whether every
  sample is finite.

Run: ``python benchmarks/bench_controllers.py [--repeats 5] [--long]``. The machine is shared:
the load average is printed before and after; take figures when it is low.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _timing import best_run_info  # noqa: E402  (benchmarks/, next to this script)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

CASES: tuple[tuple[str, str, str | None, tuple[str, ...]], ...] = (
    ("pid", "pid_elbow_sine", None, ()),
    ("predictor (section 5.9)", "predictor_elbow_sine", None, ()),
    (PYTHON_LOOP := "predictor (section 5.9), Python loop", "predictor_elbow_sine", None, ()),
    ("predictor tuned", "predictor_elbow_sine", "tuned", ()),
    ("predictor tuned, 2 sub-steps", "predictor_elbow_sine", "tuned", ("controller.params.substeps=2",)),
    ("predictor tuned, 1 sub-step", "predictor_elbow_sine", "tuned", ("controller.params.substeps=1",)),
)
DURATION = 20.0
BAR_RTF = 50.0


def closed_loop(repeats: int) -> dict[str, dict[str, float]]:
    from fes_bench.run.load import load_protocol
    from fes_bench.controllers.predictor import _PredictorBase

    out = {}
    compiled_step = _PredictorBase.compiled_step
    for label, name, variant, sets in CASES:
        proto = load_protocol(ROOT / "protocols" / f"{name}.yaml", [f"simulation.duration={DURATION}", *sets], variant)
        if label == PYTHON_LOOP:  # the runner's Python loop: compute() every period (the ratio to the compiled loop)
            _PredictorBase.compiled_step = lambda self: None  # type: ignore[method-assign]
        wall = best_run_info(proto, repeats)["simulation_wall_time_s"]
        _PredictorBase.compiled_step = compiled_step  # type: ignore[method-assign]
        out[label] = {"wall_s": wall, "rtf": DURATION / wall, "us_per_step": wall / DURATION * 1e3}
    return out


def engine_alone(repeats: int) -> float:
    """Wall time per physics step (s) of the plant of ``predictor_elbow_sine`` run open loop."""
    from fes_bench.run.load import load_protocol
    from fes_bench.plant.build import build_engine

    proto = load_protocol(ROOT / "protocols" / "predictor_elbow_sine.yaml", [f"simulation.duration={DURATION}"])
    engine, _ = build_engine(proto)
    n = proto.simulation.steps
    t = np.arange(n + 1) * proto.simulation.timestep
    u = np.zeros((n + 1, len(engine.muscle_names)))
    bra = engine.muscle_names.index("BRA")
    u[:, bra] = 0.3 + 0.2 * np.sin(t)
    best = np.inf
    for _ in range(repeats + 1):
        engine.reset({"r_elbow_flex": np.radians(90.0)}, None, u[0])
        start = time.perf_counter()
        engine.run(u)
        best = min(best, time.perf_counter() - start)
    return best / n


def predictor_call(variant: str | None, calls: int = 20000) -> tuple[float, float]:
    """Wall time (s) of one ``compute`` and one ``internal_values`` call, fed a smooth y."""
    from fes_bench.run.load import load_protocol
    from fes_bench.controllers import Observation, ReferenceSample
    from fes_bench.plant.build import build_engine
    from fes_bench.run.runner import make_controller

    proto = load_protocol(ROOT / "protocols" / "predictor_elbow_sine.yaml", [], variant)
    engine, _ = build_engine(proto)
    ctrl = make_controller(proto, engine)
    ref = ReferenceSample(np.array([1.57]), np.zeros(1), np.zeros(1))
    ctrl.reset(Observation(0.0, np.array([1.57]), np.zeros(1)), ref)
    u = np.zeros(1)
    obs = [Observation(k * 1e-3, np.array([1.57 + 0.01 * np.sin(k * 1e-3)]), u) for k in range(1, calls + 1)]
    start = time.perf_counter()
    for o in obs:
        ctrl.compute(o, ref)
    compute = (time.perf_counter() - start) / calls
    start = time.perf_counter()
    for _ in range(calls):
        ctrl.internal_values()
    internals = (time.perf_counter() - start) / calls
    return compute, internals


def long_runs() -> None:
    from fes_bench.run.load import load_protocol
    from fes_bench.run.protocol_run import run_protocol

    print("\npredictor_elbow_fast, 300 s (dissertation: mean |y_m - y| 1.81 deg, std 2.48 deg):")
    for variant in (None, "tuned"):
        res = run_protocol(load_protocol(ROOT / "protocols" / "predictor_elbow_fast.yaml", [], variant))
        df = res.timeseries
        y = np.degrees(df["q.r_elbow_flex"].to_numpy())
        e_m = np.abs(np.degrees(df["reference_model.r_elbow_flex"].to_numpy()) - y)
        late = df["time"].to_numpy() >= 1.0
        e_r = np.abs(np.degrees(df["reference.r_elbow_flex"].to_numpy()) - y)[late]
        sat = res.metrics["controller.predictor"]["saturated_fraction"]["r_elbow_flex"]
        finite = bool(np.isfinite(df.select_dtypes("number").to_numpy()).all())
        print(f"  {variant or 'section 5.9':12s} |y_m - y| mean {e_m.mean():.3f} std {e_m.std():.3f} deg   "
              f"|r - y| (t >= 1 s) mean {e_r.mean():.3f} std {e_r.std():.3f} RMS {np.sqrt(np.mean(e_r ** 2)):.3f} deg   "
              f"saturated {100 * sat:.1f} %   finite to the end: {finite}   "
              f"({res.info['real_time_factor']:.0f}x real time)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--long", action="store_true", help="also the 300 s fast-reference runs (bar 3)")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    runs = closed_loop(args.repeats)
    print(f"\nclosed-loop elbow, {DURATION:.0f} s simulated, 1 kHz control, one thread, best of {args.repeats}:")
    for label, r in runs.items():
        print(f"  {label:32s} {r['wall_s'] * 1e3:7.1f} ms -> {r['rtf']:6.1f}x real time ({r['us_per_step']:5.1f} us/step)"
              f"   bar >= {BAR_RTF:.0f}x: {'PASS' if r['rtf'] >= BAR_RTF else 'FAIL'}")
    step = engine_alone(args.repeats)
    print("\nper 1 ms step:")
    print(f"  engine alone (open loop)        {step * 1e6:5.1f} us")
    for label, variant in (("section 5.9", None), ("tuned", "tuned")):
        compute, internals = predictor_call(variant)
        total = runs["predictor (section 5.9)" if variant is None else "predictor tuned"]["us_per_step"]
        print(f"  predictor {label:12s} compiled loop {total:5.1f} us: engine {step * 1e6:4.1f} us, predictor "
              f"kernel and loop {total - step * 1e6:4.1f} us (one compute() from Python: {compute * 1e6:4.1f} us, "
              f"internal_values {internals * 1e6:4.1f} us)")
    py, comp = runs[PYTHON_LOOP]["rtf"], runs["predictor (section 5.9)"]["rtf"]
    print(f"  compiled loop / Python loop (section 5.9): {comp / py:.2f}x faster")
    if args.long:
        long_runs()
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
