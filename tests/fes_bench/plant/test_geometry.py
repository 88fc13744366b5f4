"""``fes_bench.plant.geometry``: tables in OpenSim's reference layout, comparison and plot.

Reference: ``tests/data/arm26_geometry_opensim.csv`` (OpenSim 4.6 ``Muscle.getLength`` /
``computeMomentArm`` on Arm26; see ``tests/data/README.md``) for the column layout and posture
grid; the comparison is checked against errors computed by hand here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from arm_models.arm26 import ARM26_MUSCLES, compile_arm, default_spec, mtu_geometry
from fes_bench.plant.geometry import (
    CROSSING_PAIRS,
    GEOMETRY_COLUMNS,
    compare_geometry,
    geometry_table,
    plot_geometry,
    postures_from_table,
)

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.fixture(scope="module")
def ref() -> pd.DataFrame:
    return pd.read_csv(DATA / "arm26_geometry_opensim.csv")


@pytest.fixture(scope="module")
def ours(ref: pd.DataFrame) -> pd.DataFrame:
    return geometry_table(compile_arm(default_spec()), postures_from_table(ref))


def test_table_has_the_reference_columns_and_rows(ours: pd.DataFrame, ref: pd.DataFrame) -> None:
    assert tuple(ours.columns) == GEOMETRY_COLUMNS == tuple(ref.columns)
    assert len(ours) == len(ref)
    # Same row order as OpenSim's file: postures outer, muscles inner in ARM26_MUSCLES order.
    np.testing.assert_array_equal(ours.shoulder_rad, ref.shoulder_rad)
    np.testing.assert_array_equal(ours.elbow_rad, ref.elbow_rad)
    assert list(ours.muscle) == list(ref.muscle)


def test_table_values_are_mtu_geometry(ours: pd.DataFrame) -> None:
    q = postures_from_table(ours)[:5]
    lengths, moments = mtu_geometry(default_spec(), q)
    first = ours.iloc[: 5 * len(ARM26_MUSCLES)]
    np.testing.assert_array_equal(first.mtu_length_m.to_numpy(), lengths.ravel())
    np.testing.assert_array_equal(first.moment_arm_shoulder_m.to_numpy(), moments[:, :, 0].ravel())
    np.testing.assert_array_equal(first.moment_arm_elbow_m.to_numpy(), moments[:, :, 1].ravel())


def test_compare_geometry_by_hand(ours: pd.DataFrame, ref: pd.DataFrame) -> None:
    cmp = compare_geometry(ours, ref)
    assert len(cmp) == 2 * len(ARM26_MUSCLES)
    assert set(map(tuple, cmp.loc[cmp.crosses, ["muscle", "joint"]].to_numpy())) == set(CROSSING_PAIRS)
    row = cmp[(cmp.muscle == "BRA") & (cmp.joint == "r_elbow_flex")].iloc[0]
    diff = 1e3 * (ours[ours.muscle == "BRA"].moment_arm_elbow_m.to_numpy() - ref[ref.muscle == "BRA"].moment_arm_elbow_m.to_numpy())
    assert row.n == len(diff)
    assert row.moment_arm_rms_mm == pytest.approx(np.sqrt(np.mean(diff**2)), rel=1e-12)
    assert row.moment_arm_max_mm == pytest.approx(np.max(np.abs(diff)), rel=1e-12)


def test_compare_detects_a_known_offset(ref: pd.DataFrame) -> None:
    shifted = ref.copy()
    shifted.loc[shifted.muscle == "TRIlat", "mtu_length_m"] += 0.003
    shifted.loc[shifted.muscle == "TRIlat", "moment_arm_elbow_m"] -= 0.001
    cmp = compare_geometry(shifted, ref).set_index(["muscle", "joint"])
    assert cmp.loc[("TRIlat", "r_elbow_flex"), "mtu_length_rms_mm"] == pytest.approx(3.0, rel=1e-9)
    assert cmp.loc[("TRIlat", "r_elbow_flex"), "moment_arm_rms_mm"] == pytest.approx(1.0, rel=1e-9)
    assert cmp.loc[("BRA", "r_elbow_flex"), "moment_arm_max_mm"] == 0.0


def test_compare_tolerates_duplicated_postures(ours: pd.DataFrame, ref: pd.DataFrame) -> None:
    doubled = pd.concat([ours, ours], ignore_index=True)
    pd.testing.assert_frame_equal(compare_geometry(doubled, ref), compare_geometry(ours, ref))


def test_compare_rejects_bad_tables(ref: pd.DataFrame) -> None:
    with pytest.raises(ValueError, match="moment_arm_elbow_m"):
        compare_geometry(ref.drop(columns=["moment_arm_elbow_m"]), ref)
    with pytest.raises(ValueError, match="no posture"):
        compare_geometry(ref.assign(shoulder_rad=ref.shoulder_rad + 1.0), ref)


def test_plot_writes_a_png(ours: pd.DataFrame, ref: pd.DataFrame, tmp_path: Path) -> None:
    out = plot_geometry(ours, ref, tmp_path / "geometry.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 10_000
