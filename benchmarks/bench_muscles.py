"""Time the muscle kernels the simulation engine calls, Thelen2003 and Millard2012 side by side.

Both models are built for the six Arm26 muscles as a protocol builds them
(``fes_bench.plant.build.muscle_model`` on the default Arm26 spec). A compiled driver loop then
replays what ``fes_bench.plant.engine`` does every 1 ms physics step, for each muscle:
``muscles.kernels.fiber_step`` then ``muscles.kernels.tendon_force`` at the end-of-step
activation and MTU length/velocity. The MTU lengths and activations follow 0.5 Hz
sinusoids like those of the validation protocol ``opensim_elbow_slow_millard`` (MTU length
1.05 +- 0.05 (lTs + l0), speeds up to 0.055 m/s; activations 0.05..0.45), starting from
static equilibrium. Each kernel is then timed alone on the recorded states (``evaluate`` and
``equilibrium`` too, for reference).

Figures are microseconds per call per muscle: the best of ``--repeat`` runs of the whole
trajectory, in CPU time of the benchmarking thread (so that other load on a shared machine
counts as little as it can)::

    python benchmarks/bench_muscles.py [--seconds 4] [--repeat 7]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numba
import numpy as np

from arm_models.arm26 import default_spec
from fes_bench.plant.build import muscle_model
from muscles import kernels as mk
from muscles.base import MuscleModel
from muscles.outputs import N_OUT

H = 1e-3  # s, the physics step of the validation protocols


@numba.njit(cache=False, nogil=True)
def _trajectory(kind: int, params: np.ndarray, a: np.ndarray, lmt: np.ndarray, vmt: np.ndarray,
                lf0: np.ndarray, h: float, lf: np.ndarray, force: np.ndarray) -> None:
    """The engine's per-step muscle update along a prescribed trajectory (rows: steps)."""
    x = lf0.copy()
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            x[i] = mk.fiber_step(kind, params[i], a[k, i], x[i], lmt[k, i], vmt[k, i], h)
            lf[k, i] = x[i]
            force[k, i] = mk.tendon_force(kind, params[i], a[k, i], x[i], lmt[k, i], vmt[k, i])


@numba.njit(cache=False, nogil=True)
def _fiber_steps(kind: int, params: np.ndarray, a: np.ndarray, lf_start: np.ndarray, lmt: np.ndarray,
                 vmt: np.ndarray, h: float, out: np.ndarray) -> None:
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            out[k, i] = mk.fiber_step(kind, params[i], a[k, i], lf_start[k, i], lmt[k, i], vmt[k, i], h)


@numba.njit(cache=False, nogil=True)
def _tendon_forces(kind: int, params: np.ndarray, a: np.ndarray, lf: np.ndarray, lmt: np.ndarray,
                   vmt: np.ndarray, out: np.ndarray) -> None:
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            out[k, i] = mk.tendon_force(kind, params[i], a[k, i], lf[k, i], lmt[k, i], vmt[k, i])


@numba.njit(cache=False, nogil=True)
def _evaluations(kind: int, params: np.ndarray, a: np.ndarray, lf: np.ndarray, lmt: np.ndarray,
                 vmt: np.ndarray, out: np.ndarray) -> None:
    row = np.empty(N_OUT)
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            mk.evaluate(kind, params[i], a[k, i], lf[k, i], lmt[k, i], vmt[k, i], row)
            out[k, i] = row[0]


@numba.njit(cache=False, nogil=True)
def _equilibria(kind: int, params: np.ndarray, a: np.ndarray, lmt: np.ndarray, out: np.ndarray) -> None:
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            out[k, i] = mk.equilibrium(kind, params[i], a[k, i], lmt[k, i], 0.0)


def prescribed_motion(model: MuscleModel, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Activations, MTU lengths (m) and speeds (m/s), shape (steps, muscles)."""
    t = np.arange(1, int(round(seconds / H)) + 1)[:, None] * H
    props = list(model)
    phase = np.arange(len(props))[None, :]
    rest = np.array([p.tendon_slack_length + p.optimal_fiber_length for p in props])[None, :]
    w = 2.0 * math.pi * 0.5  # rad/s: 0.5 Hz, the protocol's excitation frequency
    stretch = 0.05  # of lTs + l0: ~15 mm, ~0.05 m/s peak, as the elbow's sweep
    lmt = rest * (1.05 + stretch * np.sin(w * t + phase))
    vmt = rest * stretch * w * np.cos(w * t + phase)
    a = 0.25 + 0.2 * np.sin(w * t + 0.7 * phase)
    return a, lmt, vmt


def best_time(fn, *args, repeat: int) -> float:  # type: ignore[no-untyped-def]
    """Best CPU time (s) of this thread running ``fn(*args)`` over ``repeat`` runs, after a warm-up.

    CPU time rather than wall time: on a shared machine the wall clock also counts the
    time other processes hold the core.
    """
    fn(*args)
    times = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn(*args)
        times.append(time.thread_time() - t0)
    return min(times)


def bench(model: MuscleModel, seconds: float, repeat: int) -> dict[str, float]:
    """Microseconds per call per muscle of each kernel."""
    a, lmt, vmt = prescribed_motion(model, seconds)
    params = np.require(model.params, np.float64, ["C", "W"])
    lf0 = model.equilibrium(a[0], lmt[0], vmt[0]).fiber_length
    n = a.size
    lf = np.empty_like(a)
    force = np.empty_like(a)
    out = np.empty_like(a)
    kind = model.kind
    per = 1e6 / n
    figures = {"fiber_step + tendon_force": best_time(_trajectory, kind, params, a, lmt, vmt, lf0, H, lf, force,
                                                      repeat=repeat) * per}
    start = np.vstack([lf0[None, :], lf[:-1]])  # the state each step starts from
    figures["fiber_step"] = best_time(_fiber_steps, kind, params, a, start, lmt, vmt, H, out, repeat=repeat) * per
    figures["tendon_force"] = best_time(_tendon_forces, kind, params, a, lf, lmt, vmt, out, repeat=repeat) * per
    figures["evaluate"] = best_time(_evaluations, kind, params, a, lf, lmt, vmt, out, repeat=repeat) * per
    k = min(a.shape[0], 100)  # equilibrium solves are slower: the first 100 steps' states
    seconds = best_time(_equilibria, kind, params, a[:k], lmt[:k], out[:k], repeat=repeat)
    figures["equilibrium"] = seconds * 1e6 / a[:k].size
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds (default 4, as the protocol)")
    parser.add_argument("--repeat", type=int, default=7, help="timed runs per figure; the best is kept")
    args = parser.parse_args()
    spec = default_spec()
    models = {"thelen": muscle_model("thelen", spec), "millard": muscle_model("millard", spec)}
    results = {name: bench(model, args.seconds, args.repeat) for name, model in models.items()}
    n_muscles = models["millard"].n_muscles
    load = os.getloadavg()[0]
    print(f"muscle kernels, {n_muscles} Arm26 muscles, {args.seconds:g} s at {H * 1e3:g} ms "
          f"(best of {args.repeat}; 1-min load average {load:.2f} on {os.cpu_count()} cores)")
    print(f"{'us per call per muscle':<28}{'thelen':>10}{'millard':>10}{'millard/thelen':>16}")
    for key in results["thelen"]:
        t, m = results["thelen"][key], results["millard"][key]
        print(f"{key:<28}{t:>10.3f}{m:>10.3f}{m / t:>16.1f}")
    step = results["millard"]["fiber_step + tendon_force"] * n_muscles
    print(f"millard muscle update per physics step ({n_muscles} muscles): {step:.2f} us "
          f"(muscles alone would run {H * 1e6 / step:.0f}x real time)")


if __name__ == "__main__":
    main()
