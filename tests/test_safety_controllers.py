"""Assumption 1 as a verified property for the two case studies of ref. [10].

:func:`verimpc.algorithms.verify_safety_controller` (closed-loop embedding tube of
``pi_safe`` from the whole safe set) must FAIL for the authors' safety controllers with
their safe sets (docs/reference/ref10_case_studies.md §1-2: not invariant, Assumption 1 fails) and
PASS for the replacements of :mod:`verimpc.models` (a braking controller within the input
box for the vehicle, an attitude-stabilising hover controller with omega damping for the
multirotor, on smaller honest safe sets); ``run_algorithm1`` refuses the authors' problems.

Independent references: closed-loop trajectories integrated by ``solve_ivp`` (DOP853) from
the vertices and random points of the safe set stay in the verified tubes and out of the
unsafe set; the vehicle's tube growth equals the closed-form path-length bound
``v_max / (k (1 - gamma_max)) = 5 / (100 * 0.2) = 0.25`` m.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from verimpc import Box
from verimpc.algorithms import run_algorithm1, verify_safety_controller
from verimpc.models import (
    ICY_INPUTS,
    ICY_SAFE,
    WIND_INPUTS,
    WIND_SAFE,
    HoverController,
    IcyField,
    icy_authors_pi_safe,
    icy_pi_safe,
    icy_vehicle_problem,
    wind_authors_pi_safe,
    wind_multirotor_problem,
)

PHYSICAL_GAMMA = Box([0.0], [0.8])


def closed_loop(problem, X0, T, n_out, field=None):
    """True closed-loop states under ``pi_safe`` (continuous feedback) of all rows of
    ``X0`` (M, n), at ``n_out`` equally spaced times in [0, T]: shape (n_out, M, n).
    ``field``: a batched disturbance ``X (M, n) -> W (M, p)`` (default: the problem's
    true disturbance, state by state)."""
    M, n = X0.shape

    def rhs(_t, y):
        X = y.reshape(M, n)
        W = np.array([problem.true_disturbance(x) for x in X]) if field is None else field(X)
        return np.asarray(problem.system.f(X, problem.pi_safe(X), W), dtype=float).ravel()

    ts = np.linspace(0.0, T, n_out)
    sol = solve_ivp(rhs, (0.0, T), X0.ravel(), method="DOP853", rtol=1e-9, atol=1e-11, t_eval=ts)
    assert sol.success, sol.message
    return sol.y.T.reshape(n_out, M, n)


def start_states(box, rng, k):
    V = box.vertices()
    return np.vstack([V, box.sample(rng, k)])


# ----------------------------------------------------------------------- the vehicle
def test_vehicle_authors_controller_fails_assumption_1():
    problem = icy_vehicle_problem(safety="authors")
    report = verify_safety_controller(problem, horizon=problem.D)
    assert not report.success and report.boxes_failed == 1 and report.min_separation < -1.0
    with pytest.raises(ValueError, match="Assumption 1"):
        run_algorithm1(problem, max_steps=1)
    # ... and a true trajectory confirms it: from v = 50 m/s heading at obstacle 1 the car
    # brakes into it (so the failure is real, not interval conservatism)
    x0 = np.array([[0.0, 2.5, 0.0, 50.0]])
    traj = closed_loop(problem, x0, 0.4, 81)[:, 0]
    assert any(problem.in_unsafe(x) is not None for x in traj)
    # its saturation (±1000) leaves the input box (±600)
    assert not ICY_INPUTS.contains(np.asarray(icy_authors_pi_safe(np.array([0.0, 0.0, 0.0, 40.0]))))


def test_vehicle_braking_controller_passes_assumption_1():
    problem = icy_vehicle_problem()
    assert problem.safe_set == ICY_SAFE
    report = verify_safety_controller(problem, horizon=problem.D)
    assert report.success and report.min_separation > 0.2
    # partitioned (4 x 4 cells in X, Y) it passes with the same margin
    cells = verify_safety_controller(problem, horizon=problem.D, partition=(4, 4, 1, 1))
    assert cells.success and cells.boxes_checked == 16 and cells.min_separation >= report.min_separation - 1e-9


def test_vehicle_braking_is_safe_forever_for_every_admissible_ice():
    """With only the physical range gamma ∈ [0, 0.8] (no learning), the tube from the whole
    safe set grows by exactly the closed-form bound 0.25 m, for any horizon; the authors'
    gain 20 on the same set would need 5 / (20 * 0.2) = 1.25 m and fails."""
    problem = icy_vehicle_problem()
    for horizon in (4, 40, 100):
        rep = verify_safety_controller(problem, horizon=horizon, w_bounds=PHYSICAL_GAMMA, keep_tubes=True)
        assert rep.success
        tube = rep.tubes[0]
        growth = np.concatenate(
            [ICY_SAFE.lower[:2] - tube.lower.min(0)[:2], tube.upper.max(0)[:2] - ICY_SAFE.upper[:2]]
        )
        # the validated tube encloses the exact embedding (growth 0.25) with a slack of ~3e-5 from
        # the step where the braking reaches v = 0 (a switch of the decomposition inside a step)
        assert np.all(growth <= 0.25 + 1e-4) and np.all(growth >= 0.0)
        if horizon == 100:
            np.testing.assert_allclose(growth, 0.25, atol=1e-4)
    weak = dataclasses.replace(problem, pi_safe=icy_authors_pi_safe)
    rep = verify_safety_controller(weak, horizon=40, w_bounds=PHYSICAL_GAMMA, keep_tubes=True)
    assert not rep.success
    np.testing.assert_allclose(rep.tubes[0].upper.max(0)[0] - ICY_SAFE.upper[0], 1.25, atol=1e-3)


def test_vehicle_braking_trajectories_stay_in_the_verified_tube():
    """Closed-loop trajectories under random admissible ice fields (clipped GP means through
    random anchors) from the vertices and 200 random points of the safe set: inside the
    verified tube (physical gamma bounds) at every integration point, never unsafe, and
    with a path shorter than 0.25 m."""
    problem = icy_vehicle_problem()
    rng = np.random.default_rng(3)
    rep = verify_safety_controller(problem, horizon=8, w_bounds=PHYSICAL_GAMMA, keep_tubes=True)
    tube = rep.tubes[0]
    X0 = start_states(ICY_SAFE, rng, 200)
    assert X0.shape[0] >= 200
    for _ in range(2):
        pts = np.column_stack([rng.uniform(-3, 8, 8), rng.uniform(-6, 6, 8)])
        field = IcyField(np.column_stack([pts, rng.uniform(-0.3, 1.1, 8)]))
        traj = closed_loop(
            problem,
            X0,
            tube.times[-1],
            len(tube.times),
            field=lambda X, f=field: np.asarray(f(X[:, :2]), dtype=float)[:, None],
        )
        tol = 1e-6
        assert np.all(traj >= tube.lower[:, None, :] - tol) and np.all(traj <= tube.upper[:, None, :] + tol)
        path = np.sum(np.linalg.norm(np.diff(traj[:, :, :2], axis=0), axis=-1), axis=0)
        assert np.all(path <= 0.25 + 1e-6)
        assert not any(problem.in_unsafe(x) is not None for x in traj.reshape(-1, 4))


def test_vehicle_controllers_map_into_the_input_box():
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, (5000, 4)) * [20, 20, 10, 200]
    U = icy_pi_safe(X)
    assert U.shape == (5000, 2) and np.all(ICY_INPUTS.contains(U))
    for i in range(0, 5000, 250):  # batch and single-state evaluation agree
        np.testing.assert_array_equal(icy_pi_safe(X[i]), U[i])
    np.testing.assert_allclose(U[:, 0], np.clip(-100 * X[:, 3], -600, 600))
    assert np.all(U[:, 1] == 0.0)


# -------------------------------------------------------------------- the multirotor
def test_multirotor_authors_controller_fails_assumption_1():
    problem = wind_multirotor_problem(safety="authors")
    report = verify_safety_controller(problem, horizon=problem.D)
    assert not report.success and report.min_separation < -10
    with pytest.raises(ValueError, match="Assumption 1"):
        run_algorithm1(problem, max_steps=1)
    # a true trajectory: from the authors' safe set (v_y = 30 next to the right wall) the
    # free-falling multirotor hits the wall
    x0 = np.array([[4.0, 30.0, -0.5, 0.0, 0.0, 0.0]])
    traj = closed_loop(problem, x0, 0.2, 41)[:, 0]
    assert any(problem.in_unsafe(x) is not None for x in traj)


def test_multirotor_hover_controller_passes_assumption_1():
    problem = wind_multirotor_problem()
    assert problem.safe_set == WIND_SAFE and isinstance(problem.pi_safe, HoverController)
    report = verify_safety_controller(problem, horizon=problem.D)
    assert report.success and report.min_separation > 0.1
    # the hover thrust compensates the learned vertical wind: a_g - mean g_2 at z_ref = -1
    gp_mean = 5.2406  # g_2(-1) of the authors' wind (docs/reference/ref10_case_studies.md §2: 5.241)
    assert abs(problem.pi_safe.T0 - (9.81 - gp_mean)) < 0.05
    # the authors' controller on the same smaller set passes too (it drops below the walls,
    # which end at z = -1, as the sheet notes) but it never hovers: it falls for ever
    falling = dataclasses.replace(problem, pi_safe=wind_authors_pi_safe)
    assert verify_safety_controller(falling, horizon=problem.D).success
    traj = closed_loop(falling, problem.x0[None, :], 2.0, 11)[:, 0]
    assert traj[-1, 2] < -8.0


def test_multirotor_hover_trajectories_stay_in_the_verified_tube():
    problem = wind_multirotor_problem()
    rep = verify_safety_controller(problem, horizon=problem.D, keep_tubes=True)
    tube = rep.tubes[0]
    # precondition: the true wind lies inside the GP bounds used by the tube over its z range
    model = problem.disturbance_model()
    z = np.linspace(tube.lower[:, 2].min(), tube.upper[:, 2].max(), 401)
    mu, sd = model.predict(np.column_stack([np.zeros_like(z), np.zeros_like(z), z]))
    truth = np.array([problem.true_disturbance([0, 0, zi, 0, 0, 0]) for zi in z])
    assert np.all(np.abs(truth - mu) <= problem.beta * sd)
    rng = np.random.default_rng(5)
    X0 = start_states(WIND_SAFE, rng, 136)
    assert X0.shape[0] >= 200
    traj = closed_loop(problem, X0, tube.times[-1], len(tube.times))
    tol = 1e-6
    assert np.all(traj >= tube.lower[:, None, :] - tol) and np.all(traj <= tube.upper[:, None, :] + tol)
    assert not any(problem.in_unsafe(x) is not None for x in traj.reshape(-1, 6))
    # attitude stabilisation with omega damping: after 8 s every start has theta at the
    # wind-balancing tilt and omega ~ 0 (the authors' undamped u2 = sat(-50 theta) keeps
    # oscillating with its initial amplitude)
    late = closed_loop(problem, X0[::4], 8.0, 2)[-1]
    assert np.all(np.abs(late[:, 4] - problem.pi_safe.theta_ff) < 0.01) and np.all(np.abs(late[:, 5]) < 0.01)
    falling = dataclasses.replace(problem, pi_safe=wind_authors_pi_safe)
    x_tilt = np.array([[-3.0, 0.0, -1.0, 0.0, 0.3, 0.0]])
    theta = closed_loop(falling, x_tilt, 3.0, 301)[200:, 0, 4]
    assert np.max(np.abs(theta)) > 0.29


def test_multirotor_controllers_map_into_the_input_box():
    problem = wind_multirotor_problem()
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (5000, 6)) * [10, 40, 20, 40, 8, 20]
    for pi in (problem.pi_safe, HoverController.from_data(1.0, 5.0, k_z=2.0, k_y=1.0, k_vy=1.5)):
        U = pi(X)
        assert U.shape == (5000, 2) and np.all(WIND_INPUTS.contains(U))
        for i in range(0, 5000, 500):
            np.testing.assert_allclose(pi(X[i]), U[i], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="hover thrust"):
        HoverController.from_data(0.0, 12.0)
