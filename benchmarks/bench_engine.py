"""Engine speed: single validation runs and a batch of 64 perturbed instances (engine issue, bar 4).

Prints, side by side in one run:

* each validation protocol (``protocols/validation/*.yaml``, the settings that pass the OpenSim
  accuracy bar) as a single run on one thread: real-time factor of the simulation loop
  (simulated s / wall s; model compile, muscle equilibrium and kernel loading excluded, as
  OpenSim's own figure excludes model building), best of ``--repeats``;
* 64 perturbed instances (+-30% max isometric force per muscle, +-20% forearm mass) of the
  Thelen validation case stepped together in batch mode on every core: aggregate simulated
  seconds per wall second;
* OpenSim on the same case, when ``import opensim`` works here or ``--opensim-python`` names an
  interpreter that has it (e.g. ``/work/osim-venv/bin/python``): its Manager wall time
  (Runge-Kutta-Merson, accuracy 1e-6, model building excluded) and the speed ratio.

Run: ``python benchmarks/bench_engine.py [--repeats 5] [--opensim-python PATH]``. The machine is
noisy: the load average is printed; compare figures taken in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _timing import best_run_info  # noqa: E402  (benchmarks/, next to this script)
os.environ.setdefault("MUJOCO_GL", "egl")

_OPENSIM_SNIPPET = r"""
import json, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from forward import CASES, build, integrate
model_path = Path(sys.argv[2])
out = {}
for kind in ("thelen", "millard"):
    walls = []
    for _ in range(int(sys.argv[3])):
        model, state = build(kind, model_path, CASES["elbow_slow"])
        _, wall, _ = integrate(model, state, CASES["elbow_slow"].duration_s, 1e-6, None, record=False)
        walls.append(wall)
    out[kind] = {"wall_s": min(walls), "simulated_s": CASES["elbow_slow"].duration_s}
print(json.dumps(out))
"""


def single_runs(repeats: int) -> dict[str, dict[str, float]]:
    from fes_bench.run.load import load_protocol

    out = {}
    for path in sorted((ROOT / "protocols" / "validation").glob("*.yaml")):
        proto = load_protocol(path)
        best = best_run_info(proto, repeats)
        out[path.stem] = {"simulated_s": best["simulated_time_s"], "wall_s": best["simulation_wall_time_s"],
                          "setup_s": best["setup_time_s"], "rtf": best["real_time_factor"],
                          "timestep_s": proto.simulation.timestep}
    return out


def batch_run(instances: int, repeats: int) -> dict[str, float]:
    import numba

    from arm_models.arm26 import compile_arm
    from fes_bench.run.load import load_protocol
    from fes_bench.plant.engine import BatchEngine
    from fes_bench.plant.build import arm_spec, muscle_model
    from muscles import Thelen2003Muscle

    proto = load_protocol(ROOT / "protocols" / "validation" / "opensim_elbow_slow_thelen.yaml")
    base = arm_spec(proto.model, proto.model.initial_posture.radians())
    rng = np.random.default_rng(0)
    arms, props = [], []
    f0 = {m: p["max_isometric_force"] for m, p in base.muscle_properties.items()}
    mass = base.bodies["r_ulna_radius_hand"].mass
    for _ in range(instances):
        spec = base.with_overrides(
            muscles={m: {"max_isometric_force": f * rng.uniform(0.7, 1.3)} for m, f in f0.items()},
            bodies={"r_ulna_radius_hand": {"mass": mass * rng.uniform(0.8, 1.2)}})
        arms.append(compile_arm(spec, timestep=proto.simulation.timestep))
        props.append(list(muscle_model("thelen", spec)))
    engine = BatchEngine(arms, Thelen2003Muscle(props))
    h = proto.simulation.timestep
    t = np.arange(proto.simulation.steps + 1) * h
    names = arms[0].muscle_names
    exc = proto.controller.params["excitations"]
    from fes_bench.protocol.schema import Problems, convert
    from fes_bench.protocol.signals import SignalNode

    u = np.zeros((t.size, len(names)))
    for i, m in enumerate(names):
        sig = convert(exc[m], SignalNode, m, Problems())
        u[:, i] = sig.evaluate(t)[0]
    q0 = proto.model.initial_posture.radians()
    walls = []
    for _ in range(repeats + 1):
        engine.reset({"r_elbow_flex": q0["r_elbow_flex"]}, None, u[0])
        start = time.perf_counter()
        engine.run(u, record_every=10)
        walls.append(time.perf_counter() - start)
    wall = min(walls[1:])
    return {"instances": instances, "threads": numba.get_num_threads(), "simulated_s_each": float(t[-1]),
            "wall_s": wall, "aggregate_sim_s_per_s": instances * float(t[-1]) / wall}


def opensim_times(python: str | None, repeats: int) -> dict[str, dict[str, float]] | None:
    tools = ROOT / "tools" / "opensim_reference"
    model = ROOT / "arm_models" / "data" / "arm26.osim"
    try:
        import opensim  # noqa: F401

        python = sys.executable
    except ImportError:
        if python is None:
            return None
    res = subprocess.run([python, "-c", _OPENSIM_SNIPPET, str(tools), str(model), str(repeats)],
                         capture_output=True, text=True, timeout=1800)
    if res.returncode != 0:
        print(f"(OpenSim timing failed: {res.stderr.strip().splitlines()[-1] if res.stderr else res.returncode})")
        return None
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--instances", type=int, default=64)
    ap.add_argument("--opensim-python", help="a Python interpreter with the opensim package")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    singles = single_runs(args.repeats)
    print("\nsingle runs (one thread, best of %d):" % args.repeats)
    for name, r in singles.items():
        print(f"  {name:32s} {r['simulated_s']:.1f} s simulated in {r['wall_s'] * 1e3:7.1f} ms  "
              f"-> {r['rtf']:7.1f}x real time  (h = {r['timestep_s'] * 1e3:g} ms, setup {r['setup_s']:.2f} s)   "
              f"bar >= 100x: {'PASS' if r['rtf'] >= 100 else 'FAIL'}")
    batch = batch_run(args.instances, max(1, args.repeats // 2))
    print(f"\nbatch: {batch['instances']} perturbed instances x {batch['simulated_s_each']:.1f} s on "
          f"{batch['threads']} threads in {batch['wall_s']:.2f} s -> {batch['aggregate_sim_s_per_s']:.0f} simulated s "
          f"per wall s   bar >= 200: {'PASS' if batch['aggregate_sim_s_per_s'] >= 200 else 'FAIL'}")
    osim = opensim_times(args.opensim_python, 3)
    if osim:
        print("\nOpenSim 4.6 (Manager, RK-Merson, accuracy 1e-6, same case, one thread):")
        for kind, r in osim.items():
            ours = singles.get(f"opensim_elbow_slow_{kind}")
            rtf = r["simulated_s"] / r["wall_s"]
            ratio = f"   fes-bench is {ours['rtf'] / rtf:.0f}x faster" if ours else ""
            print(f"  {kind:8s} {r['wall_s']:.2f} s -> {rtf:.2f}x real time{ratio}")
    else:
        print("\nOpenSim not importable here (pass --opensim-python to time it); its measured speed on this "
              "machine is in tests/data/opensim_extra/opensim_speed.json")
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
