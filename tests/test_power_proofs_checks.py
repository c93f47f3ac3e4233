"""Each proofs_checks check fails on a SLIGHTLY wrong implementation, and the pass
criteria are pinned (which end of a confidence interval, which tolerance).

The broken implementations differ from the real ones by one small thing: a strict
instead of a non-strict inequality, a small negative cross-coupling in a decomposition,
a disturbance box shrunk by 20 %, a confidence multiplier 10 % too small or too large, a
predicted state off by 1e-3.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from proofs_checks.monotonicity import check_decomposition, check_embedding_monotone
from proofs_checks.order import check_order
from proofs_checks.result import clopper_pearson, mean_ci
from proofs_checks.soundness import check_gp_soundness, check_tube_soundness
from proofs_checks.theorem2 import check_theorem2, check_theorem2_steps
from verimpc import Box, embedding_tube, se_leq
from verimpc.gp.posterior import GaussianProcess
from verimpc.models import boat
from verimpc.scalar import ScalarPlan, ScalarProblem, plan_many


# ============================================================================ statistics helpers
def test_mean_ci_and_clopper_pearson_closed_forms():
    d = np.array([1.0, 2.0, 4.0, 7.0])
    mean, se, (lo, hi) = mean_ci(d, 0.99)
    s = np.std(d, ddof=1) / 2.0
    q = stats.t.ppf(0.995, df=3)
    assert mean == pytest.approx(3.5) and se == pytest.approx(s)
    assert (lo, hi) == pytest.approx((3.5 - q * s, 3.5 + q * s))
    lo, hi = clopper_pearson(3, 10, 0.95)
    assert lo == pytest.approx(stats.beta.ppf(0.025, 3, 8)) and hi == pytest.approx(stats.beta.ppf(0.975, 4, 7))
    assert clopper_pearson(0, 10, 0.95)[0] == 0.0 and clopper_pearson(10, 10, 0.95)[1] == 1.0


# ============================================================================ Theorem 2 (44)
_GP = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0], [0.0])
_PROBLEM = ScalarProblem(0.0, (1.0, 2.0), _GP, 3.0, g0=0.0)


def _scripted(differences: np.ndarray):
    """sampler/planner/realize that make the paired differences J_O - J_P exactly ``differences``."""
    counter = iter(range(len(differences)))

    def sampler(rng):
        return _PROBLEM, next(counter)

    def planner(problems, strategy):
        return [
            ScalarPlan(
                strategy=strategy, status="optimal", u0=1.0, u1=0.0, cost=1.0, reaches_at=1, x1=1.0, gap_bound=0.0
            )
            for _ in problems
        ]

    def realize(problem, plan, i):
        return 5.0 + (differences[i] if plan.strategy == "Optimism" else 0.0)

    return dict(sampler=sampler, planner=planner, realize=realize)


def _standardised(n, seed=0):
    z = np.random.default_rng(seed).normal(size=n)
    return (z - z.mean()) / z.std(ddof=1)


@pytest.mark.parametrize(("shift", "passes"), [(-0.5, True), (-0.2, False), (0.2, False)])
def test_theorem2_passes_iff_the_upper_end_of_the_99_percent_interval_is_below_zero(shift, passes):
    """D = shift + z with mean(z) = 0, sd(z) = 1, N = 50: the 99 % t-interval is
    shift -/+ 0.379.  With shift = -0.2 the mean is negative and the LOWER end is below 0, but
    the upper end is not: the check must fail (criterion: upper end <= 0)."""
    N = 50
    D = shift + _standardised(N)
    r = check_theorem2(n=N, **_scripted(D))
    half = stats.t.ppf(0.995, N - 1) / math.sqrt(N)
    assert r.statistic == pytest.approx(shift, abs=1e-12)
    assert r.ci == pytest.approx((shift - half, shift + half), abs=1e-12)
    assert r.success is passes
    assert r.details["fraction_J_O_lt_J_P"] == pytest.approx(np.mean(D < -1e-9))


def test_theorem2_fails_on_a_non_finite_cost():
    D = -1.0 + _standardised(30)
    D[7] = math.inf
    r = check_theorem2(n=30, **_scripted(D))
    assert not r.success and r.details["non_finite_costs"] == 1


def _scaled_beta(factor, strategies=("Optimism",)):
    """A planner whose given strategies plan with beta_max scaled by ``factor`` (slightly wrong)."""

    def planner(problems, strategy):
        if strategy not in strategies:
            return plan_many(problems, strategy)
        scaled = [dataclasses.replace(p, beta_max=factor * p.beta_max) for p in problems]
        base = "Pessimism" if strategy == "Optimism" else strategy
        return [dataclasses.replace(pl, strategy=strategy) for pl in plan_many(scaled, base)]

    return planner


def test_theorem2_fails_for_an_optimist_only_ten_percent_more_cautious_than_the_pessimist():
    r = check_theorem2(n=200, seed=6, planner=_scaled_beta(1.1))
    assert not r.success and r.statistic > 0


def test_theorem2_steps_catch_a_pessimist_with_a_slightly_wrong_multiplier():
    """(35) pins u_P^0[1] = x_G - (x + mu - sigma beta_MAX): a Pessimist planning with
    0.9 beta_MAX violates it wherever the premise (34) holds."""
    r = check_theorem2_steps(n=120, seed=7, planner=_scaled_beta(0.9, strategies=("Pessimism",)))
    (k35,) = [k for k in r.details["steps"] if k.startswith("(35)")]
    assert r.details["steps"][k35]["instances_with_premise"] > 0
    assert r.details["steps"][k35]["violations"] == r.details["steps"][k35]["instances_with_premise"]


def test_theorem2_steps_catch_a_predicted_state_off_by_a_millimetre():
    def shifted(problems, strategy):
        return [dataclasses.replace(pl, x1=pl.x1 + 1e-3) for pl in plan_many(problems, strategy)]

    r = check_theorem2_steps(n=60, seed=7, planner=shifted)
    (k38,) = [k for k in r.details["steps"] if k.startswith("(38)")]
    assert r.details["steps"][k38]["violations"] == r.details["steps"][k38]["instances_with_premise"] > 0


# ============================================================================ order (1)
def test_order_check_fails_for_a_strict_inequality_in_one_half():
    """``<`` instead of ``<=`` for the upper corners only: wrong exactly on shared faces."""

    def strict_upper(a, b):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = a.shape[-1] // 2
        return bool(np.all(a[:n] <= b[:n]) and np.all(b[n:] < a[n:]))

    r = check_order(n=600, se_leq=strict_upper)
    assert not r.success and r.details["se_leq_disagreements"] > 0
    assert check_order(n=600, se_leq=se_leq).success


# ============================================================================ Sec. 5.1 and (8)
def _cross_coupled(system, eps=0.01, i=0, j=1):
    """delta_i gets ``- eps (x_j - xh_j)``: still (1), but decreasing in x_j where the true
    coupling is weaker than eps (a small sign error in one off-diagonal term)."""

    def delta(x, u, w, xh, wh):
        d = np.array(system.delta(x, u, w, xh, wh), dtype=float)
        d[..., i] = d[..., i] - eps * (np.asarray(x)[..., j] - np.asarray(xh)[..., j])
        return d

    return dataclasses.replace(system, delta=delta, embedding=None)


def _offset(system, eps=1e-4, i=2):
    """delta_i shifted by a constant 1e-4: monotone, but (1) fails by 1e-4."""

    def delta(x, u, w, xh, wh):
        d = np.array(system.delta(x, u, w, xh, wh), dtype=float)
        d[..., i] = d[..., i] + eps
        return d

    return dataclasses.replace(system, delta=delta, embedding=None)


def test_decomposition_check_fails_for_slightly_wrong_deltas():
    r = check_decomposition(system=_cross_coupled(boat()), n=3000, seed=2)
    assert not r.success and r.details["conditions"]["(2) d delta_i / d x_j >= 0 (j != i)"]["violations"] > 0
    r = check_decomposition(system=_offset(boat()), n=3000, seed=2)
    assert not r.success and r.details["conditions"]["(1) delta(x,u,w,x,w) = f(x,u,w)"]["violations"] > 0


def test_embedding_monotone_check_fails_for_a_small_negative_cross_coupling():
    assert not check_embedding_monotone(system=_cross_coupled(boat(), eps=0.05), n=12, seed=3).success


# ============================================================================ (9)
def _shrunk_disturbance_tube(system, box0, inputs, h, w_bounds):
    """The tube with the disturbance box shrunk by 20 % around its centre."""
    c, r = w_bounds.center, 0.4 * w_bounds.width
    return embedding_tube(system, box0, inputs, h, Box(c - r, c + r))


def test_tube_soundness_check_fails_for_a_disturbance_box_shrunk_by_20_percent():
    r = check_tube_soundness(system="boat", n=3, trajectories=6, seed=4, tube_fn=_shrunk_disturbance_tube)
    assert not r.success and 0 < r.statistic


# ============================================================================ (22)
def test_gp_soundness_check_fails_for_a_multiplier_too_small():
    """The bounds with 0.3 sqrt(beta_t) (they fail in about 40 % of the draws: 30
    draws make the Clopper-Pearson lower bound exceed eta), and beta_t ** 0.25 in place of
    sqrt(beta_t) (a wrong root)."""
    from verimpc.gp import beta_t, interval_bounds

    smaller = lambda gp, lo, hi, beta, **kw: interval_bounds(gp, lo, hi, 0.3 * beta, **kw)  # noqa: E731
    r = check_gp_soundness(n=30, seed=5, boxes=6, t_max=3, bounds=smaller)
    assert not r.success and r.ci[0] > 0.05
    r = check_gp_soundness(n=12, seed=5, boxes=6, t_max=3, beta_fn=lambda *a: beta_t(*a) ** 0.25)
    assert not r.success


def test_multirotor_checks_fail_for_the_same_slight_errors():
    from verimpc.models import planar_multirotor

    quad = planar_multirotor()
    r = check_decomposition(system=_cross_coupled(quad), n=3000, seed=2)
    assert not r.success and sum(c["violations"] for c in r.details["conditions"].values()) > 0
    r = check_tube_soundness(system="multirotor", n=3, trajectories=6, seed=4, tube_fn=_shrunk_disturbance_tube)
    assert not r.success


def test_expected_u1_with_zero_sigma_is_the_deterministic_move():
    """sd = 0: E[u] = clip(0, lo - m, hi - m) exactly (and no overflow warning)."""
    from proofs_checks.theorem2 import expected_u1

    e, ea = expected_u1([1.0, 1.0], [2.0, 2.0], [0.0, 3.0], [0.5, 0.5], [0.0, 0.0])
    np.testing.assert_allclose(e, [0.5, -1.5])
    np.testing.assert_allclose(ea, [0.5, 1.5])
