"""The icy-road vehicle of ref. [10] (docs/reference/ref10_case_studies.md §1).

* the vector field is the kinematic bicycle written out independently here (numpy, floats,
  CasADi); the ice field is the clipped GP mean through the sheet's 2-D anchors (closed
  form, the sheet's reference values);
* the hand-derived decomposition function satisfies conditions (1)-(4) of Sec. 5.1 on the
  whole space (finite differences, monotone sampling, hypothesis), is tight on ordered
  boxes (brute force), its joint embedding equals eq. (7) built from it on every backend,
  and it is never wider than the automatic one (:mod:`verimpc.auto`);
* tube soundness (9): >= 200 true trajectories (``solve_ivp``, DOP853) from the vertices
  and random points of hypothesis-drawn boxes, under time-varying disturbances inside the
  disturbance box, lie in the embedding tube (up to the tube's own RK4 error estimate);
* Algorithm 1 reaches the goal from the sheet's start with no violation, and the Theorem 1
  audit (:func:`proofs_checks.theorem1.check_persistent_safety`) passes.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from decomposition_conditions import assert_sign_conditions  # tests/decomposition_conditions.py
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from proofs_checks.theorem1 import check_persistent_safety
from verimpc import Box, embedding_rhs, embedding_tube
from verimpc.algorithms import Algorithm1Controller, run_algorithm1
from verimpc.models import (
    ICY_GOAL,
    ICY_INPUTS,
    ICY_SAFE,
    ICY_UNSAFE,
    IcyExplorationCost,
    icy_road,
    icy_vehicle,
    icy_vehicle_problem,
)
from verimpc.models.icy_vehicle import ICY_ANCHORS, ICY_GP, L_R, slip_angle
from verimpc.mpc import CostContext
from verimpc.testing import boxes

SYS = icy_vehicle()
RAW = icy_vehicle(gamma_range=None)
SX_RANGE = np.array([10.0, 10.0, 8.0, 40.0])
SU_RANGE = np.array([600.0, 1.0])  # |delta| <= 1 rad (< pi/2: tan finite)


def random_args(rng, N):
    """(x, u, w, xh, wh): whole-space pairs (any order), with ties, zeros, ordered pairs,
    and gamma values inside and outside the clip range [0, 0.8]."""
    x = rng.uniform(-1, 1, (N, 4)) * SX_RANGE
    xh = rng.uniform(-1, 1, (N, 4)) * SX_RANGE
    u = rng.uniform(-1, 1, (N, 2)) * SU_RANGE
    w = rng.uniform(-0.5, 1.3, (N, 1))
    wh = rng.uniform(-0.5, 1.3, (N, 1))
    tie = rng.random((N, 4)) < 0.15
    xh[tie] = x[tie]
    x[rng.random((N, 4)) < 0.05] = 0.0
    u[rng.random(u.shape) < 0.05] = 0.0
    k = N // 5
    xh[:k] = x[:k] + np.abs(xh[:k] - x[:k]) * 0.1
    wtie = rng.random((N, 1)) < 0.15
    wh[wtie] = w[wtie]
    return x, u, w, xh, wh


def reference_f(x, u, w, clip=True):
    """The bicycle of the sheet, written out independently."""
    psi, v = x[:, 2], x[:, 3]
    a, delta = u.T
    g = np.clip(w[:, 0], 0.0, 0.8) if clip else w[:, 0]
    beta = np.arctan(3.3 * np.tan(delta) / (3.3 + 2.2))
    return np.column_stack([v * np.cos(psi + beta), v * np.sin(psi + beta), v / 3.3 * np.sin(beta), a * (1 - g)])


# ----------------------------------------------------------------------- the model
def test_vector_field_matches_the_sheet():
    rng = np.random.default_rng(1)
    x, u, w, _, _ = random_args(rng, 400)
    for system, clip in ((SYS, True), (RAW, False)):
        want = reference_f(x, u, w, clip)
        np.testing.assert_allclose(system.f(x, u, w), want, rtol=1e-14, atol=1e-12)
        X, U, W = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("w", 1)
        F = ca.Function("f", [X, U, W], [system.f(X, U, W)]).map(400)
        np.testing.assert_allclose(np.asarray(F(x.T, u.T, w.T)).T, want, rtol=1e-13, atol=1e-12)
        for i in range(0, 400, 40):
            np.testing.assert_allclose(system.f(list(x[i]), list(u[i]), list(w[i])), want[i], atol=1e-12)
    assert slip_angle(math.pi / 3) == pytest.approx(0.8046, abs=1e-4)  # the sheet's example
    assert (SYS.n, SYS.m, SYS.p) == (4, 2, 1) and SYS.state_names == ("X", "Y", "psi", "v") and L_R == 3.3
    with pytest.raises(ValueError, match="gamma_range"):
        icy_vehicle(gamma_range=(0.8, 0.0))


def _gp_mean(points, values, hyper, q):
    ell, sf, sn2 = hyper
    k = lambda A, Bm: sf * np.exp(-np.sum((A[:, None, :] - Bm[None, :, :]) ** 2, -1) / (2 * ell**2))  # noqa: E731
    alpha = np.linalg.solve(k(points, points) + sn2 * np.eye(len(points)), values)
    return k(q, points) @ alpha


def test_ice_field_is_the_clipped_gp_mean_through_the_anchors():
    gamma = icy_road()
    X, Y = np.meshgrid(np.linspace(-2.5, 7.5, 81), np.linspace(-5, 5, 81))
    q = np.column_stack([X.ravel(), Y.ravel()])
    ref = np.clip(_gp_mean(ICY_ANCHORS[:, :2], ICY_ANCHORS[:, 2], ICY_GP, q), 0.0, 0.8)
    np.testing.assert_allclose(gamma(q), ref, atol=1e-12)
    # the sheet's numbers: Y = 0 and Y = 1 rows at X = -2..7, range [0, 0.200] with the
    # maximum near (2.05, 0.95), about 34% exactly zero
    row0 = [0, 0, 0, 0.100, 0.167, 0.120, 0.030, 0, 0.048, 0.100]
    row1 = [0, 0, 0.019, 0.133, 0.200, 0.151, 0.055, 0.014, 0.044, 0.082]
    xs = np.arange(-2.0, 7.5)
    np.testing.assert_allclose(gamma(np.column_stack([xs, 0 * xs])), row0, atol=6e-4)
    np.testing.assert_allclose(gamma(np.column_stack([xs, 0 * xs + 1])), row1, atol=6e-4)
    fine = gamma(q)
    assert fine.min() == 0.0 and fine.max() == pytest.approx(0.200, abs=2e-3)
    assert np.linalg.norm(q[fine.argmax()] - [2.05, 0.95]) < 0.15
    assert 0.30 < np.mean(fine == 0.0) < 0.38
    # CasADi evaluation agrees
    s = ca.SX.sym("s", 2)
    G = ca.Function("g", [s], [gamma(s)])
    for p in q[::400]:
        assert float(G(p)) == pytest.approx(float(gamma(p)), abs=1e-12)


def test_problem_data_match_the_sheet():
    p = icy_vehicle_problem()
    assert (p.h, p.D, p.substeps, p.beta) == (0.05, 4, 7, 3.0)
    np.testing.assert_array_equal(p.x0, [-1.5, 0.0, 0.0, 0.0])
    assert np.all(p.box_radius == 0)
    assert p.goal_set == ICY_GOAL and p.input_box == ICY_INPUTS
    np.testing.assert_allclose(ICY_INPUTS.upper, [600.0, math.pi / 3])
    np.testing.assert_allclose(ICY_GOAL.lower[[0, 1, 3]], [5, -5, -15])
    xy = [(b.lower[0], b.upper[0], b.lower[1], b.upper[1]) for b in ICY_UNSAFE]
    assert xy == [(0.5, 2, 2, 3.5), (0.5, 2, -3.5, -2), (3, 4.5, -1, 1), (-2, 7, 5, 6), (-2, 7, -6, -5)]
    assert p.safe_set == ICY_SAFE
    X, y = p.initial_observations[0]
    assert X.shape == (9, 2) and set(map(tuple, X)) == {(a, b) for a in (-2.0, -1.0, 0.0) for b in (0.0, -2.0, 2.0)}
    nz = y > 0
    assert nz.sum() == 1 and tuple(X[nz][0]) == (0.0, 2.0) and y[nz][0] == pytest.approx(0.031, abs=5e-4)
    # one field drives the plant and the observations
    for x in ICY_SAFE.sample(0, 20):
        assert p.true_disturbance(x)[0] == pytest.approx(float(p.true_fields[0](x[:2])), abs=0)
    with pytest.raises(ValueError, match="safety"):
        icy_vehicle_problem(safety="none")


# ------------------------------------------------------ conditions (1)-(4) of Sec. 5.1
@pytest.mark.parametrize("system", [SYS, RAW], ids=["clipped", "raw"])
def test_condition_1(system):
    x, u, w, _, _ = random_args(np.random.default_rng(2), 20000)
    np.testing.assert_allclose(system.delta(x, u, w, x, w), system.f(x, u, w), rtol=1e-13, atol=1e-11)


@pytest.mark.parametrize("system", [SYS, RAW], ids=["clipped", "raw"])
def test_sign_conditions_finite_differences_and_monotone_sampling(system):
    rng = np.random.default_rng(3)
    args = random_args(rng, 20000)
    assert_sign_conditions(system, *args, step=1e-6)
    assert_sign_conditions(system, *args, step=rng.uniform(0.0, 4.0, 20000))


@given(data=st.data())
def test_conditions_property(data):
    """Hypothesis draws whole-space pairs (any order, ties likely) and a step."""

    def vec(s):
        return np.array([data.draw(st.one_of(st.floats(-float(b), float(b)), st.just(0.0))) for b in s])

    x, u = vec(SX_RANGE), vec(SU_RANGE)
    w = np.array([data.draw(st.floats(-0.5, 1.3))])
    xh = np.where([data.draw(st.booleans()) for _ in range(4)], x, vec(SX_RANGE))
    wh = w if data.draw(st.booleans()) else np.array([data.draw(st.floats(-0.5, 1.3))])
    np.testing.assert_allclose(SYS.delta(x, u, w, x, w), SYS.f(x, u, w), rtol=1e-13, atol=1e-11)
    step = data.draw(st.one_of(st.just(1e-7), st.floats(0.0, 5.0)))
    assert_sign_conditions(SYS, x[None], u[None], w[None], xh[None], wh[None], step)


# ----------------------------------------------------------------------- tightness
def test_delta_is_tight_on_ordered_boxes():
    """On an ordered box the lower half of eq. (7) is the exact minimum of f_i over the box
    with x_i at its lower end (upper half: maximum at the upper end): brute force over a
    2001-point grid of psi and both ends of the other coordinates (f is bilinear in them)."""
    rng = np.random.default_rng(4)
    for trial in range(15):
        lo = rng.uniform(-1, 1, 4) * SX_RANGE / 2
        hi = lo + rng.uniform(0, 1, 4) * np.where(trial % 5 == 0, [3, 3, 7, 20], [1, 1, 1.5, 5]) * (
            rng.random(4) < 0.85
        )
        u = rng.uniform(-1, 1, 2) * SU_RANGE
        wlo = rng.uniform(-0.4, 1.0, 1)
        whi = wlo + rng.uniform(0, 0.6, 1)
        low, high = embedding_rhs(SYS, lo, hi, u, wlo, whi)
        for i in range(4):
            for end, pick in ((lo, np.min), (hi, np.max)):
                axes = [
                    np.array([end[i]])
                    if j == i
                    else (np.linspace(lo[j], hi[j], 2001) if j == 2 else np.unique([lo[j], hi[j]]))
                    for j in range(4)
                ]
                axes.append(np.linspace(wlo[0], whi[0], 41))
                mesh = np.meshgrid(*axes, indexing="ij")
                pts = np.stack([m.ravel() for m in mesh], axis=-1)
                vals = SYS.f(pts[:, :4], u, pts[:, 4:])[:, i]
                ref = pick(vals)
                step = (hi[2] - lo[2]) / 2000
                slack = abs(hi[3]) * step**2 + abs(lo[3]) * step**2 + 1e-10 * (1 + abs(ref))
                got = low[i] if pick is np.min else high[i]
                if pick is np.min:
                    assert ref - slack <= got <= ref + 1e-10 * (1 + abs(ref)), (trial, i, got, ref)
                else:
                    assert ref - 1e-10 * (1 + abs(ref)) <= got <= ref + slack, (trial, i, got, ref)


def test_joint_embedding_equals_per_half_deltas_on_every_backend():
    x, u, w, xh, wh = random_args(np.random.default_rng(5), 20000)
    lo_ref, hi_ref = SYS.delta(x, u, w, xh, wh), SYS.delta(xh, u, wh, x, w)
    lo, hi = embedding_rhs(SYS, x, xh, u, w, wh)
    np.testing.assert_allclose(lo, lo_ref, rtol=1e-13, atol=1e-11)
    np.testing.assert_allclose(hi, hi_ref, rtol=1e-13, atol=1e-11)
    for i in range(0, 20000, 100):
        lo_s, hi_s = embedding_rhs(SYS, list(x[i]), list(xh[i]), list(u[i]), list(w[i]), list(wh[i]))
        np.testing.assert_allclose(lo_s, lo_ref[i], rtol=1e-13, atol=1e-11)
        np.testing.assert_allclose(hi_s, hi_ref[i], rtol=1e-13, atol=1e-11)
    X, XH, U = ca.SX.sym("x", 4), ca.SX.sym("xh", 4), ca.SX.sym("u", 2)
    W, WH = ca.SX.sym("w", 1), ca.SX.sym("wh", 1)
    J = ca.Function("J", [X, XH, U, W, WH], list(embedding_rhs(SYS, X, XH, U, W, WH))).map(2000)
    lo_c, hi_c = J(x[:2000].T, xh[:2000].T, u[:2000].T, w[:2000].T, wh[:2000].T)
    np.testing.assert_allclose(np.asarray(lo_c).T, lo_ref[:2000], rtol=1e-13, atol=1e-11)
    np.testing.assert_allclose(np.asarray(hi_c).T, hi_ref[:2000], rtol=1e-13, atol=1e-11)


def test_hand_decomposition_is_never_wider_than_the_automatic_one():
    auto = icy_vehicle(auto=True)
    rng = np.random.default_rng(6)
    lo = rng.uniform(-1, 1, (5000, 4)) * SX_RANGE / 2
    hi = lo + rng.uniform(0, 1, (5000, 4)) * [2, 2, 3, 10]
    u = rng.uniform(-1, 1, (5000, 2)) * SU_RANGE
    wlo = rng.uniform(-0.4, 1.0, (5000, 1))
    whi = wlo + rng.uniform(0, 0.6, (5000, 1))
    a_lo, a_hi = embedding_rhs(auto, lo, hi, u, wlo, whi)
    h_lo, h_hi = embedding_rhs(SYS, lo, hi, u, wlo, whi)
    tol = 1e-9 * (1 + np.abs(a_lo) + np.abs(a_hi))
    assert np.all(h_lo >= a_lo - tol) and np.all(h_hi <= a_hi + tol)


# ------------------------------------------------------------------- soundness (9)
K, H, S = 4, 0.05, 7


def simulate(X0, inputs, wfun, pieces=2):
    """True trajectories of all rows of X0 (M, 4) (one vectorised ODE per piece), inputs
    held per move, disturbance ``wfun(t, X, piece) -> (M, 1)`` (may jump between pieces):
    states at the substep points, shape (K*S + 1, M, 4)."""
    M = X0.shape[0]
    dt = H / (S * pieces)
    X = np.array(X0, dtype=float)
    rows, piece = [X], 0
    for k in range(K):
        u = inputs[k]
        for _ in range(S):
            for _ in range(pieces):
                t0 = piece * dt

                def rhs(t, y, piece=piece, u=u):
                    Y = y.reshape(M, 4)
                    return SYS.f(Y, u, wfun(t, Y, piece)).ravel()

                sol = solve_ivp(rhs, (t0, t0 + dt), X.ravel(), method="DOP853", rtol=1e-9, atol=1e-11)
                assert sol.success, sol.message
                X = sol.y[:, -1].reshape(M, 4)
                piece += 1
            rows.append(X)
    return np.array(rows)


def disturbances(rng, wbox, M, n_pieces):
    kind = rng.integers(0, 4, M)
    levels = rng.random((n_pieces, M, 1))
    corners = (rng.random((n_pieces, M, 1)) < 0.5).astype(float)
    omega = rng.uniform(0.5, 200.0, (M, 1))
    phase = rng.uniform(0, 2 * np.pi, (M, 1))
    gain = rng.normal(0, 3, (M, 1))
    coord = rng.integers(0, 4, (M, 1))

    def wfun(t, X, piece):
        smooth = 0.5 + 0.5 * np.sin(omega * t + phase)
        feedback = 0.5 + 0.5 * np.tanh(gain * np.take_along_axis(X, coord, axis=1))
        s = np.select(
            [kind[:, None] == 0, kind[:, None] == 1, kind[:, None] == 2],
            [smooth, levels[piece], corners[piece]],
            feedback,
        )
        return wbox.lower + s * wbox.width

    return wfun


@st.composite
def scenario(draw):
    vec = lambda lo, hi: np.array([draw(st.floats(a, b)) for a, b in zip(lo, hi, strict=True)])  # noqa: E731
    box0 = draw(boxes(lower=([-3, -3, -math.pi, -30], [3, 3, math.pi, 30]), max_width=(0.5, 0.5, 0.6, 5.0)))
    inputs = np.array([vec([-600, -1.0], [600, 1.0]) for _ in range(K)])
    wbox = draw(boxes(lower=([-0.3], [1.0]), max_width=0.6))
    return box0, inputs, wbox, draw(st.integers(0, 2**32 - 1))


def _soundness(box0, inputs, wbox, seed):
    rng = np.random.default_rng(seed)
    X0 = np.vstack([box0.vertices(), box0.sample(rng, 240 - 16)])
    assert X0.shape[0] >= 200
    traj = simulate(X0, inputs, disturbances(rng, wbox, X0.shape[0], K * S * 2))
    tube = embedding_tube(SYS, box0, inputs, H, wbox, substeps=S)
    fine = embedding_tube(SYS, box0, inputs, H, wbox, substeps=S, steps_per_substep=2)
    assert tube.success and tube.lower.shape == (K * S + 1, 4)
    err_lo = 2 * np.abs(tube.lower - fine.lower)[:, None, :]
    err_hi = 2 * np.abs(tube.upper - fine.upper)[:, None, :]
    out = np.maximum(tube.lower[:, None, :] - traj - err_lo, traj - tube.upper[:, None, :] - err_hi)
    viol = float(out.max())
    assert viol <= 1e-6 * (1 + np.abs(traj).max()), f"a true trajectory leaves the tube by {viol:.3g}"


@settings(max_examples=12)
@given(scenario())
def test_tube_soundness_property(sc):
    _soundness(*sc)


def test_tube_soundness_case_study_start():
    """The sheet's start (zero-width box) with the full input range and the clip range."""
    rng = np.random.default_rng(7)
    inputs = np.column_stack([rng.uniform(-600, 600, K), rng.uniform(-math.pi / 3, math.pi / 3, K)])
    _soundness(Box([-1.5, 0, 0, 0], [-1.5, 0, 0, 0]).inflate(0.05), inputs, Box([-0.2], [1.0]), 8)


# ------------------------------------------------------------------ the explore cost
def test_exploration_cost_matches_numpy_reference():
    """The authors' AV cost evaluated through the planning surrogate equals the exact GP
    formula to the surrogate's accuracy."""
    problem = icy_vehicle_problem()
    model = problem.disturbance_model()
    from verimpc.mpc import GPSurrogate

    provider = GPSurrogate(model, problem.gp_domain, n_samples=3)
    params = provider.values()
    rng = np.random.default_rng(9)
    rows = 1 + K * S
    lower = np.column_stack([rng.uniform(-2, 6, rows), rng.uniform(-4, 4, rows), np.zeros(rows), np.zeros(rows)])
    upper = lower + 0.1
    ctx = CostContext(lower, upper, np.zeros((K, 2)), S, K, params, provider, 3.0, 3.0)
    cost = IcyExplorationCost((6.0, 0.0))
    got = float(cost.build(ctx).value)
    c = 0.5 * (lower + upper)[::S, :2]
    _mu, sd = model.gps[0].predict(c)
    want = float(np.sum(np.linalg.norm(c - [6.0, 0.0], axis=1) * np.exp(-5 * sd) - 5 * sd))
    assert got == pytest.approx(want, abs=2e-2)


# -------------------------------------------------------------------- Algorithm 1
@pytest.fixture(scope="module")
def run():
    problem = icy_vehicle_problem()
    return run_algorithm1(problem, max_steps=15, seed=0, controller=Algorithm1Controller(problem))


def test_algorithm1_reaches_the_goal_safely(run):
    assert run.reached_goal and run.violations == [], run.summary()
    assert ICY_GOAL.contains(run.trajectory[-1])
    assert "explore" in run.modes and run.modes[-1] == "goal"
    # the true path never enters an obstacle or a road edge (fine samples)
    for box in ICY_UNSAFE:
        assert not np.any(
            np.all((run.trajectory[:, :2] >= box.lower[:2]) & (run.trajectory[:, :2] <= box.upper[:2]), axis=1)
        )
    check = check_persistent_safety(run)
    assert check.success, check.details["failures"]
    assert check.statistic > 0.0


def test_ref10_plots_of_the_run(run):
    import matplotlib.pyplot as plt

    from verimpc.gp import GaussianProcess
    from verimpc.plotting import (
        plot_executed_path,
        plot_field_along_path,
        plot_gp_field,
        plot_mode_history,
        plot_scalar_field,
    )

    gp = GaussianProcess(*ICY_GP).fit(*run.observations[0])
    assert gp.n_observations == 9 + run.steps  # one observation per executed step
    fig, axes = plt.subplots(1, 5)
    xs, ys = np.linspace(-2, 7, 30), np.linspace(-5, 5, 25)
    assert plot_scalar_field(icy_road(), xs, ys, ax=axes[0]) is axes[0]
    plot_gp_field(gp, xs, ys, what="band", ax=axes[1])
    assert len(axes[1].lines) == 1 and len(axes[1].lines[0].get_xdata()) == gp.n_observations
    plot_field_along_path(gp, run.trajectory[:, :2], truth=icy_road(), clip=(0.0, 0.8), ax=axes[2])
    band = axes[2].collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() >= 0.0 and band.max() <= 0.8
    plot_mode_history(run, 0, ax=axes[3])
    assert {t.get_text() for t in axes[3].legend().get_texts()} == set(run.modes)
    plot_executed_path(run, (0, 1), ax=axes[4])
    np.testing.assert_allclose(axes[4].lines[0].get_xdata(), run.trajectory[:, 0])
    with pytest.raises(ValueError, match="what"):
        plot_gp_field(gp, xs, ys, what="median", ax=axes[1])
    plt.close(fig)
