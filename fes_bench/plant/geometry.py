"""Musculotendon geometry tables: MTU lengths and moment arms, compared against OpenSim.

Backs ``fes-bench geometry arm26``: :func:`geometry_table` evaluates the MuJoCo Arm26 on a
posture list with the columns of OpenSim's ``arm26_geometry_opensim.csv``,
:func:`compare_geometry` summarises the errors per muscle and joint (mm), and
:func:`plot_geometry` draws the moment arms against each joint angle with the reference
overlaid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES, Arm26Spec, CompiledArm, mtu_geometry

GEOMETRY_COLUMNS: tuple[str, ...] = (
    "shoulder_rad",
    "elbow_rad",
    "muscle",
    "mtu_length_m",
    "moment_arm_shoulder_m",
    "moment_arm_elbow_m",
)
_ANGLE_COLUMNS = ("shoulder_rad", "elbow_rad")
_MOMENT_COLUMNS = {"r_shoulder_elev": "moment_arm_shoulder_m", "r_elbow_flex": "moment_arm_elbow_m"}

# Muscle-joint pairs where the muscle crosses the joint (all six cross the elbow; the biarticular
# TRIlong and BIClong and the shoulder-origin BICshort cross the shoulder too).
CROSSING_PAIRS: tuple[tuple[str, str], ...] = tuple(
    [(m, "r_elbow_flex") for m in ARM26_MUSCLES] + [(m, "r_shoulder_elev") for m in ("TRIlong", "BIClong", "BICshort")]
)


def postures_from_table(table: pd.DataFrame) -> np.ndarray:
    """The distinct (shoulder, elbow) postures of a table, in first-appearance order, rad."""
    missing = [c for c in _ANGLE_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"posture table: missing column(s) {', '.join(missing)}; need {', '.join(_ANGLE_COLUMNS)}")
    return table.loc[:, list(_ANGLE_COLUMNS)].drop_duplicates().to_numpy(dtype=float)


def geometry_table(arm: CompiledArm | Arm26Spec, postures: np.ndarray) -> pd.DataFrame:
    """MTU length and moment arms per posture and muscle, OpenSim's reference columns.

    Args:
        arm: compiled arm or spec (evaluated with every joint unlocked).
        postures: (N, 2) rad, ordered as ``ARM26_JOINTS`` (shoulder, elbow).

    Returns:
        One row per posture and muscle (postures outer, muscles in ``ARM26_MUSCLES`` order),
        columns ``GEOMETRY_COLUMNS``; metres, radians; a positive moment arm rotates the
        coordinate positively.
    """
    q = np.asarray(postures, dtype=float)
    lengths, moments = mtu_geometry(arm, q)
    n, m = lengths.shape
    return pd.DataFrame(
        {
            "shoulder_rad": np.repeat(q[:, 0], m),
            "elbow_rad": np.repeat(q[:, 1], m),
            "muscle": np.tile(np.array(ARM26_MUSCLES, dtype=object), n),
            "mtu_length_m": lengths.ravel(),
            "moment_arm_shoulder_m": moments[:, :, 0].ravel(),
            "moment_arm_elbow_m": moments[:, :, 1].ravel(),
        },
        columns=list(GEOMETRY_COLUMNS),
    )


def _check_table(table: pd.DataFrame, what: str) -> None:
    missing = [c for c in GEOMETRY_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"{what} table: missing column(s) {', '.join(missing)}; need {', '.join(GEOMETRY_COLUMNS)}")


def _paired(ours: pd.DataFrame, ref: pd.DataFrame) -> pd.DataFrame:
    _check_table(ours, "ours")
    _check_table(ref, "reference")
    keys = ["shoulder_rad", "elbow_rad", "muscle"]
    # Angles are matched to 1e-9 rad so that tables written by different tools still pair up.
    # A posture listed twice (e.g. a posture file with one row per muscle) is compared once.
    a = ours.assign(_sh=np.round(ours.shoulder_rad, 9), _el=np.round(ours.elbow_rad, 9))
    b = ref.assign(_sh=np.round(ref.shoulder_rad, 9), _el=np.round(ref.elbow_rad, 9))
    a = a.drop_duplicates(subset=["_sh", "_el", "muscle"])
    b = b.drop_duplicates(subset=["_sh", "_el", "muscle"])
    merged = a.merge(b.drop(columns=keys[:2]), on=["_sh", "_el", "muscle"], suffixes=("", "_ref"))
    if merged.empty:
        raise ValueError("no posture/muscle of the reference table is in ours")
    return merged.drop(columns=["_sh", "_el"])


def compare_geometry(ours: pd.DataFrame, ref: pd.DataFrame) -> pd.DataFrame:
    """Errors of ``ours`` against ``ref`` on their common postures, per muscle and joint (mm).

    Returns:
        One row per muscle and joint: ``muscle``, ``joint``, ``crosses`` (the muscle spans the
        joint), ``n`` (postures compared), ``moment_arm_rms_mm``, ``moment_arm_max_mm`` and
        ``mtu_length_rms_mm``, ``mtu_length_max_mm`` (the same for both joints of a muscle).
    """
    merged = _paired(ours, ref)
    rows = []
    crossing = set(CROSSING_PAIRS)
    for muscle in ARM26_MUSCLES:
        mm = merged[merged.muscle == muscle]
        if mm.empty:
            continue
        dl = 1e3 * (mm.mtu_length_m - mm.mtu_length_m_ref).to_numpy()
        for joint in ARM26_JOINTS:
            col = _MOMENT_COLUMNS[joint]
            dr = 1e3 * (mm[col] - mm[f"{col}_ref"]).to_numpy()
            rows.append(
                {
                    "muscle": muscle,
                    "joint": joint,
                    "crosses": (muscle, joint) in crossing,
                    "n": len(mm),
                    "moment_arm_rms_mm": float(np.sqrt(np.mean(dr**2))),
                    "moment_arm_max_mm": float(np.max(np.abs(dr))),
                    "mtu_length_rms_mm": float(np.sqrt(np.mean(dl**2))),
                    "mtu_length_max_mm": float(np.max(np.abs(dl))),
                }
            )
    return pd.DataFrame(rows)


def plot_geometry(ours: pd.DataFrame, ref: pd.DataFrame | None, png: str | Path) -> Path:
    """Moment arms against each joint angle, ours as lines and the reference as dots.

    One panel per muscle-joint pair that crosses; curves are drawn for a few values of the
    other joint's angle. Saved to ``png`` (returned).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _check_table(ours, "ours")
    if ref is not None:
        _check_table(ref, "reference")
    pairs = CROSSING_PAIRS
    ncol = 3
    nrow = int(np.ceil(len(pairs) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.0 * nrow), squeeze=False)
    for ax, (muscle, joint) in zip(axes.ravel(), pairs):
        col = _MOMENT_COLUMNS[joint]
        x_col, other = ("shoulder_rad", "elbow_rad") if joint == "r_shoulder_elev" else ("elbow_rad", "shoulder_rad")
        mine = ours[ours.muscle == muscle]
        levels = np.unique(np.round(mine[other], 9))
        if len(levels) > 3:
            levels = levels[np.linspace(0, len(levels) - 1, 3).round().astype(int)]
        for k, level in enumerate(levels):
            color = f"C{k}"
            sel = mine[np.isclose(mine[other], level, atol=1e-9)].sort_values(x_col)
            ax.plot(np.degrees(sel[x_col]), 1e3 * sel[col], color=color, label=f"{other[:-4]} {np.degrees(level):.0f} deg")
            if ref is not None:
                rs = ref[(ref.muscle == muscle) & np.isclose(ref[other], level, atol=1e-9)].sort_values(x_col)
                ax.plot(np.degrees(rs[x_col]), 1e3 * rs[col], "o", color=color, ms=3, mfc="none")
        ax.set_title(f"{muscle} at {joint}", fontsize=9)
        ax.set_xlabel(f"{x_col[:-4]} (deg)", fontsize=8)
        ax.set_ylabel("moment arm (mm)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(pairs) :]:
        ax.axis("off")
    fig.suptitle("Arm26 moment arms: MuJoCo (lines) vs OpenSim (circles)" if ref is not None else "Arm26 moment arms")
    fig.tight_layout()
    out = Path(png)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
