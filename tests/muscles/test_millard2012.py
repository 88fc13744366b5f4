"""Millard2012EquilibriumMuscle (``muscles.millard2012``).

Reference: OpenSim 4.6 ``Model.equilibrateMuscles`` on Arm26 with each Thelen2003Muscle
swapped for a Millard2012EquilibriumMuscle (``tests/data/arm26_equilibrium_opensim.csv``,
rows ``model=millard``) and OpenSim 4.6's forward run of the same model
(``tests/data/forward_elbow_slow_millard_opensim.csv``; provenance of both in
``tests/data/README.md``), and the equations of OpenSim's ``Millard2012EquilibriumMuscle.cpp``
(damped force balance, classic Hill inverse, rigid tendon, fiber clamping) checked against
the curves of ``muscles.bezier``.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from arm_models.osim import read_osim
from muscles import Millard2012EquilibriumMuscle, Millard2012Properties, get_muscle_model
from muscles.millard2012 import MIN_NONZERO_DAMPING_COEFFICIENT

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
# Properties the reference copied from each Arm26 Thelen2003Muscle; the rest are defaults.
COPIED = (
    "max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal",
    "max_contraction_velocity", "activation_time_constant", "deactivation_time_constant",
)


def arm26_properties(**overrides: object) -> list[Millard2012Properties]:
    osim = read_osim(ROOT / "arm_models" / "data" / "arm26.osim")
    copied = [{k: m.properties[k] for k in COPIED} for m in osim.muscles]
    return [
        Millard2012Properties(name=m.name, **c, **overrides)  # type: ignore[arg-type]
        for m, c in zip(osim.muscles, copied)
    ]


PROPS = arm26_properties()
MODEL = Millard2012EquilibriumMuscle(PROPS)
F0 = np.array([p.max_isometric_force for p in PROPS])
L0 = np.array([p.optimal_fiber_length for p in PROPS])


def load_reference(name: str, n_rows: int) -> pd.DataFrame:
    """Millard rows, one line per (posture, activation), one column block per muscle."""
    df = pd.read_csv(DATA / name)
    df = df[df.model == "millard"].drop(columns="model")
    assert len(df) == n_rows  # every row of the reference
    wide = df.pivot(index=["shoulder_rad", "elbow_rad", "activation"], columns="muscle")
    return wide.reindex(columns=list(MODEL.names), level=1)


@pytest.fixture(scope="module")
def reference() -> pd.DataFrame:
    # Shoulder 0 and 90 deg x elbow 0..130 deg x 5 activations x 6 muscles.
    return load_reference("arm26_equilibrium_opensim.csv", 2 * 14 * 5 * 6)


# The reference grid, and the lead's extra grid (shoulder -45/45/135 deg x 7 elbow angles x
# activations 0.05/0.5/0.9; provenance in tests/data/opensim_extra/README.md).
EQUILIBRIUM_FILES = [("arm26_equilibrium_opensim.csv", 840), ("opensim_extra/arm26_equilibrium_extra_opensim.csv", 378)]


# ----------------------------------------------------------------------------- bar 1
@pytest.mark.parametrize("name, n_rows", EQUILIBRIUM_FILES)
def test_static_equilibrium_matches_opensim(name: str, n_rows: int) -> None:
    reference = load_reference(name, n_rows)
    a = reference.index.get_level_values("activation").to_numpy()[:, None]
    lmt = reference["mtu_length_m"].to_numpy()
    q = MODEL.equilibrium(a, lmt)  # shape (n_postures x n_activations, 6): broadcast
    assert q.tendon_force.shape == lmt.shape
    # Both solvers stop at |F_m cos(alpha) - F_t| < 1e-8 F0 after the same Newton iterates,
    # so they agree to round-off (measured: 6e-13 F0, 6e-15 m); 1e-7 leaves room for
    # a different summation order, far inside the 1% F0 / 0.5 mm bar.
    np.testing.assert_allclose(q.tendon_force / F0, reference["tendon_force_n"].to_numpy() / F0, rtol=0, atol=1e-7)
    np.testing.assert_allclose(q.fiber_length, reference["fiber_length_m"].to_numpy(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(q.pennation_angle, reference["pennation_rad"].to_numpy(), rtol=0, atol=1e-8)
    np.testing.assert_allclose(
        q.active_fiber_force / F0, reference["active_fiber_force_n"].to_numpy() / F0, rtol=0, atol=1e-7
    )
    # OpenSim's passive force includes the damping force (zero at equilibrium up to the
    # velocity solver's 1e-10 F0 tolerance).
    np.testing.assert_allclose(
        q.passive_fiber_force / F0, reference["passive_fiber_force_n"].to_numpy() / F0, rtol=0, atol=1e-7
    )


def test_batch_of_instances(reference: pd.DataFrame) -> None:
    stronger = [p.replace(max_isometric_force=2.0 * p.max_isometric_force) for p in PROPS]
    batch = Millard2012EquilibriumMuscle([PROPS, stronger])
    assert batch.batch_shape == (2,)
    lmt = reference["mtu_length_m"].to_numpy()[:10]
    q = batch.equilibrium(0.5, lmt[:, None, :])  # (10, 2, 6)
    single = MODEL.equilibrium(0.5, lmt)
    np.testing.assert_array_equal(q.tendon_force[:, 0], single.tendon_force)
    assert np.all(q.tendon_force[:, 1] > q.tendon_force[:, 0])


# ----------------------------------------------------------------------------- properties
def test_defaults_are_opensims() -> None:
    p = Millard2012Properties(name="m", max_isometric_force=100.0, optimal_fiber_length=0.1, tendon_slack_length=0.2)
    expected = dict(
        fiber_damping=0.1, default_activation=0.05, minimum_activation=0.01, activation_time_constant=0.01,
        deactivation_time_constant=0.04, maximum_pennation_angle=math.acos(0.1), ignore_tendon_compliance=False,
        min_norm_active_fiber_length=0.47 - 0.0259, transition_norm_fiber_length=0.73,
        max_norm_active_fiber_length=1.8123, shallow_ascending_slope=0.8616, minimum_value=0.1,
        concentric_slope_at_vmax=0.0, concentric_slope_near_vmax=0.25, isometric_slope=5.0,
        eccentric_slope_at_vmax=0.0, eccentric_slope_near_vmax=0.15, max_eccentric_velocity_force_multiplier=1.4,
        concentric_curviness=0.6, eccentric_curviness=0.9, fiber_strain_at_zero_force=0.0,
        fiber_strain_at_one_norm_force=0.7, tendon_strain_at_one_norm_force=0.049,
    )
    assert {k: getattr(p, k) for k in expected} == expected
    assert p.use_fiber_damping and p.fiber_damping_in_use == 0.1
    assert get_muscle_model("millard") is Millard2012EquilibriumMuscle and Millard2012EquilibriumMuscle.kind == 2
    # Floor: the active force-length minimum (0.4441 l0) beats the pennation limit here.
    assert p.minimum_fiber_length() == pytest.approx(0.4441 * 0.1, rel=1e-15)


def test_curves_follow_opensims_finalize_rules() -> None:
    base = PROPS[5]  # BRA
    damped = base.curves()
    classic = base.replace(fiber_damping=0.0).curves()
    # Damped: fal minimum 0.1 -> 0; classic Hill: kept at (at least) 0.1.
    assert float(damped.active_force_length(0.3)) == 0.0
    assert float(classic.active_force_length(0.3)) == pytest.approx(0.1, abs=1e-15)
    # Classic Hill: f_v end slopes raised to half the near-vmax slopes, so it is invertible.
    assert (classic.force_velocity.dydx0, classic.force_velocity.dydx1) == (0.125, 0.075)
    assert (damped.force_velocity.dydx0, damped.force_velocity.dydx1) == (0.0, 0.0)
    # Tendon and passive fiber use OpenSim's fitted optional parameters when unset.
    assert float(damped.tendon_force_length.derivative(1.049)) == pytest.approx(1.375 / 0.049, rel=1e-12)
    explicit = base.replace(
        tendon_stiffness_at_one_norm_force=1.375 / 0.049, tendon_norm_force_at_toe_end=2 / 3, tendon_curviness=0.5
    ).curves()
    np.testing.assert_array_equal(explicit.tendon_force_length.packed[7:], damped.tendon_force_length.packed[7:])
    below = base.replace(fiber_damping=0.5 * MIN_NONZERO_DAMPING_COEFFICIENT)
    assert not below.use_fiber_damping and below.fiber_damping_in_use == 0.0


@pytest.mark.parametrize(
    "prop, value",
    [
        ("fiber_damping", -0.1),
        ("max_isometric_force", 0.0),
        ("maximum_pennation_angle", 2.0),
        ("ignore_tendon_compliance", 1),
        ("min_norm_active_fiber_length", 0.8),
        ("max_norm_active_fiber_length", 0.9),
        ("shallow_ascending_slope", 5.0),
        ("minimum_value", -0.1),
        ("concentric_slope_near_vmax", 1.0),
        ("isometric_slope", 0.5),
        ("max_eccentric_velocity_force_multiplier", 1.0),
        ("eccentric_curviness", 1.5),
        ("fiber_strain_at_one_norm_force", -0.1),
        ("tendon_strain_at_one_norm_force", 0.0),
        ("default_activation", 1.5),
        ("fiber_curviness", 0.5),  # optional parameters: all or none
        ("tendon_curviness", float("nan")),
    ],
)
def test_invalid_properties_raise_naming_muscle_and_property(prop: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"'BRA'.*{prop}"):
        PROPS[5].replace(**{prop: value})


def test_classic_hill_needs_minimum_activation() -> None:
    with pytest.raises(ValueError, match="'BRA'.*minimum_activation"):
        PROPS[5].replace(fiber_damping=0.0, minimum_activation=0.0)
    PROPS[5].replace(minimum_activation=0.0)  # the damped model allows a = 0


# ----------------------------------------------------------------------------- bar 3
def independent_state(props: Millard2012Properties, lf: np.ndarray, lmt: np.ndarray) -> dict[str, np.ndarray]:
    """Pennation, tendon length and multipliers from the curves and the geometry."""
    c = props.curves()
    alpha = np.arcsin(props.optimal_fiber_length * math.sin(props.pennation_angle_at_optimal) / lf)
    tl = lmt - lf * np.cos(alpha)
    ln = lf / props.optimal_fiber_length
    return dict(cos=np.cos(alpha), fal=c.active_force_length(ln), fpe=c.fiber_force_length(ln),
                fse=c.tendon_force_length(tl / props.tendon_slack_length))


def random_states(model: Millard2012EquilibriumMuscle, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Activations, fiber lengths and MTU lengths around equilibrium, in the muscles' range."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.01, 1.0, (n, 6))
    lmt = rng.uniform(0.85, 1.15, (n, 6)) * np.array([p.tendon_slack_length + p.optimal_fiber_length for p in PROPS])
    lf = model.equilibrium(a, lmt).fiber_length * rng.uniform(0.95, 1.05, (n, 6))
    return a, lf, lmt


def test_damped_fiber_velocity_satisfies_the_force_balance() -> None:
    a, lf, lmt = random_states(MODEL, 40, seed=1)
    q = MODEL.evaluate(a, lf, lmt, 0.0)
    assert np.all(q.fiber_length > np.array([p.minimum_fiber_length() for p in PROPS]))  # not clamped
    assert np.abs(q.fiber_velocity).max() > 0.1  # off equilibrium: a real velocity solve
    for j, p in enumerate(PROPS):
        s = independent_state(p, lf[:, j], lmt[:, j])
        v_norm = q.fiber_velocity[:, j] / (p.optimal_fiber_length * p.max_contraction_velocity)
        fv = p.curves().force_velocity(v_norm)
        balance = (a[:, j] * s["fal"] * fv + s["fpe"] + p.fiber_damping * v_norm) * s["cos"] - s["fse"]
        # OpenSim's Newton tolerance is 1e-10 F0; the bar is 1e-9 F0.
        assert np.abs(balance).max() < 1e-9, p.name
        np.testing.assert_allclose(q.tendon_force[:, j], s["fse"] * p.max_isometric_force, rtol=1e-12)
        # Passive = elastic + damping, active = a f_al f_v F0 (OpenSim's reports).
        np.testing.assert_allclose(q.passive_fiber_force[:, j] / p.max_isometric_force,
                                   s["fpe"] + p.fiber_damping * v_norm, rtol=0, atol=1e-12)
        np.testing.assert_allclose(q.active_fiber_force[:, j] / p.max_isometric_force,
                                   a[:, j] * s["fal"] * fv, rtol=0, atol=1e-12)


def test_undamped_fiber_velocity_uses_the_inverse_force_velocity_curve() -> None:
    props = [p.replace(fiber_damping=0.0) for p in PROPS]
    model = Millard2012EquilibriumMuscle(props)
    a, lf, lmt = random_states(model, 20, seed=2)
    q = model.evaluate(a, lf, lmt, 0.0)
    for j, p in enumerate(props):
        s = independent_state(p, lf[:, j], lmt[:, j])
        fv = (s["fse"] / s["cos"] - s["fpe"]) / (a[:, j] * s["fal"])  # Millard eq. 6
        expected = p.curves().force_velocity_inverse(fv) * p.optimal_fiber_length * p.max_contraction_velocity
        np.testing.assert_allclose(q.fiber_velocity[:, j], expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 2e-3])
def test_fiber_step_is_a_converged_backward_euler_step(h: float) -> None:
    activations = np.array([0.01, 0.1, 0.3, 0.6, 1.0])[:, None]
    lmt = np.array([p.tendon_slack_length + p.optimal_fiber_length for p in PROPS])
    start = MODEL.equilibrium(1.0 - activations, lmt).fiber_length  # far from the new equilibrium
    vmt = 0.05  # m/s, lengthening
    new = MODEL.fiber_step(activations, start, lmt, vmt, h)
    v_new = MODEL.fiber_velocity(activations, new, lmt, vmt)
    # The step's own equation holds to the solver tolerance (1e-11 l0), with margin for
    # the velocity solve's round-off.
    np.testing.assert_allclose((new - start - h * v_new) / L0, 0.0, atol=5e-11)
    assert np.all(np.abs(new - start) > 0.0)
    # Held at zero MTU speed, repeated steps reach the static equilibrium (slowest time
    # constant ~0.04 s: BIClong at full activation; 1 s leaves e^-25 of the gap).
    x = start
    for _ in range(int(round(1.0 / h))):
        x = MODEL.fiber_step(activations, x, lmt, 0.0, h)
    target = MODEL.equilibrium(activations, lmt).fiber_length
    # The equilibrium itself is solved to 1e-8 F0, i.e. ~1e-11 m of fiber length.
    np.testing.assert_allclose(x, target, rtol=0, atol=1e-9)


def nested_backward_euler(p: Millard2012Properties, a: np.ndarray, lf: np.ndarray, lmt: np.ndarray,
                          h: np.ndarray) -> np.ndarray:
    """The backward-Euler fiber length as first formulated: nested bisections, vectorised over states.

    Outer: the root x of ``x - lf - h v(x)`` on [floor, 3 l0]. Inner: v(x) solves the damped
    balance ``(a f_al f_v(v) + f_pe + beta v) cos(alpha) = f_se`` at x, bracketed by f_v in
    [0, fmax]; a fiber at the floor cannot shorten (OpenSim's clamped state). Bisection to
    round-off, no derivatives, only the curves and the geometry.
    """
    c = p.curves()
    l0, lts, beta = p.optimal_fiber_length, p.tendon_slack_length, p.fiber_damping
    height = l0 * math.sin(p.pennation_angle_at_optimal)
    ac = np.clip(a, p.minimum_activation, 1.0)
    lmin = p.minimum_fiber_length()
    lf = np.maximum(lf, lmin)

    def velocity(x: np.ndarray) -> np.ndarray:
        cos = np.cos(np.arcsin(height / x))
        fal, fpe = c.active_force_length(x / l0), c.fiber_force_length(x / l0)
        fse = c.tendon_force_length((lmt - x * cos) / lts)
        lo = (fse / cos - fpe - ac * fal * p.max_eccentric_velocity_force_multiplier) / beta - 1.0
        hi = (fse / cos - fpe) / beta + 1.0
        for _ in range(80):  # from a width of at most ~50 to round-off
            mid = 0.5 * (lo + hi)
            above = (ac * fal * c.force_velocity(mid) + fpe + beta * mid) * cos > fse
            lo, hi = np.where(above, lo, mid), np.where(above, mid, hi)
        v = 0.5 * (lo + hi) * l0 * p.max_contraction_velocity
        shortens = (ac * fal * c.force_velocity(0.0) + fpe) * cos >= fse  # v <= 0, without round-off
        return np.where((x <= lmin) & shortens, 0.0, v)

    def g(x: np.ndarray) -> np.ndarray:
        return x - lf - h * velocity(x)

    lo = np.full_like(lf, lmin)
    hi = np.full_like(lf, 3.0 * l0)
    assert np.all(g(hi) > 0.0)  # a bracket: g(floor) <= 0 always (the fiber cannot shorten there)
    held = g(lo) >= 0.0
    for _ in range(70):  # from 3 l0 to round-off
        mid = 0.5 * (lo + hi)
        above = g(mid) > 0.0
        lo, hi = np.where(above, lo, mid), np.where(above, mid, hi)
    return np.where(held, lmin, 0.5 * (lo + hi))


def test_fiber_step_is_the_nested_formulations_root() -> None:
    # Activations x MTU lengths x starting fiber lengths (equilibria at other activations)
    # x steps of 0.1, 1 and 10 ms; then fibers with slack tendons below, at and just above
    # their floor (held there, or shortening towards it: the damped model's f_al is 0 there).
    a, stretch, a0, h = (g.ravel() for g in np.meshgrid(
        [0.01, 0.3, 1.0], [0.92, 1.0, 1.08], [0.02, 1.0], [1e-4, 1e-3, 1e-2], indexing="ij"))
    lmt = stretch[:, None] * np.array([p.tendon_slack_length + p.optimal_fiber_length for p in PROPS])
    lf = MODEL.equilibrium(a0[:, None], lmt).fiber_length
    lmin = np.array([p.minimum_fiber_length() for p in PROPS])
    near_floor = np.array([0.5, 1.0, 1.02, 1.1])[:, None] * lmin
    lf = np.vstack([lf, near_floor])
    height = L0 * np.sin([p.pennation_angle_at_optimal for p in PROPS])
    along = np.sqrt(np.maximum(near_floor, lmin) ** 2 - height**2)  # the fiber along the tendon
    lmt = np.vstack([lmt, 0.99 * np.array([p.tendon_slack_length for p in PROPS]) + along])
    a = np.concatenate([a, np.ones(4)])
    h = np.concatenate([h, np.full(4, 1e-2)])
    new = np.stack([MODEL.fiber_step(a[k], lf[k], lmt[k], 0.0, h[k]) for k in range(len(a))])
    expected = np.stack([nested_backward_euler(p, a, lf[:, j], lmt[:, j], h) for j, p in enumerate(PROPS)], axis=1)
    assert np.median(np.abs(expected - lf) / L0) > 1e-3  # the fibers really move
    np.testing.assert_array_equal(expected[-4:-2], np.broadcast_to(lmin, (2, 6)))  # held at the floor
    assert np.all(expected[-2:] > lmin) and np.all(expected[-2:] < lf[-2:])  # shortening towards it
    # The solver stops at a Newton step of 1e-13 l0 (measured error 1.5e-14 l0, the
    # bisections' round-off included); the bar is 1e-12 l0.
    np.testing.assert_allclose((new - expected) / L0, 0.0, rtol=0, atol=1e-12)


def test_rigid_tendon() -> None:
    props = [p.replace(ignore_tendon_compliance=True) for p in PROPS]
    model = Millard2012EquilibriumMuscle(props)
    a = np.array([[0.05], [0.5], [1.0]])
    lmt = np.array([p.tendon_slack_length + 1.05 * p.optimal_fiber_length for p in PROPS])
    vmt = -0.02
    q = model.evaluate(a, 0.0, lmt, vmt)  # the fiber-length argument is ignored
    tsl = np.array([p.tendon_slack_length for p in PROPS])
    height = L0 * np.sin([p.pennation_angle_at_optimal for p in PROPS])
    np.testing.assert_allclose(q.fiber_length, np.broadcast_to(np.hypot(height, lmt - tsl), (3, 6)), rtol=1e-14)
    np.testing.assert_allclose(q.tendon_length, np.broadcast_to(tsl, (3, 6)), rtol=1e-14)
    along = (q.active_fiber_force + q.passive_fiber_force) * np.cos(q.pennation_angle)
    np.testing.assert_allclose(q.tendon_force, along, rtol=1e-14)
    np.testing.assert_allclose(q.fiber_velocity, np.broadcast_to(vmt * np.cos(q.pennation_angle), (3, 6)), rtol=1e-14)
    np.testing.assert_array_equal(model.equilibrium(a, lmt).fiber_length, q.fiber_length)
    np.testing.assert_array_equal(model.fiber_step(a, 0.1, lmt, vmt, 1e-3), q.fiber_length)
    np.testing.assert_array_equal(model.tendon_force(a, 0.1, lmt, vmt), q.tendon_force)
    # Fast shortening at low activation: damping would push; OpenSim saturates it to F = 0.
    slack = model.evaluate(0.01, 0.0, lmt, -2.0)
    assert np.all(slack.tendon_force >= 0.0)
    assert np.any(slack.tendon_force == 0.0)


def test_fiber_clamped_at_its_floor() -> None:
    for damping in (0.1, 0.0):  # damped and classic Hill
        p = PROPS[5].replace(fiber_damping=damping)
        bra = Millard2012EquilibriumMuscle([p])
        lmin = p.minimum_fiber_length()
        lmt = 0.99 * p.tendon_slack_length + lmin  # slack tendon: nothing holds the fiber out
        q = bra.evaluate(1.0, 0.5 * lmin, lmt, 0.0)  # below the floor: raised to it
        assert q.fiber_length[0] == lmin
        # OpenSim's isFiberStateClamped: held, f_v = 1, and the fiber reports no force
        # (classic Hill would otherwise shorten at -vmax: f_v^-1(0) = -1).
        assert (q.fiber_velocity[0], q.force_velocity_multiplier[0]) == (0.0, 1.0)
        assert (q.active_fiber_force[0], q.passive_fiber_force[0], q.tendon_force[0]) == (0.0, 0.0, 0.0)
        assert bra.fiber_step(1.0, lmin, lmt, 0.0, 1e-3)[0] == lmin
        assert bra.equilibrium(1.0, lmt).fiber_length[0] == lmin
    # Pulled by a stretched tendon, a fiber at the floor lengthens, resisted by damping alone
    # (the damped model's f_al is 0 there).
    bra = Millard2012EquilibriumMuscle([PROPS[5]])
    lmin = PROPS[5].minimum_fiber_length()
    q = bra.evaluate(1.0, lmin, 1.02 * PROPS[5].tendon_slack_length + lmin, 0.0)
    assert q.fiber_velocity[0] > 0.0 and q.active_fiber_force[0] == 0.0
    assert q.passive_fiber_force[0] == pytest.approx(q.tendon_force[0], rel=1e-12)


def test_fiber_velocity_matches_opensim_forward_run() -> None:
    # OpenSim's forward run (``forward_elbow_slow_millard_opensim.csv``) records activation,
    # fiber length and tendon force. The MTU length follows from them (tendon length from
    # the inverse tendon curve, plus the fiber along the tendon), and the damped model's
    # fiber velocity depends on lengths and activation only: it must match OpenSim's
    # dl_f/dt, here the central difference of the 1 kHz samples (every 10 ms).
    df = pd.read_csv(DATA / "forward_elbow_slow_millard_opensim.csv")
    t = df["time"].to_numpy()
    k = np.arange(1, len(t) - 1, 10)
    a = np.stack([df[f"{p.name}.activation"].to_numpy() for p in PROPS], axis=1)
    lf = np.stack([df[f"{p.name}.fiber_length"].to_numpy() for p in PROPS], axis=1)
    fse = np.stack([df[f"{p.name}.tendon_force"].to_numpy() for p in PROPS], axis=1)[k] / F0
    assert fse.min() > 0.01  # taut tendons: the inverse is well conditioned
    tendon_n = 1.0 + 0.049 * fse
    for _ in range(40):  # Newton on each tendon curve (convex, monotone: converges)
        for j, p in enumerate(PROPS):
            c = p.curves().tendon_force_length
            tendon_n[:, j] -= (c(tendon_n[:, j]) - fse[:, j]) / c.derivative(tendon_n[:, j])
    height = L0 * np.sin([p.pennation_angle_at_optimal for p in PROPS])
    lmt = tendon_n * [p.tendon_slack_length for p in PROPS] + np.sqrt(lf[k] ** 2 - height**2)
    v = MODEL.fiber_velocity(a[k], lf[k], lmt)
    v_opensim = (lf[k + 1] - lf[k - 1]) / (t[k + 1] - t[k - 1])[:, None]
    assert np.abs(v_opensim).max() > 0.1  # m/s: the fibers really move
    err = np.abs(v - v_opensim)
    # Central differences of linearly resampled output err by ~h^2 |d3 l_f/dt3| / 6, up to
    # ~1.5e-4 m/s at the fastest elbow motion, and more across the kinks of OpenSim's TRI
    # wrapping path (6.6e-4 m/s once: TRIlong at 100 deg). Where the motion is smooth the
    # agreement is the model's own (measured median 4e-7 m/s).
    assert err.max() < 1e-3
    assert np.percentile(err, 99) < 1.5e-4
    assert np.median(err) < 1e-5


def test_equilibrium_with_mtu_velocity_shares_it_by_stiffness() -> None:
    lmt = np.array([p.tendon_slack_length + p.optimal_fiber_length for p in PROPS])
    static = MODEL.equilibrium(0.5, lmt)
    tiny = MODEL.equilibrium(0.5, lmt, 1e-15)  # below SignificantReal: static (OpenSim)
    np.testing.assert_array_equal(tiny.fiber_length, static.fiber_length)
    for vmt in (-0.1, 0.1):
        q = MODEL.equilibrium(0.5, lmt, vmt)
        # The fiber takes part of the MTU speed in the same direction (the tendon is
        # stiffer than the active fiber, so most of it): shortening lowers f_v and the
        # fiber force, so the tendon force drops, and conversely.
        assert np.all(np.sign(q.fiber_velocity) == np.sign(vmt))
        assert np.all(np.abs(q.fiber_velocity) < np.abs(vmt) / np.cos(q.pennation_angle))
        assert np.all(np.sign(q.tendon_force - static.tendon_force) == np.sign(vmt))


# ----------------------------------------------------------------------------- bar 4
def test_import_and_equilibrium_without_numba(reference: pd.DataFrame) -> None:
    row = reference.iloc[37]
    script = textwrap.dedent(
        f"""
        import sys

        class BlockNumba:
            def find_spec(self, name, path=None, target=None):
                if name == "numba" or name.startswith("numba."):
                    raise ImportError("numba blocked for this test")
                return None

        sys.meta_path.insert(0, BlockNumba())
        from muscles import Millard2012EquilibriumMuscle, Millard2012Properties, jit
        assert not jit.HAVE_NUMBA and "numba" not in sys.modules
        p = Millard2012Properties(name="BRA", max_isometric_force={PROPS[5].max_isometric_force!r},
                                  optimal_fiber_length={PROPS[5].optimal_fiber_length!r},
                                  tendon_slack_length={PROPS[5].tendon_slack_length!r})
        q = Millard2012EquilibriumMuscle([p]).equilibrium({float(row.name[2])!r}, {float(row["mtu_length_m"]["BRA"])!r})
        print(repr(float(q.tendon_force[0])), repr(float(q.fiber_length[0])))
        """
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.returncode == 0, out.stderr
    force, length = map(float, out.stdout.split())
    # Same algorithm in plain Python: OpenSim's figures to the same tolerance as bar 1.
    assert abs(force - row["tendon_force_n"]["BRA"]) < 1e-7 * PROPS[5].max_isometric_force
    assert abs(length - row["fiber_length_m"]["BRA"]) < 1e-9
