"""The whole-arm tremor comparison table of docs/tremor.md: every variant of the arm protocols.

Runs each protocol's default controller and every variant (each with its no-FES twin) and prints
a Markdown table per protocol: both joints' 3-12 Hz reduction, band power, mean angle, 12-30 Hz
power against the twin's, voluntary RMS error (kinetic) and the largest mean FES excitation.

    python tools/tremor_table.py protocols/tremor_postural_arm26.yaml protocols/tremor_kinetic_arm26.yaml
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
import yaml

import fes_bench
from fes_bench.analysis.metrics import band_power

JOINTS = ("r_shoulder_elev", "r_elbow_flex")
ABOVE = (12.0, 30.0)


def _above(result, twin: bool) -> dict[str, float]:
    run = result.companions["no_fes"] if twin else result
    df = run.timeseries
    t = df["time"].to_numpy()
    window = t >= result.metrics["tremor"]["analysis_start_s"]
    fs = 1.0 / (t[1] - t[0])
    return {j: band_power(np.degrees(df[f"q.{j}"].to_numpy()[window]), fs, ABOVE)[0] for j in JOINTS}


def rows(path: Path) -> list[str]:
    variants = [None] + [v for v in (yaml.safe_load(path.read_text()).get("variants") or {}) if v != "none"]
    out = ["| controller | shoulder reduction | elbow reduction | shoulder band power (twin) | shoulder mean | "
           "elbow mean | 12-30 Hz shoulder / elbow, x twin | voluntary RMS shoulder / elbow | largest mean FES |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for v in variants:
        result = fes_bench.run_protocol(fes_bench.load_protocol(path, variant=v))
        tremor = result.metrics["tremor"]
        name = result.protocol.controller.name + ("" if v is None else f" (`--variant {v}`)")
        if v is None:
            name = f"**{name}** (default)"
        s, e = tremor[JOINTS[0]], tremor[JOINTS[1]]
        above, above_twin = _above(result, False), _above(result, True)
        ratio = " / ".join(f"{above[j] / above_twin[j]:.2f}" for j in JOINTS)
        vrms = " / ".join(f"{tremor[j]['voluntary_rms_error_deg']:.2f}" if "voluntary_rms_error_deg" in tremor[j]
                          else "-" for j in JOINTS)
        fes = max(f["mean_excitation"] for f in tremor["fes"].values())
        out.append(f"| {name} | {s['reduction_percent']:.1f} % | {e['reduction_percent']:.1f} % | "
                   f"{s['band_power_deg2']:.4f} ({s['no_fes_band_power_deg2']:.4f}) deg^2 | {s['mean_angle_deg']:.2f} deg | "
                   f"{e['mean_angle_deg']:.2f} deg | {ratio} | {vrms} | {fes:.3f} |")
        print(out[-1], file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("protocols", type=Path, nargs="+")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="glfw")
    for path in args.protocols:
        print(f"\n**{path.stem}**\n")
        print("\n".join(rows(path)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
