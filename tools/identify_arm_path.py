"""Identify the ``arm_canceller``'s secondary path G(w) on a protocol (``docs/arm_canceller.md``).

The path runs from the canceller's joint-torque command (through the static distribution to the
muscles, the patient's activation and posture loop, the arm and the sensor) to the measured
angles, coupling included. For each frequency ``f`` and each controlled joint ``j`` the protocol
runs with its tremor removed and the canceller's own posture hold on but its cancelling phasors
frozen at zero; a probe torque ``a sin(2 pi f (t + dt))`` is added on joint ``j`` from
``--probe-start`` s (the phase one sample ahead, as the canceller's command is), its amplitude
raised over ``--ramp`` s (raised cosine: a step onset rings the arm's lightly damped ~3 Hz mode,
which a short fit then mistakes for the path). The measured angles are fitted, after
``--settle`` s more, over whole periods of the last ``--fit`` s by least squares on
``[sin, cos, 1, t]``; ``G_ij`` is the fitted phasor of angle ``i`` over the probe's phasor, its phase
unwrapped along frequency (a lag is negative). Prints the table as YAML, ready for the
controller's ``path_frequency_hz``, ``path_gain`` and ``path_phase_deg``:

    python tools/identify_arm_path.py protocols/tremor_postural_arm26.yaml --variant arm_canceller
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import yaml

import fes_bench
from fes_bench.controllers import CONTROLLERS
from fes_bench.controllers.arm_canceller import ArmCanceller
from fes_bench.run.load import protocol_from_tree

FREQUENCIES = (3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0)


class _Probe(ArmCanceller):
    """``arm_canceller`` whose cancelling phasors never adapt, plus a sinusoidal probe torque."""

    name = "arm_canceller_probe"
    # joint, amplitude (N m), frequency (Hz), start (s), ramp (s)
    probe: tuple[int, float, float, float, float] = (0, 0.0, 1.0, 0.0, 1.0)

    def extra_torque(self, t: float) -> np.ndarray | None:
        joint, amplitude, frequency, start, ramp = self.probe
        out = np.zeros(len(self.context.joints))
        if t >= start:
            gain = 0.5 - 0.5 * math.cos(math.pi * min((t - start) / ramp, 1.0))
            out[joint] = gain * amplitude * math.sin(2.0 * math.pi * frequency * (t + self.context.sample_time))
        return out


def _tree(path: Path, variant: str | None) -> dict:
    tree = yaml.safe_load(path.read_text())
    variants = tree.pop("variants", {}) or {}
    if variant:
        for key, value in variants[variant].items():
            tree[key] = value
    if tree["controller"]["name"] != "arm_canceller":
        raise SystemExit(f"{path}: the controller (variant {variant}) is {tree['controller']['name']!r}, "
                         "not arm_canceller")
    tree.pop("tremor", None)
    params = dict(tree["controller"].get("params", {}))
    params["adaptation_time"] = 1.0e12  # the cancelling phasors stay at zero
    tree["controller"] = dict(tree["controller"], name=_Probe.name, params=params)
    return tree


def identify(path: Path, *, variant: str | None, amplitude: tuple[float, ...], probe_start: float, ramp: float, settle: float,
             fit: float, frequencies: tuple[float, ...]) -> tuple[list[str], np.ndarray]:
    """``(joints, G (F, J, J) complex)``: ``G[f, i, j]`` from the torque on joint j to angle i (rad/N m)."""
    tree = _tree(path, variant)
    duration = probe_start + ramp + settle + fit
    tree["simulation"] = dict(tree["simulation"], duration=duration)
    protocol = protocol_from_tree(tree, str(path), path.parent)
    joints = list(protocol.controlled_joints)
    out = np.zeros((len(frequencies), len(joints), len(joints)), dtype=complex)
    for fi, f in enumerate(frequencies):
        for j in range(len(joints)):
            a = amplitude[j] if len(amplitude) > 1 else amplitude[0]
            _Probe.probe = (j, a, f, probe_start, ramp)
            result = fes_bench.run_protocol(protocol)
            df = result.timeseries
            t = df["time"].to_numpy()
            periods = math.floor(fit * f)
            t1 = t[-1]
            window = (t > t1 - periods / f) & (t <= t1)
            tw = t[window]
            basis = np.column_stack([np.sin(2 * math.pi * f * tw), np.cos(2 * math.pi * f * tw),
                                     np.ones_like(tw), tw - tw.mean()])
            probe = -1j * a  # a sin(w t) = Re(-j a e^{jwt})
            for i, joint in enumerate(joints):
                coef, *_ = np.linalg.lstsq(basis, df[f"measured.{joint}"].to_numpy()[window], rcond=None)
                out[fi, i, j] = complex(coef[1], -coef[0]) / probe
            print(f"  {f:5.1f} Hz, probe on {joints[j]}: |G| = "
                  + ", ".join(f"{abs(out[fi, i, j]):.4g}" for i in range(len(joints))), file=sys.stderr)
    return joints, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("protocol", type=Path)
    ap.add_argument("--variant")
    ap.add_argument("--amplitude", type=float, nargs="+", default=[1.0, 3.0],
                    help="probe torque amplitude (N m): one, or one per controlled joint; the path is "
                         "amplitude-dependent (muscles switch on and off over a period), so probe at the "
                         "cancelling torques the canceller will need")
    ap.add_argument("--probe-start", type=float, default=1.0, help="probe onset (s)")
    ap.add_argument("--ramp", type=float, default=1.0, help="probe amplitude ramp (s)")
    ap.add_argument("--settle", type=float, default=1.0, help="wait after the ramp before the fit (s)")
    ap.add_argument("--fit", type=float, default=3.0, help="fit window (s), whole periods")
    ap.add_argument("--frequencies", type=float, nargs="+", default=FREQUENCIES)
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="glfw")
    if _Probe.name not in CONTROLLERS:
        CONTROLLERS.add(_Probe.name, _Probe)
    joints, g = identify(args.protocol, variant=args.variant, amplitude=args.amplitude,
                         probe_start=args.probe_start, ramp=args.ramp, settle=args.settle, fit=args.fit, frequencies=tuple(args.frequencies))
    n = len(joints)
    gains = np.abs(g).reshape(len(args.frequencies), n * n)
    phases = np.degrees(np.unwrap(np.angle(g).reshape(len(args.frequencies), n * n), axis=0))
    # a lag: start each entry's unwrapped phase in (-360, 0]
    phases -= 360.0 * np.ceil(phases[0] / 360.0)
    print(f"# joints (row-major G_ij, i output, j command): {', '.join(joints)}; probe {args.amplitude} N m")
    print(yaml.safe_dump({
        "path_frequency_hz": [float(f) for f in args.frequencies],
        "path_gain": [[float(f"{v:.5g}") for v in row] for row in gains],
        "path_phase_deg": [[round(float(v), 1) for v in row] for row in phases],
    }, default_flow_style=None, sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
