"""Static muscle equilibrium of Arm26 in OpenSim 4.6 at postures the shipped file lacks.

Writes ``arm26_equilibrium_extra_opensim.csv`` with the columns of the shipped
``arm26_equilibrium_opensim.csv`` (model, shoulder_rad, elbow_rad, activation, muscle,
mtu_length_m, fiber_length_m, pennation_rad, tendon_force_n, active_fiber_force_n,
passive_fiber_force_n) for both muscle models (``thelen`` as shipped, ``millard`` swapped, see
``_common.load_millard``): shoulder -45, 45, 135 deg x elbow 5..125 deg every 20 deg x
activation 0.05, 0.5, 0.9, zero speeds, fibers from ``Model.equilibrateMuscles``, read after
realizing Dynamics.

Before writing, it recomputes the shipped grid (shoulder 0 and 90 deg, elbow 0..130 every
10 deg, activation 0.01, 0.1, 0.3, 0.6, 1.0) and stops unless every row matches bit for bit.

Run (OpenSim venv, a few seconds)::

    /work/osim-venv/bin/python tools/opensim_reference/equilibrium_extra.py --out tests/data/opensim_extra
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import opensim as osim

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ELBOW, MUSCLES, SHOULDER, load, parse_args, quiet_logs  # noqa: E402

COLUMNS: tuple[str, ...] = (
    "model",
    "shoulder_rad",
    "elbow_rad",
    "activation",
    "muscle",
    "mtu_length_m",
    "fiber_length_m",
    "pennation_rad",
    "tendon_force_n",
    "active_fiber_force_n",
    "passive_fiber_force_n",
)
Row = tuple[str, float, float, float, str, float, float, float, float, float, float]


def equilibrium_rows(
    kind: str, model_path: Path, shoulder_deg: list[int], elbow_deg: list[int], activations: list[float]
) -> list[Row]:
    """Equilibrium fiber state and forces of every muscle at every posture and activation."""
    model = load(kind, model_path)
    initial = model.initSystem()
    coords = model.getCoordinateSet()
    muscles = model.getMuscles()
    rows: list[Row] = []
    for sh_deg in shoulder_deg:
        for el_deg in elbow_deg:
            for activation in activations:
                state = osim.State(initial)
                sh, el = math.radians(sh_deg), math.radians(el_deg)
                coords.get(SHOULDER).setValue(state, sh, False)
                coords.get(ELBOW).setValue(state, el, False)
                for name in MUSCLES:
                    muscles.get(name).setActivation(state, activation)
                model.equilibrateMuscles(state)
                model.realizeDynamics(state)
                for name in MUSCLES:
                    m = muscles.get(name)
                    rows.append(
                        (
                            kind,
                            sh,
                            el,
                            activation,
                            name,
                            m.getLength(state),
                            m.getFiberLength(state),
                            m.getPennationAngle(state),
                            m.getTendonForce(state),
                            m.getActiveFiberForce(state),
                            m.getPassiveFiberForce(state),
                        )
                    )
    return rows


def check_shipped(model_path: Path, shipped_dir: Path) -> None:
    """Stop unless the shipped equilibrium grid is reproduced exactly (same floats, same order)."""
    shipped = shipped_dir / "arm26_equilibrium_opensim.csv"
    with shipped.open() as f:
        reader = csv.reader(f)
        header = next(reader)
        if tuple(header) != COLUMNS:
            raise ValueError(f"{shipped}: header {header}, expected {COLUMNS}")
        ref = [(r[0], *map(float, r[1:4]), r[4], *map(float, r[5:])) for r in reader]
    mine: list[Row] = []
    for kind in ("thelen", "millard"):
        mine += equilibrium_rows(kind, model_path, [0, 90], list(range(0, 131, 10)), [0.01, 0.1, 0.3, 0.6, 1.0])
    if len(mine) != len(ref):
        raise SystemExit(f"{shipped.name}: {len(ref)} rows shipped, {len(mine)} recomputed")
    for i, (a, b) in enumerate(zip(mine, ref)):
        if tuple(a) != tuple(b):
            raise SystemExit(f"{shipped.name} row {i} differs: {a} vs {b}")
    print(f"reproduced all {len(ref)} rows of {shipped.name} exactly")


def main() -> None:
    args = parse_args(__doc__)
    quiet_logs()
    check_shipped(args.model, args.shipped)
    rows: list[Row] = []
    for kind in ("thelen", "millard"):
        rows += equilibrium_rows(kind, args.model, [-45, 45, 135], list(range(5, 126, 20)), [0.05, 0.5, 0.9])
    out = args.out / "arm26_equilibrium_extra_opensim.csv"
    with out.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(COLUMNS)
        writer.writerows(rows)  # floats written with repr(): shortest exact round-trip
    print(f"wrote {len(rows)} rows to {out}")


if __name__ == "__main__":
    main()
