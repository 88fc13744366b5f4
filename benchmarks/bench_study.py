"""Wall time of ``protocols/study_predictor_elbow.yaml`` (200 runs of 5 s) and executor parity.

Runs ``fes-bench study`` as a user would (a fresh process, the local executor on all cores),
reports the wall time of the whole command, the CPU time it used (from ``getrusage``: the
command and the processes it waited for, which excludes workers forked by the fork server; on
a shared machine the wall time also counts the other users' load, the CPU time does not) and
the runs' own CPU time, then runs the same study on a Dask
``LocalCluster`` and checks that both ``runs.parquet`` tables hold the same rows (every
column but the timing and worker columns). The load average is printed before and after: the
wall figure means something only on an idle machine.

    python benchmarks/bench_study.py [--study S.yaml] [--out DIR] [--skip-dask] [--set K=V ...]

Bar (issue 8): <= 20 s wall on a 2-core machine for the local executor.
"""

from __future__ import annotations

import argparse
import os
import resource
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


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(study: Path, out: Path, executor: str, sets: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the command and every process it waited for)."""
    cmd = [sys.executable, "-m", "fes_bench.cli", "study", str(study), "--out", str(out), "--executor", executor]
    for s in sets:
        cmd += ["--set", s]
    t0, c0 = time.perf_counter(), children_cpu()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall, cpu = time.perf_counter() - t0, children_cpu() - c0
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    print(proc.stdout.rstrip())
    return wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=ROOT / "protocols" / "study_predictor_elbow.yaml")
    ap.add_argument("--out", type=Path, default=None, help="keep the outputs here (default: a temporary folder)")
    ap.add_argument("--skip-dask", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="K=V")
    args = ap.parse_args()

    import pandas as pd

    from fes_bench.studies.execute import VOLATILE_COLUMNS

    root = args.out or Path(tempfile.mkdtemp(prefix="bench_study_"))
    for sub in ("local", "dask"):
        shutil.rmtree(root / sub, ignore_errors=True)
    print(f"cores: {os.cpu_count()}, load average before: {load()}")
    wall, cpu = run_cli(args.study, root / "local", "local", args.set)
    table = pd.read_parquet(root / "local" / "runs.parquet")
    runs_cpu, runs_wall = table["cpu_time_s"].sum(), table["wall_time_s"].sum()
    cores = os.cpu_count() or 1
    print(f"local: {len(table)} runs in {wall:.1f} s wall (command start to exit), bar {BAR_S:g} s: "
          f"{'met' if wall <= BAR_S else 'NOT met'}; load average after: {load()}")
    # The workers fork from the executor's fork server, not from the command: getrusage sees the
    # command (and a spawned pool's workers) but not fork-server workers; their runs are in the table.
    print(f"  CPU: {cpu:.1f} s for the command and the processes it waited for; the runs themselves "
          f"{runs_cpu:.1f} s CPU ({runs_cpu / len(table):.3f} s per run; {runs_wall / len(table):.3f} s wall per "
          f"run; >= {runs_cpu / cores:.1f} s wall on {cores} idle cores)")
    for name, group in table.groupby(table.filter(like="muscle_model").iloc[:, 0] if
                                     table.filter(like="muscle_model").shape[1] else table["controller"]):
        print(f"  {name}: {len(group)} runs, {group['cpu_time_s'].mean():.3f} s CPU per run")
    if not args.skip_dask:
        wall_dask, _ = run_cli(args.study, root / "dask", "dask", args.set)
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
