"""The stimulated tremor protocol against the same protocol without its stimulator (issue 16, bar 5).

For each controller variant of ``protocols/tremor_postural_elbow_stim.yaml``, in one run and
alternating (the machine is noisy), the simulation loop's real-time factor with the stimulator
and with ``stimulation: null`` (everything else equal), best and median of ``--repeats`` after a
warm-up. The ratio is stimulated / unstimulated: the bar is >= 0.8. The no-FES twin is not run
(it has no stimulator in either case).

    python benchmarks/bench_stimulation.py --repeats 3 --duration 10
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fes_bench.run.load import load_protocol  # noqa: E402
from fes_bench.run.protocol_run import run_protocol  # noqa: E402

PROTOCOL = ROOT / "protocols" / "tremor_postural_elbow_stim.yaml"


def rtf(protocol) -> float:
    return float(run_protocol(protocol, twin=False).info["real_time_factor"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--variants", default="default,pid,predictor",
                    help="comma-separated variants ('default' = the protocol's own controller)")
    args = ap.parse_args()
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}  ({args.duration:g} s runs, "
          f"{args.repeats} repeats)")
    print(f"{'variant':12s} {'stimulated x RT':>22s} {'unstimulated x RT':>22s} {'ratio (best)':>13s}")
    for variant in args.variants.split(","):
        v = None if variant == "default" else variant
        sets = [f"simulation.duration={args.duration}"]
        stim = load_protocol(PROTOCOL, sets, v)
        plain = load_protocol(PROTOCOL, sets + ["stimulation=null"], v)
        rtf(stim), rtf(plain)  # warm-up: kernels loaded or compiled
        a, b = [], []
        for _ in range(args.repeats):
            a.append(rtf(stim))
            b.append(rtf(plain))
        print(f"{variant:12s} {max(a):10.1f} (med {statistics.median(a):6.1f}) {max(b):10.1f} "
              f"(med {statistics.median(b):6.1f}) {max(a) / max(b):13.2f}")


if __name__ == "__main__":
    main()
