"""Tests of OpenSim's Computed Muscle Control as the ``cmc`` controller (fes_bench.controllers.cmc).

References: OpenSim 4.6's CMC on the opensim-models Arm26 tutorial (Tutorials/
Computed_Muscle_Control: kp 100, kv 20, 0.010 s window, 6 Hz low-pass, excitations >= 0.02),
whose position errors and controls are in ``tests/data/arm26_cmc_opensim_*.sto`` (see
tests/data/README.md); SciPy's Radau solution of the continuous muscle ODEs; MuJoCo's forward
dynamics of an independently compiled Arm26; SciPy's linprog and SLSQP for the static
optimisation.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import linprog, lsq_linear, minimize

from arm_models.arm26 import ARM26_JOINTS, ARM26_MUSCLES, compile_arm, default_spec
from fes_bench.run.load import load_protocol
from fes_bench.controllers import CONTROLLERS, ControllerContext
from fes_bench.controllers.cmc import (
    CMCInfeasible,
    CMCParams,
    initial_activations,
    least_squares_qp,
    mtu_path,
    reachable,
    window_forces,
    window_state,
)
from fes_bench.plant.build import build_engine
from fes_bench.run.runner import make_controller, reference_arrays
from fes_bench.run.protocol_run import run_protocol
from fes_bench.protocol.signals import read_table

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "tests" / "data"
PROTOCOL = ROOT / "protocols" / "cmc_arm26_tutorial.yaml"
WINDOW = 0.010
STEP = 0.001


def _controller(**params: object):
    """A ``cmc`` controller on the default Arm26 (both joints free, Thelen muscles)."""
    context = ControllerContext(
        joints=ARM26_JOINTS, muscles=ARM26_MUSCLES, sample_time=WINDOW, nominal=default_spec(),
        muscle_model="thelen", timestep=STEP, free_joints=ARM26_JOINTS, locked_joints={},
    )
    return CONTROLLERS["cmc"](CMCParams(**params), context)


@pytest.fixture(scope="module")
def cmc():
    return _controller(min_excitation=0.02)


# A moving arm, muscles at assorted activations in equilibrium, assorted held excitations.
Q = np.array([0.1, 1.0])
QD = np.array([0.3, 2.5])
RDD = np.array([1.0, -8.0])
A0 = np.array([0.05, 0.2, 0.3, 0.4, 0.1, 0.6])
U = np.array([0.02, 0.8, 0.1, 0.9, 0.5, 0.3])


def _window_inputs(model, n: int):
    """Muscle state at the start and the controller's MTU path over the window in ``n`` steps."""
    l0, v0, _ = model.geometry_at(Q, QD)
    lf0 = np.ascontiguousarray(model.muscles.equilibrium(A0, l0, v0).fiber_length)
    q1, qd1 = window_state(Q, QD, model.rows, QD, RDD, WINDOW)
    l1, v1, _ = model.geometry_at(q1, qd1)
    lmt, vmt = np.empty((n, 6)), np.empty((n, 6))
    mtu_path(l0, v0, l1, v1, WINDOW, n, lmt, vmt)
    return lf0, lmt, vmt


def _exact_geometry(model, s: float):
    q, qd = window_state(Q, QD, model.rows, QD, RDD, s)
    return model.geometry_at(q, qd)[:2]


# ----------------------------------------------------------------------------- window prediction
def test_window_forces_match_stepping_the_muscles_on_the_exact_path(cmc):
    model = cmc.model
    lf0, lmt, vmt = _window_inputs(model, 10)
    forces = np.empty(6)
    window_forces(model.kind, model.mparams, A0, lf0, lmt, vmt, U, STEP, forces)
    # direct integration with the MuscleModel API along the exact geometry at every step
    a, lf = A0.copy(), lf0.copy()
    for j in range(10):
        lj, vj = _exact_geometry(model, (j + 1) * STEP)
        a = model.muscles.activation_step(a, U, STEP)
        lf = model.muscles.fiber_step(a, lf, lj, vj, STEP)
    direct = model.muscles.tendon_force(a, lf, lj, vj)
    assert np.all(forces > 20.0)  # every muscle pulls: the comparison is not of zeros
    # same scheme, same step: only the Hermite path differs (< 1e-9 m in length, measured
    # 2.4e-10 m), which moves a tendon force by < 1e-3 N
    np.testing.assert_allclose(forces, direct, rtol=0, atol=1e-3)


def test_window_forces_converge_to_the_muscle_ode(cmc):
    model = cmc.model

    def rhs(t, y):
        lj, vj = _exact_geometry(model, t)
        return np.concatenate([model.muscles.activation_derivative(y[:6], U),
                               model.muscles.fiber_velocity(y[:6], y[6:], lj, vj)])

    lf0, _, _ = _window_inputs(model, 10)
    sol = solve_ivp(rhs, (0.0, WINDOW), np.concatenate([A0, lf0]), method="Radau", rtol=1e-10, atol=1e-12)
    lj, vj = _exact_geometry(model, WINDOW)
    exact = model.muscles.tendon_force(sol.y[:6, -1], sol.y[6:, -1], lj, vj)
    errors = []
    for n in (10, 100):
        _, lmt, vmt = _window_inputs(model, n)
        forces = np.empty(6)
        window_forces(model.kind, model.mparams, A0, lf0, lmt, vmt, U, WINDOW / n, forces)
        errors.append(np.max(np.abs(forces - exact) / exact))
    # backward Euler is first order: at the plant's 1 ms step the window force is within 1 %
    # of the ODE's (measured 0.56 %), and ten times finer steps cut the error about tenfold
    assert errors[0] < 0.01
    assert errors[1] < 0.15 * errors[0]


def test_window_prediction_matches_the_plant_over_the_tutorial(tutorial):
    df = tutorial[0].timeseries
    for m in ARM26_MUSCLES:
        predicted = df[f"controller.cmc.predicted_force.{m}"].to_numpy()[0:1000:10]
        plant = df[f"tendon_force.{m}"].to_numpy()[10:1001:10]
        # the plant integrates the same muscles along the arm's actual motion, which differs
        # from the window's reference-following path by the (sub-0.1 deg) tracking error:
        # measured <= 0.23 N on forces up to 267 N
        assert np.max(np.abs(predicted - plant)) < 1e-3 * np.max(plant) + 0.1, m


# ----------------------------------------------------------------------------- static optimisation
def _random_problem(rng: np.random.Generator, m: int = 2, n: int = 6):
    A = rng.normal(size=(m, n)) * rng.uniform(10.0, 500.0, size=n)
    lo = np.full(n, 0.02)
    hi = np.full(n, 1.0)
    return np.ascontiguousarray(A), lo, hi


def test_reachable_agrees_with_linear_programming():
    rng = np.random.default_rng(3)
    verdicts = []
    for _ in range(200):
        A, lo, hi = _random_problem(rng, m=int(rng.integers(1, 3)))
        b = A @ rng.uniform(lo, hi) * rng.choice([0.5, 1.0, 3.0])
        # depth t of b in the zonotope: max t s.t. A x = b, lo + t d <= x <= hi - t d (d = hi - lo)
        m, d = A.shape[0], hi - lo
        lp = linprog(np.r_[np.zeros(6), -1.0], A_eq=np.c_[A, np.zeros(m)], b_eq=b,
                     A_ub=np.block([[-np.eye(6), d[:, None]], [np.eye(6), d[:, None]]]), b_ub=np.r_[-lo, hi],
                     bounds=[(None, None)] * 6 + [(-100.0, 0.5)], method="highs")
        assert lp.status == 0
        depth = -lp.fun
        if abs(depth) < 1e-6:
            continue  # on the boundary the margin decides
        mine = bool(reachable(A, b, lo, hi, 1e-9))
        assert mine == (depth > 0)
        verdicts.append(mine)
    assert 20 < sum(verdicts) < len(verdicts) - 20  # both kinds were tested


def test_least_squares_qp_is_the_constrained_minimum():
    rng = np.random.default_rng(7)
    for _ in range(30):
        A, lo, hi = _random_problem(rng)
        b = A @ rng.uniform(lo, hi)
        w = rng.uniform(0.5, 2.0, size=6)
        x = np.empty(6)
        assert least_squares_qp(A, b, w, lo, hi, 1e-9, 100, x) >= 0
        scale = np.linalg.norm(A, axis=1)[:, None]  # SLSQP wants rows of unit size
        As, bs = A / scale, b / scale[:, 0]
        ref = minimize(lambda y: np.sum(w * y * y), np.full(6, 0.5), jac=lambda y: 2 * w * y,
                       bounds=list(zip(lo, hi)), method="SLSQP",
                       constraints={"type": "eq", "fun": lambda y: As @ y - bs, "jac": lambda y: As},
                       options={"ftol": 1e-14, "maxiter": 500})
        assert ref.success
        np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-8)  # the constraints (tol 1e-9)
        assert np.all(x >= lo) and np.all(x <= hi)
        # SLSQP converges to ~1e-7 in x; the dual Newton solution is exact
        np.testing.assert_allclose(x, ref.x, atol=1e-5)
        assert np.sum(w * x * x) <= np.sum(w * ref.x ** 2) + 1e-9


def _plant_accelerations(q: np.ndarray, qd: np.ndarray, tension: np.ndarray, torque: np.ndarray | None = None):
    """qdd of an independently compiled Arm26 with the given tendon tensions (N) and joint torques."""
    arm = compile_arm(default_spec())
    data = mujoco.MjData(arm.model)
    idx = [arm.qpos_index[j] for j in ARM26_JOINTS]
    data.qpos[idx], data.qvel[idx] = q, qd
    data.ctrl[arm.actuator_ids] = -tension  # gear-1 tendon actuators: tension = -ctrl
    if torque is not None:
        data.qfrc_applied[idx] = torque
    mujoco.mj_forward(arm.model, data)
    return data.qacc[idx].copy()


def _solve(ctrl, r_offset: np.ndarray):
    """One window from the hanging arm (elbow 0.5 rad, flexing at 0.5 rad/s), activations 0.1."""
    model = ctrl.model
    q, qd, zero = np.array([0.0, 0.5]), np.array([0.0, 0.5]), np.zeros(2)
    a = np.full(6, 0.1)
    l0, v0, _ = model.geometry_at(q, qd)
    lf = np.ascontiguousarray(model.muscles.equilibrium(a, l0, v0).fiber_length)
    sol = model.solve(q, qd, a, lf, q + r_offset, qd, zero, zero)
    return (sol,) + window_state(q, qd, model.rows, qd, zero, WINDOW)


def _muscle_shortfall(sol, q1, qd1) -> float:
    """Smallest |qdd - qdd*| (rad/s^2) the muscles alone reach (bounded least squares).

    The accelerations are affine in the tendon tensions; their map comes from the independent
    MuJoCo model, the forces from the window's linearisation ``F_lo + (F_hi - F_lo) u'``.
    """
    base = _plant_accelerations(q1, qd1, sol.force_lo)
    J = np.column_stack([_plant_accelerations(q1, qd1, sol.force_lo + 100.0 * e) - base for e in np.eye(6)]) / 100.0
    span = np.where(sol.force_hi - sol.force_lo < 1.0, 0.0, sol.force_hi - sol.force_lo)
    fit = lsq_linear(J * span, sol.desired_acceleration - base, bounds=(0.0, 1.0), tol=1e-12)
    return float(np.max(np.abs(fit.fun)))


def test_reachable_window_meets_the_accelerations_without_reserves(cmc):
    # Lower the shoulder by 1 rad/s^2 while flexing the elbow by 2: inside the muscles' reach
    # (measured: BIClong at 0.96, the rest between the floor and 0.27). Raising the shoulder is
    # near the edge from a = 0.1 within 10 ms, BIClong being its only elevator: +1 rad/s^2 is
    # out of reach with the fitted wraps (measured shortfall 1.4e-3 rad/s^2; in reach up to ~0.95).
    sol, q1, qd1 = _solve(cmc, np.array([-0.01, 0.02]))
    assert _muscle_shortfall(sol, q1, qd1) < 1e-6  # the muscles can do it ...
    assert sol.reachable  # ... and CMC sees it
    np.testing.assert_array_equal(sol.reserve, 0.0)
    assert np.all(sol.excitation >= 0.02) and np.all(sol.excitation <= 1.0)
    # the optimised forces give qdd* on an independent MuJoCo model at the window's end
    np.testing.assert_allclose(_plant_accelerations(q1, qd1, sol.force_target), sol.desired_acceleration,
                               rtol=1e-7, atol=1e-6)
    # the root-solved excitations deliver those forces to within OpenSim's 4e-3 N, i.e. qdd*
    # to within 4e-3 N x (at most ~0.3 rad/s^2 per newton)
    assert np.max(np.abs(sol.force - sol.force_target)) <= 4e-3
    np.testing.assert_allclose(_plant_accelerations(q1, qd1, sol.force), sol.desired_acceleration, atol=0.01)


def test_unreachable_window_uses_the_reserves(cmc):
    # a 1-rad elbow error asks for 100 rad/s^2 within 10 ms
    sol, q1, qd1 = _solve(cmc, np.array([0.0, 1.0]))
    assert _muscle_shortfall(sol, q1, qd1) > 1.0  # beyond the muscles ...
    assert not sol.reachable  # ... and CMC sees it
    assert np.max(np.abs(sol.reserve)) > 1.0
    assert np.all(sol.excitation >= 0.02) and np.all(sol.excitation <= 1.0)
    # muscles plus reserve torques meet qdd*
    np.testing.assert_allclose(_plant_accelerations(q1, qd1, sol.force_target, sol.reserve), sol.desired_acceleration,
                               rtol=1e-7, atol=1e-6)
    with pytest.raises(CMCInfeasible, match="reserves"):
        _solve(_controller(min_excitation=0.02, reserves=False), np.array([0.0, 1.0]))


# ----------------------------------------------------------------------------- configuration
def test_window_must_match_the_controller_period():
    with pytest.raises(ValueError, match="cmc_time_window"):
        _controller(cmc_time_window=0.02)
    problems = CMCParams(min_excitation=0.5, max_excitation=0.4).validate()
    assert [k for k, _ in problems] == ["min_excitation"]


# ----------------------------------------------------------------------------- the tutorial
@pytest.fixture(scope="module")
def tutorial():
    protocol = load_protocol(PROTOCOL)
    return run_protocol(protocol), None, protocol


def test_protocol_starts_from_the_static_optimisation(tutorial):
    protocol = tutorial[2]
    engine, _ = build_engine(protocol)
    ctrl = make_controller(protocol, engine)
    r, rd, rdd = reference_arrays(protocol, ctrl.context.joints, np.array([0.0]))
    expected = initial_activations(ctrl.context, ctrl.params, r[0], rd[0], rdd[0])
    given = [protocol.model.initial_activation[m] for m in ctrl.context.muscles]
    np.testing.assert_allclose(given, expected, atol=6e-5)  # the protocol rounds to 4 decimals
    posture = protocol.model.initial_posture
    np.testing.assert_allclose([posture.radians()[j] for j in ctrl.context.joints], r[0], atol=1e-8)
    np.testing.assert_allclose([posture.speeds_radians()[j] for j in ctrl.context.joints], rd[0], atol=1e-8)


def test_tutorial_tracks_like_opensim(tutorial):
    """Bar 1's tracking. Its speed half (>= 5x real time; OpenSim: 0.058x) is measured where
    speed belongs, in ``benchmarks/bench_protocols.py`` (``cmc_arm26_tutorial``), not by a timed
    assertion that the machine's load flips (measured 3.4-8.4x here under load)."""
    result, _, _ = tutorial
    df = result.timeseries
    t = df["time"].to_numpy()
    opensim = read_table(DATA / "arm26_cmc_opensim_position_error.sto")
    late = t >= 0.1 - 1e-9
    for j in ARM26_JOINTS:
        err = np.degrees(np.abs(df[f"reference.{j}"] - df[f"q.{j}"]).to_numpy()[late])
        osim = np.degrees(np.max(np.abs(opensim[j][opensim["time"] >= 0.1 - 1e-9])))
        assert err.max() <= 0.5, j  # bar 1 (OpenSim: 0.17 deg at the elbow)
        # same gains and window as OpenSim: no worse than 1.5x its error (plant integration and
        # reference spline differ; measured 0.6x)
        assert err.max() <= 1.5 * osim, j
    u = df[[f"excitation.{m}" for m in ARM26_MUSCLES]].to_numpy()
    assert u.min() >= 0.02 - 1e-12 and u.max() <= 1.0
    metrics = result.metrics["controller.cmc"]
    assert metrics["windows"] == 100 and metrics["unreachable_windows"] == 0
    assert all(v == 0.0 for v in metrics["reserve_max_abs_nm"].values())


def test_tutorial_excitations_follow_opensims_controls(tutorial):
    df = tutorial[0].timeseries
    t = df["time"].to_numpy()
    controls = read_table(DATA / "arm26_cmc_opensim_controls.sto")
    span = (t >= controls["time"][0]) & (t <= controls["time"][-1])
    for m in ARM26_MUSCLES:
        ours = df[f"excitation.{m}"].to_numpy()[span]
        theirs = np.interp(t[span], controls["time"], controls[m])
        # the same muscles share the load: OpenSim weighs forces by their isokinetic maximum
        # where this objective weighs excitations, so they differ a little (measured RMS
        # <= 0.060, BICshort; BIClong carries up to 0.54)
        assert math.sqrt(np.mean((ours - theirs) ** 2)) < 0.1, m
