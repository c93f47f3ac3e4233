"""The scalar problem's small closed forms (gaps found by ``make mutate``'s survivors of
the ``scalar`` group): the goal distance, the drift point, beta ranges of the strategies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from verimpc.gp import GaussianProcess
from verimpc.scalar import ScalarProblem, beta_range

GP = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0, 1.0], [0.3, -0.2])


@pytest.mark.parametrize(
    ("x0", "g0", "goal", "cost"),
    [
        (0.0, 0.5, (1.0, 2.0), 0.5),
        (3.0, 0.5, (1.0, 2.0), 1.5),
        (1.0, 0.25, (1.0, 2.0), 0.0),
        (0.0, -0.5, (-0.5, -0.5), 0.0),
    ],
)
def test_one_step_cost_is_the_distance_of_the_drift_point_to_the_goal(x0, g0, goal, cost):
    prob = ScalarProblem(x0, goal, GP, 2.0, g0=g0)
    assert prob.drift_point == x0 + g0
    assert prob.one_step_cost() == pytest.approx(cost, abs=1e-15)
    assert (prob.goal_lo, prob.goal_hi) == goal


def test_default_g0_is_the_posterior_mean_at_x0_and_beta_ranges():
    prob = ScalarProblem(0.4, (1.0, 2.0), GP, 2.5)
    assert prob.g0 == pytest.approx(float(GP.predict([0.4])[0][0]), abs=1e-15)
    assert prob.u_max == math.inf
    assert beta_range(prob, "Pessimism") == (2.5, 2.5)
    assert beta_range(prob, "Optimism") == (0.0, 2.5)
    with pytest.raises(ValueError, match="strategy"):
        beta_range(prob, "cautious")


@pytest.mark.parametrize("strategy", ["Pessimism", "Optimism"])
def test_a_freshly_built_block_lp_gives_the_cached_plan(strategy):
    """The block LPs are cached per size; a plan from freshly built LPs equals the plan from
    the cached ones (the cache must not change results; it also makes a mutated LP
    constructor visible when the cache was filled before)."""
    from verimpc.scalar import _block_lp, plan

    prob = ScalarProblem(0.0, (1.0, 2.0), GP, 2.0)
    cached = plan(prob, strategy)
    _block_lp.cache_clear()
    fresh = plan(prob, strategy)
    assert fresh.status == cached.status and fresh.feasible and cached.feasible
    assert fresh.cost == pytest.approx(cached.cost, abs=1e-9)
    assert fresh.u0 == pytest.approx(cached.u0, abs=1e-6)


def test_realized_u1_and_cost_at_the_goal_boundary():
    """eq. (37): 0 on the closed goal [lo, hi]; eq. (39): a first step landing within the
    documented tolerance 1e-7 (1 + |lo| + |hi|) of the goal stops there."""
    from verimpc.scalar import ScalarPlan, realized_cost, realized_u1

    prob = ScalarProblem(0.0, (1.0, 2.0), GP, 2.0, g0=0.5)
    assert realized_u1(prob, 1.0, 0.3) == 0.0 and realized_u1(prob, 2.0, -0.3) == 0.0
    assert realized_u1(prob, 0.5, 0.2) == pytest.approx(0.3, abs=1e-15)
    tol = 1e-7 * (1.0 + 1.0 + 2.0)
    for x1 in (1.0 - 0.9 * tol, 2.0 + 0.9 * tol, 1.0, 2.0):
        pl = ScalarPlan(strategy="Pessimism", status="optimal", u0=x1 - 0.5)
        assert realized_cost(prob, pl, lambda x: 10.0) == pytest.approx(abs(x1 - 0.5), abs=1e-15)
    pl = ScalarPlan(strategy="Pessimism", status="optimal", u0=1.0 - 1.1 * tol - 0.5)  # just outside: one more step
    assert realized_cost(prob, pl, lambda x: np.array([0.0])) == pytest.approx(abs(pl.u0) + 1.1 * tol, rel=1e-6)
    capped = ScalarProblem(0.0, (1.0, 2.0), GP, 2.0, g0=0.5, u_max=0.25)
    pl = ScalarPlan(strategy="Pessimism", status="optimal", u0=0.0)  # x1 = 0.5: the exact u1 = 0.25 = u_max is allowed
    assert realized_cost(capped, pl, lambda x: 0.25) == pytest.approx(0.25, abs=1e-15)


def test_an_optimal_plan_has_no_message_and_random_problem_defaults():
    from verimpc.scalar import plan, random_problem

    pl = plan(ScalarProblem(0.0, (1.0, 2.0), GP, 2.0), "Pessimism")
    assert pl.status == "optimal" and pl.message == ""
    inst = random_problem(np.random.default_rng(0))
    gp = inst.problem.gp
    assert (float(gp.lengthscale[0]), gp.signal_variance, gp.noise_variance) == (1.0, 1.0, 1e-4)
