"""interval_bounds (sound / sampled / paper), beta_t, tau_t and the chance-constraint map."""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from scipy.special import erf

from verimpc.gp import GaussianProcess, beta_t, coverage_probability, interval_bounds, symmetric_beta, tau_t
from verimpc.testing import gp_posteriors


def _random_gp(seed, d=1, t=12, ls=None, sf=None, noise=None):
    rng = np.random.default_rng(seed)
    ls = rng.uniform(0.3, 2.5, d) if ls is None else ls
    sf = rng.uniform(0.5, 5.0) if sf is None else sf
    noise = 10 ** rng.uniform(-6, -1) if noise is None else noise
    X = rng.uniform(-4, 4, (t, d))
    y = rng.uniform(-3, 3, t)
    return GaussianProcess(ls, sf, noise).fit(X, y)


def _dense_extrema(gp, lo, hi, beta, rng, k=600):
    """mu -/+ beta sigma at k random points of the box plus its corners and centre."""
    d = lo.size
    pts = lo + (hi - lo) * rng.random((k, d))
    corners = np.array(np.meshgrid(*[[lo[i], hi[i]] for i in range(d)], indexing="ij")).reshape(d, -1).T
    pts = np.vstack([pts, corners, 0.5 * (lo + hi)])
    m, s = gp.predict(pts)
    return m - beta * s, m + beta * s


# --------------------------------------------------------------------------- soundness
#: 12 observations in [-4, 4]^d, lengthscales 0.3-2.5 per dimension, signal variance
#: 0.5-5, noise variance 1e-6-1e-1 (as :func:`_random_gp`, but drawn, so hypothesis shrinks it)
POSTERIORS = {
    d: gp_posteriors(
        d,
        min_points=12,
        max_points=12,
        bound=4.0,
        value_bound=3.0,
        lengthscale=(0.3, 2.5),
        signal_variance=(0.5, 5.0),
        noise_variance=(1e-6, 1e-1),
        anisotropic=True,
    )
    for d in (1, 2)
}


@settings(max_examples=40)
@given(
    seed=st.integers(0, 10_000),
    d_gp=st.sampled_from([1, 1, 2]).flatmap(lambda d: st.tuples(st.just(d), POSTERIORS[d])),
    beta=st.floats(0.0, 4.0),
    lo_frac=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
    width=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
    n_points=st.sampled_from([None, 2, 5, 11]),
)
def test_sound_bounds_contain_every_point(seed, d_gp, beta, lo_frac, width, n_points):
    """>= 40 boxes x 600 random points (+ corners): never a violation, not even by rounding."""
    d, gp = d_gp
    rng = np.random.default_rng(seed + 1)
    lo = 6.0 * np.asarray(lo_frac[:d])
    hi = lo + 6.0 * np.asarray(width[:d]) ** 2
    w_lo, w_hi = interval_bounds(gp, lo, hi, beta, n_points=n_points)
    g_lo, g_hi = _dense_extrema(gp, lo, hi, beta, rng)
    assert w_lo <= g_lo.min(), (w_lo, g_lo.min())
    assert w_hi >= g_hi.max(), (w_hi, g_hi.max())
    if n_points is None and d == 1:  # the default grid is also tight
        assert g_lo.min() - w_lo < 0.05 * math.sqrt(gp.signal_variance) * (1 + beta)
        assert w_hi - g_hi.max() < 0.05 * math.sqrt(gp.signal_variance) * (1 + beta)
    # the authors' heuristic lies inside the guaranteed bound (it samples inside the box)
    s_lo, s_hi = interval_bounds(gp, lo, hi, beta, method="sampled")
    assert w_lo <= s_lo and s_hi <= w_hi


def test_sound_many_points_fixed_seed():
    """Deterministic >= 10^4-point version of the property (1-D and 2-D, reversed corners too)."""
    rng = np.random.default_rng(123)
    violations = 0
    n_checked = 0
    for k in range(24):
        d = 1 + (k % 2)
        gp = _random_gp(1000 + k, d, t=20)
        lo = rng.uniform(-6, 5, d)
        hi = lo + rng.uniform(0, 3, d)
        beta = rng.uniform(0, 4)
        w_lo, w_hi = interval_bounds(gp, hi, lo, beta, n_points=7)  # unordered pair: same box
        g_lo, g_hi = _dense_extrema(gp, lo, hi, beta, rng, k=500)
        violations += int(np.sum(g_lo < w_lo) + np.sum(g_hi > w_hi))
        n_checked += g_lo.size
    assert n_checked >= 10_000
    assert violations == 0


def test_sampled_misses_true_extremum():
    """A dip between two samples: 'sampled' is not a bound, 'sound' is."""
    gp = GaussianProcess(0.5, 1.0, 1e-6).fit([1.0, 5.0], [-3.0, 0.0])
    lo, hi = np.array([0.0]), np.array([20.0])  # 11 samples at 0, 2, ..., 20; the dip at x = 1
    xs = np.linspace(0, 20, 200_001)
    m, s = gp.predict(xs)
    true_lo = np.min(m - 2.0 * s)
    s_lo, _ = interval_bounds(gp, lo, hi, 2.0, method="sampled")
    w_lo, _ = interval_bounds(gp, lo, hi, 2.0, method="sound")
    assert s_lo > true_lo + 0.5, (s_lo, true_lo)
    assert w_lo <= true_lo < w_lo + 0.05


@pytest.mark.parametrize("n_points", [2, 3, 4])
def test_sound_sigma_peak_between_nodes(n_points):
    """sigma peaks between two data points that are grid nodes: both the first-order and
    the variance branch of the cell bound must account for the interior maximum."""
    gp = GaussianProcess(0.5, 2.0, 1e-6).fit([0.0, 2.0], [0.0, 0.0])
    xs = np.linspace(0.0, 2.0, 20001)
    m, s = gp.predict(xs)
    for beta in [0.5, 3.0]:
        w_lo, w_hi = interval_bounds(gp, [0.0], [2.0], beta, n_points=n_points)
        assert w_lo <= np.min(m - beta * s) and w_hi >= np.max(m + beta * s)
    # the variance branch alone (sigma at the nodes is tiny, interior sigma ~ sqrt(sf))
    from verimpc.gp.cells import Ops, cell_bounds
    from verimpc.gp.smoothness import smoothness_constants

    c = smoothness_constants(gp, d=1)
    nodes = np.linspace(0, 2, 2)
    mu, var = gp.predict_mean_var(nodes)
    big = np.full(2, 1e6)  # disable branch A by a huge sigma bound at the nodes
    lo, hi = cell_bounds(
        Ops(False), (2,), mu, mu, big, var + c.eps_var, [2.0], c.M, c.Mvar, c.lengthscale, c.signal_variance, 3.0, 3.0
    )
    assert lo <= np.min(m - 3 * s) and hi >= np.max(m + 3 * s)


def test_zero_width_box_is_exact():
    gp = _random_gp(4, 1)
    m, s = gp.predict([0.7])
    w_lo, w_hi = interval_bounds(gp, [0.7], [0.7], 2.0)
    assert abs(w_lo - (m[0] - 2 * s[0])) < 1e-5 and abs(w_hi - (m[0] + 2 * s[0])) < 1e-5
    assert w_lo <= m[0] - 2 * s[0] and w_hi >= m[0] + 2 * s[0]


def test_separate_betas_and_negative_beta():
    gp = _random_gp(8, 1)
    lo, hi = np.array([-1.0]), np.array([0.5])
    a_lo, _ = interval_bounds(gp, lo, hi, 1.0)
    _, b_hi = interval_bounds(gp, lo, hi, 3.0)
    c_lo, c_hi = interval_bounds(gp, lo, hi, (1.0, 3.0))
    assert c_lo == a_lo and c_hi == b_hi
    # a negative multiplier acts as 0 in 'sound' (still valid since mu + |b| sigma >= mu)
    n_lo, _ = interval_bounds(gp, lo, hi, (-1.0, 0.0))
    z_lo, _ = interval_bounds(gp, lo, hi, 0.0)
    assert n_lo == z_lo
    g_lo, _ = _dense_extrema(gp, lo, hi, -1.0, np.random.default_rng(0))
    assert n_lo <= g_lo.min()


def test_smooth_bounds_are_conservative():
    gp = _random_gp(9, 2)
    lo, hi = np.array([-1.0, 0.0]), np.array([1.0, 0.5])
    e_lo, e_hi = interval_bounds(gp, lo, hi, 2.0, n_points=6)
    s_lo, s_hi = interval_bounds(gp, lo, hi, 2.0, n_points=6, smooth=0.01)
    assert s_lo <= e_lo and s_hi >= e_hi
    assert e_lo - s_lo < 0.01 * 8 and s_hi - e_hi < 0.01 * 8


# --------------------------------------------------------------------------- casadi
@pytest.mark.parametrize(
    "method, d, smooth",
    [("sound", 1, None), ("sound", 2, None), ("sound", 1, 0.05), ("sampled", 1, None), ("sampled", 2, 0.05)],
)
def test_casadi_equals_numpy_and_beta_gradient(method, d, smooth):
    gp = _random_gp(20 + d, d, t=8)
    n_pts = 9 if d == 1 else (4, 5)
    L, U = ca.SX.sym("L", d), ca.SX.sym("U", d)
    bl, bh = ca.SX.sym("bl"), ca.SX.sym("bh")
    wl, wh = interval_bounds(gp, L, U, (bl, bh), method=method, n_points=n_pts, smooth=smooth)
    f = ca.Function("f", [L, U, bl, bh], [wl, wh])
    jac = ca.Function("j", [L, U, bl, bh], [ca.jacobian(ca.vertcat(wl, wh), ca.vertcat(bl, bh))])
    rng = np.random.default_rng(d)
    for _ in range(8):
        lo = rng.uniform(-5, 4, d)
        hi = lo + rng.uniform(0, 2, d)
        b1, b2 = rng.uniform(0.1, 4, 2)
        ref = interval_bounds(gp, lo, hi, (b1, b2), method=method, n_points=n_pts, smooth=smooth)
        got = [float(v) for v in f(lo, hi, b1, b2)]
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
        J = np.array(jac(lo, hi, b1, b2))
        assert np.all(np.isfinite(J))
        assert J[0, 0] < 0 and J[1, 1] > 0 and J[0, 1] == 0 and J[1, 0] == 0
        # derivative = finite difference of the numpy bound
        eps = 1e-6
        fd = (
            interval_bounds(gp, lo, hi, (b1, b2 + eps), method=method, n_points=n_pts, smooth=smooth)[1]
            - interval_bounds(gp, lo, hi, (b1, b2 - eps), method=method, n_points=n_pts, smooth=smooth)[1]
        ) / (2 * eps)
        assert abs(fd - J[1, 1]) < 1e-4 * (1 + abs(fd))
    # a zero-width box (the boat's first stage) keeps finite derivatives
    x0 = np.full(d, 0.3)
    assert np.all(np.isfinite(np.array(jac(x0, x0, 2.0, 2.0))))
    g = ca.Function("g", [L, U, bl, bh], [ca.jacobian(ca.vertcat(wl, wh), ca.vertcat(L, U))])
    assert np.all(np.isfinite(np.array(g(x0, x0, 2.0, 2.0))))


# --------------------------------------------------------------------------- eq. (17)
def test_beta_t_and_tau_t_closed_form():
    t, eta, n, p, a, b, r = 7, 0.05, 2, 3, 1.5, 0.8, 12.0
    inner = math.sqrt(math.log(2 * p * n * a / eta))
    ref = 2 * math.log(p * t**2 * math.pi**2 / (3 * eta)) + 2 * n * math.log(t**2 * n * b * r * inner)
    assert beta_t(t, eta, n, p, a, b, r) == pytest.approx(ref, rel=1e-14)
    assert tau_t(t, eta, n, p, a, b, r) == pytest.approx(n * t**2 * b * r * inner, rel=1e-14)
    # monotone in t, decreasing in eta
    assert beta_t(8, eta, n, p, a, b, r) > beta_t(7, eta, n, p, a, b, r)
    assert beta_t(7, 0.01, n, p, a, b, r) > beta_t(7, 0.1, n, p, a, b, r)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(eta=0.0), "eta"),
        (dict(eta=1.0), "eta"),
        (dict(eta=-0.5), "eta"),
        (dict(t=0.5), "t must be"),
        (dict(a=0.0), "a must be positive"),
        (dict(b=-1.0), "b must be positive"),
        (dict(r=0.0), "r must be positive"),
        (dict(n=0), "n must be a positive integer"),
        (dict(p=1.5), "p must be a positive integer"),
        (dict(a=1e-6), "log"),
    ],
)
def test_beta_t_bad_input(kwargs, match):
    args = dict(t=3, eta=0.1, n=1, p=2, a=1.0, b=1.0, r=5.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        beta_t(**args)
    with pytest.raises(ValueError, match=match):
        tau_t(**args)


# --------------------------------------------------------------------------- chance constraint
def test_coverage_probability_numpy_casadi_and_inverse():
    assert coverage_probability(3.0, 3.0) == pytest.approx(0.9973002039367398, abs=1e-12)
    assert coverage_probability(0.0, 3.0) == pytest.approx(stats.norm.cdf(3) - 0.5, abs=1e-14)
    bl, bh = np.array([0.0, 1.0, 2.5]), np.array([1.0, 1.0, 0.3])
    np.testing.assert_allclose(coverage_probability(bl, bh), stats.norm.cdf(bh) - stats.norm.cdf(-bl), atol=1e-14)
    x = ca.SX.sym("x", 2)
    c = coverage_probability(x[0], x[1])
    f = ca.Function("f", [x], [c, ca.gradient(c, x)])
    val, grad = f([0.7, 1.9])
    assert float(val) == pytest.approx(coverage_probability(0.7, 1.9), abs=1e-14)
    np.testing.assert_allclose(np.array(grad).ravel(), stats.norm.pdf([0.7, 1.9]), atol=1e-14)
    for prob in [0.0, 0.4, 0.5, 0.9973, 0.999]:
        b = symmetric_beta(prob)
        assert coverage_probability(b, b) == pytest.approx(prob, abs=1e-12)
    assert symmetric_beta(0.9973002039367398) == pytest.approx(3.0, abs=1e-9)
    assert 0.5 * (erf(1 / math.sqrt(2)) * 2) == pytest.approx(coverage_probability(1.0, 1.0))
    for bad in [-0.1, 1.0, np.nan]:
        with pytest.raises(ValueError, match="prob"):
            symmetric_beta(bad)


def test_coverage_probability_is_per_point_not_joint():
    """Posterior draws at ONE point fall in [mu - b_lo s, mu + b_hi s] at the rate
    coverage_probability(b_lo, b_hi); jointly over a box of points the rate is lower."""
    rng = np.random.default_rng(99)
    gp = GaussianProcess(1.0, 2.0, 1e-2).fit([0.0, 1.0, 2.0], [0.5, -0.3, 0.1])
    pts = np.linspace(3.0, 8.0, 40)
    m, s = gp.predict(pts)
    Ks = 2.0 * np.exp(-0.5 * (pts[:, None] - gp.X[:, 0][None, :]) ** 2)
    Kss = 2.0 * np.exp(-0.5 * (pts[:, None] - pts[None, :]) ** 2)
    cov = Kss - Ks @ np.linalg.solve(gp.cholesky @ gp.cholesky.T, Ks.T)
    n = 4000
    F = m[:, None] + np.linalg.cholesky(cov + 1e-9 * np.eye(40)) @ rng.standard_normal((40, n))
    b_lo, b_hi = 0.8, 1.5
    inside = (F >= (m - b_lo * s)[:, None]) & (F <= (m + b_hi * s)[:, None])
    prob = coverage_probability(b_lo, b_hi)
    ci = stats.binomtest(int(inside[0].sum()), n).proportion_ci(0.99, method="exact")
    assert ci.low <= prob <= ci.high, (prob, ci)
    joint = inside.all(axis=0).mean()
    assert joint < prob - 0.1, (joint, prob)


# --------------------------------------------------------------------------- eqs. (18)-(21)
def test_paper_method_matches_brute_force():
    gp = _random_gp(31, 1)
    dom = (np.array([-5.0]), np.array([5.0]))
    t, tau = 4, 37.3
    lo, hi = np.array([-1.234]), np.array([0.77])
    w_lo, w_hi = interval_bounds(gp, lo, hi, 2.0, method="paper", domain=dom, t=t, tau=tau)
    N = math.ceil(tau)
    grid = -5.0 + np.arange(N + 1) * 10.0 / N
    k_lo = np.max(np.flatnonzero(grid <= lo[0]))
    k_hi = np.min(np.flatnonzero(grid >= hi[0]))
    m, s = gp.predict(grid[k_lo : k_hi + 1])
    assert w_lo == pytest.approx(np.min(m - 2 * s) - 1 / t**2, abs=1e-12)
    assert w_hi == pytest.approx(np.max(m + 2 * s) + 1 / t**2, abs=1e-12)
    with pytest.raises(ValueError, match="inside the domain"):
        interval_bounds(gp, [-6.0], [0.0], 2.0, method="paper", domain=dom, t=t, tau=tau)
    with pytest.raises(ValueError, match="needs domain"):
        interval_bounds(gp, lo, hi, 2.0, method="paper")
    with pytest.raises(TypeError, match="numeric"):
        interval_bounds(gp, ca.SX.sym("l"), ca.SX.sym("u"), 2.0, method="paper", domain=dom, t=t, tau=tau)


def _prior_draws(ls, sf, X_obs, grid, n_draws, rng):
    pts = np.concatenate([X_obs, grid])
    K = sf * np.exp(-0.5 * ((pts[:, None] - pts[None, :]) / ls) ** 2)
    L = np.linalg.cholesky(K + 1e-9 * sf * np.eye(pts.size))
    F = L @ rng.standard_normal((pts.size, n_draws))
    return F[: X_obs.size], F[X_obs.size :]


def _coverage_experiment(beta, n_draws, seed, method="paper"):
    """Fraction of prior draws f for which (10) holds on 5 boxes tiling D (checked on a dense grid)."""
    rng = np.random.default_rng(seed)
    ls, sf, noise, r, t, eta = 1.0, 1.0, 1e-2, 10.0, 10, 0.05
    X_obs = rng.uniform(0, r, t)
    dense = np.linspace(0, r, 401)
    F_obs, F_dense = _prior_draws(ls, sf, X_obs, dense, n_draws, rng)
    # assumption (16) for f' ~ GP(0, sf/l^2): P(sup|f'| > L) <= 2 exp(-(L - E)^2 / (2 sf/l^2)) (Borell-TIS),
    # E = E sup f' estimated with a margin; then a = 2 exp(E^2 l^2 / (2 sf)) (b^2 = 4 sf / l^2) dominates it.
    E = 3.5
    b = 2.0 * math.sqrt(sf) / ls
    a = 2.0 * math.exp(E**2 * ls**2 / (2.0 * sf))
    bt = beta_t(t, eta, 1, 1, a, b, r)
    tau = tau_t(t, eta, 1, 1, a, b, r)
    mult = math.sqrt(bt) if beta is None else beta
    edges = np.linspace(0, r, 6)
    ok = 0
    for j in range(n_draws):
        y = F_obs[:, j] + math.sqrt(noise) * rng.standard_normal(t)
        gp = GaussianProcess(ls, sf, noise).fit(X_obs, y)
        good = True
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            kw = dict(domain=([0.0], [r]), t=t, tau=tau) if method == "paper" else {}
            w_lo, w_hi = interval_bounds(gp, [lo], [hi], mult, method=method, **kw)
            sel = (dense >= lo) & (dense <= hi)
            if np.any(F_dense[sel, j] < w_lo) or np.any(F_dense[sel, j] > w_hi):
                good = False
                break
        ok += good
    ci = stats.binomtest(ok, n_draws).proportion_ci(0.95, method="exact")
    return ok, ci, mult, eta


def test_eq22_coverage_with_beta_t_from_eq17():
    """Prior draws stay inside the gamma bounds (20)-(21) with sqrt(beta_t) in >= 1 - eta of the draws."""
    n = 500
    ok, ci, mult, eta = _coverage_experiment(None, n, seed=2024)
    msg = f"{ok}/{n} draws inside, 95% Clopper-Pearson CI [{ci.low:.4f}, {ci.high:.4f}], sqrt(beta_t)={mult:.2f}"
    assert ok / n >= 1 - eta, msg
    assert ci.high >= 1 - eta, msg


def test_coverage_experiment_has_power():
    """The same experiment with a small multiplier (0.5, no 1/t^2 help from 'sound') fails often,
    so the coverage test above could fail."""
    n = 200
    ok, ci, _, eta = _coverage_experiment(0.5, n, seed=7, method="sound")
    assert ci.high < 1 - eta, f"{ok}/{n} inside, CI [{ci.low:.3f}, {ci.high:.3f}]"


def test_bad_interval_input():
    gp = _random_gp(3, 1)
    with pytest.raises(ValueError, match="method"):
        interval_bounds(gp, [0.0], [1.0], 1.0, method="exact")
    with pytest.raises(ValueError, match="lower must have 1 entries"):
        interval_bounds(gp, [0.0, 1.0], [1.0], 1.0)
    with pytest.raises(ValueError, match="upper must be finite"):
        interval_bounds(gp, [0.0], [np.nan], 1.0)
    with pytest.raises(ValueError, match="beta must be finite"):
        interval_bounds(gp, [0.0], [1.0], np.inf)
    with pytest.raises(ValueError, match="n_points must be >= 2"):
        interval_bounds(gp, [0.0], [1.0], 1.0, n_points=1)
    with pytest.raises(ValueError, match="smooth"):
        interval_bounds(gp, [0.0], [1.0], 1.0, smooth=-1.0)
    with pytest.raises(TypeError, match="GaussianProcess"):
        interval_bounds("gp", [0.0], [1.0], 1.0)


@pytest.mark.slow
def test_eq22_coverage_large():
    """Slow version: 2000 draws, eqs. (20)-(21) and the sound bound with sqrt(beta_t)."""
    for method in ("paper", "sound"):
        ok, ci, mult, eta = _coverage_experiment(None, 2000, seed=77, method=method)
        assert ok / 2000 >= 1 - eta, f"{method}: {ok}/2000, CI [{ci.low:.4f}, {ci.high:.4f}], sqrt(beta_t)={mult:.2f}"
