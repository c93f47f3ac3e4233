"""The scalar branch and bound of (31) against brute force, cell by cell.

The cost of (31) for a candidate ``x1`` has a closed form (the inner problem in
``u[1]`` is one-dimensional): with ``a = x0 + g0``, ``A = x_G_lo + beta_min sigma - mu``,
``B = x_G_hi - beta_min sigma - mu`` (``mu``, ``sigma`` of the GP at ``x1``, from
``GaussianProcess.predict``),

    ``J(x1) = |x1 - a| + dist(0, [A - x1, B - x1])``, feasible iff ``2 beta_min sigma <= |X_G|``,

and the one-step plan costs ``dist(a, X_G)``.  A dense grid of ``J`` is an upper bound of
the optimum (every grid point is feasible), so a *certified* lower bound -- a cell's,
or the plan's ``cost - gap_bound`` -- must lie below the grid minimum over the same
set.  A lower bound that is too high (a dropped curvature term, a wrong sign in a
Taylor model, a Lipschitz constant missing a factor) is caught where it prunes the
optimum.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from verimpc.gp.posterior import GaussianProcess
from verimpc.scalar import (
    ScalarProblem,
    _Search,
    beta_range,
    plan,
    plan_many,
    random_problem,
    realized_cost,
    realized_u1,
)

N_GRID = 40_001


def brute_cost(problem: ScalarProblem, strategy: str, x: np.ndarray) -> np.ndarray:
    """``J(x)`` of (31) for candidates ``x`` (inf where infeasible), from the closed form."""
    beta_min, _ = beta_range(problem, strategy)
    mu, sd = problem.gp.predict(x)
    a = problem.x0 + problem.g0
    lo_u = problem.goal_lo + beta_min * sd - mu - x
    hi_u = problem.goal_hi - beta_min * sd - mu - x
    u1 = np.clip(0.0, lo_u, hi_u)
    feasible = (lo_u <= hi_u + 1e-12) & (np.abs(u1) <= problem.u_max) & (np.abs(x - a) <= problem.u_max)
    return np.where(feasible, np.abs(x - a) + np.abs(u1), np.inf)


def brute_optimum(problem: ScalarProblem, strategy: str) -> float:
    a = problem.x0 + problem.g0
    one = max(0.0, problem.goal_lo - a, a - problem.goal_hi)
    one = one if one <= problem.u_max else math.inf
    R = min(one, problem.u_max) if math.isfinite(one) else min(10.0, problem.u_max)
    x = np.linspace(a - R - 0.5, a + R + 0.5, N_GRID)
    return min(one, float(brute_cost(problem, strategy, x).min()))


def _instances(k, seed=7, **kw):
    rng = np.random.default_rng(seed)
    return [random_problem(rng, **kw).problem for _ in range(k)]


@pytest.mark.parametrize("strategy", ["Pessimism", "Optimism"])
@pytest.mark.parametrize("max_passes", [1, 2, 12])
def test_plan_cost_and_certified_gap_bracket_the_brute_force_optimum(strategy, max_passes):
    problems = _instances(10)
    plans = plan_many(problems, strategy, max_passes=max_passes, grid=7 if max_passes < 12 else 31)
    for p, pl in zip(problems, plans, strict=True):
        opt = brute_optimum(p, strategy)
        assert pl.feasible
        # the lower bound is certified: cost - gap <= optimum <= grid minimum
        assert pl.cost - pl.gap_bound <= opt + 1e-9, (pl.cost, pl.gap_bound, opt)
        # the inputs are feasible, so the cost cannot beat the optimum (grid spacing slack)
        assert pl.cost >= opt - 1e-3
        if pl.status == "optimal":
            assert pl.gap_bound <= 1e-3 and pl.cost <= opt + 1e-3 + 1e-9
        if max_passes == 12:
            # the documented search effort: the gap closes in a few passes (at most ~7)
            assert pl.status == "optimal" and pl.n_solves <= 8 and pl.n_candidates >= 31
            assert 0.0 <= pl.wall_time < 60.0


@pytest.mark.parametrize("strategy", ["Pessimism", "Optimism"])
def test_returned_plans_satisfy_31_with_the_largest_multipliers(strategy):
    for p in _instances(8, seed=3):
        pl = plan(p, strategy)
        beta_min, beta_max = beta_range(p, strategy)
        x1 = p.x0 + pl.u0 + p.g0
        assert pl.x1 == pytest.approx(x1, abs=1e-12) and pl.cost == pytest.approx(abs(pl.u0) + abs(pl.u1))
        mu, sd = (float(v[0]) for v in p.gp.predict([x1]))
        assert pl.mu1 == pytest.approx(mu, abs=1e-12) and pl.sigma1 == pytest.approx(sd, abs=1e-12)
        tol = 1e-7
        if pl.reaches_at == 1:
            assert p.goal_lo - tol <= x1 <= p.goal_hi + tol and pl.u1 == 0.0
            assert pl.beta_lo == pl.beta_hi == beta_max
            continue
        assert pl.reaches_at == 2
        centre = x1 + pl.u1 + mu
        assert beta_min - 1e-12 <= pl.beta_lo <= beta_max + 1e-12 and beta_min - 1e-12 <= pl.beta_hi <= beta_max + 1e-12
        assert pl.x2_lo == pytest.approx(centre - pl.beta_lo * sd, abs=1e-9)
        assert pl.x2_hi == pytest.approx(centre + pl.beta_hi * sd, abs=1e-9)
        assert p.goal_lo - tol <= pl.x2_lo and pl.x2_hi <= p.goal_hi + tol
        # the largest multipliers: each is beta_max or its end of the interval touches the goal
        assert pl.beta_lo == pytest.approx(beta_max) or pl.x2_lo == pytest.approx(p.goal_lo, abs=1e-7)
        assert pl.beta_hi == pytest.approx(beta_max) or pl.x2_hi == pytest.approx(p.goal_hi, abs=1e-7)


@pytest.mark.parametrize("strategy", ["Pessimism", "Optimism"])
def test_every_cell_lower_bound_is_below_the_brute_force_cell_minimum(strategy):
    """Drive the branch and bound with exact inner solutions (closed form, no LP) and check
    every cell's certified lower bound against the sampled minimum of J on the cell, and
    every cell declared infeasible (LB = inf) against samples."""
    for p in _instances(6, seed=19):
        s = _Search(p, strategy, 11, 1e-6)
        beta_min, _ = beta_range(p, strategy)
        checked = 0
        for _ in range(4):
            c = s.pending
            mu, sd = p.gp.predict(c)
            lo_u = p.goal_lo + beta_min * sd - mu - c
            hi_u = p.goal_hi - beta_min * sd - mu - c
            u1 = np.clip(0.0, lo_u, hi_u)
            slack = np.where(lo_u <= hi_u, 0.0, 1.0)
            if s.pending_one_step:  # the one-step block: x1 := a, u1 plays u[0]
                a = s.a
                u1 = np.append(u1, np.clip(0.0, p.goal_lo - a, p.goal_hi - a))
                slack = np.append(slack, 0.0)
            before = s.cells["c"].size
            s.ingest(u1, slack)
            cells = {k: v[before:] for k, v in s.cells.items()}
            for ci, ri, lb in zip(cells["c"], cells["r"], cells["LB"], strict=True):
                xs = np.linspace(ci - ri, ci + ri, 401)
                J = brute_cost(p, strategy, xs)
                if np.isinf(lb):
                    assert np.all(np.isinf(J)), f"cell {ci}±{ri} declared infeasible but has J = {J.min()}"
                else:
                    assert lb <= J.min() + 1e-9, f"cell {ci}±{ri}: lower bound {lb} > min J {J.min()}"
                checked += 1
            if not s.next_pass():
                break
        assert checked >= 11


def test_infeasible_instances_with_an_input_bound():
    gp = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0], [0.0])
    far = ScalarProblem(0.0, (5.0, 6.0), gp, 3.0, u_max=1.0)  # two moves of at most 1 reach 2 < 5
    for strategy in ("Pessimism", "Optimism"):
        pl = plan(far, strategy)
        assert pl.status == "infeasible" and not pl.feasible and pl.cost == math.inf
        # infeasibility is certified (every cell pruned): gap 0 and the message says so
        assert pl.gap_bound == 0.0 and pl.message == "no input pair reaches X_G"
        assert realized_cost(far, pl, lambda x: 0.0) == math.inf
    near = ScalarProblem(0.0, (1.5, 1.8), gp, 3.0, u_max=1.0)  # one move too short, two can do it
    pl = plan(near, "Optimism")
    assert pl.feasible and pl.reaches_at == 2 and abs(pl.u0) <= 1.0 + 1e-9 and abs(pl.u1) <= 1.0 + 1e-9
    assert pl.cost == pytest.approx(brute_optimum(near, "Optimism"), abs=2e-3)


def test_realized_u1_and_cost_closed_forms():
    gp = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0], [0.5])
    p = ScalarProblem(0.0, (2.0, 3.0), gp, 2.0, g0=0.5)
    assert realized_u1(p, 2.5, 10.0) == 0.0  # already in the goal
    assert realized_u1(p, 1.0, 0.25) == pytest.approx(0.75)  # 1 + 0.25 + u = 2
    assert realized_u1(p, 1.0, 2.5) == pytest.approx(-0.5)  # 1 + 2.5 + u = 3
    assert realized_u1(p, 1.0, 1.5) == 0.0  # lands inside without input
    # one-step plan: x1 = 0 + u0 + 0.5 in the goal, nothing more to pay
    pl = plan(p, "Pessimism")
    assert pl.reaches_at == 1 and pl.u0 == pytest.approx(1.5, abs=1e-6)
    assert realized_cost(p, pl, lambda x: 100.0) == pytest.approx(1.5, abs=1e-6)
    two = plan(p, "Optimism")
    x1 = p.x0 + two.u0 + p.g0
    if two.reaches_at == 2:
        g1 = -0.3
        assert realized_cost(p, two, lambda x: g1) == pytest.approx(abs(two.u0) + abs(realized_u1(p, x1, g1)))


def test_prior_draws_have_the_se_kernel_covariance():
    """Across seeds, (g(0), g(0.7)) of GPPriorDraw(l = 0.5, sf = 2) has covariance
    sf [[1, rho], [rho, 1]], rho = exp(-0.7^2 / (2 0.5^2)) (a chi-square-sized tolerance);
    repeated and already drawn points return the stored values."""
    from verimpc.scalar import GPPriorDraw

    vals = np.array([GPPriorDraw(0.5, 2.0, s)([0.0, 0.7]) for s in range(3000)])
    rho = math.exp(-(0.7**2) / (2 * 0.5**2))
    np.testing.assert_allclose(np.cov(vals.T), 2.0 * np.array([[1, rho], [rho, 1]]), atol=0.15)
    np.testing.assert_allclose(vals.mean(axis=0), 0.0, atol=0.1)
    g = GPPriorDraw(1.0, 1.0, 5)
    first = g([0.3, 1.2, 0.3])
    assert first[0] == first[2] and g(1.2) == first[1]
    again = GPPriorDraw(1.0, 1.0, 5)([0.3, 1.2, 0.3])
    np.testing.assert_array_equal(first, again)  # same seed, same path
    # conditioning: a point next to a drawn one gets (almost) the same value
    assert abs(float(g(0.3 + 1e-4)) - first[0]) < 1e-2


def test_random_problem_layout():
    rng = np.random.default_rng(2)
    for _ in range(20):
        inst = random_problem(rng, n_obs=4, goal_distance=(1.0, 2.0), goal_width=(0.5, 0.7), x0=0.5)
        p = inst.problem
        assert p.x0 == 0.5 and p.gp.n_observations == 5 and p.gp.X[0, 0] == 0.5
        assert p.g0 == pytest.approx(float(inst.g_true(0.5)))
        width = p.goal_hi - p.goal_lo
        assert 0.5 <= width <= 0.7
        near = p.goal_lo if p.goal_lo > p.x0 else p.goal_hi
        assert 1.0 <= abs(near - p.x0) <= 2.0 and not (p.goal_lo <= p.x0 <= p.goal_hi)
    sides = {random_problem(np.random.default_rng(s)).problem.goal_lo > 0 for s in range(12)}
    assert sides == {True, False}
    with pytest.raises(ValueError, match="n_obs"):
        random_problem(rng, n_obs=-1)
