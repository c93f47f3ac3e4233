"""DisturbanceModel (eqs. 11, 25) and the parametric CasADi bounds built once."""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc.boxes import Box
from verimpc.gp import DisturbanceModel, GaussianProcess, ParametricBounds, interval_bounds
from verimpc.models.fields import BOAT_GP, MULTIROTOR_GP, boat_river, multirotor_wind


def _boat_model(n_extra=0, seed=0):
    """The boat's learner: g_x(x) -> state 2, g_y(y) -> state 3, initial data of case_studies.md §1."""
    gx, gy = boat_river()
    m = DisturbanceModel([GaussianProcess(*BOAT_GP), GaussianProcess(*BOAT_GP)], [2, 3], ["g_x", "g_y"])
    pts = [(-1.0, 13.0), (0.0, 14.0), (1.0, 15.0)]
    rng = np.random.default_rng(seed)
    pts += [tuple(rng.uniform([-2, -5], [12, 15])) for _ in range(n_extra)]
    for x, y in pts:
        m.observe([0.0, 0.0, x, y], [float(gx(np.array([x]))), float(gy(np.array([y])))])
    return m, gx, gy


BOAT_DOMAIN = Box([-10.0, -20.0, -4.0, -7.0], [10.0, 20.0, 14.0, 17.0])


def _model_2d(seed=0, t=10):
    """A 2-D input component (the icy vehicle's g(X, Y)) next to a 1-D one."""
    rng = np.random.default_rng(seed)
    g2 = GaussianProcess([1.5, 2.5], 2.0, 1e-3).fit(rng.uniform(0, 5, (t, 2)), rng.uniform(-2, 2, t))
    g1 = GaussianProcess(1.0, 1.0, 1e-2).fit(rng.uniform(0, 5, (t, 1)), rng.uniform(-1, 1, t))
    return DisturbanceModel([g2, g1], [(0, 1), 2], ["g_xy", "g_z"])


# --------------------------------------------------------------------------- model
def test_observe_predict_and_copy():
    m, gx, gy = _boat_model()
    assert m.p == 2 and m.inputs == [(2,), (3,)]
    states = np.array([[1.0, 0.2, 0.5, 14.2], [0.0, 0.0, 3.0, 2.0]])
    mean, std = m.predict(states)
    assert mean.shape == (2, 2) and std.shape == (2, 2)
    ref0 = m.gps[0].predict([[0.5], [3.0]])
    np.testing.assert_allclose(mean[:, 0], ref0[0])
    np.testing.assert_allclose(std[:, 0], ref0[1])
    c = m.copy()
    c.observe([0, 0, 5.0, 5.0], [1.0, 2.0])
    assert c.gps[0].n_observations == 4 and m.gps[0].n_observations == 3
    # observations are exact truth at the state coordinates
    assert abs(m.predict([[0, 0, 0.0, 14.0]])[0][0, 0] - float(gx(np.array([0.0])))) < 1e-3


def test_bounds_per_component_and_separate_betas():
    m, _, _ = _boat_model(n_extra=4)
    lo, hi = np.array([0.0, -0.1, 0.2, 12.0]), np.array([1.0, 0.1, 0.9, 13.5])
    w_lo, w_hi = m.bounds(lo, hi, [1.0, 2.0], [3.0, 0.5], n_points=7)
    for i, (idx, bl, bh) in enumerate([(2, 1.0, 3.0), (3, 2.0, 0.5)]):
        ref = interval_bounds(m.gps[i], lo[[idx]], hi[[idx]], (bl, bh), n_points=7)
        assert (w_lo[i], w_hi[i]) == pytest.approx(ref, abs=1e-14)
    # casadi version with symbolic corners and betas equals numpy
    L, U, bl, bh = ca.SX.sym("L", 4), ca.SX.sym("U", 4), ca.SX.sym("bl", 2), ca.SX.sym("bh", 2)
    f = ca.Function("f", [L, U, bl, bh], list(m.bounds(L, U, bl, bh, n_points=7)))
    got = f(lo, hi, [1.0, 2.0], [3.0, 0.5])
    np.testing.assert_allclose(np.array(got[0]).ravel(), w_lo, atol=1e-10)
    np.testing.assert_allclose(np.array(got[1]).ravel(), w_hi, atol=1e-10)
    # w_bounds callable (eq. 11) with the default sound method
    wb = m.w_bounds(beta=3.0)
    a, b = wb(lo, hi)
    ref = m.bounds(lo, hi, 3.0, 3.0)
    np.testing.assert_array_equal(a, ref[0])
    np.testing.assert_array_equal(b, ref[1])


def test_w_bounds_in_embedding_tube():
    from verimpc.models import boat
    from verimpc.reach import embedding_tube

    m, _, _ = _boat_model(n_extra=3)
    sysm = boat()
    box0 = Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0])
    tube = embedding_tube(sysm, box0, np.array([[5.0, 0.1], [5.0, -0.1]]), 0.2, m.w_bounds(beta=3.0), substeps=3)
    assert tube.success
    assert np.all(tube.upper - tube.lower >= -1e-9)


def test_bad_model_input():
    gp = GaussianProcess(1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="one entry per GP"):
        DisturbanceModel([gp, gp.copy()], [0])
    with pytest.raises(ValueError, match="non-negative state indices"):
        DisturbanceModel([gp], [-1])
    with pytest.raises(ValueError, match="input dimension"):
        DisturbanceModel([GaussianProcess([1.0, 2.0], 1.0, 0.1)], [0])
    with pytest.raises(TypeError, match="GaussianProcess"):
        DisturbanceModel(["gp"], [0])
    m = DisturbanceModel([gp], [(2,)])
    with pytest.raises(ValueError, match="w must have p = 1"):
        m.observe([0, 0, 1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="at least 3 entries"):
        m.observe([0, 1.0], [1.0])
    with pytest.raises(ValueError, match="NaN"):
        m.observe([0, 0, np.nan], [1.0])
    with pytest.raises(ValueError, match="beta_lo must be a scalar or have 1"):
        m.bounds([0, 0, 0.0], [0, 0, 1.0], [1.0, 2.0])


# --------------------------------------------------------------------------- parametric
@pytest.fixture(scope="module")
def boat_pb():
    m, _, _ = _boat_model(n_extra=5, seed=3)
    pb = m.parametric(BOAT_DOMAIN)
    fn = pb.function()
    return m, pb, fn


def _dense_truth(gp, lo, hi, b_lo, b_hi, rng, k=400):
    d = lo.size
    pts = lo + (hi - lo) * rng.random((k, d))
    pts = np.vstack([pts, lo, hi])
    mu, s = gp.predict(pts)
    return np.min(mu - b_lo * s), np.max(mu + b_hi * s)


def test_parametric_numpy_equals_casadi(boat_pb):
    m, pb, fn = boat_pb
    v = pb.values()
    assert v.shape == (pb.n_params,)
    rng = np.random.default_rng(0)
    for k in range(12):
        lo = rng.uniform(BOAT_DOMAIN.lower - 3, BOAT_DOMAIN.upper)
        hi = lo + rng.uniform(0, 4, 4) * (k % 3 != 0)
        bl, bh = rng.uniform(0, 3.5, 2), rng.uniform(0, 3.5, 2)
        a = pb.bounds(lo, hi, v, bl, bh)
        b = fn(lo, hi, v, bl, bh)
        np.testing.assert_allclose(np.array(b[0]).ravel(), a[0], rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(np.array(b[1]).ravel(), a[1], rtol=1e-11, atol=1e-11)


@settings(max_examples=30)
@given(
    lo=st.lists(st.floats(-9.0, 18.0), min_size=2, max_size=2),
    width=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
    beta_lo=st.floats(0.0, 4.0),
    beta_hi=st.floats(0.0, 4.0),
)
def test_parametric_sound_contains_truth(boat_pb, lo, width, beta_lo, beta_hi):
    """Boxes inside, partly outside and wholly outside the domain (x in [-4, 14], y in [-7, 17])."""
    m, pb, _ = boat_pb
    v = pb.values()
    lo_s = np.array([0.0, 0.0, lo[0], lo[1]])
    hi_s = lo_s + np.array([0.1, 0.1, 8.0 * width[0] ** 2, 8.0 * width[1] ** 2])
    w_lo, w_hi = pb.bounds(lo_s, hi_s, v, beta_lo, beta_hi)
    rng = np.random.default_rng(0)
    for i, idx in enumerate([2, 3]):
        t_lo, t_hi = _dense_truth(m.gps[i], lo_s[[idx]], hi_s[[idx]], beta_lo, beta_hi, rng)
        assert w_lo[i] <= t_lo and w_hi[i] >= t_hi


def test_parametric_within_slack_of_direct_sound(boat_pb):
    m, pb, _ = boat_pb
    v = pb.values()
    rng = np.random.default_rng(1)
    slack = pb.slack(3.0, v)
    assert np.all(slack < 0.1)  # documented looseness of the default 1001-node tables
    worst = 0.0
    for _ in range(25):
        lo = rng.uniform(BOAT_DOMAIN.lower, BOAT_DOMAIN.upper - 2)
        hi = lo + rng.uniform(0, 2, 4)
        w_lo, w_hi = pb.bounds(lo, hi, v, 3.0)
        for i, idx in enumerate([2, 3]):
            d_lo, d_hi = interval_bounds(m.gps[i], lo[[idx]], hi[[idx]], 3.0, n_points=11)
            assert d_lo - slack[i] <= w_lo[i] and w_hi[i] <= d_hi + slack[i]
            t_lo, t_hi = _dense_truth(m.gps[i], lo[[idx]], hi[[idx]], 3.0, 3.0, rng)
            assert w_lo[i] <= t_lo and w_hi[i] >= t_hi
            worst = max(worst, t_lo - w_lo[i], w_hi[i] - t_hi)
    assert worst < 0.5  # sound but not useless at 11 samples


def test_parametric_built_once_follows_data():
    m, gx, gy = _boat_model()
    pb = m.parametric(BOAT_DOMAIN, resolution=301)
    fn = pb.function()
    lo, hi = np.array([0, 0, 5.0, 3.0]), np.array([0, 0, 5.5, 3.4])
    before = [np.array(a).ravel() for a in fn(lo, hi, pb.values(), 3.0, 3.0)]
    for x, y in [(5.2, 3.1), (5.4, 3.3), (4.9, 2.9)]:
        m.observe([0, 0, x, y], [float(gx(np.array([x]))), float(gy(np.array([y])))])
    after = [np.array(a).ravel() for a in fn(lo, hi, pb.values(), 3.0, 3.0)]
    assert np.all(after[1] - after[0] < 0.5 * (before[1] - before[0]))  # the data shrank the bounds
    fresh = m.copy().parametric(BOAT_DOMAIN, resolution=301)
    ref = fresh.bounds(lo, hi, fresh.values(), 3.0, 3.0)
    np.testing.assert_allclose(after[0], ref[0], atol=1e-10)
    np.testing.assert_allclose(after[1], ref[1], atol=1e-10)


def test_parametric_graph_size_independent_of_data():
    """One call node per component per call; the graph does not grow with t."""
    sizes = []
    for n_extra in (0, 150):
        m, _, _ = _boat_model(n_extra=n_extra)
        pb = m.parametric(BOAT_DOMAIN, resolution=201)
        L, U, P = ca.SX.sym("L", 4), ca.SX.sym("U", 4), ca.SX.sym("P", pb.n_params)
        outs = [pb.bounds(L + k, U + k, P, 3.0) for k in range(5)]
        f = ca.Function("f", [L, U, P], [ca.vertcat(*[ca.vertcat(*o) for o in outs])])
        sizes.append((f.n_instructions(), pb.components[0].fn.n_instructions(), pb.n_params))
    assert sizes[0] == sizes[1]


def test_parametric_smooth_sampled_and_mean_std(boat_pb):
    m, pb, _ = boat_pb
    v = pb.values()
    lo, hi = np.array([0, 0, 1.0, 2.0]), np.array([0, 0, 2.5, 4.0])
    sm = m.parametric(BOAT_DOMAIN, smooth=0.02)
    vs = sm.values()
    np.testing.assert_array_equal(vs, v)
    e = pb.bounds(lo, hi, v, 2.0)
    s = sm.bounds(lo, hi, vs, 2.0)
    assert np.all(s[0] <= e[0]) and np.all(s[1] >= e[1])
    assert np.all(e[0] - s[0] < 0.02 * 6) and np.all(s[1] - e[1] < 0.02 * 6)
    # smooth casadi bound has finite, nonzero beta derivatives, also for a zero-width box
    L, U, bb = ca.SX.sym("L", 4), ca.SX.sym("U", 4), ca.SX.sym("b")
    P = ca.SX.sym("P", sm.n_params)
    wl, wh = sm.bounds(L, U, P, bb, bb)
    J = ca.Function("J", [L, U, P, bb], [ca.jacobian(ca.vertcat(wl, wh), ca.vertcat(bb, L, U))])
    for a, b in [(lo, hi), (lo, lo)]:
        Jv = np.array(J(a, b, vs, 2.0))
        assert np.all(np.isfinite(Jv)) and np.all(Jv[:2, 0] < 0) and np.all(Jv[2:, 0] > 0)
    # sampled parametric ~ direct sampled (table interpolation only)
    sp = m.parametric(BOAT_DOMAIN, method="sampled")
    a = sp.bounds(lo, hi, sp.values(), 3.0)
    for i, idx in enumerate([2, 3]):
        ref = interval_bounds(m.gps[i], lo[[idx]], hi[[idx]], 3.0, method="sampled")
        assert abs(a[0][i] - ref[0]) < 0.05 and abs(a[1][i] - ref[1]) < 0.05
    # mean_std (numpy and casadi) ~ predict
    s_sym = ca.SX.sym("s")
    ms = ca.Function("ms", [s_sym, P], list(pb.mean_std(1, s_sym, P)))
    for q in [-6.5, 0.3, 7.77, 16.9]:
        mu, sd = pb.mean_std(1, [q], v)
        ref = m.gps[1].predict([q])
        assert abs(mu - ref[0][0]) < 1e-3 and abs(sd - ref[1][0]) < 1e-2
        c = ms(q, v)
        assert abs(float(c[0]) - mu) < 1e-12 and abs(float(c[1]) - sd) < 1e-12


def test_parametric_2d_component():
    m = _model_2d()
    dom = Box([0.0, 0.0, 0.0], [5.0, 5.0, 5.0])
    pb = m.parametric(dom, resolution=41, n_samples=5)
    v = pb.values()
    fn = pb.function()
    rng = np.random.default_rng(5)
    for _ in range(10):
        lo = rng.uniform(-1.0, 5.0, 3)
        hi = lo + rng.uniform(0, 1.5, 3)
        b = rng.uniform(0, 3)
        w_lo, w_hi = pb.bounds(lo, hi, v, b)
        got = fn(lo, hi, v, b, b)
        np.testing.assert_allclose(np.array(got[0]).ravel(), w_lo, rtol=1e-11, atol=1e-11)
        for i, idx in enumerate([[0, 1], [2]]):
            t_lo, t_hi = _dense_truth(m.gps[i], lo[idx], hi[idx], b, b, rng)
            assert w_lo[i] <= t_lo and w_hi[i] >= t_hi


def test_parametric_tube_function_matches_numpy_tube():
    """The parametric bounds inside embedding_tube_function equal the numpy tube with the same bounds."""
    from verimpc.models import planar_multirotor
    from verimpc.reach import embedding_tube, embedding_tube_function

    g1, g2 = multirotor_wind(501)
    m = DisturbanceModel([GaussianProcess(*MULTIROTOR_GP), GaussianProcess(*MULTIROTOR_GP)], [2, 2])
    for z in [0.0, 1.0, 2.0, 3.0]:
        m.observe([0, 0, z, 0, 0, 0], [float(g1(np.array([z]))), float(g2(np.array([z])))])
    dom = Box([-50.0] * 6, [50.0] * 6)
    pb = m.parametric(dom, resolution=501)
    wb, n_par = pb.tube_bounds(n_beta=1)
    sysm = planar_multirotor()
    F = embedding_tube_function(sysm, 3, 0.2, wb, substeps=2, n_params=n_par)
    v = pb.values()
    x0 = np.array([-4.5, 0, 3.0, 0, 0, 0])
    U = np.array([[10.0, 0.5], [9.0, -0.5], [11.0, 0.0]])
    lo, hi = F(x0, x0, U, np.r_[v, 2.0, 1.0])
    tube = embedding_tube(sysm, Box(x0, x0), U, 0.2, lambda a, b: pb.bounds(a, b, v, 2.0, 1.0), substeps=2)
    np.testing.assert_allclose(np.array(lo), tube.lower, atol=1e-9)
    np.testing.assert_allclose(np.array(hi), tube.upper, atol=1e-9)


def test_bad_parametric_input():
    m, _, _ = _boat_model()
    with pytest.raises(TypeError, match="Box"):
        ParametricBounds(m, ([0] * 4, [1] * 4))
    with pytest.raises(ValueError, match="positive width"):
        m.parametric(Box([0, 0, 1.0, 0], [1, 1, 1.0, 1]))
    with pytest.raises(ValueError, match="finite"):
        m.parametric(Box([0, 0, -np.inf, 0], [1, 1, 1.0, 1], allow_inf=True))
    with pytest.raises(ValueError, match="method"):
        m.parametric(BOAT_DOMAIN, method="paper")
    with pytest.raises(ValueError, match="dimension"):
        m.parametric(Box([0, 0], [1, 1]))
    pb = m.parametric(BOAT_DOMAIN, resolution=11)
    with pytest.raises(ValueError, match="n_params"):
        pb.bounds(np.zeros(4), np.ones(4), np.zeros(3))
    with pytest.raises(ValueError, match="lower must have 4"):
        pb.bounds(np.zeros(3), np.ones(4), pb.values())
    with pytest.raises(ValueError, match="resolution must be >= 2"):
        m.parametric(BOAT_DOMAIN, resolution=1)
    with pytest.raises(ValueError, match="smooth"):
        m.parametric(BOAT_DOMAIN, smooth=0.0)
    assert math.isfinite(pb.slack(3.0).sum())


def test_paper_method_through_model_projects_domain():
    m, _, _ = _boat_model(n_extra=2)
    lo, hi = np.array([0, 0, 1.0, 2.0]), np.array([0, 0, 1.5, 2.2])
    w_lo, w_hi = m.bounds(lo, hi, 2.0, method="paper", domain=BOAT_DOMAIN, t=5, tau=200.0)
    for i, idx in enumerate([2, 3]):
        ref = interval_bounds(
            m.gps[i],
            lo[[idx]],
            hi[[idx]],
            2.0,
            "paper",
            domain=([BOAT_DOMAIN.lower[idx]], [BOAT_DOMAIN.upper[idx]]),
            t=5,
            tau=200.0,
        )
        assert (w_lo[i], w_hi[i]) == pytest.approx(ref, abs=1e-14)
