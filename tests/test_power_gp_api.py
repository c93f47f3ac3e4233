"""The GP layer's less-travelled paths pinned by closed forms and brute force (found by
``make mutate``'s survivors of the ``gp`` group): the prior (no data) on both backends,
backend-preserving returns, incremental Cholesky updates, defaults of the multipliers,
the table's grid rounding (eqs. (18)-(19), brute-forced) and its documented slack and
outside-the-domain widening."""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
import pytest
from scipy import special

from verimpc.boxes import Box
from verimpc.gp import (
    DisturbanceModel,
    GaussianProcess,
    IntervalBounds,
    TabulatedBounds,
    coverage_probability,
    disturbance_bounds,
    interval_bounds,
    smoothness_constants,
    sound_bounds,
    symmetric_beta,
)
from verimpc.gp.cells import Ops
from verimpc.gp.posterior import se_kernel
from verimpc.gp.tabulated import default_spacing


def _fn(expr_of, n):
    x = ca.SX.sym("x", n)
    out = expr_of(x)
    outs = list(out) if isinstance(out, tuple) else [out]
    return ca.Function("f", [x], outs)


# ============================================================================ the prior (no data)
def test_unfitted_gp_mean_is_zero_with_the_documented_shapes():
    gp1 = GaussianProcess(1.0, 2.0, 1e-4)
    assert gp1.mean(np.zeros(5)).shape == (5,)  # d = 1: (k,) points
    assert gp1.mean(np.zeros((5, 1))).shape == (5,)
    gp2 = GaussianProcess([1.0, 2.0], 2.0, 1e-4)
    np.testing.assert_array_equal(gp2.mean(np.ones((4, 2))), np.zeros(4))
    assert gp2.mean(np.ones((2, 3, 2))).shape == (2, 3)
    # CasADi: an expression that is identically 0 (also at x = 0, where 0/x would be NaN)
    f = _fn(gp1.mean, 1)
    assert isinstance(gp1.mean(ca.SX.sym("x", 1)), ca.SX)
    for v in (0.0, 0.7, -3.0):
        assert float(f(v)) == 0.0


def test_unfitted_gp_casadi_mean_std_is_the_prior():
    for d, sf in ((1, 2.25), (2, 4.0)):
        gp = GaussianProcess([1.0] * d if d > 1 else 1.0, sf, 1e-4)
        f = _fn(lambda x, gp=gp: gp.casadi_mean_std(x), d)
        for v in (np.zeros(d), np.full(d, 0.3)):
            m, s = f(v)
            assert float(m) == 0.0 and float(s) == pytest.approx(math.sqrt(sf), abs=1e-15)


def test_casadi_std_floor_default_and_override():
    """A nearly noise-free GP has posterior variance ~1e-14 at its datum; the CasADi std
    is then sqrt(floor), floor = 1e-12 sf by default or the given variance_floor."""
    sf = 4.0
    gp = GaussianProcess(1.0, sf, 1e-14).fit([[0.5]], [1.0])
    f_def = _fn(lambda x: gp.casadi_mean_std(x)[1], 1)
    f_set = _fn(lambda x: gp.casadi_mean_std(x, variance_floor=0.25)[1], 1)
    assert float(f_def(0.5)) == pytest.approx(math.sqrt(1e-12 * sf), rel=1e-6)
    assert float(f_set(0.5)) == pytest.approx(0.5, rel=1e-12)
    # away from the datum the floor is inactive: the exact posterior std
    k = sf * math.exp(-0.5 * 1.5**2)
    assert float(f_set(2.0)) == pytest.approx(math.sqrt(sf - k * k / sf), rel=1e-9)


def test_cholesky_inverse_of_an_unfitted_gp_is_empty_square():
    gp = GaussianProcess(1.0, 1.0, 1e-4)
    assert gp.cholesky_inverse().shape == (0, 0)
    gp.fit([[0.0], [1.0], [2.5]], [0.0, 1.0, 0.5])
    np.testing.assert_allclose(gp.cholesky_inverse() @ gp.cholesky, np.eye(3), atol=1e-12)


def test_casadi_point_as_a_row_or_a_column():
    gp = GaussianProcess([1.0, 0.5], 1.0, 1e-4).fit([[0.0, 0.0], [1.0, 1.0]], [1.0, -1.0])
    ref = float(gp.mean(np.array([[0.3, 0.6]]))[0])
    col, row = ca.SX.sym("c", 2, 1), ca.SX.sym("r", 1, 2)
    assert float(ca.Function("f", [col], [gp.mean(col)])([0.3, 0.6])) == pytest.approx(ref, abs=1e-14)
    assert float(ca.Function("f", [row], [gp.mean(row)])(ca.DM([[0.3, 0.6]]))) == pytest.approx(ref, abs=1e-14)
    with pytest.raises(ValueError, match=r"\(2, 1\) column"):
        gp.mean(ca.SX.sym("z", 3, 1))
    with pytest.raises(ValueError, match=r"\(2, 1\) column"):
        gp.mean(ca.SX.sym("z", 2, 2))


def test_numpy_mean_is_the_closed_form_off_the_data():
    """mu(x) = sum_i alpha_i sf exp(-|x - x_i|^2 / (2 l^2)) with alpha = (K + sn I)^{-1} y,
    computed here with scipy's Cholesky solve; points away from symmetric positions."""
    X = np.array([[0.2, -0.4], [1.1, 0.9], [-0.7, 0.5]])
    y = np.array([0.3, -1.0, 0.8])
    ls, sf, sn = np.array([0.8, 1.3]), 1.7, 1e-3
    gp = GaussianProcess(ls, sf, sn).fit(X, y)
    K = sf * np.exp(-0.5 * (((X[:, None, :] - X[None, :, :]) / ls) ** 2).sum(-1))
    alpha = np.linalg.solve(K + sn * np.eye(3), y)
    Q = np.array([[1.5, 2.0], [-1.2, -0.3], [0.4, 0.4]])
    ref = (sf * np.exp(-0.5 * (((Q[:, None, :] - X[None, :, :]) / ls) ** 2).sum(-1))) @ alpha
    np.testing.assert_allclose(gp.mean(Q), ref, rtol=1e-10, atol=1e-12)


# ============================================================================ incremental updates
def test_add_observation_to_an_unfitted_multi_input_gp():
    gp = GaussianProcess([1.0, 2.0], 1.0, 1e-3).add_observation([0.5, -1.0], 2.0)
    assert gp.X.shape == (1, 2)
    ref = GaussianProcess([1.0, 2.0], 1.0, 1e-3).fit([[0.5, -1.0]], [2.0])
    np.testing.assert_allclose(gp.predict(np.array([[0.0, 0.0]]))[0], ref.predict(np.array([[0.0, 0.0]]))[0])
    gp.add_observation(np.array([1.0, 1.0]), -1.0)  # the incremental path with a (2,) point
    assert gp.X.shape == (2, 2)


def test_incremental_cholesky_keeps_the_jitter_of_the_factor():
    """After a fit that needed jitter (duplicate noise-free points), the factor extended by
    add_observation is still the Cholesky factor of K + (sigma^2 + jitter) I."""
    gp = GaussianProcess(1.0, 1.0, 1e-30).fit([[0.0], [0.0]], [1.0, 1.0])
    assert gp.jitter > 0
    gp.add_observation([1.3], 0.2)
    X = gp.X
    K = se_kernel(X, X, np.array([1.0]), 1.0) + (gp.noise_variance + gp.jitter) * np.eye(3)
    L = gp.cholesky
    np.testing.assert_allclose(L @ L.T, K, rtol=0, atol=1e-15)


# ============================================================================ backends and types
def test_coverage_probability_and_symmetric_beta_return_types():
    assert type(coverage_probability(1.0, 2.0)) is float
    assert type(symmetric_beta(0.5)) is float
    assert isinstance(coverage_probability(np.array([1.0]), np.array([2.0])), np.ndarray)
    out = coverage_probability(ca.DM(1.0), ca.DM(2.0))  # DM in, DM out (the CasADi formula)
    assert isinstance(out, ca.DM)
    ref = 0.5 * (special.erf(2.0 / math.sqrt(2)) + special.erf(1.0 / math.sqrt(2)))
    assert float(out) == pytest.approx(ref, abs=1e-15)


def test_ops_vsum_on_both_backends():
    assert Ops(False).vsum(np.array([1.0, 2.5])) == 3.5
    assert not isinstance(Ops(False).vsum(np.array([1.0, 2.5])), ca.DM)
    v = ca.SX.sym("v", 3)
    s = Ops(True).vsum(v)
    assert isinstance(s, ca.SX) and float(ca.Function("f", [v], [s])([1.0, 2.0, 4.0])) == 7.0


def test_symbolic_interval_bounds_of_the_prior():
    """No data: mu = 0, sigma = sqrt(sf) everywhere, so the bounds are -/+ beta sqrt(sf)
    (the global cap is exact), also on a box through the origin."""
    sf = 2.25
    gp = GaussianProcess(0.7, sf, 1e-4)
    lo, hi = ca.SX.sym("lo", 1), ca.SX.sym("hi", 1)
    f = ca.Function("f", [lo, hi], list(interval_bounds(gp, lo, hi, 2.0)))
    for a, b in ((0.0, 1.0), (-2.0, 0.0), (0.3, 0.4)):
        w_lo, w_hi = f(a, b)
        assert float(w_lo) == pytest.approx(-2.0 * math.sqrt(sf), abs=1e-9)
        assert float(w_hi) == pytest.approx(2.0 * math.sqrt(sf), abs=1e-9)
    assert interval_bounds(gp, [0.0], [1.0], 2.0) == pytest.approx((-3.0, 3.0), abs=1e-9)


def test_symbolic_interval_bounds_sort_swapped_corners():
    """The CasADi path reads lower > upper as the same box, like numpy (the NLP's stage
    corners are not ordered in every iterate)."""
    gp = GaussianProcess([1.0, 0.7], 1.5, 1e-4).fit([[0.0, 0.0], [1.0, -1.0], [2.0, 0.5]], [0.3, -0.4, 0.9])
    lo, hi = ca.SX.sym("lo", 2), ca.SX.sym("hi", 2)
    f = ca.Function("f", [lo, hi], list(interval_bounds(gp, lo, hi, 2.0)))
    a, b = np.array([0.2, -0.8]), np.array([1.5, 0.4])
    ref = [float(v) for v in f(a, b)]
    assert ref[0] < ref[1]
    for p, q in ((b, a), ([a[0], b[1]], [b[0], a[1]])):
        assert [float(v) for v in f(p, q)] == pytest.approx(ref, abs=1e-12)


# ============================================================================ disturbance model
def _model():
    g1 = GaussianProcess(1.2, 2.0, 1e-3).fit([[0.0], [1.0], [-1.5]], [0.4, -0.2, 1.0])
    g2 = GaussianProcess([1.0, 0.8], 1.0, 1e-3).fit([[0.0, 0.0], [1.0, -1.0]], [0.5, -0.5])
    return DisturbanceModel([g1, g2], [1, (0, 2)], ["g_b", "g_ac"])


def test_disturbance_model_repr_and_predict_shapes():
    m = _model()
    assert repr(m) == "DisturbanceModel(g_b(1,):t=3, g_ac(0, 2):t=2)"
    mean, std = m.predict([0.1, 0.2, 0.3])  # one state as a (n,) vector
    assert mean.shape == std.shape == (1, 2)
    ref = m.gps[1].predict(np.array([[0.1, 0.3]]))
    assert mean[0, 1] == pytest.approx(ref[0][0]) and std[0, 1] == pytest.approx(ref[1][0])
    with pytest.raises(ValueError, match="states must have shape"):
        m.predict(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="states must have shape"):
        m.predict(np.zeros((2, 2)))


def test_multiplier_defaults_are_three_and_hi_follows_lo():
    m = _model()
    lo, hi = np.array([-0.5, 0.1, -0.2]), np.array([0.4, 0.6, 0.5])
    ref3 = disturbance_bounds(m, lo, hi, 3.0, 3.0)
    np.testing.assert_allclose(disturbance_bounds(m, lo, hi), ref3, atol=1e-14)
    np.testing.assert_allclose(IntervalBounds(m)(lo, hi), ref3, atol=1e-14)
    np.testing.assert_allclose(sound_bounds(m)(lo, hi), ref3, atol=1e-14)
    asym = disturbance_bounds(m, lo, hi, 1.0, 2.5)
    np.testing.assert_allclose(IntervalBounds(m, beta_lo=1.0, beta_hi=2.5)(lo, hi), asym, atol=1e-14)
    np.testing.assert_allclose(sound_bounds(m, beta=9.0, beta_lo=1.0, beta_hi=2.5)(lo, hi), asym, atol=1e-14)
    np.testing.assert_allclose(IntervalBounds(m, beta_lo=1.0)(lo, hi), disturbance_bounds(m, lo, hi, 1.0, 1.0))
    dom = Box([-3.0, -3.0, -3.0], [3.0, 3.0, 3.0])
    tb = TabulatedBounds(m, dom)
    t3 = tb.bounds(lo, hi, 3.0, 3.0)
    np.testing.assert_allclose(tb.bounds(lo, hi), t3, atol=0)
    np.testing.assert_allclose(tb.w_bounds()(lo, hi), t3, atol=0)
    np.testing.assert_allclose(tb.w_bounds(beta_lo=1.0, beta_hi=2.5)(lo, hi), tb.bounds(lo, hi, 1.0, 2.5), atol=0)
    np.testing.assert_allclose(
        sound_bounds(m, domain=dom, beta_lo=1.0, beta_hi=2.5)(lo, hi), tb.bounds(lo, hi, 1.0, 2.5)
    )
    np.testing.assert_allclose(tb.slack(), tb.slack(3.0, 3.0), atol=0)
    s_lo, s_hi = tb.slack(1.0, 2.5)
    assert np.all(s_hi > s_lo)  # the beta_hi end has the larger multiplier


# ============================================================================ the table
def test_default_spacing_per_dimension():
    assert [default_spacing(d) for d in (1, 2, 3, 4)] == [0.01, 0.05, 0.1, 0.1]


def _brute_cover(nodes, low, u):
    """k0 = max{k : s_k <= low}, k1 = min{k : s_k >= u}; a degenerate range (a point on a
    node) becomes one adjacent cell."""
    nodes = np.asarray(nodes)
    k0 = int(np.flatnonzero(nodes <= low).max())
    k1 = int(np.flatnonzero(nodes >= u).min())
    if k1 <= k0:
        k0, k1 = (k0, k0 + 1) if k0 < len(nodes) - 1 else (len(nodes) - 2, len(nodes) - 1)
    return k0, k1


@pytest.mark.parametrize("d", [1, 2])
def test_table_cover_is_the_outward_grid_rounding(d):
    """eqs. (18)-(19) per axis, brute-forced over the node list: random boxes, boxes with
    corners exactly on nodes (both ends of the table included) and points."""
    gp = GaussianProcess([0.9] * d if d > 1 else 0.9, 1.0, 1e-3).fit(np.zeros((1, d)), [0.5])
    m = DisturbanceModel([gp], [tuple(range(d))])
    dom = Box([-1.3] * d, [2.1] * d)
    tb = TabulatedBounds(m, dom, spacing=0.37)
    comp = tb._current(0)
    rng = np.random.default_rng(3)
    for j in range(d):
        nodes = comp.node_lists[j]
        cases = [(nodes[0], nodes[0]), (nodes[-1], nodes[-1]), (nodes[0], nodes[-1]), (nodes[3], nodes[3])]
        cases += [(nodes[2], nodes[5]), (nodes[1], nodes[1] + 1e-9), (nodes[4] - 1e-9, nodes[4])]
        for _ in range(60):
            a, b = np.sort(rng.uniform(nodes[0], nodes[-1], 2))
            cases.append((float(a), float(b)))
        for a, b in cases:
            assert comp.cover(j, a, b) == _brute_cover(nodes, a, b), (a, b)


def test_table_slack_is_the_documented_formula():
    """slack = 2 eps_mu + 2 beta sqrt(eps_var) + E_mu + beta E_s + (Lip_mu + beta sqrt(sf))
    sum_j h_j / l_j, E_mu = sum_j M_j h_j^2 / 8, E_s = sqrt(sf) |h/l|_2 / 2 (module docstring),
    with the constants of smoothness_constants and the table's spacings h."""
    m = _model()
    tb = TabulatedBounds(m, Box([-3.0, -3.0, -3.0], [3.0, 3.0, 3.0]))
    b_lo, b_hi = 0.5, 2.0
    s_lo, s_hi = tb.slack(b_lo, b_hi)
    for i, gp in enumerate(m.gps):
        d = len(m.inputs[i])
        c = smoothness_constants(gp, d=d)
        h = np.asarray(tb.grid_spacing[i])
        hl = h / gp.lengthscales(d)
        e_mu = float(np.sum(np.asarray(c.M) * h**2)) / 8.0
        e_s = math.sqrt(gp.signal_variance) * float(np.linalg.norm(hl)) / 2.0
        for b, got in ((b_lo, s_lo[i]), (b_hi, s_hi[i])):
            ref = (
                2 * c.eps_mu
                + 2 * b * math.sqrt(c.eps_var)
                + e_mu
                + b * e_s
                + (c.lip_mu + b * math.sqrt(gp.signal_variance)) * float(np.sum(hl))
            )
            assert got == pytest.approx(ref, rel=1e-6)
    # a negative multiplier acts as 0
    np.testing.assert_allclose(tb.slack(-1.0, -1.0), tb.slack(0.0, 0.0), atol=0)


def test_table_outside_the_domain_widens_by_the_lipschitz_bound():
    """A box sticking out of the domain by e_j = max(a_j - l_j, u_j - b_j, 0): the bound of the clamped box widened by
    (Lip_mu + beta sqrt(sf)) sum_j e_j / l_j (module docstring), and sound by dense sampling;
    outside='interval' is interval_bounds on the whole box."""
    gp = GaussianProcess(1.5, 1.0, 1e-3).fit([[0.0], [0.8]], [0.3, -0.2])
    m = DisturbanceModel([gp], [0])
    dom = Box([-1.0], [1.0])
    tb = TabulatedBounds(m, dom, spacing=0.05)
    c = smoothness_constants(gp, d=1)
    cap = c.global_bounds(1.0, 2.0)  # -/+ (sup_mu + beta sqrt(sf))
    uncapped = 0
    for lo, hi, e in (([0.5], [1.6], 0.6), ([-2.2], [0.2], 1.2), ([-1.5], [1.25], 0.5), ([0.2], [1.05], 0.05)):
        got = tb.bounds(lo, hi, 1.0, 2.0)
        clamped = tb.bounds(np.clip(lo, -1, 1), np.clip(hi, -1, 1), 1.0, 2.0)
        for k, b, sign in ((0, 1.0, -1.0), (1, 2.0, 1.0)):
            ref = clamped[k][0] + sign * (c.lip_mu + b * math.sqrt(gp.signal_variance)) * e / 1.5
            clipped = max(ref, cap[0]) if k == 0 else min(ref, cap[1])
            uncapped += clipped == ref
            assert got[k][0] == pytest.approx(clipped, rel=1e-9, abs=1e-12)
        x = np.linspace(lo[0], hi[0], 2001)
        mean, std = gp.predict(x)
        assert got[0][0] <= np.min(mean - std) and got[1][0] >= np.max(mean + 2.0 * std)
        ti = TabulatedBounds(m, dom, spacing=0.05, outside="interval").bounds(lo, hi, 1.0, 2.0)
        ref_i = interval_bounds(gp, lo, hi, (1.0, 2.0), method="sound")
        assert (ti[0][0], ti[1][0]) == pytest.approx(ref_i, abs=1e-14)
    assert uncapped >= 3  # the widening itself is pinned, not only the cap


def test_table_grid_is_the_coarsest_with_the_requested_spacing():
    """h_j <= spacing * l_j with the fewest nodes: G_j = ceil(width_j / (spacing l_j)) + 1."""
    gp = GaussianProcess([0.5, 2.0], 1.0, 1e-3).fit([[0.0, 0.0]], [1.0])
    m = DisturbanceModel([gp], [(0, 1)])
    tb = TabulatedBounds(m, Box([-1.0, -3.0], [1.3, 3.0]), spacing=0.1)
    G = [math.ceil(2.3 / 0.05), math.ceil(6.0 / 0.2)]
    assert tb.n_nodes == [(G[0] + 1) * (G[1] + 1)]
    np.testing.assert_allclose(tb.grid_spacing[0], [2.3 / G[0], 6.0 / G[1]], rtol=1e-9)
    # a domain narrower than one spacing still has two nodes per axis
    tb1 = TabulatedBounds(
        DisturbanceModel([GaussianProcess(1.0, 1.0, 1e-3).fit([[0.0]], [1.0])], [0]), Box([0.0], [1e-3])
    )
    assert tb1.n_nodes == [2]
    # unchanged data and hyperparameters: no rebuild between queries
    comp = tb._current(0)
    tb.bounds([0.0, 0.0], [0.5, 0.5])
    assert tb._current(0) is comp and comp.version == gp.data_version


def test_table_coarsening_keeps_the_spacing_ratio_and_the_node_cap():
    gp = GaussianProcess([0.5, 2.0], 1.0, 1e-3).fit([[0.0, 0.0]], [1.0])
    m = DisturbanceModel([gp], [(0, 1)])
    dom = Box([-1.0, -3.0], [1.3, 3.0])
    natural = TabulatedBounds(m, dom, spacing=0.1).n_nodes[0]
    assert TabulatedBounds(m, dom, spacing=0.1, max_nodes=natural).n_nodes == [natural]  # exactly at the cap
    for cap in (200, 1000, natural - 1):
        tb = TabulatedBounds(m, dom, spacing=0.1, max_nodes=cap)
        assert 0.8 * cap <= tb.n_nodes[0] <= cap
        h = np.asarray(tb.grid_spacing[0]) / np.array([0.5, 2.0])
        assert h[0] == pytest.approx(h[1], rel=0.15)  # both axes coarsened alike (in lengthscales)
    # one axis already at two nodes: the other one is reduced until the cap holds
    thin = TabulatedBounds(m, Box([-1.0, 0.0], [40.0, 0.01]), spacing=0.1, max_nodes=4)
    assert thin.n_nodes == [4]
    assert TabulatedBounds(m, Box([-1.0, 0.0], [40.0, 0.01]), spacing=0.1, max_nodes=60).n_nodes == [60]
    assert TabulatedBounds(m, dom, spacing=0.1, max_nodes=3).n_nodes == [4]  # at least two nodes per axis


def _dense_1d(gp, a, b, b_lo, b_hi, k=401):
    x = np.linspace(a, b, k)
    mean, std = gp.predict(x)
    return float(np.min(mean - b_lo * std)), float(np.max(mean + b_hi * std))


@pytest.mark.parametrize("noise", [1e-6, 0.3])
def test_table_bounds_are_sound_and_within_the_cell_margin(noise):
    """1-D: random boxes (inside one cell, across a few, across many) against dense
    sampling: sound, and no looser than twice the first-order cell margin
    E_mu + beta sqrt(sf) h / (2 l) (the margin itself plus the interpolation error of the
    node values, which near a noise-free datum is of the same size: sigma has a kink there)."""
    sf, ell = 1.3, 0.8
    gp = GaussianProcess(ell, sf, noise).fit([[-1.0], [0.0], [0.4], [1.5]], [0.5, -0.6, 0.2, 1.0])
    m = DisturbanceModel([gp], [0])
    tb = TabulatedBounds(m, Box([-2.0], [2.0]), spacing=0.1)
    c = smoothness_constants(gp, d=1)
    h = tb.grid_spacing[0][0]
    e_mu = float(c.M[0]) * h * h / 8.0
    rng = np.random.default_rng(5)
    for scale in (0.3 * h, 2.5 * h, 30 * h):
        for _ in range(10):
            a = rng.uniform(-2.0, 2.0 - scale)
            b = a + scale * rng.uniform(0.5, 1.0)
            for b_lo, b_hi in ((0.0, 0.0), (1.0, 2.0)):
                (w_lo,), (w_hi,) = tb.bounds([a], [b], b_lo, b_hi)
                t_lo, t_hi = _dense_1d(gp, a, b, b_lo, b_hi)
                assert w_lo <= t_lo + 1e-12 and w_hi >= t_hi - 1e-12
                for beta, gap in ((b_lo, t_lo - w_lo), (b_hi, w_hi - t_hi)):
                    margin = 2 * (e_mu + beta * math.sqrt(sf) * h / (2 * ell) + c.eps_mu) + 1e-9
                    assert gap <= margin, (a, b, beta, gap, margin)


def test_table_bounds_2d_use_only_the_covering_cells():
    """2-D: a small box far from the data is bounded by its covering cells, i.e. within
    one spacing times the slope of the true extremum (not the whole table's)."""
    gp = GaussianProcess([0.7, 0.9], 1.0, 1e-3).fit([[0.0, 0.0], [1.0, -0.5], [-0.8, 0.6]], [1.0, -0.8, 0.4])
    m = DisturbanceModel([gp], [(0, 1)])
    tb = TabulatedBounds(m, Box([-2.0, -2.0], [2.0, 2.0]), spacing=0.05)
    rng = np.random.default_rng(1)
    for _ in range(10):
        a = rng.uniform(-1.8, 1.6, 2)
        b = a + rng.uniform(0.05, 0.2, 2)
        w_lo, w_hi = tb.bounds(a, b, 1.0, 1.0)
        pts = a + (b - a) * rng.random((400, 2))
        mean, std = gp.predict(pts)
        t_lo, t_hi = float(np.min(mean - std)), float(np.max(mean + std))
        assert w_lo[0] <= t_lo + 1e-12 and w_hi[0] >= t_hi - 1e-12
        assert t_lo - w_lo[0] <= 0.15 and w_hi[0] - t_hi <= 0.15


def test_table_nodes_caches_and_validation():
    """The uniform grid s_k = a + k h spans exactly the domain; a fresh table has not been
    rebuilt yet; cell tables are cached per multiplier pair; a new GP object (same
    hyperparameters, same number of fits) is picked up; max_nodes >= 2 is enforced."""
    gp = GaussianProcess(1.0, 1.0, 1e-3).fit([[0.0]], [1.0])
    m = DisturbanceModel([gp], [0])
    t0 = time.perf_counter()
    tb = TabulatedBounds(m, Box([-1.0], [2.0]), spacing=0.25)
    assert tb.rebuild_time == 0.0
    tb.refresh()
    assert 0.0 < tb.rebuild_time <= time.perf_counter() - t0
    comp = tb._current(0)
    np.testing.assert_allclose(comp.node_lists[0], np.linspace(-1.0, 2.0, 13), atol=1e-15)
    assert (comp.first, comp.last) == ([-1.0], [2.0])
    assert comp.cell_table(1.0, 2.0) is comp.cell_table(1.0, 2.0)
    assert (tb.domain, tb.outside) == (Box([-1.0], [2.0]), "lipschitz")
    before = tb.bounds([0.5], [0.6], 1.0)
    other = GaussianProcess(1.0, 1.0, 1e-3).fit([[0.0]], [-1.0])
    assert other.data_version == gp.data_version
    m.gps[0] = other
    after = tb.bounds([0.5], [0.6], 1.0)
    ref = TabulatedBounds(DisturbanceModel([other], [0]), Box([-1.0], [2.0]), spacing=0.25).bounds([0.5], [0.6], 1.0)
    np.testing.assert_allclose(after, ref, atol=0)
    assert after[1][0] < before[0][0]  # the mean flipped sign
    assert TabulatedBounds(m, Box([-1.0], [2.0]), max_nodes=2).n_nodes == [2]
    for bad in (1, True, 2.5):
        with pytest.raises(ValueError, match="max_nodes"):
            TabulatedBounds(m, Box([-1.0], [2.0]), max_nodes=bad)


def test_disturbance_model_validation_messages():
    gp2 = GaussianProcess(1.0, 1.0, 1e-3).fit([[0.0, 1.0]], [1.0])  # scalar lengthscale, 2-D data
    with pytest.raises(ValueError, match=r"inputs\[0\] has 1 indices but gps\[0\] has input dimension 2"):
        DisturbanceModel([gp2], [0])
    with pytest.raises(ValueError, match="non-negative state indices"):
        DisturbanceModel([GaussianProcess(1.0, 1.0, 1e-3)], [True])
    m = DisturbanceModel([GaussianProcess(1.0, 1.0, 1e-3)], [3])
    with pytest.raises(ValueError, match="domain has dimension 2 but the model uses state index 3"):
        TabulatedBounds(m, Box([0.0, 0.0], [1.0, 1.0]))


# ============================================================================ the default grid and the paper's D_t
def test_auto_points_spacing_floor_and_cap():
    """Spacing <= 0.005 l per side (>= 11 nodes, 2 on a zero-width side), <= max_points
    (default 200 000) nodes in total."""
    from verimpc.gp.intervals import auto_points

    assert auto_points(np.array([1.0]), np.array([2.0])) == (101,)  # ceil(1 / 0.01) + 1
    assert auto_points(np.array([0.0, 1.0]), np.array([1.0, 1.0])) == (2, 201)
    assert auto_points(np.array([0.01]), np.array([1.0])) == (11,)
    wide = (np.array([0.1, 47.61]), np.array([1.0, 1.0]))
    assert auto_points(*wide, 10**9) == (21, 9523)  # 200 001 nodes: one more than the default cap
    n = auto_points(*wide)
    assert n[0] * n[1] <= 200_000 and n[0] * n[1] >= 150_000


def _paper_brute(gp, lo, hi, b_lo, b_hi, dlo, r, N, t):
    """eqs. (18)-(21) by enumeration: the grid D_t of [dlo, dlo + r] with N intervals per edge,
    x^- = max{y in D_t : y <= lo}, x^+ = min{y in D_t : y >= hi} per coordinate, the extrema
    over the D_t points of [x^-, x^+] and the margin 1 / t^2."""
    axes = []
    for i in range(len(lo)):
        g = dlo[i] + np.arange(N + 1) * (r / N)
        g = g[g <= dlo[i] + r + 1e-12]
        xm = g[g <= lo[i] + 1e-12].max() if np.any(g <= lo[i] + 1e-12) else g.min()
        xp = g[g >= hi[i] - 1e-12].min() if np.any(g >= hi[i] - 1e-12) else g.max()
        axes.append(g[(g >= xm - 1e-12) & (g <= xp + 1e-12)])
    pts = np.stack([m.reshape(-1) for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    mean, std = gp.predict(pts)
    return float(np.min(mean - b_lo * std)) - 1 / t**2, float(np.max(mean + b_hi * std)) + 1 / t**2


def test_paper_bounds_are_eqs_18_to_21_by_enumeration():
    gp = GaussianProcess([0.6, 0.9], 1.2, 1e-3).fit([[0.0, 0.0], [1.0, -0.5], [-0.8, 0.6]], [1.0, -0.8, 0.4])
    dlo, dhi = np.array([-2.0, -1.0]), np.array([2.0, 1.5])  # r = 4 (the hypercube's edge)
    N, t = 8, 3.0
    kw = {"domain": (dlo, dhi), "t": t, "tau": N - 0.5}  # ceil(tau) = 8 intervals: step 0.5
    rng = np.random.default_rng(2)
    boxes = [(np.array([-2.0, -1.0]), np.array([-2.0, -1.0])), (np.array([-1.0, 0.0]), np.array([0.5, 1.0]))]
    boxes += [(np.array([-1.5, -0.5]), np.array([-1.2, 0.0])), (np.array([0.3, 0.2]), np.array([1.9, 1.5]))]
    boxes += [tuple(np.sort(rng.uniform(dlo, dhi, (2, 2)), axis=0)) for _ in range(8)]
    for lo, hi in boxes:
        got = interval_bounds(gp, lo, hi, (1.0, 2.0), method="paper", **kw)
        ref = _paper_brute(gp, lo, hi, 1.0, 2.0, dlo, 4.0, N, t)
        assert got == pytest.approx(ref, abs=1e-12), (lo, hi)


def test_paper_bounds_argument_checks_and_edge_cases():
    gp = GaussianProcess(0.7, 1.0, 1e-3).fit([[0.0], [0.3]], [1.0, -0.5])
    ok = {"domain": ([0.0], [0.5]), "t": 1.0, "tau": 0.5}  # r = 0.5, one interval, t = 1 allowed
    got = interval_bounds(gp, [0.1], [0.2], 1.0, method="paper", **ok)
    assert got == pytest.approx(_paper_brute(gp, [0.1], [0.2], 1.0, 1.0, [0.0], 0.5, 1, 1.0), abs=1e-12)
    for drop in ("domain", "t", "tau"):
        kw = {k: v for k, v in ok.items() if k != drop}
        with pytest.raises(ValueError, match="domain=, t= and tau="):
            interval_bounds(gp, [0.1], [0.2], 1.0, method="paper", **kw)
    for dom in (([0.0, 0.0], [1.0, 1.0]), ([1.0], [0.0]), ([0.0], [math.inf])):
        with pytest.raises(ValueError, match="domain must be a finite box"):
            interval_bounds(gp, [0.1], [0.2], 1.0, method="paper", **{**ok, "domain": dom})
    with pytest.raises(ValueError, match="positive edge"):
        interval_bounds(gp, [0.1], [0.1], 1.0, method="paper", **{**ok, "domain": ([0.1], [0.1])})
    # 2 x 3 = 6 points of D_t: accepted at max_points = 6, refused at 5
    gp2 = GaussianProcess(0.7, 1.0, 1e-3).fit([[0.0, 0.0]], [1.0])
    kw2 = {"domain": ([0.0, 0.0], [1.0, 1.0]), "t": 2.0, "tau": 4.0}
    interval_bounds(gp2, [0.1, 0.3], [0.2, 0.7], 1.0, method="paper", max_points=6, **kw2)
    with pytest.raises(ValueError, match="max_points"):
        interval_bounds(gp2, [0.1, 0.3], [0.2, 0.7], 1.0, method="paper", max_points=5, **kw2)
