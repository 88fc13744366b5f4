"""Wall time of ``protocols/study_predictor_elbow.yaml`` (200 runs of 5 s) and executor parity.

Runs ``fes-bench study`` as a user would (a fresh process, the local executor on all cores),
reports the wall time of the whole command and of its phases, then runs the same study on a
Dask ``LocalCluster`` and checks that both ``runs.parquet`` tables hold the same rows (every
column but the wall time and worker name). The machine's load average is printed before and
after: the figure means something only on an idle machine.

    python benchmarks/bench_study.py [--study S.yaml] [--out DIR] [--skip-dask] [--set K=V ...]

Bar (issue 8): <= 20 s wall on a 2-core machine for the local executor.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BAR_S = 20.0


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run_cli(study: Path, out: Path, executor: str, sets: list[str]) -> float:
    cmd = [sys.executable, "-m", "fes_bench.cli", "study", str(study), "--out", str(out), "--executor", executor]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    print(proc.stdout.rstrip())
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=ROOT / "protocols" / "study_predictor_elbow.yaml")
    ap.add_argument("--out", type=Path, default=None, help="keep the outputs here (default: a temporary folder)")
    ap.add_argument("--skip-dask", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="K=V")
    args = ap.parse_args()

    import pandas as pd

    from fes_bench.studies_exec import VOLATILE_COLUMNS

    root = args.out or Path(tempfile.mkdtemp(prefix="bench_study_"))
    for sub in ("local", "dask"):
        shutil.rmtree(root / sub, ignore_errors=True)
    print(f"cores: {os.cpu_count()}, load average before: {load()}")
    wall = run_cli(args.study, root / "local", "local", args.set)
    table = pd.read_parquet(root / "local" / "runs.parquet")
    busy = table["wall_time_s"].sum()
    print(f"local: {len(table)} runs in {wall:.1f} s wall (command start to exit); "
          f"{busy:.1f} s of runs inside the workers ({busy / len(table):.3f} s per run), "
          f"bar {BAR_S:g} s: {'met' if wall <= BAR_S else 'NOT met'}; load average after: {load()}")
    if not args.skip_dask:
        wall_dask = run_cli(args.study, root / "dask", "dask", args.set)
        other = pd.read_parquet(root / "dask" / "runs.parquet")

        def rows(t: pd.DataFrame) -> pd.DataFrame:
            return t.drop(columns=list(VOLATILE_COLUMNS)).sort_values("run_id").reset_index(drop=True)

        pd.testing.assert_frame_equal(rows(table), rows(other))
        print(f"dask LocalCluster: {len(other)} runs in {wall_dask:.1f} s wall; runs.parquet identical to the "
              f"local executor's ({rows(table).shape[1]} columns compared, {', '.join(VOLATILE_COLUMNS)} excluded)")
    if args.out is None:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
