"""Locate the discontinuities of OpenSim's Arm26 muscle paths (wrap-object jumps).

Sweeps each coordinate over its grid range in fine steps (the other held at a few values) and
prints every step where a muscle's MTU length changes by more than ``--threshold`` metres, i.e.
where ``Muscle.getLength`` is not continuous and ``computeMomentArm`` is not ``-dL/dq``. Nothing
is written; the findings are recorded in ``tests/data/opensim_extra/README.md``.

Run (OpenSim venv, about a minute on one core)::

    /work/osim-venv/bin/python tools/opensim_reference/wrap_jumps.py

"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import DEFAULT_MODEL, ELBOW, MUSCLES, SHOULDER, load_thelen, quiet_logs  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--step-deg", type=float, default=0.002)
    parser.add_argument("--threshold", type=float, default=2e-4, help="length step, m")
    args = parser.parse_args()
    quiet_logs()
    model = load_thelen(args.model)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    muscles = model.getMuscles()
    sweeps = (
        (SHOULDER, ELBOW, (-90.0, 180.0), (0.0, 90.0)),
        (ELBOW, SHOULDER, (0.0, 130.0), (-90.0, 0.0, 90.0, 180.0)),
    )
    for swept, held, (lo, hi), held_values in sweeps:
        grid = np.arange(lo, hi + 0.5 * args.step_deg, args.step_deg)
        for held_deg in held_values:
            coords.get(held).setValue(state, math.radians(held_deg), False)
            lengths = np.empty((grid.size, len(MUSCLES)))
            for i, q_deg in enumerate(grid):
                coords.get(swept).setValue(state, math.radians(q_deg), False)
                model.realizePosition(state)
                lengths[i] = [muscles.get(name).getLength(state) for name in MUSCLES]
            steps = np.diff(lengths, axis=0)
            for j, name in enumerate(MUSCLES):
                jumps = np.flatnonzero(np.abs(steps[:, j]) > args.threshold)
                found = ", ".join(f"{grid[k]:.3f}->{grid[k + 1]:.3f} deg: {steps[k, j] * 1e3:+.3f} mm" for k in jumps)
                if found:
                    print(f"{swept} sweep, {held} = {held_deg:g} deg, {name}: {found}")


if __name__ == "__main__":
    main()
