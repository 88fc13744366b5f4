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
controller's ``path_frequency_hz``, ``path_gain`` and ``path_phase_deg``. Behind a stimulator
(the canceller commanding electrodes) it first measures the patient's own mean activation of each
muscle, ``held_activation``: the protocol as it is (tremor included) with no FES, averaged after
``--probe-start`` s; the probe runs then use it, as the controller will:

    python tools/identify_arm_path.py protocols/tremor_postural_arm26.yaml --variant arm_canceller
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

import fes_bench
from arm_models.arm26 import ARM26_MUSCLES
from fes_bench.controllers import CONTROLLERS
from fes_bench.controllers.arm_canceller import ArmCanceller
from fes_bench.controllers.torque_distribution import least_effort_line
from fes_bench.plant.build import build_engine
from fes_bench.protocol.spec import read_yaml, select_variant
from fes_bench.run.load import protocol_from_tree
from fes_bench.run.runner import make_controller

FREQUENCIES = (3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0)


class _Probe(ArmCanceller):
    """``arm_canceller`` whose cancelling phasors never adapt, plus a sinusoidal probe torque."""

    name = "arm_canceller_probe"
    # torque direction (J,), amplitude (N m), frequency (Hz), start (s), ramp (s)
    probe: tuple[np.ndarray, float, float, float, float] = (np.zeros(0), 0.0, 1.0, 0.0, 1.0)

    def extra_torque(self, t: float) -> np.ndarray | None:
        direction, amplitude, frequency, start, ramp = self.probe
        if t < start:
            return np.zeros(len(self.context.joints))
        gain = 0.5 - 0.5 * math.cos(math.pi * min((t - start) / ramp, 1.0))
        return direction * (gain * amplitude * math.sin(2.0 * math.pi * frequency * (t + self.context.sample_time)))


def _protocol_tree(path: Path, variant: str | None) -> dict:
    """The protocol file's tree, ``variant`` merged in, without its ``variants``."""
    tree = read_yaml(path)
    if variant:
        tree = select_variant(tree, variant, str(path))
    tree.pop("variants", None)
    return tree


def _tree(path: Path, variant: str | None) -> dict:
    """The protocol's tree for a probe run: no tremor, the probe canceller, its phasors frozen."""
    tree = _protocol_tree(path, variant)
    if tree["controller"]["name"] != "arm_canceller":
        raise SystemExit(f"{path}: the controller (variant {variant}) is {tree['controller']['name']!r}, "
                         "not arm_canceller")
    tree.pop("tremor", None)
    params = dict(tree["controller"].get("params", {}))
    params["adaptation_time"] = 1.0e12  # the cancelling phasors stay at zero
    tree["controller"] = dict(tree["controller"], name=_Probe.name, params=params)
    return tree


def held_activation(path: Path, *, variant: str | None, start: float) -> dict[str, float]:
    """Each muscle's mean activation (the patient's own: no FES) after ``start`` s of the protocol
    with its tremor, in Arm26's muscle order; the protocol's duration."""
    tree = _protocol_tree(path, variant)
    tree["controller"] = {"name": "none"}
    protocol = protocol_from_tree(tree, str(path), path.parent)
    df = fes_bench.run_protocol(protocol).timeseries
    late = df["time"].to_numpy() >= start
    return {m: float(df[f"activation.{m}"].to_numpy()[late].mean()) for m in ARM26_MUSCLES}


def identify(path: Path, *, variant: str | None, amplitude: tuple[float, ...], probe_start: float, ramp: float, settle: float,
             fit: float, frequencies: tuple[float, ...], held: Mapping[str, float] | None = None,
             direction_deg: float | None = None) -> tuple[list[str], np.ndarray]:
    """``(joints, G (F, J, J) complex)``: ``G[f, i, j]`` from the torque on joint j to angle i (rad/N m);
    ``held`` the controller's ``held_activation`` (``None``: the protocol's). With ``direction_deg``
    (two joints) one probe per frequency along ``d = (cos, sin)`` of it, and ``G`` the rank-one
    ``S_d d^T`` with ``S_d`` the angles' response to a unit torque along ``d``: the path of a
    canceller restricted to that line (``cancel_direction_deg``), whose inverse's update stays on it."""
    tree = _tree(path, variant)
    if held is not None:
        tree["controller"]["params"]["held_activation"] = [held[m] for m in ARM26_MUSCLES]
    duration = probe_start + ramp + settle + fit
    tree["simulation"] = dict(tree["simulation"], duration=duration)
    protocol = protocol_from_tree(tree, str(path), path.parent)
    joints = list(protocol.controlled_joints)
    n = len(joints)
    if direction_deg is None:
        probes = [(np.eye(n)[j], amplitude[j] if len(amplitude) > 1 else amplitude[0], joints[j]) for j in range(n)]
    else:
        theta = math.radians(direction_deg)
        probes = [(np.array([math.cos(theta), math.sin(theta)]), amplitude[0], f"direction {direction_deg:g} deg")]
    out = np.zeros((len(frequencies), n, n), dtype=complex)
    for fi, f in enumerate(frequencies):
        for j, (direction, a, label) in enumerate(probes):
            _Probe.probe = (direction, a, f, probe_start, ramp)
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
            response = np.zeros(n, dtype=complex)
            for i, joint in enumerate(joints):
                coef, *_ = np.linalg.lstsq(basis, df[f"measured.{joint}"].to_numpy()[window], rcond=None)
                response[i] = complex(coef[1], -coef[0]) / probe
            if direction_deg is None:
                out[fi, :, j] = response
            else:
                out[fi] = np.outer(response, direction)
            print(f"  {f:5.1f} Hz, probe on {label}: |G| = " + ", ".join(f"{abs(v):.4g}" for v in response),
                  file=sys.stderr)
    return joints, out


def torque_cone(path: Path, *, variant: str | None, held: Mapping[str, float] | None
                ) -> tuple[list[float], float, float] | None:
    """At the protocol's initial posture (two joints), ``(directions, theta, effort)``: the
    directions (deg, in the (shoulder, elbow) torque plane) of the torque each command of the
    canceller makes (its distribution's columns: the electrodes' behind a stimulator, with
    ``held_activation``), and the least-effort cancelling line: the ``theta`` (deg, 1 deg steps in
    [0, 180)) whose worse direction, ``+d`` or ``-d``, needs the smallest command norm per N m
    (``effort``) from the distribution. Commands that cannot make one of the two directions
    (a residual) count as infinite effort: a sinusoidal torque along that line is not deliverable.
    ``None`` for a canceller of one joint."""
    tree = _tree(path, variant)
    if held is not None:
        tree["controller"]["params"]["held_activation"] = [held[m] for m in ARM26_MUSCLES]
    protocol = protocol_from_tree(tree, str(path), path.parent)
    engine, _ = build_engine(protocol)
    controller = make_controller(protocol, engine)
    if len(controller.context.joints) != 2:
        return None
    q0 = protocol.model.initial_posture.radians()
    a = controller.torque_matrix([q0[j] for j in controller.context.joints])
    keep = np.linalg.norm(a, axis=0) > 1e-9 * np.abs(a).max()
    angles = sorted(float(v) for v in np.degrees(np.arctan2(a[1, keep], a[0, keep])) % 360.0)
    theta, effort = least_effort_line(a)
    return angles, theta, effort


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
    ap.add_argument("--direction-deg", type=float,
                    help="probe along this torque line (deg in the (shoulder, elbow) torque plane; the "
                         "controller's cancel_direction_deg) with the first --amplitude: a rank-one path")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="glfw")
    if _Probe.name not in CONTROLLERS:
        CONTROLLERS.add(_Probe.name, _Probe)
    held = None
    if "stimulation" in _protocol_tree(args.protocol, args.variant):
        held = held_activation(args.protocol, variant=args.variant, start=args.probe_start)
    cone = torque_cone(args.protocol, variant=args.variant, held=held)
    if cone is not None:
        angles, theta, effort = cone
        print("# torque directions of the commands at the initial posture (deg): "
              + ", ".join(f"{v:.1f}" for v in angles))
        print(f"# least-effort cancelling line: theta = {theta:g} deg, {effort:.4g} command per N m"
              if math.isfinite(effort) else "# no line: no sinusoidal torque is deliverable in both directions")
    joints, g = identify(args.protocol, variant=args.variant, amplitude=args.amplitude,
                         probe_start=args.probe_start, ramp=args.ramp, settle=args.settle, fit=args.fit,
                         frequencies=tuple(args.frequencies), held=held, direction_deg=args.direction_deg)
    n = len(joints)
    gains = np.abs(g).reshape(len(args.frequencies), n * n)
    phases = np.degrees(np.unwrap(np.angle(g).reshape(len(args.frequencies), n * n), axis=0))
    # a lag: start each entry's unwrapped phase in (-360, 0]
    phases -= 360.0 * np.ceil(phases[0] / 360.0)
    print(f"# joints (row-major G_ij, i output, j command): {', '.join(joints)}; probe {args.amplitude} N m")
    table = {} if held is None else {"held_activation": [round(held[m], 3) for m in ARM26_MUSCLES]}
    if args.direction_deg is not None:
        table["cancel_direction_deg"] = args.direction_deg
    print(yaml.safe_dump({
        **table,
        "path_frequency_hz": [float(f) for f in args.frequencies],
        "path_gain": [[float(f"{v:.5g}") for v in row] for row in gains],
        "path_phase_deg": [[round(float(v), 1) for v in row] for row in phases],
    }, default_flow_style=None, sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
