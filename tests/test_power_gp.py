"""GP bound ingredients pinned by closed forms: the smoothed min/max reductions stay on
their safe side, the smoothness constants are valid in BOTH branches of their minima
(and tight where a closed form exists), (17) and the chance constraint of (27).

* One observation: ``mu(x) = c exp(-u^2/2)``, ``u = (x - x1)/l``, ``c = sf alpha``, so
  ``sup|mu| = |c|``, ``sup|mu''| = |c|/l^2`` and ``sup|mu'| l = e^{-1/2}|c|`` exactly: the
  ``sum|alpha|`` branch of every constant is the smaller one and must be attained.
* Dense noise-free observations of ``h = d^2 k(., x*) / dx*^2``: the posterior mean is
  ``~h``, for which the Cauchy-Schwarz bound ``|mu''(x*)| <= |mu|_H sqrt(3 sf) / l^2`` is
  attained, and ``sum|alpha|`` is huge: the RKHS branch is the smaller one, and a wrong
  factor in it (``sqrt(sf)`` for ``sqrt(3 sf)``) makes the "bound" smaller than the
  sampled ``|mu''|``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from verimpc.gp import GaussianProcess, beta_t, coverage_probability, smoothness_constants, symmetric_beta, tau_t
from verimpc.gp.cells import Ops
from verimpc.testing import gp_posteriors


# ============================================================================ smoothed reductions
def _np_and_ca(ops_np, ops_ca, name, *arrays):
    out_np = np.asarray(getattr(ops_np, name)(*arrays), dtype=float)
    syms = [ca.SX.sym(f"v{i}", np.size(a)) for i, a in enumerate(arrays)]
    fn = ca.Function("f", syms, [getattr(ops_ca, name)(*syms)])
    out_ca = np.asarray(fn(*[np.asarray(a, dtype=float) for a in arrays]), dtype=float).reshape(out_np.shape)
    return out_np, out_ca


@pytest.mark.parametrize("tau", [None, 0.05, 1.0])
def test_smoothed_pairwise_min_max_stay_on_their_safe_side(tau):
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=200) * 3, rng.normal(size=200) * 3
    b[:20] = a[:20]  # ties
    ops_np, ops_ca = Ops(False, tau), Ops(True, tau)
    slack = 0.0 if tau is None else tau * math.log(2.0)
    for name, ref, side in (
        ("max2_up", np.maximum(a, b), +1),
        ("min2_down", np.minimum(a, b), -1),
        ("max2_down", np.maximum(a, b), -1),
        ("min2_up", np.minimum(a, b), +1),
    ):
        for got in _np_and_ca(ops_np, ops_ca, name, a, b):
            gap = side * (got - ref)  # >= 0 on the safe side, at most tau log 2 away
            assert np.all(gap >= -1e-12), f"{name} crosses the exact value"
            assert np.all(gap <= slack + 1e-12), f"{name} is looser than tau log 2"
            if tau is not None:  # with ties the LSE error is exactly tau log 2 (or 0 for the shifted ones)
                assert np.allclose(gap[:20], slack if name in ("max2_up", "min2_down") else 0.0, atol=1e-12)


@pytest.mark.parametrize("tau", [None, 0.05, 1.0])
def test_smoothed_vector_and_cell_reductions_are_conservative(tau):
    rng = np.random.default_rng(1)
    v = rng.normal(size=12) * 2
    ops_np, ops_ca = Ops(False, tau), Ops(True, tau)
    for got in _np_and_ca(ops_np, ops_ca, "max_up", v):
        assert v.max() - 1e-12 <= float(got) <= v.max() + (0 if tau is None else tau * math.log(v.size)) + 1e-12
    for got in _np_and_ca(ops_np, ops_ca, "min_down", v):
        assert v.min() - (0 if tau is None else tau * math.log(v.size)) - 1e-12 <= float(got) <= v.min() + 1e-12
    shape = (3, 4)  # a 3 x 4 node grid has 2 x 3 cells of 4 corners (C order)
    grid = v.reshape(shape)
    corners_max = np.array(
        [max(grid[i, j], grid[i + 1, j], grid[i, j + 1], grid[i + 1, j + 1]) for i in range(2) for j in range(3)]
    )
    corners_min = np.array(
        [min(grid[i, j], grid[i + 1, j], grid[i, j + 1], grid[i + 1, j + 1]) for i in range(2) for j in range(3)]
    )
    up = np.asarray(ops_np.cell_max_up(v, shape))
    down = np.asarray(ops_np.cell_min_down(v, shape))
    bound = 0.0 if tau is None else 2 * tau * math.log(2.0)  # two pairwise reductions per cell
    assert np.all(up >= corners_max - 1e-12) and np.all(up <= corners_max + bound + 1e-12)
    assert np.all(down <= corners_min + 1e-12) and np.all(down >= corners_min - bound - 1e-12)
    if tau is None:
        np.testing.assert_array_equal(up, corners_max)


def test_smoothing_parameter_is_validated():
    for bad in (0.0, -1.0, math.nan, math.inf, "x"):
        with pytest.raises(ValueError, match="smooth"):
            Ops(False, bad)


# ============================================================================ smoothness constants
def _mu_derivatives(gp, x, h=1e-3):
    m = lambda z: gp.predict(z[:, None])[0]  # noqa: E731
    mu = m(x)
    d1 = (m(x + h) - m(x - h)) / (2 * h)
    d2 = (m(x + h) - 2 * mu + m(x - h)) / (h * h)
    return mu, d1, d2


@pytest.mark.parametrize(("sf", "ell", "y"), [(2.0, 0.7, 1.3), (0.5, 1.5, -0.8)])
def test_single_observation_constants_are_attained(sf, ell, y):
    gp = GaussianProcess(ell, sf, 1e-6).fit([[0.4]], [y])
    c = smoothness_constants(gp)
    amp = sf * abs(y) / (sf + 1e-6)  # |c| = sf |alpha|
    assert c.sup_mu == pytest.approx(amp, rel=1e-9)
    assert c.M[0] == pytest.approx(amp / ell**2, rel=1e-9)
    assert c.lip_mu == pytest.approx(math.exp(-0.5) * amp, rel=1e-9)
    assert c.lip_sigma == pytest.approx(math.sqrt(sf)) and c.sup_sigma == pytest.approx(math.sqrt(sf))
    assert c.Mvar[0] == pytest.approx(2 * (1 + math.sqrt(3)) * sf / ell**2)
    x = np.linspace(-6, 6, 24001)
    mu, d1, d2 = _mu_derivatives(gp, x)
    assert np.abs(mu).max() == pytest.approx(c.sup_mu, rel=1e-6)
    assert np.abs(d2).max() == pytest.approx(c.M[0], rel=1e-4)
    assert np.abs(d1).max() * ell == pytest.approx(c.lip_mu, rel=1e-4)


def test_rkhs_branch_is_valid_and_nearly_attained():
    sf, ell, xs = 1.5, 1.0, 0.3
    X = np.linspace(-6, 6, 61)
    u = (X - xs) / ell
    h = sf * np.exp(-0.5 * u * u) * (u * u - 1) / ell**2  # d^2 k(x, x*) / dx*^2 at the data
    gp = GaussianProcess(ell, sf, 1e-10).fit(X[:, None], h)
    c = smoothness_constants(gp)
    rkhs_branch = gp.rkhs_norm * math.sqrt(3 * sf) / ell**2
    assert rkhs_branch < sf * c.abs_alpha_sum / ell**2  # the RKHS term is the smaller one
    assert c.M[0] == pytest.approx(rkhs_branch, rel=1e-9)
    x = np.linspace(-3, 3, 6001)
    mu, d1, d2 = _mu_derivatives(gp, x, h=1e-3)
    assert np.abs(d2).max() <= c.M[0] * (1 + 1e-6)
    assert np.abs(d2).max() >= 0.95 * c.M[0]  # Cauchy-Schwarz is (nearly) attained at x*
    assert np.abs(mu).max() <= c.sup_mu and np.abs(d1).max() * ell <= c.lip_mu


@given(gp_posteriors(d=1))
@settings(max_examples=25)
def test_smoothness_constants_bound_sampled_derivatives(gp):
    c = smoothness_constants(gp)
    ell = float(gp.lengthscale[0])
    x = np.linspace(-8, 8, 4001)
    mu, d1, d2 = _mu_derivatives(gp, x, h=1e-3)
    tol = 1e-6 * (1 + c.sup_mu)
    assert np.abs(mu).max() <= c.sup_mu + tol
    assert np.abs(d1).max() * ell <= c.lip_mu * (1 + 1e-5) + tol
    assert np.abs(d2).max() <= c.M[0] * (1 + 1e-4) + tol
    _, sd = gp.predict(x[:, None])
    assert np.all(np.abs(np.diff(sd)) <= c.lip_sigma * np.diff(x) / ell + 1e-9)
    assert sd.max() <= c.sup_sigma + 1e-12


# ============================================================================ (17) and (27)
def test_beta_t_and_tau_t_are_eq_17_computed_independently():
    for t, eta, n, p, a, b, r in [(1, 0.05, 1, 1, 1.0, 2.0, 14.0), (7, 0.1, 4, 2, 0.5, 3.0, 5.0)]:
        inner = math.log(2 * p * n * a / eta)
        expected_tau = n * t * t * b * r * math.sqrt(inner)
        first = 2 * math.log(p * t * t * math.pi**2 / (3 * eta))
        expected = first + 2 * n * math.log(t * t * n * b * r * math.sqrt(inner))
        assert tau_t(t, eta, n, p, a, b, r) == pytest.approx(expected_tau, rel=1e-12)
        assert beta_t(t, eta, n, p, a, b, r) == pytest.approx(expected, rel=1e-12)
    # beta_t grows with t and 1/eta
    assert beta_t(3, 0.05, 1, 1, 1.0, 2.0, 14.0) > beta_t(2, 0.05, 1, 1, 1.0, 2.0, 14.0)
    assert beta_t(2, 0.01, 1, 1, 1.0, 2.0, 14.0) > beta_t(2, 0.05, 1, 1, 1.0, 2.0, 14.0)


@given(st.floats(0.0, 4.0), st.floats(0.0, 4.0))
def test_coverage_probability_is_the_gaussian_interval_probability(b_lo, b_hi):
    expected = stats.norm.cdf(b_hi) - stats.norm.cdf(-b_lo)
    assert coverage_probability(b_lo, b_hi) == pytest.approx(expected, abs=1e-14)
    lo, hi = ca.SX.sym("lo"), ca.SX.sym("hi")
    fn = ca.Function("p", [lo, hi], [coverage_probability(lo, hi)])
    assert float(fn(b_lo, b_hi)) == pytest.approx(expected, abs=1e-14)
    # asymmetric: swapping the multipliers keeps the probability (the normal is symmetric)
    assert coverage_probability(b_hi, b_lo) == pytest.approx(expected, abs=1e-14)


def test_symmetric_beta_inverts_the_two_sided_probability():
    for beta in (0.0, 0.5, 1.0, 3.0):
        prob = stats.norm.cdf(beta) - stats.norm.cdf(-beta)
        assert symmetric_beta(prob) == pytest.approx(beta, abs=1e-9)
    np.testing.assert_allclose(symmetric_beta(np.array([0.5, 0.9])), stats.norm.ppf([0.75, 0.95]), atol=1e-12)
    for bad in (-0.1, 1.0, math.nan):
        with pytest.raises(ValueError, match="prob"):
            symmetric_beta(bad)


def test_coverage_probability_of_negative_multipliers():
    """(27) is the Gaussian probability of [mu - beta_lo sigma, mu + beta_hi sigma]: with one
    negative multiplier the interval does not contain the mean but is still an interval
    (exact probability, >= 0); an empty interval (beta_lo + beta_hi < 0) is refused."""
    assert coverage_probability(-1.0, 2.0) == pytest.approx(stats.norm.cdf(2.0) - stats.norm.cdf(1.0), abs=1e-14)
    assert coverage_probability(0.5, -0.5) == pytest.approx(0.0, abs=1e-15)  # a point interval
    np.testing.assert_allclose(
        coverage_probability(np.array([-0.2, 1.0]), np.array([0.3, 1.0])),
        [stats.norm.cdf(0.3) - stats.norm.cdf(0.2), stats.norm.cdf(1.0) - stats.norm.cdf(-1.0)],
        atol=1e-14,
    )
    for lo, hi in ((-1.0, 0.5), (0.0, -0.1), (np.array([1.0, -2.0]), np.array([1.0, 1.0]))):
        with pytest.raises(ValueError, match="beta_lo \\+ beta_hi must be >= 0"):
            coverage_probability(lo, hi)
    with pytest.raises(ValueError, match="NaN"):
        coverage_probability(math.nan, 1.0)


@pytest.mark.parametrize("method", ["sound", "sampled", "paper"])
def test_interval_bounds_read_swapped_corners_as_the_same_box(method):
    """The documented reading of lower > upper: the same box (corners sorted), not an error
    and not a flipped orientation; a lower bound above the upper bound never comes out."""
    from verimpc.gp import interval_bounds

    gp = GaussianProcess([1.0, 0.7], 1.5, 1e-4).fit([[0.0, 0.0], [1.0, -1.0], [2.0, 0.5]], [0.3, -0.4, 0.9])
    kw = {"domain": ([-3.0, -3.0], [4.0, 4.0]), "t": 3, "tau": 12.0} if method == "paper" else {}
    a, b = np.array([0.2, -0.8]), np.array([1.5, 0.4])
    ref = interval_bounds(gp, a, b, 2.0, method=method, **kw)
    assert ref[0] <= ref[1]
    for lo, hi in ((b, a), ([a[0], b[1]], [b[0], a[1]]), ([b[0], a[1]], [a[0], b[1]])):
        got = interval_bounds(gp, lo, hi, 2.0, method=method, **kw)
        assert got == pytest.approx(ref, abs=1e-12)
