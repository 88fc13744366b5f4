"""Dense Arm26 musculotendon geometry from OpenSim 4.6: MTU length and moment arms.

Writes ``arm26_geometry_dense_opensim.csv`` with the columns of the shipped
``arm26_geometry_opensim.csv`` (shoulder_rad, elbow_rad, muscle, mtu_length_m,
moment_arm_shoulder_m, moment_arm_elbow_m) from ``Muscle.getLength`` and
``Muscle.computeMomentArm`` (OpenSim's sign: positive when the muscle's tension turns the
coordinate in its positive direction) on shoulder -90..180 deg and elbow 0..130 deg, every 5 deg.

Before writing, it recomputes the shipped 30 deg x 10 deg grid and stops unless every row
matches the shipped file bit for bit (pass ``--shipped`` to point at it).

Run (OpenSim venv, one thread)::

    /work/osim-venv/bin/python tools/opensim_reference/geometry_dense.py --out tests/data/opensim_extra
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import opensim as osim

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ELBOW, MUSCLES, SHOULDER, load_thelen, parse_args, quiet_logs  # noqa: E402

COLUMNS: tuple[str, ...] = (
    "shoulder_rad",
    "elbow_rad",
    "muscle",
    "mtu_length_m",
    "moment_arm_shoulder_m",
    "moment_arm_elbow_m",
)


def geometry_rows(
    model: osim.Model, state: osim.State, shoulder_deg: list[int], elbow_deg: list[int]
) -> list[tuple[float, float, str, float, float, float]]:
    """MTU length and both moment arms of every muscle at every (shoulder, elbow) posture."""
    coords = model.getCoordinateSet()
    shoulder, elbow = coords.get(SHOULDER), coords.get(ELBOW)
    muscles = model.getMuscles()
    rows = []
    for sh_deg in shoulder_deg:
        for el_deg in elbow_deg:
            sh, el = math.radians(sh_deg), math.radians(el_deg)
            shoulder.setValue(state, sh, False)
            elbow.setValue(state, el, False)
            model.realizePosition(state)
            for name in MUSCLES:
                muscle = muscles.get(name)
                rows.append(
                    (
                        sh,
                        el,
                        name,
                        muscle.getLength(state),
                        muscle.computeMomentArm(state, shoulder),
                        muscle.computeMomentArm(state, elbow),
                    )
                )
    return rows


def check_shipped(rows: list[tuple[float, float, str, float, float, float]], shipped: Path) -> None:
    """Stop unless ``rows`` equal the shipped grid file exactly (same floats, same order)."""
    with shipped.open() as f:
        reader = csv.reader(f)
        header = next(reader)
        if tuple(header) != COLUMNS:
            raise ValueError(f"{shipped}: header {header}, expected {COLUMNS}")
        ref = [row for row in reader]
    if len(ref) != len(rows):
        raise SystemExit(f"shipped grid has {len(ref)} rows, recomputed {len(rows)}")
    for i, (mine, theirs) in enumerate(zip(rows, ref)):
        theirs_parsed = (float(theirs[0]), float(theirs[1]), theirs[2], *map(float, theirs[3:]))
        if tuple(mine) != theirs_parsed:
            raise SystemExit(f"row {i} differs from shipped file: {mine} vs {theirs_parsed}")
    print(f"reproduced all {len(rows)} rows of {shipped.name} exactly")


def main() -> None:
    args = parse_args(__doc__)
    quiet_logs()
    model = load_thelen(args.model)
    state = model.initSystem()
    shipped = args.shipped / "arm26_geometry_opensim.csv"
    check_shipped(geometry_rows(model, state, list(range(-90, 181, 30)), list(range(0, 131, 10))), shipped)
    rows = geometry_rows(model, state, list(range(-90, 181, 5)), list(range(0, 131, 5)))
    out = args.out / "arm26_geometry_dense_opensim.csv"
    with out.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(COLUMNS)
        writer.writerows(rows)  # floats written with repr(): shortest exact round-trip
    print(f"wrote {len(rows)} rows to {out}")


if __name__ == "__main__":
    main()
