"""Tests of verimpc.scalar (Theorem 2's scalar setting, problems (29)-(31), protocol (37)-(39))."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc import scalar
from verimpc.gp.posterior import GaussianProcess
from verimpc.scalar import (
    STRATEGIES,
    GPPriorDraw,
    ScalarPlan,
    ScalarProblem,
    beta_range,
    plan,
    plan_many,
    random_problem,
    realized_cost,
    realized_u1,
)


# ----------------------------------------------------------------------------- references
def brute_force(problem: ScalarProblem, strategy: str, n: int = 200_001) -> tuple[float, float]:
    """Optimum of (31) by a dense grid over x1 and the closed form of the inner problem
    (the optimal beta is beta_min; u1 is the point of the feasible interval closest to 0).

    Returns the grid minimum (an upper bound of the optimum, being a feasible value) and a
    bound of its error from the Lipschitz constants of the cost (global SE-kernel bounds)."""
    bmin, _ = beta_range(problem, strategy)
    a = problem.x0 + problem.g0
    best = problem.one_step_cost() if problem.one_step_cost() <= problem.u_max else math.inf
    R = min(problem.one_step_cost(), problem.u_max)
    c = np.linspace(a - R, a + R, n)
    mu, sd = problem.gp.predict(c)
    lo = problem.goal_lo + bmin * sd - c - mu
    hi = problem.goal_hi - bmin * sd - c - mu
    u1 = np.clip(0.0, lo, hi)
    ok = (lo <= hi) & (np.abs(u1) <= problem.u_max)
    J = np.where(ok, np.abs(c - a) + np.abs(u1), np.inf)
    gp = problem.gp
    sf2, ell = gp.signal_variance, float(gp.lengthscale[0])
    L = 2.0 + np.abs(gp.alpha).sum() * sf2 / (ell * math.sqrt(math.e)) + bmin * math.sqrt(sf2) / ell
    return min(best, float(J.min())), L * (2 * R / (n - 1)) / 2


def assert_plan_feasible(problem: ScalarProblem, pl: ScalarPlan, tol: float = 1e-6) -> None:
    """Independent check that the returned inputs satisfy (30)-(31)."""
    assert pl.feasible
    bmin, bmax = beta_range(problem, pl.strategy)
    x1 = problem.x0 + pl.u0 + problem.g0
    assert pl.x1 == pytest.approx(x1, abs=1e-9)
    assert pl.cost == pytest.approx(abs(pl.u0) + abs(pl.u1), abs=1e-12)
    assert abs(pl.u0) <= problem.u_max + tol and abs(pl.u1) <= problem.u_max + tol
    if pl.reaches_at == 1:
        assert problem.goal_lo - tol <= x1 <= problem.goal_hi + tol
        assert pl.u1 == 0.0
    else:
        mu, sd = (float(v[0]) for v in problem.gp.predict([x1]))
        assert bmin - 1e-12 <= pl.beta_lo <= bmax + 1e-12 and bmin - 1e-12 <= pl.beta_hi <= bmax + 1e-12
        lo = x1 + pl.u1 + mu - pl.beta_lo * sd
        hi = x1 + pl.u1 + mu + pl.beta_hi * sd
        assert lo >= problem.goal_lo - tol and hi <= problem.goal_hi + tol
        assert pl.x2_lo == pytest.approx(lo, abs=1e-9) and pl.x2_hi == pytest.approx(hi, abs=1e-9)


def _gp(X, y, ell=1.0, sf2=1.0, noise=1e-4):
    return GaussianProcess(ell, sf2, noise).fit(np.asarray(X, dtype=float), np.asarray(y, dtype=float))


# ----------------------------------------------------------------------------- validation
def test_problem_validation():
    gp = _gp([0.0, 1.0], [0.3, -0.2])
    with pytest.raises(ValueError, match="goal"):
        ScalarProblem(0.0, (2.0, 1.0), gp, 3.0)
    with pytest.raises(TypeError, match="goal"):
        ScalarProblem(0.0, 5.0, gp, 3.0)
    with pytest.raises(ValueError, match="beta_max"):
        ScalarProblem(0.0, (1.0, 2.0), gp, -1.0)
    with pytest.raises(ValueError, match="fitted"):
        ScalarProblem(0.0, (1.0, 2.0), GaussianProcess(1.0, 1.0, 1e-4), 3.0)
    with pytest.raises(ValueError, match="1-D"):
        ScalarProblem(0.0, (1.0, 2.0), GaussianProcess([1.0, 1.0], 1.0, 1e-4).fit([[0.0, 0.0]], [1.0]), 3.0)
    with pytest.raises(TypeError, match="gp"):
        ScalarProblem(0.0, (1.0, 2.0), "gp", 3.0)
    with pytest.raises(ValueError, match="x0"):
        ScalarProblem(math.nan, (1.0, 2.0), gp, 3.0)
    with pytest.raises(ValueError, match="u_max"):
        ScalarProblem(0.0, (1.0, 2.0), gp, 3.0, u_max=-1.0)
    p = ScalarProblem(0.0, (1.0, 2.0), gp, 3.0)
    assert p.g0 == pytest.approx(float(gp.predict([0.0])[0][0]))  # default: GP mean at x0
    with pytest.raises(ValueError, match="strategy"):
        plan(p, "cautious")
    with pytest.raises(ValueError, match="grid"):
        plan(p, "Optimism", grid=1)


# ----------------------------------------------------------------------------- optimality
@pytest.mark.parametrize("seed", range(6))
def test_plan_matches_brute_force_and_is_feasible(seed):
    inst = random_problem(seed)
    for s in STRATEGIES:
        pl = plan(inst.problem, s)
        assert pl.status == "optimal" and pl.gap_bound <= 1e-3
        assert_plan_feasible(inst.problem, pl)
        ref, err = brute_force(inst.problem, s)
        # the plan is feasible (never below the optimum) and within its certified gap
        assert pl.cost >= ref - err - 1e-7
        assert pl.cost <= ref + pl.gap_bound + 1e-7


@settings(max_examples=25)
@given(
    x0=st.floats(-3, 3),
    goal_lo=st.floats(-6, 6),
    # (a goal of width 0 makes the two-step plans feasible only to the LP's tolerance, which
    # the exact brute force refuses: with beta = 1e-10 the planner's cost 0.5 fell below the
    # brute force's 1.0; randomized runs found it)
    goal_w=st.floats(1e-3, 3.0),
    obs=st.lists(st.tuples(st.floats(-4, 4), st.floats(-2, 2)), min_size=0, max_size=4),
    g0=st.floats(-2, 2),
    beta=st.floats(0.0, 4.0),
    ell=st.floats(0.5, 2.0),
)
def test_plan_property_vs_brute_force(x0, goal_lo, goal_w, obs, g0, beta, ell):
    X = [x0] + [o[0] for o in obs]
    y = [g0] + [o[1] for o in obs]
    problem = ScalarProblem(x0, (goal_lo, goal_lo + goal_w), _gp(X, y, ell=ell), beta, g0=g0)
    plans = {}
    for s in STRATEGIES:
        pl = plan(problem, s)
        plans[s] = pl
        assert pl.status in ("optimal", "suboptimal")
        assert_plan_feasible(problem, pl)
        ref, err = brute_force(problem, s, n=50_001)
        assert ref - err - 1e-7 <= pl.cost <= ref + pl.gap_bound + 1e-7
    # the Optimist's feasible set contains the Pessimist's
    assert plans["Optimism"].cost <= plans["Pessimism"].cost + plans["Optimism"].gap_bound + 1e-6


def test_beta_zero_makes_the_strategies_equal():
    inst = random_problem(3)
    p0 = dataclasses.replace(inst.problem, beta_max=0.0)
    a, b = plan(p0, "Pessimism"), plan(p0, "Optimism")
    assert a.cost == pytest.approx(b.cost, abs=max(a.gap_bound, b.gap_bound) + 1e-7)


def test_one_step_goal_and_zero_cost():
    gp = _gp([0.0, 2.0], [0.5, 0.0])
    p = ScalarProblem(0.0, (0.0, 1.0), gp, 3.0, g0=0.5)  # x0 + g0 = 0.5 is already in X_G
    for s in STRATEGIES:
        pl = plan(p, s)
        assert pl.cost == pytest.approx(0.0, abs=1e-7) and pl.reaches_at == 1


def test_pessimist_cannot_use_a_wide_band():
    # sigma >> goal width away from the data: the Pessimist must reach the goal in one step
    gp = _gp([0.0], [0.0], sf2=4.0)
    p = ScalarProblem(0.0, (5.0, 5.1), gp, 3.0, g0=0.0)
    pes, opt = plan(p, "Pessimism"), plan(p, "Optimism")
    assert pes.reaches_at == 1 and pes.cost == pytest.approx(5.0, abs=1e-6)
    assert opt.cost <= pes.cost + 1e-6


# ----------------------------------------------------------------------------- input bounds / status
def test_infeasible_with_input_bound_is_a_status():
    gp = _gp([0.0, 1.0], [0.0, 0.0])
    p = ScalarProblem(0.0, (10.0, 11.0), gp, 3.0, g0=0.0, u_max=1.0)
    for s in STRATEGIES:
        pl = plan(p, s)
        assert pl.status == "infeasible" and not pl.feasible
        assert math.isinf(pl.cost) and pl.reaches_at == 0
        assert math.isinf(realized_cost(p, pl, lambda x: 0.0))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_input_bound_vs_brute_force(seed):
    inst = random_problem(seed)
    u_max = 0.6 * inst.problem.one_step_cost()
    p = dataclasses.replace(inst.problem, u_max=u_max)
    for s in STRATEGIES:
        pl = plan(p, s)
        ref, err = brute_force(p, s)
        if math.isinf(ref):
            assert pl.status == "infeasible"
        else:
            assert_plan_feasible(p, pl)
            assert ref - err - 1e-7 <= pl.cost <= ref + pl.gap_bound + 1e-7


def test_solver_failure_is_a_status(monkeypatch):
    monkeypatch.setattr(scalar._BlockLP, "solve", lambda self, values: False)
    pl = plan(random_problem(0).problem, "Optimism")
    assert pl.status == "solver-error" and pl.solver_status and not pl.feasible and math.isinf(pl.cost)


# ----------------------------------------------------------------------------- DPP and batching
def test_lp_is_dpp_and_not_recompiled():
    p1, p2 = random_problem(10).problem, random_problem(11).problem
    plan(p1, "Optimism")
    lp = scalar._block_lp(32, False)
    assert lp.problem.is_dpp()
    compiled = lp.problem._cache.param_prog
    misses = scalar._block_lp.cache_info().misses
    solves = lp.n_solves
    plan(p2, "Pessimism")
    plan(p1, "Optimism")
    assert lp.n_solves > solves
    assert lp.problem._cache.param_prog is compiled  # re-solved, not re-compiled
    assert scalar._block_lp.cache_info().misses == misses


def test_plan_many_equals_plan():
    problems = [random_problem(s).problem for s in range(20, 31)]
    for s in STRATEGIES:
        many = plan_many(problems, s, batch=4)
        for p, m in zip(problems, many, strict=True):
            one = plan(p, s)
            assert m.cost == pytest.approx(one.cost, abs=m.gap_bound + one.gap_bound + 1e-7)
            assert_plan_feasible(p, m)


# ----------------------------------------------------------------------------- the protocol (37)-(39)
def test_realized_cost_protocol():
    gp = _gp([0.0, 1.0, 2.0], [1.0, 0.8, 0.2])
    p = ScalarProblem(0.0, (4.0, 5.0), gp, 3.0, g0=1.0)
    pl = plan(p, "Optimism")
    x1 = p.x0 + pl.u0 + p.g0
    assert not 4.0 <= x1 <= 5.0  # the Optimist plans two steps here
    for c in (-1.0, 0.0, 0.5, 3.0):  # a constant true g(x1) = c
        u1 = float(np.clip(0.0, 4.0 - x1 - c, 5.0 - x1 - c))  # smallest |u| with x1 + u + c in [4, 5]
        assert realized_cost(p, pl, lambda x, c=c: c) == pytest.approx(abs(pl.u0) + abs(u1))
    # a strategy name plans first
    assert realized_cost(p, "Optimism", lambda x: 0.0) == pytest.approx(realized_cost(p, pl, lambda x: 0.0))
    # reaching the goal at k = 1 costs |u0| only, whatever g(x1) is
    one = ScalarProblem(0.0, (0.5, 1.5), gp, 3.0, g0=1.0)
    assert realized_cost(one, "Pessimism", lambda x: 100.0) == pytest.approx(0.0, abs=1e-7)
    assert realized_u1(p, 4.5, 7.0) == 0.0
    assert realized_u1(p, 1.0, 0.5) == pytest.approx(2.5)
    assert realized_u1(p, 1.0, 6.0) == pytest.approx(-2.0)


def test_realized_cost_with_the_mean_equals_the_optimists_plan():
    # (40) with g(x1) = mu(x1): the Optimist's proposed u1 is exactly what it applies
    for seed in range(5):
        inst = random_problem(seed)
        pl = plan(inst.problem, "Optimism")
        got = realized_cost(inst.problem, pl, lambda x: float(inst.problem.gp.predict([x])[0][0]))
        assert got == pytest.approx(pl.cost, abs=1e-6)


# ----------------------------------------------------------------------------- random instances
def test_random_problem_reproducible_and_consistent():
    a, b = random_problem(5), random_problem(5)
    assert a.problem.goal == b.problem.goal and a.problem.g0 == b.problem.g0
    assert a.g_true(a.problem.x0) == a.problem.g0  # g0 is the exact observation
    d = min(abs(a.problem.goal_lo), abs(a.problem.goal_hi))
    assert 1.0 <= d <= 4.0 and 0.5 <= a.problem.goal_hi - a.problem.goal_lo <= 2.0
    assert a.problem.gp.n_observations == 4


def test_prior_draw_is_consistent_and_has_the_kernel_covariance():
    g = GPPriorDraw(1.0, 2.0, 0)
    v = g(np.array([0.0, 0.5]))
    assert g(0.5) == v[1] and g(np.array([0.0]))[0] == v[0]
    rng = np.random.default_rng(1)
    pts = np.array([0.0, 0.7, 2.0])
    samples = np.array([GPPriorDraw(1.0, 2.0, rng)(pts) for _ in range(3000)])
    K = 2.0 * np.exp(-0.5 * (pts[:, None] - pts[None, :]) ** 2)
    assert np.allclose(np.cov(samples.T), K, atol=0.2)
    # sequential queries give the same joint law as one joint query
    seq = np.array([[d(0.0), d(0.7), d(2.0)] for d in (GPPriorDraw(1.0, 2.0, rng) for _ in range(3000))])
    assert np.allclose(np.cov(seq.T), K, atol=0.2)


# ----------------------------------------------------------------------------- plotting
def test_plotting_scalar_figures():
    import matplotlib.pyplot as plt

    from verimpc import plotting

    inst = random_problem(2)
    plans = {s: plan(inst.problem, s) for s in STRATEGIES}
    fig, (a1, a2) = plt.subplots(1, 2)
    assert plotting.plot_scalar_instance(inst.problem, plans, ax=a1, g_true=inst.g_true, points=80) is a1
    assert len(a1.lines) >= 4 and a1.get_legend() is not None
    assert plotting.plot_cost_cdf({"Optimism": [1.0, 2.0, math.inf], "Pessimism": [1.5, 2.5]}, ax=a2) is a2
    ys = a2.lines[0].get_ydata()
    assert ys[-1] == pytest.approx(1.0)  # the CDF ends at 1 (the inf is dropped)
    plt.close(fig)


def test_plotting_package_is_lazy_and_guarded(monkeypatch):
    from verimpc import plotting

    assert {"plot_scalar_instance", "plot_cost_cdf"} <= set(plotting.available())
    assert "plot_cost_cdf" in dir(plotting) and "plot_cost_cdf" in plotting.__all__
    with pytest.raises(AttributeError):
        plotting.no_such_plot  # noqa: B018
    monkeypatch.setitem(plotting._index(), "plot_missing", "no_such_submodule")
    with pytest.raises(AttributeError, match="unavailable"):
        plotting.plot_missing  # noqa: B018
    code = (
        "import sys, verimpc.plotting; "
        "print('matplotlib.pyplot' in sys.modules, 'verimpc.plotting.scalar' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
