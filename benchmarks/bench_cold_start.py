"""Cold and warm start of README.md's main job, side by side for one or more source trees.

For each tree, ``--repeats`` times: clone it into a temporary folder (so no numba cache lives
next to its sources and no ``.pyc`` of its own exists), point every cache folder at an empty
temporary one (``XDG_CACHE_HOME``, ``FES_BENCH_CACHE_DIR``: the user's own caches are never
touched), and time the main job's command (``fes-bench run protocols/tremor_postural_elbow.yaml``,
from the clone, with the clone first on ``sys.path``) from process start to exit: the first run
is the cold start, then ``--warm`` more runs in the same clone and cache are warm. A cold start
"on a fresh clone with a used cache" is also measured (``--shared-cache``): a second clone at
another path, run against the cache the first clone filled -- what a user sees after a re-clone
or a reinstall on a machine that ran the job before.

Then, per tree, the imports of a warm run: the wall time of the imports (``python -X importtime``,
sum over top-level imports; the flag itself adds some overhead) and the five heaviest.

    python benchmarks/bench_cold_start.py                       # this checkout
    python benchmarks/bench_cold_start.py --trees /work/baseline . --repeats 3

A tree is a checkout of this repository, or ``PATH@REV`` for a revision of it (cloned at that
revision); the dependencies are this interpreter's. Reported per tree: best and median of the
wall times (s), the set-up/compile and loop times from the job's own summary line, and the load
average (``/proc/loadavg``) before each repeat. Trees alternate repeat by repeat, so a change in
the machine's load hits them alike.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROTOCOL = "protocols/tremor_postural_elbow.yaml"

# The console script's body (pyproject.toml: fes-bench = fes_bench.cli:console_main), with the
# clone importable first: exactly what `fes-bench run ...` does from an installed clone.
RUN = ("import sys; sys.path.insert(0, {root!r}); import fes_bench; "
       "assert fes_bench.__file__.startswith({root!r}), fes_bench.__file__; "
       "from fes_bench.cli import console_main; sys.argv = ['fes-bench', 'run', {protocol!r}]; console_main()")

SUMMARY = re.compile(r"\(loop ([0-9.e+-]+) s\); set-up and compile ([0-9.e+-]+) s")


def loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def clone(tree: str, dest: Path) -> None:
    path, _, rev = tree.partition("@")
    rev = rev or subprocess.run(["git", "-C", path, "rev-parse", "HEAD"], check=True, capture_output=True,
                                text=True).stdout.strip()
    subprocess.run(["git", "clone", "--quiet", "--no-checkout", path, str(dest)], check=True)
    subprocess.run(["git", "-C", str(dest), "checkout", "--quiet", rev], check=True)


def environment(cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "FES_BENCH_"))}
    env.pop("PYTHONPATH", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a fresh clone writes its .pyc on the first run, as a user's does
    env.update(XDG_CACHE_HOME=str(cache), FES_BENCH_CACHE_DIR=str(cache / "fes-bench"), MUJOCO_GL="egl")
    return env


def run_job(root: Path, cache: Path, extra: list[str] | None = None) -> tuple[float, str]:
    """Wall time (s) of the main job from ``root``, and its stdout."""
    shutil.rmtree(root / "runs", ignore_errors=True)  # the job refuses a folder holding an earlier run
    code = RUN.format(root=str(root), protocol=PROTOCOL)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *(extra or []), "-c", code], cwd=root, env=environment(cache),
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"the main job failed in {root} (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    return wall, proc.stdout + "\n" + proc.stderr


def parts(output: str) -> str:
    m = SUMMARY.search(output)
    return f"set-up+compile {float(m.group(2)):5.2f} s, loop {float(m.group(1)):5.2f} s" if m else "no summary line"


def imports(root: Path, cache: Path) -> tuple[float, list[tuple[float, str]]]:
    """Wall time of a warm run's imports (sum of top-level ``-X importtime`` entries, s) and the
    heaviest top-level imports."""
    _, out = run_job(root, cache, ["-X", "importtime"])
    top: list[tuple[float, str]] = []
    for line in out.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\s*)(\S+)", line)
        if m and not m.group(2):
            top.append((int(m.group(1)) / 1e6, m.group(3)))
    return sum(t for t, _ in top), sorted(top, reverse=True)[:5]


def stats(xs: list[float]) -> str:
    return f"best {min(xs):6.2f} s, median {statistics.median(xs):6.2f} s" if xs else "n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trees", nargs="+", default=[str(ROOT)], help="checkouts (PATH or PATH@REV) to compare")
    ap.add_argument("--repeats", type=int, default=3, help="cold starts per tree (a fresh clone and cache each)")
    ap.add_argument("--warm", type=int, default=2, help="warm runs after each cold start")
    ap.add_argument("--shared-cache", action="store_true",
                    help="also time a second fresh clone against the first clone's cache")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folders")
    args = ap.parse_args()

    base = Path(tempfile.mkdtemp(prefix="bench_cold_start_"))
    res: dict[str, dict[str, list]] = {t: {"cold": [], "warm": [], "reclone": [], "load": []} for t in args.trees}
    print(f"python {sys.version.split()[0]} ({sys.executable}); load average {loadavg()}")
    try:
        for rep in range(args.repeats):
            for i, tree in enumerate(args.trees):
                work = base / f"t{i}r{rep}"
                root, cache = work / "clone", work / "cache"
                clone(tree, root)
                cache.mkdir(parents=True)
                load = loadavg()
                res[tree]["load"].append(load)
                wall, out = run_job(root, cache)
                res[tree]["cold"].append(wall)
                print(f"[{tree}] repeat {rep + 1}: cold {wall:6.2f} s ({parts(out)}); load {load}", flush=True)
                for _ in range(args.warm):
                    wall, out = run_job(root, cache)
                    res[tree]["warm"].append(wall)
                    print(f"[{tree}]           warm {wall:6.2f} s ({parts(out)}); load {loadavg()}", flush=True)
                if args.shared_cache:
                    other = work / "second-clone"
                    clone(tree, other)
                    wall, out = run_job(other, cache)
                    res[tree]["reclone"].append(wall)
                    print(f"[{tree}]           fresh clone, used cache {wall:6.2f} s ({parts(out)}); "
                          f"load {loadavg()}", flush=True)
                    if not args.keep:
                        shutil.rmtree(other, ignore_errors=True)
                if rep == args.repeats - 1:
                    total, heavy = imports(root, cache)
                    res[tree]["imports"] = [total, heavy]
                if not args.keep:
                    shutil.rmtree(work, ignore_errors=True)
        print(f"\nsummary (wall time of `fes-bench run {PROTOCOL}`, process start to exit); "
              f"load average now {loadavg()}")
        for tree in args.trees:
            r = res[tree]
            print(f"  {tree}")
            print(f"    cold start (fresh clone, empty caches): {stats(r['cold'])}  [n={len(r['cold'])}]")
            if r["reclone"]:
                print(f"    fresh clone, cache used before:         {stats(r['reclone'])}  [n={len(r['reclone'])}]")
            print(f"    warm:                                   {stats(r['warm'])}  [n={len(r['warm'])}]")
            if "imports" in r:
                total, heavy = r["imports"]
                print(f"    imports of a warm run (-X importtime):  {total:6.2f} s; heaviest: "
                      + ", ".join(f"{n} {t:.2f}" for t, n in heavy))
            print(f"    load averages at the cold starts: {'; '.join(r['load'])}")
    finally:
        if args.keep:
            print(f"kept {base}")
        else:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
