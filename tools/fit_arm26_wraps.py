"""Fit the MuJoCo wrapping surfaces that stand in for Arm26's shoulder wrap objects.

OpenSim's Arm26 wraps TRIlong's P1-P2 segment over an ellipsoid (``TRIlonghh``) and a cylinder
(``TRIlongglen``), chained, and BIClong's P2-P3 segment over an ellipsoid (``BIClonghh``).
MuJoCo wraps spheres and (infinite) cylinders only, one per pair of sites, so each of these
segments gets one fitted surface with a side site. The elbow wrap cylinder ``TRI`` is used as
is (MuJoCo's cylinder geodesic is exact; OpenSim's agrees to ~0.2 mm in moment arm).

What is fitted, per muscle: the surface (centre in its body frame, radius, and for a cylinder
its axis) and the side-site direction and distance, to OpenSim 4.6's shoulder moment arm
``Muscle.computeMomentArm`` on a 0.25 deg shoulder sweep at elbow 0
(``tests/data/arm26_geometry/arm26_shoulder_sweep_opensim.csv``, written by this script's
``sweep`` command in the OpenSim venv). The shoulder moment arms of both muscles do not depend
on the elbow angle (checked below on the 5 deg grid). The sweep is offset by 0.125 deg, so the
5 deg grid (``tests/data/opensim_extra/arm26_geometry_dense_opensim.csv``) and the shipped
30 x 10 deg grid stay unseen; they are reported here and checked by the tests. The objective
(all in mm):

- mean squared moment-arm error, weight 1 on shoulder -30..120 deg (where the bars are measured)
  and 0.03 (TRIlong) or 0.3 (BIClong) elsewhere; BIClong below -77 deg has weight 0: OpenSim's solution
  there is a separate branch (moment arm -11 mm instead of +18 mm, reached through a kink
  at -78.4 deg), not anatomy;
- MTU length error beyond 1 mm (TRIlong only up to shoulder 30 deg: above, OpenSim's TRIlong
  length is not the integral of its moment arm, steps of +2.0, +2.7 and -8.0 mm at 41.6, 70.8
  and 144.6 deg, so there only errors beyond 7.85 mm are penalised, against the 8 mm bar);
- no wrapping jumps: on a 0.5 deg sweep over -90..180 deg, ``|dL + r dq|`` beyond 0.01 mm and
  moment-arm steps beyond 1 mm are penalised heavily;
- during the search only, a pull towards contact where OpenSim's path is wrapped but the
  candidate's is straight (the gap between segment and surface), so the search does not stall
  on "no wrap anywhere". Samples in OpenSim's spurious bands are dropped (``opensim_glitches``).

Search: ``scipy.optimize.differential_evolution`` (seeded, Sobol initialisation) and a
Nelder-Mead polish. Writes ``arm_models/data/arm26_wraps.json`` with the fit's numbers and
metrics.

Run (project venv, one core, a few minutes)::

    python tools/fit_arm26_wraps.py --out arm_models/data/arm26_wraps.json

and, to regenerate the sweep (OpenSim venv)::

    /work/osim-venv/bin/python tools/fit_arm26_wraps.py sweep
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

try:
    import mujoco
    import pandas as pd
    from scipy.optimize import differential_evolution, minimize

    from arm_models.arm26 import (
        WRAPS_PATH,
        PathWrapSpec,
        SideSite,
        WrapSet,
        WrapSurface,
        _osim,
        build_mjcf,
        default_spec,
        load_wraps,
    )
    from arm_models.sparse import tendon_jacobian
except ImportError:  # the OpenSim venv, which only runs the ``sweep`` command
    if sys.argv[1:2] != ["sweep"]:
        raise

DENSE = REPO / "tests" / "data" / "opensim_extra" / "arm26_geometry_dense_opensim.csv"
SWEEP = REPO / "tests" / "data" / "arm26_geometry" / "arm26_shoulder_sweep_opensim.csv"
SWEEP_DEG = (-89.875, 180.0, 0.25)  # start, stop (exclusive), step: never on the 5 deg grid
MUSCLES = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")
COLUMNS = ("shoulder_rad", "elbow_rad", "muscle", "mtu_length_m", "moment_arm_shoulder_m", "moment_arm_elbow_m")


def opensim_sweep(model_path: Path, out: Path) -> None:
    """OpenSim 4.6 geometry at elbow 0 on the shoulder sweep ``SWEEP_DEG`` (run in the OpenSim venv).

    Same calls and columns as ``tools/opensim_reference/geometry_dense.py``: ``Coordinate.setValue``
    for both coordinates, ``realizePosition``, ``Muscle.getLength``, ``Muscle.computeMomentArm``.
    """
    import csv

    import opensim as osim

    osim.Logger.setLevelString("error")
    model = osim.Model(str(model_path))
    state = model.initSystem()
    shoulder = model.getCoordinateSet().get("r_shoulder_elev")
    elbow = model.getCoordinateSet().get("r_elbow_flex")
    muscles = model.getMuscles()
    start, stop, step = SWEEP_DEG
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(COLUMNS)
        for k in range(int(round((stop - start) / step))):
            sh = math.radians(start + k * step)
            shoulder.setValue(state, sh, False)
            elbow.setValue(state, 0.0, False)
            model.realizePosition(state)
            for name in MUSCLES:
                m = muscles.get(name)
                writer.writerow((sh, 0.0, name, m.getLength(state), m.computeMomentArm(state, shoulder), m.computeMomentArm(state, elbow)))
    print(f"wrote {out} ({osim.GetVersionAndDate()})")
RESTRICTED_DEG = (-30.0, 120.0)


@dataclass(frozen=True)
class Target:
    """One muscle's shoulder segment to be fitted."""

    muscle: str
    surface: str  # geom name
    side_site: str
    after_point: int  # the wrap sits between OpenSim path points after_point and after_point + 1
    kind: str  # "sphere" | "cylinder"
    body: str  # body carrying the surface and the side site
    approximates: str
    length_fit_max_deg: float  # MTU length is fitted up to this shoulder angle
    ignore_below_deg: float  # moment arms below this angle are not fitted
    outside_weight: float  # weight of moment-arm errors outside shoulder -30..120 deg
    length_tol_mm: float = 1.0  # MTU length errors beyond this are penalised (up to length_fit_max_deg)


TARGETS = {
    "TRIlong": Target(
        "TRIlong", "TRIlong_shoulder", "TRIlong_shoulder_side", 1, "sphere", "r_humerus",
        "TRIlonghh (WrapEllipsoid, r_humerus) chained with TRIlongglen (WrapCylinder, base)", 30.0, -90.0, 0.03,
    ),
    "BIClong": Target(
        "BIClong", "BIClong_shoulder", "BIClong_shoulder_side", 2, "cylinder", "r_humerus",
        "BIClonghh (WrapEllipsoid, r_humerus)", 180.0, -77.0, 0.3,
    ),
}


def euler_xyz_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Body-fixed X-Y-Z angles (rad) of a rotation matrix: R = Rx(a) Ry(b) Rz(c)."""
    b = math.asin(max(-1.0, min(1.0, rot[0, 2])))
    a = math.atan2(-rot[1, 2], rot[2, 2])
    c = math.atan2(-rot[0, 1], rot[0, 0])
    return np.array([a, b, c])


def unit(polar: float, azimuth: float) -> np.ndarray:
    return np.array([math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth), math.cos(polar)])


class Candidate:
    """The compiled Arm26 with one muscle's surface and side site exposed for fast editing."""

    def __init__(self, target: Target, wraps: WrapSet):
        self.t = target
        surfaces = dict(wraps.surfaces)
        surfaces[target.surface] = WrapSurface(target.surface, target.body, target.kind, (0.001, 0.002, 0.003), (0.1, 0.2, 0.3), 0.01, 0.04, target.approximates)
        sides = dict(wraps.side_sites)
        sides[target.side_site] = SideSite(target.side_site, target.body, (0.0, 0.0, 0.05))
        muscle_wraps = dict(wraps.muscle_wraps)
        others = tuple(w for w in muscle_wraps.get(target.muscle, ()) if w.after_point != target.after_point)
        muscle_wraps[target.muscle] = tuple(sorted(others + (PathWrapSpec(target.after_point, target.surface, target.side_site),), key=lambda w: w.after_point))
        self.wraps = WrapSet(surfaces, sides, muscle_wraps, wraps.provenance)
        root = build_mjcf(default_spec(), self.wraps)
        self.model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, target.surface)
        self.sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, target.side_site)
        self.tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, target.muscle)
        # Compiled models skip the local offset of geoms/sites that sat at their body origin;
        # these are edited in place, so make MuJoCo always apply their offsets.
        m.geom_sameframe[self.gid] = 0
        m.site_sameframe[self.sid] = 0
        path = _osim().muscle(target.muscle).path
        self.p0 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, path[target.after_point - 1].name)
        self.p1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, path[target.after_point].name)
        shoulder = next(j for j in _osim().joints if j.child_body == "r_humerus")
        # Parameters are relative to the shoulder centre, in the surface's body frame.
        self.origin = np.zeros(3) if target.body == "r_humerus" else shoulder.parent_translation.copy()

    @property
    def bounds(self) -> list[tuple[float, float]]:
        b = [(-0.05, 0.05)] * 3 + [(0.003, 0.04), (0.0, math.pi), (-math.pi, math.pi), (0.0, 3.0)]
        if self.t.kind == "cylinder":
            b += [(0.0, math.pi), (-math.pi, math.pi)]
        return b

    def geometry(self, p: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """(centre, radius, side-site position, rotation) in the body frame from parameters."""
        centre = self.origin + p[0:3]
        radius = float(p[3])
        side = centre + unit(p[4], p[5]) * p[6] * radius
        rot = np.eye(3)
        if self.t.kind == "cylinder":
            quat = np.zeros(4)
            mujoco.mju_quatZ2Vec(quat, unit(p[7], p[8]))
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, quat)
            rot = mat.reshape(3, 3)
        return centre, radius, side, rot

    def set(self, p: np.ndarray) -> None:
        centre, radius, side, rot = self.geometry(p)
        m = self.model
        m.geom_pos[self.gid] = centre
        m.geom_size[self.gid, 0] = radius
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        m.geom_quat[self.gid] = quat
        m.site_pos[self.sid] = side

    def sweep(self, shoulder: np.ndarray, want_gap: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MTU length (m), shoulder moment arm (m) and surface gap (m, where asked) at elbow 0."""
        m, d = self.model, self.data
        n = len(shoulder)
        length, moment, gap = np.empty(n), np.empty(n), np.zeros(n)
        jac = np.empty((m.ntendon, m.nv))
        for i, q in enumerate(shoulder):
            d.qpos[:] = (q, 0.0)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_tendon(m, d)
            tendon_jacobian(m, d, out=jac)  # ten_J is sparse, its layout version-dependent
            length[i] = d.ten_length[self.tid]
            moment[i] = -jac[self.tid, 0]
            if want_gap is not None and want_gap[i] and not self._wrapped():
                gap[i] = self._gap()
        return length, moment, gap

    def straight_moment_arm(self, shoulder: np.ndarray) -> np.ndarray:
        """Shoulder moment arm (m) of the straight segment P(after_point)-P(after_point + 1)."""
        m, d = self.model, self.data
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "r_shoulder_elev")
        out = np.empty(len(shoulder))
        for i, q in enumerate(shoulder):
            d.qpos[:] = (q, 0.0)
            mujoco.mj_kinematics(m, d)
            a, b = d.site_xpos[self.p0], d.site_xpos[self.p1]
            u = (b - a) / np.linalg.norm(b - a)
            # Only the distal point rides on the humerus (the proximal one is on base or humerus).
            vel = lambda x: np.cross(d.xaxis[jid], x - d.xanchor[jid])  # noqa: E731
            va = vel(a) if m.site_bodyid[self.p0] == m.site_bodyid[self.p1] else np.zeros(3)
            out[i] = -float(u @ (vel(b) - va))
        return out

    def _wrapped(self) -> bool:
        d = self.data
        adr, num = d.ten_wrapadr[self.tid], d.ten_wrapnum[self.tid]
        return bool(np.any(d.wrap_obj.ravel()[adr : adr + num] == self.gid))

    def _gap(self) -> float:
        d = self.data
        g, rot = d.geom_xpos[self.gid], d.geom_xmat[self.gid].reshape(3, 3)
        a, b = rot.T @ (d.site_xpos[self.p0] - g), rot.T @ (d.site_xpos[self.p1] - g)
        if self.t.kind == "cylinder":
            a[2] = b[2] = 0.0
        u = b - a
        s = float(np.clip(-(a @ u) / (u @ u), 0.0, 1.0))
        return max(0.0, float(np.linalg.norm(a + s * u)) - self.model.geom_size[self.gid, 0])

    def surface_json(self, p: np.ndarray) -> tuple[dict, dict]:
        centre, radius, side, rot = self.geometry(p)
        surface = {
            "body": self.t.body,
            "kind": self.t.kind,
            "pos": [float(x) for x in centre],
            "xyz_body_rotation": [float(x) for x in euler_xyz_from_matrix(rot)],
            "radius": radius,
            "length": 0.04 if self.t.kind == "cylinder" else 0.0,
            "approximates": self.t.approximates,
        }
        return surface, {"body": self.t.body, "pos": [float(x) for x in side]}


class Objective:
    """Scalar fit objective of one muscle (see the module docstring), in mm^2."""

    def __init__(self, cand: Candidate, ref: pd.DataFrame):
        self.c = cand
        t = cand.t
        deg = np.degrees(ref.shoulder_rad.to_numpy())
        self.q = ref.shoulder_rad.to_numpy()
        self.r_ref = 1e3 * ref.moment_arm_shoulder_m.to_numpy()
        self.l_ref = 1e3 * ref.mtu_length_m.to_numpy()
        inside = (deg >= RESTRICTED_DEG[0] - 1e-9) & (deg <= RESTRICTED_DEG[1] + 1e-9)
        self.w = np.where(inside, 1.0, t.outside_weight) * (deg >= t.ignore_below_deg - 1e-9)
        valid = deg >= t.ignore_below_deg - 1e-9
        self.lw = ((deg <= t.length_fit_max_deg + 1e-9) & valid).astype(float)
        # Above length_fit_max_deg only a loose band (the TRIlong bar there is 8 mm).
        self.lw_loose = ((deg > t.length_fit_max_deg + 1e-9) & valid & inside).astype(float)
        self.use_contact = True
        self.q_fine = np.radians(np.arange(-90.0, 180.0 + 1e-9, 0.5))
        # Where OpenSim's path is wrapped (moment arm off the straight segment's by > 0.5 mm).
        self.want = (np.abs(cand.straight_moment_arm(self.q) * 1e3 - self.r_ref) > 1.0) & inside & (self.w > 0)

    def terms(self, p: np.ndarray) -> dict[str, float]:
        c = self.c
        c.set(p)
        length, moment, gap = c.sweep(self.q, self.want)
        r = 1e3 * moment
        el = 1e3 * length
        out = {
            "moment_arm": float(np.sum(self.w * (r - self.r_ref) ** 2) / np.sum(self.w)),
            "length": float(
                np.sum(self.lw * np.maximum(0.0, np.abs(el - self.l_ref) - self.c.t.length_tol_mm) ** 2) / np.sum(self.lw)
                + 100.0 * np.sum(self.lw_loose * np.maximum(0.0, np.abs(el - self.l_ref) - 7.85) ** 2) / max(1.0, np.sum(self.lw_loose))
            ),
            "contact": float(0.01 * np.sum((1e3 * gap) ** 2)),
        }
        lf, mf, _ = c.sweep(self.q_fine)
        lf, rf = 1e3 * lf, 1e3 * mf
        mismatch = np.diff(lf) + 0.5 * (rf[1:] + rf[:-1]) * np.diff(self.q_fine)
        out["jumps"] = float(1e4 * np.sum(np.maximum(0.0, np.abs(mismatch) - 0.01) ** 2))
        out["moment_steps"] = float(np.sum(np.maximum(0.0, np.abs(np.diff(rf)) - 1.0) ** 2))
        out["max_mismatch_mm"] = float(np.max(np.abs(mismatch)))
        return out

    def __call__(self, p: np.ndarray) -> float:
        t = self.terms(p)
        return t["moment_arm"] + t["length"] + t["jumps"] + t["moment_steps"] + (t["contact"] if self.use_contact else 0.0)


def shoulder_reference(table: pd.DataFrame, muscle: str) -> pd.DataFrame:
    """OpenSim's rows of ``muscle`` at elbow 0, after checking the shoulder moment arm ignores the elbow."""
    rows = table[table.muscle == muscle]
    spread = rows.groupby("shoulder_rad").moment_arm_shoulder_m.agg(lambda x: x.max() - x.min()).max()
    if spread > 1e-12:
        raise SystemExit(f"{muscle}: shoulder moment arm depends on the elbow angle (spread {spread} m)")
    return rows[rows.elbow_rad == 0.0].sort_values("shoulder_rad").reset_index(drop=True)


def opensim_glitches(ref: pd.DataFrame, window: int = 9, threshold_mm: float = 5.0) -> np.ndarray:
    """Samples inside OpenSim's spurious wrap bands (moment arm > 5 mm off its running median).

    Catches e.g. BIClong at shoulder 29.50..29.64 deg, where OpenSim's path jumps 87 mm long
    and the moment arm flips sign; real steps of OpenSim's solution (< 4 mm) are kept.
    """
    r = 1e3 * ref.moment_arm_shoulder_m
    median = r.rolling(window, center=True, min_periods=1).median()
    return (np.abs(r - median) > threshold_mm).to_numpy()


def report(cand: Candidate, p: np.ndarray, refs: dict[str, pd.DataFrame]) -> dict[str, float]:
    """Restricted-range moment-arm RMS and length errors per reference set; worst 0.5 deg mismatch."""
    cand.set(p)
    out: dict[str, float] = {}
    for name, ref in refs.items():
        length, moment, _ = cand.sweep(ref.shoulder_rad.to_numpy())
        deg = np.degrees(ref.shoulder_rad.to_numpy())
        err_r = 1e3 * (moment - ref.moment_arm_shoulder_m.to_numpy())
        err_l = 1e3 * (length - ref.mtu_length_m.to_numpy())
        inside = (deg >= RESTRICTED_DEG[0] - 1e-9) & (deg <= RESTRICTED_DEG[1] + 1e-9)
        low = inside & (deg <= cand.t.length_fit_max_deg + 1e-9)
        out[f"{name}_moment_arm_rms_mm"] = float(np.sqrt(np.mean(err_r[inside] ** 2)))
        out[f"{name}_moment_arm_max_mm"] = float(np.max(np.abs(err_r[inside])))
        out[f"{name}_mtu_length_max_mm"] = float(np.max(np.abs(err_l[low])))
        out[f"{name}_mtu_length_max_mm_all_angles"] = float(np.max(np.abs(err_l[inside])))
    q_fine = np.radians(np.arange(-90.0, 180.0 + 1e-9, 0.5))
    lf, mf, _ = cand.sweep(q_fine)
    dq = np.diff(q_fine)
    mismatch = np.maximum(np.abs(np.diff(lf) + mf[:-1] * dq), np.abs(np.diff(lf) + mf[1:] * dq))
    out["max_jump_mm_0p5deg"] = float(1e3 * mismatch.max())
    return out


def fit(target: Target, wraps: WrapSet, sweep: pd.DataFrame, dense: pd.DataFrame, args: argparse.Namespace) -> tuple[dict, dict, dict]:
    ref_sweep = shoulder_reference(sweep, target.muscle)
    ref_sweep = ref_sweep[~opensim_glitches(ref_sweep)].reset_index(drop=True)
    ref_fit = ref_sweep.iloc[:: args.stride]
    ref_dense = shoulder_reference(dense, target.muscle)
    cand = Candidate(target, wraps)
    objective = Objective(cand, ref_fit)
    start = time.time()
    x, fx, seed = None, math.inf, None
    for s in args.seeds:
        res = differential_evolution(
            objective, cand.bounds, seed=s, maxiter=args.maxiter, popsize=15, tol=0.0, atol=0.0,
            polish=False, init="sobol", mutation=(0.5, 1.0), recombination=0.7,
        )
        # The contact pull only guides the search; the polish and the ranking go without it.
        objective.use_contact = False
        f0 = objective(res.x)
        best = minimize(objective, res.x, method="Nelder-Mead", options=dict(maxiter=args.polish, xatol=1e-9, fatol=1e-12, adaptive=True))
        xs, fs = (best.x, best.fun) if best.fun < f0 else (res.x, f0)
        objective.use_contact = True
        print(f"{target.muscle} seed {s}: objective {fs:.5f}", flush=True)
        if fs < fx:
            x, fx, seed = xs, fs, s
    objective.use_contact = False
    metrics = {"seed": seed, "objective": float(objective(x)), **{f"term_{k}": v for k, v in objective.terms(x).items()}, **report(cand, x, {"sweep": ref_sweep, "dense_5deg": ref_dense})}
    metrics["seconds"] = round(time.time() - start, 1)
    surface, side = cand.surface_json(x)
    print(f"{target.muscle}: {json.dumps(metrics, indent=1)}")
    return surface, side, metrics


def main() -> None:
    if sys.argv[1:2] == ["sweep"]:
        parser = argparse.ArgumentParser(description="OpenSim shoulder sweep (OpenSim venv)")
        parser.add_argument("sweep")
        parser.add_argument("--model", type=Path, default=REPO / "arm_models" / "data" / "arm26.osim")
        parser.add_argument("--out", type=Path, default=SWEEP)
        a = parser.parse_args()
        opensim_sweep(a.model, a.out)
        return
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sweep", type=Path, default=SWEEP, help="OpenSim shoulder sweep CSV (fit data)")
    parser.add_argument("--dense", type=Path, default=DENSE, help="OpenSim 5 deg grid CSV (checked, not fitted)")
    parser.add_argument("--stride", type=int, default=2, help="fit every n-th sweep sample (2: every 0.5 deg)")
    parser.add_argument("--out", type=Path, default=WRAPS_PATH, help="wraps JSON to write")
    parser.add_argument("--muscles", default="TRIlong,BIClong", help="which shoulder wraps to fit")
    parser.add_argument("--seeds", type=lambda t: [int(x) for x in t.split(",")], default=[2], help="DE seeds; the best objective wins")
    parser.add_argument("--maxiter", type=int, default=200, help="differential-evolution generations")
    parser.add_argument("--length-tol", type=float, help="override the target's length tolerance (mm, exploration)")
    parser.add_argument("--surface", help="override the surface as KIND@BODY, e.g. cylinder@base (exploration)")
    parser.add_argument("--polish", type=int, default=4000, help="Nelder-Mead iterations after the search")
    args = parser.parse_args()

    sweep = pd.read_csv(args.sweep)
    dense = pd.read_csv(args.dense)
    wraps = load_wraps(WRAPS_PATH)
    raw = json.loads(WRAPS_PATH.read_text())
    fitted = {}
    for name in args.muscles.split(","):
        target = TARGETS[name]
        if args.length_tol is not None:
            target = replace(target, length_tol_mm=args.length_tol)
        if args.surface:
            kind, body = args.surface.split("@")
            target = replace(target, kind=kind, body=body)
        surface, side, metrics = fit(target, wraps, sweep, dense, args)
        raw["surfaces"].pop({"TRIlong": "TRIlong_shoulder", "BIClong": "BIClong_shoulder"}[name], None)
        raw["surfaces"][target.surface] = surface
        raw.setdefault("side_sites", {})[target.side_site] = side
        others = [w for w in raw["muscle_wraps"].get(name, []) if w["after_point"] != target.after_point]
        raw["muscle_wraps"][name] = sorted(
            others + [{"after_point": target.after_point, "surface": target.surface, "side_site": target.side_site}],
            key=lambda w: w["after_point"],
        )
        fitted[name] = metrics
    raw["provenance"] = (
        "TRI: OpenSim's WrapCylinder as is. Shoulder surfaces fitted by tools/fit_arm26_wraps.py "
        f"(seeds {args.seeds}, maxiter {args.maxiter}) to OpenSim 4.6 shoulder moment arms on "
        "tests/data/arm26_geometry/arm26_shoulder_sweep_opensim.csv (elbow 0, every 0.25 deg, off the 5 deg grid); "
        "fit_metrics: restricted-range (-30..120 deg) figures on that sweep and on the unseen 5 deg grid."
    )
    raw.setdefault("fit_metrics", {}).update(fitted)
    args.out.write_text(json.dumps(raw, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
