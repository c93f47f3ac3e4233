"""More survivors of ``make mutate``'s ``gp`` group, pinned: the table's index search one ulp
off a node (brute force), the documented slack for multipliers below 1, the cell margin of a
GP with a large signal variance, the outside widening summed over coordinates, state vectors,
the one-datum CasADi path, smoothed prior bounds and symbolic GP weights."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from verimpc.boxes import Box
from verimpc.gp import DisturbanceModel, GaussianProcess, TabulatedBounds, interval_bounds, smoothness_constants


def _model():
    g1 = GaussianProcess(1.2, 2.0, 1e-3).fit([[0.0], [1.0], [-1.5]], [0.4, -0.2, 1.0])
    g2 = GaussianProcess([1.0, 0.8], 1.0, 1e-3).fit([[0.0, 0.0], [1.0, -1.0]], [0.5, -0.5])
    return DisturbanceModel([g1, g2], [1, (0, 2)], ["g_b", "g_ac"])


@pytest.mark.parametrize("d", [1, 2])
def test_table_cover_one_ulp_off_the_nodes(d):
    """eqs. (18)-(19) where the float index guess (x - first) / step is closest to rounding to
    the wrong side: corners one ulp below and above every inner node (brute force)."""
    gp = GaussianProcess([0.9] * d if d > 1 else 0.9, 1.0, 1e-3).fit(np.zeros((1, d)), [0.5])
    tb = TabulatedBounds(DisturbanceModel([gp], [tuple(range(d))]), Box([-1.3] * d, [2.1] * d), spacing=0.37)
    comp = tb._current(0)
    for j in range(d):
        nodes = np.asarray(comp.node_lists[j])
        for k in range(1, len(nodes) - 1):
            below, above = float(np.nextafter(nodes[k], -np.inf)), float(np.nextafter(nodes[k], np.inf))
            for a, b in ((below, above), (below, below), (above, above)):
                k0 = int(np.flatnonzero(nodes <= a).max())
                k1 = int(np.flatnonzero(nodes >= b).min())
                if k1 <= k0:
                    k1 = k0 + 1
                assert comp.cover(j, a, b) == (k0, k1), (a, b)


def test_table_slack_for_multipliers_below_one():
    """The documented slack (see test_power_gp_api) at beta_lo = 0.3, beta_hi = 0.7."""
    m = _model()
    tb = TabulatedBounds(m, Box([-3.0, -3.0, -3.0], [3.0, 3.0, 3.0]))
    s_lo, s_hi = tb.slack(0.3, 0.7)
    for i, gp in enumerate(m.gps):
        d = len(m.inputs[i])
        c = smoothness_constants(gp, d=d)
        h = np.asarray(tb.grid_spacing[i])
        hl = h / gp.lengthscales(d)
        sf = math.sqrt(gp.signal_variance)
        for b, got in ((0.3, s_lo[i]), (0.7, s_hi[i])):
            ref = (
                2 * c.eps_mu
                + 2 * b * math.sqrt(c.eps_var)
                + float(np.sum(np.asarray(c.M) * h**2)) / 8.0
                + b * sf * float(np.linalg.norm(hl)) / 2.0
                + (c.lip_mu + b * sf) * float(np.sum(hl))
            )
            assert got == pytest.approx(ref, rel=1e-6)


def test_table_bounds_are_sound_for_a_large_signal_variance():
    """sf = 9 near noise-free data: sound against dense sampling at random boxes of several
    widths (the first-order margin scales with sqrt(sf))."""
    ell, sf = 0.8, 9.0
    gp = GaussianProcess(ell, sf, 1e-6).fit([[-1.0], [0.0], [0.4], [1.5]], [0.5, -0.6, 0.2, 1.0])
    tb = TabulatedBounds(DisturbanceModel([gp], [0]), Box([-2.0], [2.0]), spacing=0.1)
    h = tb.grid_spacing[0][0]
    rng = np.random.default_rng(5)
    for scale in (0.3 * h, 2.5 * h, 30 * h):
        for _ in range(10):
            a = rng.uniform(-2.0, 2.0 - scale)
            b = a + scale * rng.uniform(0.5, 1.0)
            (w_lo,), (w_hi,) = tb.bounds([a], [b], 1.0, 2.0)
            x = np.linspace(a, b, 401)
            mean, std = gp.predict(x)
            assert w_lo <= float(np.min(mean - std)) + 1e-12
            assert w_hi >= float(np.max(mean + 2.0 * std)) - 1e-12


def test_table_outside_the_domain_in_two_coordinates_sums_the_excesses():
    """2-D: the widening is (Lip_mu + beta sqrt(sf)) * sum_j e_j / l_j over BOTH coordinates."""
    gp = GaussianProcess([0.8, 1.6], 2.0, 1e-3).fit([[0.0, 0.0], [0.5, -0.5]], [0.3, -0.2])
    m = DisturbanceModel([gp], [(0, 1)])
    tb = TabulatedBounds(m, Box([-1.0, -1.0], [1.0, 1.0]), spacing=0.1)
    c = smoothness_constants(gp, d=2)
    lo, hi = np.array([0.2, -1.1]), np.array([1.05, 0.3])  # out by 0.05 in x0 and 0.1 in x1
    got = tb.bounds(lo, hi, 1.0, 1.0)
    clamped = tb.bounds(np.clip(lo, -1, 1), np.clip(hi, -1, 1), 1.0, 1.0)
    widen = (c.lip_mu + math.sqrt(2.0)) * (0.05 / 0.8 + 0.1 / 1.6)
    assert got[0][0] == pytest.approx(max(clamped[0][0] - widen, c.global_bounds(1.0, 1.0)[0]), rel=1e-9)
    assert got[1][0] == pytest.approx(min(clamped[1][0] + widen, c.global_bounds(1.0, 1.0)[1]), rel=1e-9)
    assert clamped[1][0] + widen < c.global_bounds(1.0, 1.0)[1]  # the widening is what is pinned


def test_disturbance_model_states_are_vectors():
    m = _model()
    for ok in (np.zeros(3), np.zeros((1, 3)), np.zeros((3, 1)), np.zeros(4)):
        assert m.check_state(ok, "x").shape == (ok.size,)
    for bad in (np.zeros((2, 3)), np.zeros((1, 3, 1))):
        with pytest.raises(ValueError, match="x must be a vector"):
            m.check_state(bad, "x")


def test_one_observation_symbolic_bounds_are_the_posterior_not_the_prior():
    """With exactly one datum the CasADi path uses the data (it equals the numpy path)."""
    gp = GaussianProcess(0.7, 1.5, 1e-4).fit([[0.2]], [0.9])
    lo, hi = ca.SX.sym("lo", 1), ca.SX.sym("hi", 1)
    f = ca.Function("f", [lo, hi], list(interval_bounds(gp, lo, hi, 1.0, n_points=9)))
    ref = interval_bounds(gp, [0.0], [0.5], 1.0, n_points=9)
    assert [float(v) for v in f(0.0, 0.5)] == pytest.approx(ref, abs=1e-9)
    prior = interval_bounds(GaussianProcess(0.7, 1.5, 1e-4), [0.0], [0.5], 1.0)
    assert abs(ref[1] - prior[1]) > 0.05  # the datum changes the bound


def test_smoothed_symbolic_prior_bounds_are_finite_and_conservative():
    """Smoothed (log-sum-exp) reductions of the prior's constant mean and variance: finite
    and on the safe side of -/+ beta sqrt(sf) (a NaN variance would not be hidden by a max)."""
    sf = 2.25
    gp = GaussianProcess(0.7, sf, 1e-4)
    lo, hi = ca.SX.sym("lo", 1), ca.SX.sym("hi", 1)
    f = ca.Function("f", [lo, hi], list(interval_bounds(gp, lo, hi, 2.0, smooth=0.05, n_points=5)))
    w_lo, w_hi = (float(v) for v in f(0.0, 1.0))
    assert math.isfinite(w_lo) and math.isfinite(w_hi)
    assert -2.0 * math.sqrt(sf) - 0.5 <= w_lo <= -2.0 * math.sqrt(sf) + 1e-9
    assert 2.0 * math.sqrt(sf) - 1e-9 <= w_hi <= 2.0 * math.sqrt(sf) + 0.5


def test_casadi_se_mean_var_takes_symbolic_weights():
    from verimpc.gp.posterior import casadi_se_mean_var

    gp = GaussianProcess(0.9, 1.2, 1e-3).fit([[0.0], [1.0]], [0.5, -0.3])
    S = ca.DM([[0.3, 0.7, 1.4]])
    ls = gp.lengthscales(1)
    ref = casadi_se_mean_var(S, gp.X, ls, gp.signal_variance, gp.alpha)[0]
    w = ca.SX.sym("w", 2)
    m_sym = casadi_se_mean_var(S, gp.X, ls, gp.signal_variance, w)[0]
    got = ca.Function("m", [w], [m_sym])(gp.alpha)
    np.testing.assert_allclose(np.asarray(got), np.asarray(ref), atol=1e-14)
    np.testing.assert_allclose(np.asarray(ref).reshape(-1), gp.mean(np.array([0.3, 0.7, 1.4])), atol=1e-12)
