"""Real-time factor of every shipped protocol, side by side for one or more source trees.

For each protocol (its default controller; ``--variants`` for every variant too) and each tree,
a fresh process imports that tree's code, runs the protocol once to load (and, on a cold cache,
compile) its kernels, then ``--repeats`` more times, and reports the best and the median
``real_time_factor`` of ``run.json`` (simulated s per wall s of the simulation loop). Trees
alternate protocol by protocol, so a change in the machine's load hits them alike; the load average is
printed before and after. The last column is the ratio of the last tree to the first.

    python benchmarks/bench_protocols.py --trees /path/to/old/checkout . --repeats 3

A tree is a checkout of this repository (its ``protocols/`` are the ones run); the dependencies
are this interpreter's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, os, sys, warnings
sys.path.insert(0, sys.argv[1])
os.environ.setdefault("MUJOCO_GL", "egl")
warnings.filterwarnings("ignore")
try:
    from fes_bench import load_protocol, run_protocol
    load_protocol.__name__
except (ImportError, AttributeError):
    from fes_bench.config import load_protocol
    from fes_bench.runner import run_protocol
path, variant, repeats = sys.argv[2], (sys.argv[3] or None), int(sys.argv[4])
p = load_protocol(path, [], variant)
run_protocol(p)  # kernels loaded (compiled on a cold cache)
print(json.dumps([run_protocol(p).info["real_time_factor"] for _ in range(repeats)]))
"""


def cases(variants: bool) -> list[tuple[str, str | None]]:
    out = []
    for f in sorted((ROOT / "protocols").rglob("*.yaml")):
        tree = yaml.safe_load(f.read_text())
        if not isinstance(tree, dict) or ("base" in tree and "perturb" in tree):
            continue
        rel = str(f.relative_to(ROOT))
        out.append((rel, None))
        if variants:
            out += [(rel, v) for v in sorted(tree.get("variants") or {})]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trees", nargs="+", default=[str(ROOT)], help="source trees to compare (first = reference)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", action="store_true", help="every variant too")
    ap.add_argument("--only", nargs="*", default=[], help="substrings of protocol paths")
    args = ap.parse_args()
    trees = [str(Path(t).resolve()) for t in args.trees]
    print(f"load average before: {os.getloadavg()}")
    width = max(len(f"{p}#{v or 'default'}") for p, v in cases(args.variants))
    head = "".join(f"{Path(t).name[:18]:>22}" for t in trees)
    print(f"{'protocol':<{width}}{head}{'ratio':>8}   (best / median real-time factor)")
    for rel, variant in cases(args.variants):
        if args.only and not any(o in rel for o in args.only):
            continue
        cells, best = [], []
        for tree in trees:
            path = str(Path(tree) / rel)
            if not Path(path).exists():
                cells.append(f"{'-':>22}")
                best.append(float("nan"))
                continue
            out = subprocess.run([sys.executable, "-c", CHILD, tree, path, variant or "", str(args.repeats)],
                                 capture_output=True, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
            if out.returncode != 0:
                cells.append(f"{'error':>22}")
                best.append(float("nan"))
                print(out.stderr.strip().splitlines()[-1], file=sys.stderr)
                continue
            rtf = json.loads(out.stdout.strip().splitlines()[-1])
            best.append(max(rtf))
            cells.append(f"{max(rtf):>12.1f} / {statistics.median(rtf):<7.1f}")
        ratio = best[-1] / best[0] if len(best) > 1 and best[0] == best[0] and best[0] > 0 else float("nan")
        print(f"{rel + '#' + (variant or 'default'):<{width}}{''.join(cells)}{ratio:>8.2f}", flush=True)
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
