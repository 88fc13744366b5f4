"""Rerun sink overhead: the 10 s PID protocol (1 kHz physics) with and without recording.

Side by side in one process, after one warm-up of each (numba caches, Rerun's lazy imports),
alternating runs without and with a ``RerunSink`` that records everything the CLI records
(``save`` mode: every time-series column at 1 kHz, the 3D arm at ~60 Hz, band power). The
sink is attached the way ``fes-bench run --rerun save=...`` attaches it (as the run's
observer, chunks sent during the run, file finalised in ``finish``), so the wall time of
``run_protocol`` includes all of its work. Live modes send the same chunks; only the
transport differs (``--live`` also measures ``connect`` to a headless ``rerun --serve-grpc``).

Usage: ``python benchmarks/bench_rerun.py [--repeats 5] [--protocol P.yaml] [--live]``
Bar (issue 7): overhead <= 25 % of the wall time without logging.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
warnings.filterwarnings("ignore", message=".*DISPLAY environment variable.*")
warnings.filterwarnings("ignore", category=UserWarning, module="glfw")

ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--protocol", default=str(ROOT / "protocols" / "pid_elbow_sine.yaml"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--live", action="store_true", help="also stream to a headless `rerun --serve-grpc`")
    args = ap.parse_args()

    t0 = time.perf_counter()
    import rerun  # noqa: F401  (timed: the one-off import cost a CLI run pays)

    import_s = time.perf_counter() - t0
    from fes_bench.run.load import load_protocol
    from fes_bench.run.protocol_run import run_protocol
    from fes_bench.sinks.rerun import RerunMode, RerunSink

    proto = load_protocol(args.protocol, [])
    tmp = Path(tempfile.mkdtemp(prefix="bench_rerun_"))
    server = None
    modes = {"save": lambda i: RerunMode("save", path=tmp / f"run{i}.rrd")}
    if args.live:
        port = _free_port()
        exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        server = subprocess.Popen([exe, "--serve-grpc", "--port", str(port)], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True)  # its own group: the
        # `rerun` entry point is a Python wrapper around the viewer binary
        time.sleep(2.0)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        modes["connect"] = lambda i: RerunMode("connect", url=url)

    def timed(sink: RerunSink | None) -> tuple[float, float, float]:
        """(wall s, CPU s of the run's thread, CPU s of the whole process: Rerun encodes and
        writes on its own threads)."""
        t, c, m = time.perf_counter(), time.process_time(), time.thread_time()
        run_protocol(proto, observer=sink)
        return time.perf_counter() - t, time.thread_time() - m, time.process_time() - c

    try:
        timed(None)
        for make in modes.values():
            timed(RerunSink(make(-1)))
        base: list[tuple[float, float, float]] = []
        logged: dict[str, list[tuple[float, float, float]]] = {k: [] for k in modes}
        for i in range(args.repeats):
            base.append(timed(None))
            for k, make in modes.items():
                logged[k].append(timed(RerunSink(make(i))))
    finally:
        if server is not None:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=10)
    size = (tmp / "run0.rrd").stat().st_size
    shutil.rmtree(tmp, ignore_errors=True)

    def fmt(xs: list[float]) -> str:
        return f"median {statistics.median(xs):.3f} s (min {min(xs):.3f}, max {max(xs):.3f})"

    def med(rows: list[tuple[float, float, float]], i: int) -> float:
        return statistics.median(r[i] for r in rows)

    wall0 = [r[0] for r in base]
    b = statistics.median(wall0)
    print(f"protocol: {proto.name}, {proto.simulation.duration:g} s at {1 / proto.simulation.timestep:g} Hz, "
          f"{args.repeats} repeats, cpus {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")
    print(f"one-off `import rerun`: {import_s:.3f} s (not in the figures below)")
    print(f"without logging: wall {fmt(wall0)}; CPU run thread {med(base, 1):.3f} s, process {med(base, 2):.3f} s")
    ok = True
    for k, rows in logged.items():
        wall = [r[0] for r in rows]
        m = statistics.median(wall)
        ratio = (m - b) / b
        paired = statistics.median([(x - y) / y for x, y in zip(wall, wall0)])
        best = (min(wall) - min(wall0)) / min(wall0)
        thread = (med(rows, 1) - med(base, 1)) / med(base, 1)
        process = (med(rows, 2) - med(base, 2)) / b
        ok &= ratio <= 0.25
        print(f"with Rerun ({k}): wall {fmt(wall)}; CPU run thread {med(rows, 1):.3f} s, process {med(rows, 2):.3f} s")
        print(f"  wall overhead {m - b:+.3f} s = {100 * ratio:.1f} % of the unlogged wall time "
              f"(median of paired ratios {100 * paired:.1f} %, best against best {100 * best:.1f} %)")
        print(f"  run-thread CPU +{100 * thread:.1f} % (the wall overhead on idle cores); "
              f"whole-process extra CPU = {100 * process:.1f} % of the unlogged wall time")
    print(f".rrd size: {size / 1e6:.2f} MB")
    print("bar (<= 25 %):", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
