"""ReachMPC (24)/(27), plan certificates, smoothing and the GP surrogate."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc import Box, embedding_tube
from verimpc.backend import lower_softmax, smooth_minmax, softmax, softmin
from verimpc.models import BOAT_UNSAFE, boat, boat_problem
from verimpc.mpc import (
    ConstantDisturbance,
    GoalDistanceCost,
    GPSurrogate,
    InputForceCost,
    MPCStatus,
    ReachMPC,
    hull_separation,
    verify_plan,
)

W_BOX = Box([-0.3, -0.3], [0.3, 0.3])
BOX0 = Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0])
SAFE = Box([-5000, -6 * math.pi, -2, -5], [5000, 6 * math.pi, 1, 15])


def _constant_boat_mpc(target: Box, **options) -> ReachMPC:
    """The boat's MPC (rocks avoided, eq. 48 cost, 5 moves) with the known constant
    disturbance box ``W_BOX`` and target ``target``; ``options`` as :class:`ReachMPC` takes them."""
    prob = boat_problem()
    return ReachMPC(
        boat(),
        ConstantDisturbance(W_BOX),
        D=5,
        h=0.2,
        substeps=6,
        input_box=prob.input_box,
        target_set=target,
        unsafe_sets=list(BOAT_UNSAFE),
        cost=GoalDistanceCost(prob.goal_center),
        smooth=0.01,
        initial_guesses=[np.zeros((5, 2))],
        **options,
    )


@pytest.fixture(scope="module")
def constant_mpc():
    """An explore-type MPC (target X_safe, rocks) with a known constant disturbance box."""
    return _constant_boat_mpc(SAFE, max_iter=150)


def test_constant_disturbance_plan_is_certified(constant_mpc):
    res = constant_mpc.solve(BOX0)
    assert res.success, res.message
    assert res.inputs.shape == (5, 2)
    assert res.constraint_violation <= 1e-6
    cert = verify_plan(
        boat(),
        BOX0,
        res.inputs,
        h=0.2,
        substeps=6,
        w_bounds=W_BOX,
        target_set=SAFE,
        unsafe_sets=list(BOAT_UNSAFE),
        input_box=constant_mpc.input_box,
    )
    assert cert.success, cert.message
    # the NLP's own tube agrees with an independent numpy tube of the same inputs (RK4,
    # same step, exact decomposition): the smoothed planning model is only wider
    ref = embedding_tube(boat(), BOX0, res.inputs, 0.2, W_BOX, substeps=6)
    assert np.all(res.tube.lower <= ref.lower + 1e-6) and np.all(res.tube.upper >= ref.upper - 1e-6)
    assert np.max(res.tube.upper - res.tube.lower - (ref.upper - ref.lower)) < 0.2


def test_warm_start_resolves_quickly(constant_mpc):
    first = constant_mpc.solve(BOX0)
    again = constant_mpc.solve(BOX0, warm_start=first.inputs, max_attempts=1)
    assert again.success
    assert again.cost == pytest.approx(first.cost, rel=0.05, abs=0.5)


def test_verify_plan_rejects_garbage_and_unsafe_plans():
    prob = boat_problem()
    sysb = boat()
    bad = np.full((5, 2), np.nan)
    assert verify_plan(sysb, BOX0, bad, h=0.2, substeps=6, w_bounds=W_BOX).status == "invalid-inputs"
    outside = np.tile([900.0, 0.0], (5, 1))
    cert = verify_plan(sysb, BOX0, outside, h=0.2, substeps=6, w_bounds=W_BOX, input_box=prob.input_box)
    assert cert.status == "invalid-inputs" and "outside the input box" in cert.message
    # full throttle into the river for 1 s: the tube crosses rocks / leaves the safe set
    dash = np.tile([200.0, 0.0], (5, 1))
    cert = verify_plan(
        sysb,
        BOX0,
        dash,
        h=0.2,
        substeps=6,
        w_bounds=W_BOX,
        target_set=SAFE,
        unsafe_sets=list(BOAT_UNSAFE),
        input_box=prob.input_box,
    )
    assert not cert.success and cert.status in ("unsafe", "target-missed")
    # a plan that stays put is safe and ends in the safe set
    hold = np.zeros((5, 2))
    cert = verify_plan(
        sysb,
        BOX0,
        hold,
        h=0.2,
        substeps=6,
        w_bounds=Box([-0.05, -0.05], [0.05, 0.05]),
        target_set=Box([-5000, -20, -2, -5], [5000, 20, 1, 15]),
        unsafe_sets=list(BOAT_UNSAFE),
    )
    assert cert.success, cert.message


def test_hull_separation_matches_brute_force():
    rng = np.random.default_rng(3)
    unsafe = Box([-np.inf, -np.inf, 2.0, 3.0], [np.inf, np.inf, 4.0, 5.0], allow_inf=True)
    for _ in range(50):
        lo = rng.uniform(0, 6, size=(6, 4))
        hi = lo + rng.uniform(0, 1.5, size=(6, 4))
        sep = hull_separation(lo, hi, unsafe)
        for i in range(5):
            hlo, hhi = np.minimum(lo[i], lo[i + 1]), np.maximum(hi[i], hi[i + 1])
            gaps = [2.0 - hhi[2], hlo[2] - 4.0, 3.0 - hhi[3], hlo[3] - 5.0]
            assert sep[i] == pytest.approx(max(gaps))
            assert (sep[i] >= 0) == (not Box(hlo[2:], hhi[2:]).intersects(Box([2, 3], [4, 5])) or sep[i] == 0)


@settings(max_examples=60)
@given(st.lists(st.floats(-5, 5), min_size=2, max_size=6), st.sampled_from([1e-3, 0.05, 0.5]))
def test_smooth_extrema_are_conservative_bounds(values, tau):
    v = np.array(values)
    assert softmax(list(v), tau) >= v.max() - 1e-12
    assert softmax(list(v), tau) <= v.max() + tau * math.log(len(v)) + 1e-12
    assert softmin(list(v), tau) <= v.min() + 1e-12
    assert lower_softmax(list(v), tau) <= v.max() + 1e-12


@pytest.mark.parametrize("model", ["boat", "multirotor"])
def test_smoothed_embeddings_enclose_the_exact_ones(model):
    """Under smooth_minmax the models' joint embeddings (what the MPC integrates) give lower
    ends <= and upper ends >= the exact ones on ordered boxes, degenerate ones included,
    within a few tau*log(2)."""
    from verimpc.models import planar_multirotor
    from verimpc.system import embedding_rhs

    system = boat() if model == "boat" else planar_multirotor()
    n, m, p = system.n, system.m, system.p
    x, xh = ca.SX.sym("x", n), ca.SX.sym("xh", n)
    u, wl, wh = ca.SX.sym("u", m), ca.SX.sym("wl", p), ca.SX.sym("wh", p)
    with smooth_minmax(0.01):
        lo_s, hi_s = embedding_rhs(system, x, xh, u, wl, wh)
    smooth = ca.Function("s", [x, xh, u, wl, wh], [lo_s, hi_s])
    rng = np.random.default_rng(7)
    for trial in range(300):
        a = rng.uniform(-4, 4, n)
        width = rng.uniform(0, 2, n) * (rng.random(n) < 0.7)  # many degenerate coordinates
        uu = rng.uniform(-5, 5, m) * (rng.random(m) < 0.8)
        w0 = rng.uniform(-1, 1, p)
        w1 = w0 + rng.uniform(0, 1, p) * (trial % 2)
        lo_e, hi_e = embedding_rhs(system, a, a + width, uu, w0, w1)
        lo_v, hi_v = (np.array(v).reshape(-1) for v in smooth(a, a + width, uu, w0, w1))
        assert np.all(lo_v <= lo_e + 1e-9) and np.all(hi_v >= hi_e - 1e-9)
        assert np.max(np.abs(lo_v - lo_e)) < 0.2 and np.max(np.abs(hi_v - hi_e)) < 0.2


def test_gp_surrogate_tracks_the_posterior_and_rebinds():
    prob = boat_problem()
    model = prob.disturbance_model()
    rng = np.random.default_rng(0)
    for _ in range(15):
        x = np.array([0, 0, rng.uniform(-2, 12), rng.uniform(-5, 15)])
        model.observe(x, prob.true_disturbance(x))
    sur = GPSurrogate(model, prob.gp_domain)
    params = sur.values()
    for i, lo, hi in ((0, -6, 16), (1, -8, 18)):
        s = rng.uniform(lo, hi, 200)
        mu, sd = model.gps[i].predict(s[:, None])
        got = np.array([sur.mean_std(i, float(v), params) for v in s])
        assert np.max(np.abs(got[:, 0] - mu)) < 5e-3
        assert np.max(np.abs(got[:, 1] - sd)) < 5e-2
    # the sampled bounds with the rigorous gap margin contain mu -/+ 3 sigma on the box
    lows, highs = sur.sample_bounds(0, [1.0], [3.0], params, 3.0, 3.0)
    s = np.linspace(1.0, 3.0, 400)
    mu, sd = model.gps[0].predict(s[:, None])
    assert min(lows) <= np.min(mu - 3 * sd) + 1e-9 and max(highs) >= np.max(mu + 3 * sd) - 1e-9
    # rebind to a fresh model: the values follow the new data, structure unchanged
    fresh = prob.disturbance_model()
    sur.rebind(fresh)
    assert sur.values().shape == params.shape and not np.allclose(sur.values(), params)
    with pytest.raises(ValueError, match="same components"):
        sur.rebind(type(model)(model.gps[:1], model.inputs[:1]))


def test_2d_gp_surrogate_fit_through_kronecker_factors_equals_the_dense_fit():
    """The 2-D surrogate fits through per-axis factors (``kron(M0, M1) @ a`` and the ridge
    by per-axis eigen-decompositions); the dense design matrices and the dense ridge solve
    of the 1-D path, built here from the same bases, give the same fitted values on the
    check grid, and the same margins (the coefficients of this ill-conditioned least
    squares may differ by round-off amplified by its condition number; the fit may not)."""
    from verimpc.models import icy_vehicle_problem
    from verimpc.mpc.surrogate import _Component

    prob = icy_vehicle_problem()
    model = prob.disturbance_model()
    rng = np.random.default_rng(3)
    for _ in range(6):  # data away from the initial grid
        x = np.array([rng.uniform(-2.5, 7.5), rng.uniform(-5.0, 5.0), 0.0, 0.0])
        model.observe(x, prob.true_disturbance(x))
    comp = GPSurrogate(model, prob.gp_domain, n_samples=3).components[0]
    assert comp.d == 2
    mu, sd = comp.gp.predict(comp.fit_points)
    red = comp.sf - sd**2
    dense = {}
    for label, basis, y in (("mean", comp.mean_basis, mu), ("var", comp.var_basis, red)):
        P = _Component._ridge(_Component._design(basis, comp.fit_points))
        C = _Component._design(basis, comp.check_points)
        dense[label] = C @ (P @ y)
    kron_mean = comp.C_mean @ (comp.P_mean @ mu)
    kron_var = comp.C_var @ (comp.P_var @ red)
    assert np.max(np.abs(kron_mean - dense["mean"])) <= 1e-7 * (1.0 + np.max(np.abs(dense["mean"])))
    assert np.max(np.abs(kron_var - dense["var"])) <= 1e-7 * (1.0 + np.max(np.abs(dense["var"])))
    # and the fit is a fit: the surrogate reproduces the posterior on the check grid
    mu_c, sd_c = comp.gp.predict(comp.check_points)
    assert np.max(np.abs(kron_mean - mu_c)) < 1e-3 and np.max(np.abs(kron_var - (comp.sf - sd_c**2))) < 1e-3
    e_mu, e_var = comp.values()[comp.n_mean + comp.n_var : comp.n_mean + comp.n_var + 2]
    assert e_mu >= np.max(np.abs(kron_mean - mu_c)) and e_var >= np.max(np.abs(kron_var - (comp.sf - sd_c**2)))


def test_2d_gp_surrogate_symbolic_fast_path_is_the_pointwise_sum_on_a_smaller_graph():
    """The symbolic 2-D ``mean_var`` (CasADi matrix operations, ``f0^T (A f1)``) is the
    Python-level sum of :meth:`_dot` over :meth:`_features`: the same values at random
    points up to round-off, on a graph with fewer nodes."""
    from verimpc.models import icy_vehicle_problem

    prob = icy_vehicle_problem()
    comp = GPSurrogate(prob.disturbance_model(), prob.gp_domain, n_samples=3).components[0]
    prm, s = ca.SX.sym("p", comp.n_params), [ca.SX.sym("x"), ca.SX.sym("y")]
    fast = ca.Function("fast", [ca.vertcat(*s), prm], list(comp.mean_var(s, prm)))
    a, b, *_rest = comp.split(prm)
    slow_out = [
        comp._dot(comp._features(comp.mean_basis, s), a),
        comp.sf - comp._dot(comp._features(comp.var_basis, s), b),
    ]
    slow = ca.Function("slow", [ca.vertcat(*s), prm], slow_out)
    assert fast.n_nodes() < 0.8 * slow.n_nodes()
    vals = GPSurrogate(prob.disturbance_model(), prob.gp_domain, n_samples=3).values()[: comp.n_params]
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = [rng.uniform(-3.0, 8.0), rng.uniform(-5.5, 5.5)]
        got, want = np.array([float(v) for v in fast(x, vals)]), np.array([float(v) for v in slow(x, vals)])
        assert np.max(np.abs(got - want)) <= 1e-12 * (1.0 + np.max(np.abs(want)))


def test_2d_gp_surrogate_symbolic_sampled_bounds_are_the_numeric_ones_on_a_shared_grid():
    """The symbolic 2-D sampled bounds (the NLP's disturbance pinning) equal the numeric
    ones (Python-level sums at each point) up to round-off, and the sample grid's points
    share their products ``A f1(y)``: the graph of the 3 x 3 samples is smaller than nine
    separate points' graphs."""
    from verimpc.models import icy_vehicle_problem

    prob = icy_vehicle_problem()
    model = prob.disturbance_model()
    rng = np.random.default_rng(5)
    for _ in range(8):
        x = np.array([rng.uniform(-2.5, 7.5), rng.uniform(-5.0, 5.0), 0.0, 0.0])
        model.observe(x, prob.true_disturbance(x))
    sur = GPSurrogate(model, prob.gp_domain, n_samples=3)
    lo, hi, gp = ca.SX.sym("lo", 2), ca.SX.sym("hi", 2), ca.SX.sym("gp", sur.n_params)
    lows, highs = sur.sample_bounds(0, [lo[0], lo[1]], [hi[0], hi[1]], gp, 2.0, 2.5)
    sym = ca.Function("sb", [lo, hi, gp], [ca.vertcat(*lows), ca.vertcat(*highs)], {"cse": True})
    point = ca.Function("pt", [lo, gp], list(sur.components[0].mean_var([lo[0], lo[1]], gp)), {"cse": True})
    assert sym.n_nodes() < 0.5 * 9 * point.n_nodes()
    params = sur.values()
    for _ in range(20):
        a = np.array([rng.uniform(-3.0, 7.0), rng.uniform(-5.0, 4.0)])
        b = a + rng.uniform(0.0, 2.0, 2)
        num_lo, num_hi = (np.array(v, dtype=float) for v in sur.sample_bounds(0, list(a), list(b), params, 2.0, 2.5))
        got_lo, got_hi = (np.asarray(v).ravel() for v in sym(a, b, params))
        assert np.max(np.abs(got_lo - num_lo)) <= 1e-12 * (1.0 + np.max(np.abs(num_lo)))
        assert np.max(np.abs(got_hi - num_hi)) <= 1e-12 * (1.0 + np.max(np.abs(num_hi)))


def test_gp_surrogate_values_are_refitted_exactly_when_the_data_change():
    """``values()`` is cached per data version: repeated calls give the fit of the current
    data (equal to a fresh surrogate's), a new observation or a rebound model a new fit,
    and the returned array is the caller's own (mutating it changes nothing)."""
    prob = boat_problem()
    model = prob.disturbance_model()
    sur = GPSurrogate(model, prob.gp_domain)
    first = sur.values()
    first[:] = np.nan  # the caller's copy
    again = sur.values()
    np.testing.assert_array_equal(again, GPSurrogate(model, prob.gp_domain).values())
    x = np.array([0.0, 0.0, 3.0, 4.0])
    model.observe(x, prob.true_disturbance(x))
    after = sur.values()
    assert not np.allclose(after, again)
    np.testing.assert_array_equal(after, GPSurrogate(model, prob.gp_domain).values())
    sur.rebind(prob.disturbance_model())
    np.testing.assert_array_equal(sur.values(), again)


def _multirotor_gp_mpc(**options):
    """``(problem, mpc)``: the Monte Carlo multirotor of seed 501 and its MPC (27) on the GP
    surrogate (betas in [0, 3], a chance constraint, eq. (48) input-force cost); ``options``
    as :class:`ReachMPC` takes them."""
    from verimpc.models.multirotor_scenario import multirotor_problem

    prob = multirotor_problem(501, max_steps=3)
    sur = GPSurrogate(prob.disturbance_model(), prob.gp_domain, gap_margin=0.0)
    mpc = ReachMPC(
        prob.system,
        sur,
        D=prob.D,
        h=prob.h,
        substeps=prob.substeps,
        input_box=prob.input_box,
        target_set=prob.goal_set,
        cost=InputForceCost(0.5),
        beta=(0.0, 3.0),
        min_probability=0.0,
        initial_guesses=[np.tile([9.81, 0.0], (prob.D, 1))],
        **options,
    )
    return prob, mpc


def test_beta_bounds_and_chance_constraint_overrides():
    prob, mpc = _multirotor_gp_mpc(smooth=0.01, max_iter=100)
    box0 = prob.state_box(prob.x0)
    res = mpc.solve(box0, beta_bounds=(3.0, 3.0), min_probability=0.4)
    assert res.beta_lo == pytest.approx(3.0) and res.beta_hi == pytest.approx(3.0)
    with pytest.raises(ValueError, match="beta_bounds"):
        mpc.solve(box0, beta_bounds=(2.0, 1.0))
    with pytest.raises(ValueError, match="min_probability"):
        mpc.solve(box0, min_probability=1.5)


def test_bad_construction_arguments():
    prob = boat_problem()
    prov = ConstantDisturbance(W_BOX)
    common = dict(h=0.2, substeps=6, input_box=prob.input_box, target_set=SAFE, cost=GoalDistanceCost(prob.goal_center))
    with pytest.raises(ValueError, match="D must be"):
        ReachMPC(boat(), prov, D=0, **common)
    with pytest.raises(ValueError, match="terminal"):
        ReachMPC(boat(), prov, D=5, terminal="sometimes", **common)
    with pytest.raises(ValueError, match="p = 2"):
        ReachMPC(boat(), ConstantDisturbance(Box([0.0], [1.0])), D=5, **common)
    with pytest.raises(ValueError, match="beta range"):
        ReachMPC(boat(), prov, D=5, beta=(2.0, 1.0), **common)


def test_mpc_runs_unchanged_on_the_automatic_decomposition():
    """Issue 7: the automatic boat decomposition drops into the same MPC (same NLP code)
    and gives a certified plan; its tube equals the hand-derived one for those inputs."""
    prob = boat_problem()
    auto = boat(auto=True)
    mpc = ReachMPC(
        auto,
        ConstantDisturbance(W_BOX),
        D=5,
        h=0.2,
        substeps=6,
        input_box=prob.input_box,
        target_set=SAFE,
        unsafe_sets=list(BOAT_UNSAFE),
        cost=GoalDistanceCost(prob.goal_center),
        smooth=0.01,
        max_iter=150,
        initial_guesses=[np.zeros((5, 2))],
    )
    res = mpc.solve(BOX0)
    assert res.feasible, res.message
    cert = verify_plan(
        auto,
        BOX0,
        res.inputs,
        h=0.2,
        substeps=6,
        w_bounds=W_BOX,
        target_set=SAFE,
        unsafe_sets=list(BOAT_UNSAFE),
        input_box=prob.input_box,
    )
    assert cert.success, cert.message
    hand = embedding_tube(boat(), BOX0, res.inputs, 0.2, W_BOX, substeps=6)
    auto_tube = embedding_tube(auto, BOX0, res.inputs, 0.2, W_BOX, substeps=6)
    assert np.allclose(hand.lower, auto_tube.lower, atol=1e-9) and np.allclose(hand.upper, auto_tube.upper, atol=1e-9)


def _constant_goal_mpc(target: Box, **options) -> ReachMPC:
    """A goal-type MPC (elastic target, eq. 48 cost) with the known constant disturbance."""
    return _constant_boat_mpc(target, terminal_penalty=1e3, name="constant_goal", **options)


def _certify_constant(inputs, target: Box) -> bool:
    return verify_plan(
        boat(),
        BOX0,
        inputs,
        h=0.2,
        substeps=6,
        w_bounds=W_BOX,
        target_set=target,
        unsafe_sets=list(BOAT_UNSAFE),
        input_box=boat_problem().input_box,
    ).success


def test_in_solve_acceptance_stops_at_the_first_accepted_plan(constant_mpc):
    """``accept`` is asked every ``accept_every`` iterations; the first plan it accepts
    ends the solve (status ``Accepted_Plan``) and is the plan returned.  An ``accept``
    that refuses everything leaves the solve exactly as without it."""
    mpc = ReachMPC(
        boat(),
        ConstantDisturbance(W_BOX),
        D=5,
        h=0.2,
        substeps=6,
        input_box=boat_problem().input_box,
        target_set=SAFE,
        unsafe_sets=list(BOAT_UNSAFE),
        cost=GoalDistanceCost(boat_problem().goal_center),
        smooth=0.01,
        max_iter=150,
        accept_every=2,
        initial_guesses=[np.zeros((5, 2))],
    )
    asked: list = []

    def third(inputs):
        asked.append(np.array(inputs))
        return len(asked) >= 3

    res = mpc.solve(BOX0, accept=third, max_attempts=1)
    assert res.solver_status == "Accepted_Plan"
    assert res.iterations <= 3 * 2  # stopped at the third question (iterations 2, 4, 6)
    np.testing.assert_array_equal(res.inputs, asked[2])  # the accepted plan is returned
    mpc.reset()
    plain = mpc.solve(BOX0, max_attempts=1)
    mpc.reset()
    refused = mpc.solve(BOX0, accept=lambda inputs: False, max_attempts=1)
    assert refused.solver_status == plain.solver_status and refused.iterations == plain.iterations
    np.testing.assert_allclose(refused.inputs, plain.inputs)


def test_accept_slack_gates_the_questions_of_an_elastic_target():
    """With an elastic target the monitor asks only about plans whose NLP slack is at most
    ``accept_slack``: with 0 and an unreachable target, ``accept`` is asked only once, about
    the solve's final plan (by ``solve`` itself)."""
    far = Box([40.0, 40.0, -5.0, -5.0], [41.0, 41.0, 5.0, 5.0])
    mpc = _constant_goal_mpc(far, accept_every=1, accept_slack=0.0, max_iter=30)
    calls: list = []
    res = mpc.solve(BOX0, accept=lambda inputs: calls.append(1) or False, max_attempts=1)
    assert res.terminal_violation > 1.0
    assert len(calls) == 1


def test_early_stops_keep_a_reachable_goal(constant_mpc):
    """The early stops of the goal NLPs (stagnation counted over all iterations, the
    in-solve certificate) must not lose a goal that a full solve reaches: on a fixed,
    reachable target (the final box of a certified plan, inflated), the full-budget rules
    (``stagnation="feasible"``, no in-solve question, 300 iterations) and the goal MPC's
    (``stagnation="iterations"``, the in-solve certificate) both return certified goal plans."""
    first = constant_mpc.solve(BOX0)
    assert first.success
    lo, hi = first.tube.final_box.lower, first.tube.final_box.upper
    goal = Box(lo - 0.3, hi + 0.3)
    full = _constant_goal_mpc(goal, stagnation="feasible", accept_every=0, max_iter=300)
    early = _constant_goal_mpc(goal, stagnation="iterations")  # Algorithm 1's goal MPC
    res_full = full.solve(BOX0)
    assert _certify_constant(res_full.inputs, goal), res_full.message
    res_early = early.solve(BOX0, accept=lambda inputs: _certify_constant(inputs, goal))
    assert _certify_constant(res_early.inputs, goal), res_early.message
    assert res_early.iterations <= res_full.iterations


def test_accept_with_betas_gets_the_plans_confidence_multipliers():
    """``solve(accept=..., accept_betas=True)`` asks ``accept(inputs, (beta_lo, beta_hi))``
    with the betas of the plan asked about (eq. 27: the certificate checks them), inside
    the solve and about its final plan; the plan accepted is the one returned."""
    prob, mpc = _multirotor_gp_mpc(accept_every=2)
    asked: list = []

    def second(inputs, betas):
        asked.append((np.array(inputs), betas))
        return len(asked) >= 2

    res = mpc.solve(prob.state_box(prob.x0), beta_bounds=(1.0, 2.5), accept=second, accept_betas=True)
    assert len(asked) == 2 and res.solver_status == "Accepted_Plan"
    inputs, (b_lo, b_hi) = asked[-1]
    np.testing.assert_array_equal(res.inputs, inputs)
    assert (res.beta_lo, res.beta_hi) == (b_lo, b_hi)
    assert all(1.0 - 1e-9 <= b <= 2.5 + 1e-9 for _u, bs in asked for b in bs)


# ----------------------------------------------------------------- deadlines (real time)
def test_a_passed_deadline_returns_the_start_after_one_attempt():
    """``solve(deadline=...)`` already passed: one attempt, stopped at Ipopt's first
    callback (no iteration), status DEADLINE; the plan returned is the start (here the only
    guess), and the cut solve is kept as the next warm start (continued, not re-seeded)."""
    import time

    mpc = _constant_boat_mpc(SAFE, max_iter=150)
    assert not mpc.has_warm_start
    res = mpc.solve(BOX0, deadline=time.perf_counter())
    assert res.status == MPCStatus.DEADLINE and res.solver_status == "Deadline_Reached"
    assert not res.success and res.attempts == 1 and res.iterations == 0
    np.testing.assert_allclose(res.inputs, np.zeros((5, 2)), atol=1e-12)
    assert "step budget" in res.message
    assert mpc.has_warm_start
    # the attribute is the default deadline; a later solve without one runs to its end
    mpc.deadline = time.perf_counter()
    assert mpc.solve(BOX0, max_attempts=1).status == MPCStatus.DEADLINE
    mpc.deadline = None
    full = mpc.solve(BOX0)
    assert full.status != MPCStatus.DEADLINE and full.iterations > 0


def test_a_deadline_on_an_iteration_clock_stops_after_that_many_iterations():
    """``ReachMPC.clock`` an :class:`IterationClock`: a deadline ``k`` callbacks ahead stops
    the solve after ``k - 1`` iterations (the starting point is the first callback), the
    clock has advanced by exactly ``k``, and the same solve repeated gives the same plan."""
    import time

    from verimpc.mpc.solvers import IterationClock

    plans = []
    for _ in range(2):
        mpc = _constant_boat_mpc(SAFE, max_iter=150)
        clock = IterationClock()
        mpc.clock = clock
        res = mpc.solve(BOX0, deadline=clock() + 6, max_attempts=1)
        assert res.status == MPCStatus.DEADLINE and res.iterations == 5
        assert clock.count == 6
        plans.append(res.inputs.tobytes())
        mpc.clock = time.perf_counter
    assert plans[0] == plans[1]


def test_a_deadline_needs_the_ipopt_monitor():
    import time

    mpc = _constant_boat_mpc(SAFE, max_iter=5, monitor=False)
    with pytest.raises(ValueError, match="deadline"):
        mpc.solve(BOX0, deadline=time.perf_counter() + 10.0)


def test_the_monitor_stops_at_its_deadline_with_the_best_plan_so_far():
    """The first callback after the deadline judges the waiting iterates and stops: the
    best feasible iterate seen (not the last one) is the answer; before it, nothing stops."""
    import casadi as ca

    from verimpc.mpc.solvers import IterationMonitor

    mon = IterationMonitor("deadline_mon", 1, 0, patience=50, rel_tol=1e-3, feas_tol=1e-6)
    mon.judge_every = 10
    mon.bounds = (np.array([-1.0]), np.array([1.0]), np.zeros(0), np.zeros(0))
    mon.deadline = float("inf")

    def feed(x, f):
        return int(mon.eval([ca.DM([x]), ca.DM(f), ca.DM(0, 1), ca.DM([0.0]), ca.DM(0, 1), ca.DM(0, 1)])[0])

    assert [feed(x, f) for x, f in ((0.5, 3.0), (0.2, 1.0), (2.0, 0.5))] == [0, 0, 0]
    assert mon.best_x is None  # (lazy: nothing judged yet)
    mon.deadline = 0.0  # passed
    assert feed(3.0, 0.1) == 1
    assert mon.timed_out and mon.stopped and not mon.accepted and mon.stop_call == 4
    assert float(mon.best_x[0]) == 0.2  # the feasible iterate of least objective
    mon.reset()
    assert not mon.timed_out and not mon.stopped
