"""The chapter-5/6 predictor controller on the Arm26 arm, and the static limits of the arm.

References: dissertation section 5.9 (elbow set-up, Figs. 5.14-5.17: |y - y_m| within 0.5 s,
the 300 s run's mean/std of |y_m - y| = 1.81/2.48 deg, the Millard plant without retuning),
Fig. 5.18 (predictor against the chapter-2 ASMC), section 6.2 (MIMO law); the bars of issue 5.
Physical limits come from ``fes_bench.plant.feasibility`` (the plant's own static muscle forces,
moment arms and gravity), checked here against the box formula for one joint.

Figures of the full runs on the Arm26 wraps fitted to OpenSim (docs/predictor.md; the tests
shorten some):
* sine 25 sin t + 90 deg, section-5.9 parameters: max |y - y_m| 0.013 deg after 0.5 s, RMS
  y - r 0.67 deg after 1 s, command saturated 99 %; ``tuned``: 0.39 deg, 0.18 deg, 0.1 %.
* fast 15 tanh(3 sin 5t) + 70 deg, 300 s: section 5.9 mean/std |y_m - y| 0.028/0.024 deg
  (saturated 99 %: (5.50) pulls y_m onto y), |r - y| 1.69/1.39 deg; ``tuned`` 0.29/0.19 deg
  against y_m (saturated 1.2 %), |r - y| 1.03/1.02 deg, RMS 1.44 deg.
* Millard: RMS y - y_m 0.012 deg, y - r 13.6 deg (static limit 99 deg); ``reachable``
  (55-95 deg) RMS y - r 3.67 deg; ``all_flexors`` (BIClong and BICshort added to the agonists,
  and TRIlong to the antagonists, the controller unchanged) RMS y - r 2.73 deg, y - y_m 0.022 deg;
  the unsaturated reference model alone lags r by 1.65 deg.
* MIMO ``reachable`` (20 s): RMS after 2 s 0.10 deg (shoulder), 0.24 deg (elbow), unsaturated;
  with F = I (no decoupling) 3.6 / 2.5 deg, the shoulder command saturated 62 %.
* Fig. 5.18 reference: RMS after 1 s 0.94 deg (section 5.9), 0.12 deg (``tuned``), 0.57 deg
  (ASMC); settling into 1 deg 9.99 s, 0 s, 1.25 s.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from fes_bench.run.load import load_protocol
from fes_bench.controllers.predictor import PredictorDesign, initial_state, predictor_step
from fes_bench.plant.feasibility import StaticArm, static_arm
from fes_bench.run.runner import RunResult
from fes_bench.run.protocol_run import run_protocol

ROOT = Path(__file__).resolve().parents[3]
PROTOCOLS = ROOT / "protocols"
ELBOW = "r_elbow_flex"
SHOULDER = "r_shoulder_elev"


def run(name: str, sets: list[str] | None = None, variant: str | None = None) -> RunResult:
    return run_protocol(load_protocol(PROTOCOLS / f"{name}.yaml", sets or [], variant))


def deg(result: RunResult, column: str) -> np.ndarray:
    return np.degrees(result.timeseries[column].to_numpy())


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def saturated(result: RunResult, joint: str = ELBOW) -> float:
    return result.metrics[f"controller.{result.info['controller']}"]["saturated_fraction"][joint]


# --------------------------------------------------------------------------- feasibility


@pytest.fixture(scope="module")
def millard_arm() -> StaticArm:
    return static_arm(load_protocol(PROTOCOLS / "predictor_elbow_millard.yaml"))


def test_capacity_of_one_joint_is_the_box_formula(millard_arm: StaticArm) -> None:
    """With one free joint the LP has no equality constraint: the largest net moment is every
    muscle at the end of its force range that helps, sum_i max(r_i F_min,i, r_i F_max,i)."""
    assert millard_arm.excitable.tolist() == [m in ("TRIlat", "TRImed", "BRA") for m in millard_arm.muscles]
    c = millard_arm.capacity({ELBOW: math.radians(90.0)})
    r = c.moment_arms[:, 0]
    box_hi = np.sum(np.maximum(r * c.force_min, r * c.force_max))
    box_lo = np.sum(np.minimum(r * c.force_min, r * c.force_max))
    # HiGHS solves to ~1e-9 relative; 1e-6 N m is far below anything the tests read
    assert c.max_torque[0] == pytest.approx(box_hi, abs=1e-6)
    assert c.min_torque[0] == pytest.approx(box_lo, abs=1e-6)
    # muscles outside the mapping cannot be excited: their force range is a point
    fixed = ~millard_arm.excitable
    np.testing.assert_array_equal(c.force_min[fixed], c.force_max[fixed])
    # the static tendon force grows with activation (what makes the box [F(a_min), F(1)] exact)
    muscles = millard_arm.engine.muscles
    forces = np.array([muscles.equilibrium(np.full(6, a), c.mtu_length).tendon_force for a in np.linspace(0.01, 1, 12)])
    assert np.all(np.diff(forces, axis=0) >= -1e-9)


def test_millard_elbow_cannot_be_held_above_99_deg(millard_arm: StaticArm) -> None:
    """Section 5.9's Millard muscles (BRA l0 = 0.05 m, lTs = 0.09 m): the elbow flexion moment
    at full BRA activation, net of the triceps' passive pull, falls below gravity between 99
    and 100 deg; at 110 deg the net is -3.8 N m. The reference's 80-120 deg is half unreachable."""
    margins = {a: millard_arm.capacity({ELBOW: math.radians(a)}).margin[0] for a in (80, 95, 99, 100, 110, 120)}
    assert margins[80] > 5.0 and margins[95] > 2.0 and margins[99] > 0.0
    assert margins[100] < 0.0 and margins[110] < -5.0 and margins[120] < -5.0
    c100 = millard_arm.capacity({ELBOW: math.radians(100.0)})
    assert c100.gravity_torque[0] == pytest.approx(2.69, abs=0.01)  # N m, forearm and hand
    assert c100.max_torque[0] == pytest.approx(2.37, abs=0.01)
    assert not c100.holdable
    c110 = millard_arm.capacity({ELBOW: math.radians(110.0)})
    assert c110.max_torque[0] == pytest.approx(-3.80, abs=0.01)
    lo, hi = millard_arm.holdable_range(ELBOW, np.radians(np.arange(80.0, 121.0, 1.0)))
    assert math.degrees(hi) == pytest.approx(99.0)


def test_arm26_shoulder_cannot_follow_the_chapter_2_reference() -> None:
    """At shoulder 30 / elbow 70 deg gravity asks 6.57 N m of the shoulder, the muscles give at
    most 5.78 N m with the elbow balanced. The LP's optimum is checked against the vertices of
    its feasible set: with one equality (the elbow's balance) and box bounds, a vertex has every
    force but at most one at a bound. The ``reachable`` task (shoulder 5 +- 8 deg, elbow 40-100
    deg) stays holdable at its corners."""
    arm = static_arm(load_protocol(PROTOCOLS / "predictor_arm26_mimo.yaml"))
    c = arm.capacity(np.radians([30.0, 70.0]))
    r, lo, hi = c.moment_arms, c.force_min, c.force_max
    best = -math.inf
    for k in range(r.shape[0]):
        others = [i for i in range(r.shape[0]) if i != k]
        for corner in itertools.product(*[(lo[i], hi[i]) for i in others]):
            f = np.empty(r.shape[0])
            f[others] = corner
            f[k] = (c.gravity_torque[1] - r[others, 1] @ f[others]) / r[k, 1]  # every muscle crosses the elbow
            if lo[k] - 1e-9 <= f[k] <= hi[k] + 1e-9:  # N, round-off on a force at its bound
                best = max(best, float(r[:, 0] @ f))
    assert c.max_torque[0] == pytest.approx(best, abs=1e-6)  # HiGHS to ~1e-9 relative
    assert c.gravity_torque[0] == pytest.approx(6.57, abs=0.01)  # N m, the bodies' (unchanged by the wraps)
    # The figure docs/predictor.md quotes, on the wraps fitted to OpenSim (4.76 N m on the
    # placeholder wraps before); 0.01 N m is its rounding.
    assert c.max_torque[0] == pytest.approx(5.78, abs=0.01)
    assert not c.holdable
    for sh, el in ((13.0, 100.0), (13.0, 40.0), (-3.0, 100.0), (-3.0, 40.0)):
        assert arm.capacity(np.radians([sh, el])).holdable, (sh, el)
    # measured: holdable up to 28.0 deg at elbow 70 deg and 16.0 deg at elbow 100 deg
    _, hi70 = arm.holdable_range(SHOULDER, np.radians(np.arange(0.0, 50.0, 0.5)), {ELBOW: math.radians(70.0)})
    _, hi100 = arm.holdable_range(SHOULDER, np.radians(np.arange(0.0, 50.0, 0.5)), {ELBOW: math.radians(100.0)})
    assert 25.0 < math.degrees(hi70) < 30.0 and 15.0 < math.degrees(hi100) < 20.0


def test_feasibility_rejects_bad_input(millard_arm: StaticArm) -> None:
    with pytest.raises(ValueError, match="excitable muscle"):
        StaticArm(millard_arm.engine, ["BRA", "DELT1"])
    with pytest.raises(ValueError, match="missing"):
        millard_arm.capacity({SHOULDER: 0.0})
    with pytest.raises(ValueError, match="1 angles"):
        millard_arm.capacity([0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        millard_arm.capacity([math.nan])
    with pytest.raises(ValueError, match="not free"):
        millard_arm.holdable_range(SHOULDER, [0.0])


# --------------------------------------------------------------------------- the law in the limit


def lti_equivalent(params: dict, w: float) -> complex:
    """u / y of the law when the prediction is exact: with x_hat = x, (5.25) reads
    tau = -k_C ((s + k_p) s^n / Delta(s) + lambda_{n-1}) y and u = Delta(s) / Lambda(s) tau."""
    delta = np.asarray(params["filter_polynomial"], float)
    lam = np.asarray(params["control_polynomial"], float)
    s = 1j * w
    n = delta.size - 1
    return -params["k_c"] * (delta[1] * np.polyval(delta, s) + (s + 1.0) * s**n) / np.polyval(lam, s)


def test_fast_adaptation_makes_the_law_an_lti_filter_of_y() -> None:
    """Why the arm tuning is loop shaping: the controller's response to a small sinusoidal y
    (no saturation, u fed back as applied) matches the exact-prediction limit within 5 % up to
    the tremor band (measured 0.2 % at 3 rad/s, 3.4 % at 31 rad/s) and 15 % at 100 rad/s (11 %:
    the prediction loop, ~630 rad/s, lags 6 deg there)."""
    params = {"filter_polynomial": [1, 12, 54, 108, 81], "control_polynomial": [1, 9, 27, 27, 0],
              "k_c": 0.35, "gamma": 4e5, "h0": 0.1, "u_max": 1e9}
    design = PredictorDesign.from_params(params, 1e-3)
    for w, tolerance in ((3.0, 0.05), (31.4, 0.05), (100.0, 0.15)):
        state = initial_state(design, [1.57], [1.57])
        n = int(round((2.0 + 8 * 2 * math.pi / w) / 1e-3))
        u, us, ys = 0.0, [], []
        for k in range(1, n + 1):
            y = 1.57 + 1e-4 * math.sin(w * k * 1e-3)
            state, u_s, _ = predictor_step(design, state, np.array([y]), np.array([u]), np.array([1.57]), 1e-3)
            u = float(u_s[0])
            us.append(u)
            ys.append(y - 1.57)
        t = np.arange(1, n + 1) * 1e-3
        keep = t > 2.0
        basis = np.exp(-1j * w * t[keep])
        measured = (np.asarray(us)[keep] @ basis) / (np.asarray(ys)[keep] @ basis)
        expected = lti_equivalent(params, w)
        assert abs(measured / expected - 1.0) < tolerance, (w, measured, expected)


# --------------------------------------------------------------------------- elbow, bars 2-5


@pytest.mark.parametrize("variant", [None, "tuned"])
def test_elbow_sine_converges_and_tracks(variant: str | None) -> None:
    """Bar 2: y, y_hat and y_m within 2 deg of each other from 0.5 s; RMS y - r <= 1 deg after 1 s
    (measured against the desired reference too: under saturation y_m follows y, eq. 5.50)."""
    res = run("predictor_elbow_sine", ["simulation.duration=5.0"], variant)
    t = res.timeseries["time"].to_numpy()
    y, ym, yhat, r = (deg(res, f"{c}.{ELBOW}") for c in ("q", "reference_model", "prediction", "reference"))
    late = t >= 0.5
    assert np.max(np.abs(y - ym)[late]) <= 2.0
    assert np.max(np.abs(y - yhat)[late]) <= 2.0
    assert rms((y - r)[t >= 1.0]) <= 1.0
    if variant == "tuned":  # a proportional command, not bang-bang
        assert saturated(res) < 0.01
    else:
        assert saturated(res) > 0.9


@pytest.mark.parametrize("variant", [None, "tuned"])
def test_fast_reference_error_statistics(variant: str | None) -> None:
    """Bar 3 on a 30 s window (the 300 s figures are in the benchmark and the docstring):
    mean and std of |y_m - y| below the dissertation's 1.81 and 2.48 deg, finite to the end."""
    res = run("predictor_elbow_fast", ["simulation.duration=30.0"], variant)
    df = res.timeseries
    assert np.isfinite(df.select_dtypes("number").to_numpy()).all()
    e = np.abs(deg(res, f"reference_model.{ELBOW}") - deg(res, f"q.{ELBOW}"))
    assert e.mean() <= 1.81 and e.std() <= 2.48
    er = np.abs(deg(res, f"reference.{ELBOW}") - deg(res, f"q.{ELBOW}"))[df["time"].to_numpy() >= 1.0]
    # against the desired reference too (30 s: section 5.9 1.54 / 1.22 deg, tuned 1.13 / 1.13 deg)
    assert er.mean() <= 1.81 and er.std() <= 2.48
    if variant == "tuned":
        assert saturated(res) < 0.02


def reference_model_alone(result: RunResult) -> np.ndarray:
    """y_m (deg) of the unsaturated reference model (5.2) fed the desired r: what the controller
    steers towards, whatever it does."""
    p = result.protocol
    design = PredictorDesign.from_params(dict(p.controller.params), 1.0 / p.controller.rate_hz)
    t = result.timeseries["time"].to_numpy()
    r = result.timeseries[f"reference.{ELBOW}"].to_numpy()
    x0 = initial_state(design, [r[0]], [r[0]]).x_m[0]
    _, y, _ = scipy.signal.lsim((design.a_m, design.k_g * design.b_m[:, None], design.c_m[None, :], 0.0), r, t, X0=x0)
    return np.degrees(y)


def test_millard_without_retuning() -> None:
    """Bar 4. Stable for the whole run and RMS y - y_m after 1 s within 3 deg, as the
    dissertation measures it (saturated, so y_m is pulled onto y by (5.50)). Against r the bar
    cannot be met: r reaches 120 deg, the elbow stays near its 99 deg static limit. On the
    ``reachable`` variant the error is 3.7 deg RMS: 1.65 deg is the unsaturated reference
    model's own lag behind this 40 deg square-ish wave, the rest the weak Millard BRA's speed."""
    res = run("predictor_elbow_millard")
    t = res.timeseries["time"].to_numpy()
    assert np.isfinite(res.timeseries.select_dtypes("number").to_numpy()).all()
    y, ym, r = (deg(res, f"{c}.{ELBOW}") for c in ("q", "reference_model", "reference"))
    late = t >= 1.0
    assert rms((y - ym)[late]) <= 3.0
    assert r.max() > 119.0 and y.max() < 104.0  # static limit 99 deg (test above), transients
    assert rms((y - r)[late]) > 10.0  # measured 13.5
    reach = run("predictor_elbow_millard", variant="reachable")
    assert np.isfinite(reach.timeseries.select_dtypes("number").to_numpy()).all()
    y, r = deg(reach, f"q.{ELBOW}"), deg(reach, f"reference.{ELBOW}")
    lag = rms((reference_model_alone(reach) - r)[late])
    assert 1.5 < lag < 1.8  # Delta = (s+10)^4, k_p = 1: measured 1.65 deg
    assert lag < rms((y - r)[late]) < 4.5  # measured 3.67 deg: the bar's 3 deg is not met


def test_millard_with_every_elbow_flexor_meets_the_bar() -> None:
    """Bar 4 against r: what stops section 5.9's mapping is BRA's strength, not the controller.
    The same controller (section 5.9's parameters, not retuned) given every muscle that crosses
    the elbow (agonists BRA, BIClong, BICshort; antagonists TRIlat, TRImed and TRIlong, which
    with the shoulder locked acts on the elbow only) follows the whole 80-120 deg reference:
    RMS y - r after 1 s within the bar's 3 deg with margin (measured 2.73 deg on the locked
    stack; 2.99-3.02 deg without TRIlong, which sat on the bar), y - y_m 0.022 deg: the command is
    saturated 99 % of the time, so the error is the muscles' speed. Stable to the end.

    The 2.85 deg assertion is the bar less 5 %: a figure closer to 3 deg than that flips with a
    floating-point library version (issue 13), so it would not count as meeting the bar."""
    res = run("predictor_elbow_millard", variant="all_flexors")
    t = res.timeseries["time"].to_numpy()
    assert np.isfinite(res.timeseries.select_dtypes("number").to_numpy()).all()
    y, ym, r = (deg(res, f"{c}.{ELBOW}") for c in ("q", "reference_model", "reference"))
    late = t >= 1.0
    assert y.max() > 119.0  # above the 99 deg that BRA alone can hold
    assert rms((y - ym)[late]) <= 0.1
    assert rms((y - r)[late]) <= 2.85


def test_predictor_against_asmc_on_fig_5_18() -> None:
    """Bar 5 (Fig. 5.18, ``predictor_vs_asmc_elbow``: the ASMC chain is the default, settling
    band 1 deg): the predictor tuned for the arm, measuring only the angle, settles sooner and
    tracks -35 cos(pi t) + 70 deg better than the full-state chapter-2 chain (RMS after 1 s
    measured 0.14 against 0.57 deg); section 5.9's parameters track to 0.93 deg, their peaks
    grazing 2.7 deg, so they never stay inside 1 deg."""
    results = {v or "asmc": run("predictor_vs_asmc_elbow", variant=v) for v in (None, "predictor", "tuned")}

    def after_1s(result: RunResult) -> float:
        t = result.timeseries["time"].to_numpy()
        return rms((deg(result, f"q.{ELBOW}") - deg(result, f"reference.{ELBOW}"))[t >= 1.0])

    errors = {v: after_1s(res) for v, res in results.items()}
    settling = {v: res.metrics[ELBOW]["settling_time_s"] for v, res in results.items()}
    assert all(e < 1.5 for e in errors.values()), errors
    assert settling["asmc"] is not None and settling["tuned"] is not None
    assert errors["tuned"] < errors["asmc"] and settling["tuned"] < settling["asmc"]


# --------------------------------------------------------------------------- MIMO, bar 6


@pytest.fixture(scope="module")
def mimo_reachable() -> RunResult:
    return run("predictor_arm26_mimo", ["simulation.duration=10.0"], "reachable")


def test_mimo_tracks_the_reachable_task(mimo_reachable: RunResult) -> None:
    """Bar 6 on the ``reachable`` variant (shortened to 10 s): RMS y - r after 2 s <= 3 deg at
    each joint (measured 0.08 and 0.23 deg), FES excitations in [0, 1] and never clipped, the
    commands off their bounds."""
    res = mimo_reachable
    df = res.timeseries
    late = df["time"].to_numpy() >= 2.0
    assert np.isfinite(df.select_dtypes("number").to_numpy()).all()
    for j in (SHOULDER, ELBOW):
        assert rms((deg(res, f"q.{j}") - deg(res, f"reference.{j}"))[late]) <= 3.0, j
        assert saturated(res, j) < 0.01, j
    fes = df[[c for c in df.columns if c.startswith("excitation_fes.")]].to_numpy()
    assert fes.min() >= 0.0 and fes.max() <= 1.0
    assert not df[[c for c in df.columns if c.startswith("excitation_clipped.")]].to_numpy().any()


def test_mimo_needs_the_decoupling(mimo_reachable: RunResult) -> None:
    """With F = I (the elbow channel blind to BIClong's elbow moment) the same gains track the
    shoulder ~35 times worse (measured 2.8 against 0.08 deg RMS), its command saturated 60 %."""
    identity = "[[0, 0, 0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0, 1]]"
    sets = ["simulation.duration=10.0",
            "controller.params.beta_min=[[0, 0, 0, 1, 0, 0, 0, -0.02], [0, 0, 0, -0.02, 0, 0, 0, 1]]",
            "controller.params.beta_max=[[0, 0, 0, 1, 0, 0, 0, 0.02], [0, 0, 0, 0.02, 0, 0, 0, 1]]",
            f"controller.params.beta_0={identity}"]
    res = run("predictor_arm26_mimo", sets, "reachable")
    late = res.timeseries["time"].to_numpy() >= 2.0

    def shoulder_rms(result: RunResult) -> float:
        return rms((deg(result, f"q.{SHOULDER}") - deg(result, f"reference.{SHOULDER}"))[late])

    assert shoulder_rms(res) > 10.0 * shoulder_rms(mimo_reachable)
    assert saturated(res, SHOULDER) > 0.3


def test_mimo_dissertation_references_are_lost_where_the_arm_cannot_hold() -> None:
    """The chapter-2 references: the shoulder reference passes the holdable limit (~28 deg at
    elbow 70) at t ~ 0; the arm follows while it can and falls, so the bar cannot be met."""
    res = run("predictor_arm26_mimo", ["simulation.duration=6.0"])
    late = res.timeseries["time"].to_numpy() >= 2.0
    assert rms((deg(res, f"q.{SHOULDER}") - deg(res, f"reference.{SHOULDER}"))[late]) > 10.0
    assert saturated(res, SHOULDER) > 0.9  # BIClong at full, and still falling
