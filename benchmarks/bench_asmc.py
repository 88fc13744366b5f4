"""Speed of the chapter-2 chain in closed loop on the MuJoCo Arm26 (ASMC issue, bar 6: >= 20x real time).

For each protocol below, on one thread (numba and BLAS pinned to one), best of ``--repeats``
runs after a warm-up run (compile and kernel loading excluded, as ``RunResult.info`` does):

* ``rtf``: simulated seconds per wall second of the runner's loop (``real_time_factor``);
* ``us_per_step``: wall time of the loop per 1 ms physics step;
* ``controller_us``: mean wall time of one ``controller.compute`` (timed in a separate pass
  with a wrapper, so it does not slow the timed runs), and the rest of the step (engine,
  runner, recording) as ``other_us``.

Run: ``python benchmarks/bench_asmc.py [--repeats 3] [--only NAME]``. The machine is shared:
the load average before and after is printed; compare figures taken when it is below ~1.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _timing import best_run_info  # noqa: E402  (benchmarks/, next to this script)

#: (label, protocol file, variant)
CASES = (
    ("asmc_arm26_reachable", "asmc_arm26_tracking", "reachable"),
    ("asmc_arm26_chapter2", "asmc_arm26_tracking", None),
    ("asmc_arm26_tight_reachable", "asmc_arm26_tracking_tight", "reachable"),
    ("asmc_arm26_millard_force_feedback", "asmc_arm26_millard", "force_feedback"),
    ("asmc_elbow_locked_shoulder", "predictor_vs_asmc_elbow", None),
    ("asmc_two_link_torque", "asmc_two_link_torque", None),
    ("cmc_arm26_reachable", "asmc_arm26_tracking", "cmc"),
)


def controller_cost(proto) -> float:
    """Mean wall time (us) of ``controller.compute`` over one run of ``proto``."""
    from fes_bench.run import runner

    spent: list[int] = []
    original = runner.make_controller

    def timed(protocol, engine):
        controller = original(protocol, engine)
        compute = controller.compute

        def wrapped(obs, ref):
            t0 = time.perf_counter_ns()
            out = compute(obs, ref)
            spent.append(time.perf_counter_ns() - t0)
            return out

        controller.compute = wrapped
        return controller

    runner.make_controller = timed
    try:
        runner.run_protocol(proto)
    finally:
        runner.make_controller = original
    return sum(spent) / len(spent) / 1e3


def measure(name: str, variant: str | None, repeats: int) -> dict[str, float]:
    from fes_bench.run.load import load_protocol

    proto = load_protocol(ROOT / "protocols" / f"{name}.yaml", variant=variant)
    best = best_run_info(proto, repeats)
    steps = best["physics_steps"]
    per_step = best["simulation_wall_time_s"] / steps * 1e6
    ctrl = controller_cost(proto)
    every = int(round(1.0 / proto.controller.rate_hz / proto.simulation.timestep))
    return {
        "rtf": round(best["real_time_factor"], 1),
        "us_per_step": round(per_step, 1),
        "controller_us": round(ctrl, 1),
        "other_us": round(per_step - ctrl / every, 1),
        "simulated_s": best["simulated_time_s"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", default=None, help="run only the case with this label")
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f}", flush=True)
    results = {}
    for label, name, variant in CASES:
        if args.only and label != args.only:
            continue
        results[label] = measure(name, variant, args.repeats)
        r = results[label]
        print(f"{label:36s} {r['rtf']:6.1f}x real time  {r['us_per_step']:6.1f} us/step  "
              f"controller {r['controller_us']:6.1f} us  rest {r['other_us']:5.1f} us", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
