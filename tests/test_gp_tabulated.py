"""TabulatedBounds: guaranteed table-based gamma bounds (eqs. 18-19, 25), the
sound_bounds(domain=...) façade, GP data versions and the BLAS thread helper."""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc.boxes import Box
from verimpc.gp import (
    DisturbanceModel,
    GaussianProcess,
    IntervalBounds,
    TabulatedBounds,
    disturbance_bounds,
    interval_bounds,
    sound_bounds,
)
from verimpc.models.fields import BOAT_GP, boat_river
from verimpc.reach import embedding_tube

# state (a, b, c, unused): component 0 is a 1-D GP of b, component 1 a 2-D GP of (a, c)
DOMAIN = Box([-3.0, -4.0, -2.0, -1.0], [3.0, 4.0, 2.0, 1.0])


def _model(seed, t1=12, t2=10):
    rng = np.random.default_rng(seed)
    g1 = GaussianProcess(rng.uniform(0.6, 2.0), rng.uniform(0.5, 4.0), 10 ** rng.uniform(-5, -2))
    g1.fit(rng.uniform(-4, 4, (t1, 1)), rng.uniform(-2, 2, t1))
    g2 = GaussianProcess(rng.uniform(0.8, 2.0, 2), rng.uniform(0.5, 3.0), 10 ** rng.uniform(-4, -2))
    g2.fit(rng.uniform([-3, -2], [3, 2], (t2, 2)), rng.uniform(-2, 2, t2))
    return DisturbanceModel([g1, g2], [1, (0, 2)], ["g_b", "g_ac"])


def _dense(model, lo, hi, beta_lo, beta_hi, rng, k=600):
    """Per component: min of mu - beta_lo sigma and max of mu + beta_hi sigma over k random
    points of the box, its corners and its centre (exact posterior)."""
    n = lo.size
    pts = lo + (hi - lo) * rng.random((k, n))
    corners = np.array(np.meshgrid(*[[lo[i], hi[i]] for i in range(n)], indexing="ij")).reshape(n, -1).T
    pts = np.vstack([pts, corners, 0.5 * (lo + hi)])
    mean, std = model.predict(pts)
    return (mean - np.asarray(beta_lo) * std).min(axis=0), (mean + np.asarray(beta_hi) * std).max(axis=0)


def _boat_model(n_extra=20, seed=0):
    gx, gy = boat_river()
    m = DisturbanceModel([GaussianProcess(*BOAT_GP), GaussianProcess(*BOAT_GP)], [2, 3], ["g_x", "g_y"])
    rng = np.random.default_rng(seed)
    pts = [(-1.0, 13.0), (0.0, 14.0), (1.0, 15.0)] + [tuple(rng.uniform([-2, -5], [12, 15])) for _ in range(n_extra)]
    for x, y in pts:
        m.observe([0.0, 0.0, x, y], [float(gx(np.array([x]))), float(gy(np.array([y])))])
    return m


BOAT_DOMAIN = Box([-10.0, -20.0, -6.0, -8.0], [10.0, 20.0, 16.0, 18.0])


# --------------------------------------------------------------------------- soundness
@settings(max_examples=40)
@given(
    seed=st.integers(0, 5_000),
    frac=st.lists(st.floats(-1.4, 1.4), min_size=3, max_size=3),
    width=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
    beta_lo=st.floats(-0.5, 4.0),
    beta_hi=st.floats(-0.5, 4.0),
    outside=st.sampled_from(["lipschitz", "interval"]),
    swap=st.booleans(),
    spacing=st.sampled_from([0.05, 0.3, 1.0]),
)
def test_sound_on_random_boxes_inside_and_partly_outside(seed, frac, width, beta_lo, beta_hi, outside, swap, spacing):
    """Whole random boxes (corners up to 40 % beyond the domain, widths up to 4 units): the
    bounds contain mu -/+ beta sigma at 600 random points + corners of the box, per component.
    Coarse tables (up to one lengthscale per cell) make the between-node margins matter."""
    model = _model(seed)
    tb = TabulatedBounds(model, DOMAIN, spacing=spacing, outside=outside)
    half = 0.5 * (DOMAIN.upper[:3] - DOMAIN.lower[:3])
    lo3 = DOMAIN.center[:3] + np.asarray(frac) * half
    hi3 = lo3 + 4.0 * np.asarray(width) ** 2
    lo, hi = np.append(lo3, 0.0), np.append(hi3, 0.5)
    w_lo, w_hi = tb.bounds(hi, lo, beta_lo, beta_hi) if swap else tb.bounds(lo, hi, beta_lo, beta_hi)
    b_lo, b_hi = max(beta_lo, 0.0), max(beta_hi, 0.0)  # a negative multiplier acts as 0
    g_lo, g_hi = _dense(model, lo, hi, b_lo, b_hi, np.random.default_rng(seed + 7))
    assert np.all(w_lo <= g_lo), (w_lo, g_lo)
    assert np.all(w_hi >= g_hi), (w_hi, g_hi)
    # never looser than the prior-based global bound
    for i, gp in enumerate(model.gps):
        c = tb._components[i].const
        assert w_lo[i] >= -c.sup_mu - c.eps_mu - b_lo * math.sqrt(gp.signal_variance) - 1e-12
        assert w_hi[i] <= c.sup_mu + c.eps_mu + b_hi * math.sqrt(gp.signal_variance) + 1e-12


def test_sound_many_points_default_spacing_fixed_seed():
    """Deterministic >= 10^4-point check with the default tables (1-D: 0.01 l, 2-D: 0.05 l),
    including degenerate boxes exactly on grid nodes and boxes spanning the whole domain."""
    rng = np.random.default_rng(11)
    violations, checked = 0, 0
    for k in range(10):
        model = _model(100 + k)
        tb = TabulatedBounds(model, DOMAIN)
        beta = rng.uniform(0, 4)
        comp0 = tb._components[0]
        node = comp0.axes[0][rng.integers(0, comp0.G[0])]
        boxes = [
            (np.array([0.1, node, 0.2, 0.0]), np.array([0.1, node, 0.2, 0.0])),  # a point on a node
            (DOMAIN.lower.copy(), DOMAIN.upper.copy()),
        ]
        for _ in range(3):
            lo = rng.uniform(DOMAIN.lower, DOMAIN.upper)
            boxes.append((lo, np.minimum(lo + rng.uniform(0, 2.5, 4), DOMAIN.upper)))
        for lo, hi in boxes:
            w_lo, w_hi = tb.bounds(lo, hi, beta)
            g_lo, g_hi = _dense(model, lo, hi, beta, beta, rng, k=500)
            violations += int(np.sum(g_lo < w_lo) + np.sum(g_hi > w_hi))
            checked += 2 * 503
    assert checked >= 10_000
    assert violations == 0


def test_infinite_and_far_outside_boxes_get_global_bounds():
    model = _model(3)
    for outside in ("lipschitz", "interval"):
        tb = TabulatedBounds(model, DOMAIN, outside=outside)
        lo = np.array([-np.inf, -1.0, 0.0, 0.0])
        hi = np.array([1.0, np.inf, 0.5, 0.0])
        w_lo, w_hi = tb.bounds(lo, hi, 2.0)
        for i in range(2):
            c = tb._components[i].const
            assert w_lo[i] == pytest.approx(-c.sup_mu - c.eps_mu - 2.0 * c.sup_sigma, rel=1e-12)
            assert w_hi[i] == pytest.approx(c.sup_mu + c.eps_mu + 2.0 * c.sup_sigma, rel=1e-12)
    # a box far from the domain (and the data): sound, bounded by the global bound
    tb = TabulatedBounds(model, DOMAIN)
    lo, hi = np.array([20.0, 30.0, 20.0, 0.0]), np.array([21.0, 31.0, 21.0, 0.0])
    w_lo, w_hi = tb.bounds(lo, hi, 3.0)
    g_lo, g_hi = _dense(model, lo, hi, 3.0, 3.0, np.random.default_rng(0))
    assert np.all(w_lo <= g_lo) and np.all(w_hi >= g_hi)
    assert np.all(np.isfinite(w_lo)) and np.all(np.isfinite(w_hi))


def test_partial_edge_cells_sound_and_never_looser_than_whole_cells():
    """1-D edge refinement: on coarse tables, the bound over a random part of a cell holds
    at 400 points of that part and is at least as tight as the whole-cell bound."""
    rng = np.random.default_rng(8)
    for seed in range(4):
        model = _model(200 + seed)
        tb = TabulatedBounds(model, DOMAIN, spacing=0.7)
        comp = tb._current(0)
        gp = model.gps[0]
        for b_lo, b_hi in ((0.0, 0.0), (2.0, 3.0), (4.0, 1.0)):
            tab = comp.cell_table(b_lo, b_hi)
            for k in range(comp.G[0] - 1):
                s0, s1 = comp.axes[0][k], comp.axes[0][k + 1]
                x0, x1 = np.sort(rng.uniform(s0, s1, 2))
                lo, hi = comp.edge(tab, k, x0, x1)
                xs = np.r_[np.linspace(x0, x1, 400), x0, x1]
                mu, sd = gp.predict(xs[:, None])
                assert lo <= np.min(mu - b_lo * sd) and hi >= np.max(mu + b_hi * sd)
                cell_lo, cell_hi = comp.range_1d(tab, k, k + 1)
                assert lo >= cell_lo and hi <= cell_hi


# --------------------------------------------------------------------------- agreement
def test_agrees_with_interval_bounds_within_documented_slack():
    """Inside the domain: interval_lo - slack <= tab_lo <= true min (and the same for the
    upper bound), with the rigorous slack of TabulatedBounds.slack; for the boat at beta = 3
    the table is in practice within the first-order cell margin beta sqrt(sf) h / (2 l) = 0.026
    (+ E_mu) of the true extremum (the 1-D edge cells remove the rounding-out term)."""
    rng = np.random.default_rng(5)
    model = _boat_model()
    tb = TabulatedBounds(model, BOAT_DOMAIN)
    s_lo, s_hi = tb.slack(3.0)
    assert np.all(s_lo > 0) and np.all(s_lo < 0.3)
    gaps = []
    for k in range(25):
        width = [0.05, 0.5, 2.0, 5.0][k % 4]
        lo = np.array([0.0, 0.0, *rng.uniform([-6, -8], [16 - width, 18 - width])])
        hi = lo + np.array([0.3, 0.1, width, width * rng.uniform(0.2, 1.0)])
        w_lo, w_hi = tb.bounds(lo, hi, 3.0)
        ref_lo, ref_hi = disturbance_bounds(model, lo, hi, 3.0, method="sound", n_points=201)
        assert np.all(ref_lo - s_lo <= w_lo) and np.all(w_hi <= ref_hi + s_hi)
        g_lo, g_hi = _dense(model, lo, hi, 3.0, 3.0, rng, k=2000)
        assert np.all(w_lo <= g_lo) and np.all(w_hi >= g_hi)
        assert np.all(g_lo - w_lo <= s_lo) and np.all(w_hi - g_hi <= s_hi)
        gaps.append(np.r_[g_lo - w_lo, w_hi - g_hi])
    assert np.max(gaps) < 0.03, np.max(gaps)


def test_sparse_and_slice_queries_agree():
    model = _boat_model(seed=2)
    a = TabulatedBounds(model, BOAT_DOMAIN, range_query="sparse")
    b = TabulatedBounds(model, BOAT_DOMAIN, range_query="slice")
    rng = np.random.default_rng(9)
    for _ in range(40):
        lo = rng.uniform(BOAT_DOMAIN.lower, BOAT_DOMAIN.upper)
        hi = lo + rng.uniform(0, 3, 4)
        np.testing.assert_array_equal(a.bounds(lo, hi, 2.5, 1.0)[0], b.bounds(lo, hi, 2.5, 1.0)[0])
        np.testing.assert_array_equal(a.bounds(lo, hi, 2.5, 1.0)[1], b.bounds(lo, hi, 2.5, 1.0)[1])


# --------------------------------------------------------------------------- rebuilds
def test_rebuild_after_observe_no_stale_table():
    model = _boat_model(n_extra=5, seed=4)
    tb = TabulatedBounds(model, BOAT_DOMAIN)
    wb = tb.w_bounds(3.0)
    lo, hi = np.array([0.0, 0.0, 6.0, 6.0]), np.array([0.0, 0.0, 6.5, 6.4])
    before = wb(lo, hi)
    v0 = [gp.data_version for gp in model.gps]
    gx, gy = boat_river()
    model.observe([0.0, 0.0, 6.2, 6.2], [float(gx(np.array([6.2]))), float(gy(np.array([6.2])))])
    assert [gp.data_version for gp in model.gps] == [v + 1 for v in v0]
    after = wb(lo, hi)
    # the new observation shrinks sigma in the box: strictly narrower bounds
    assert np.all(after[1] - after[0] < before[1] - before[0] - 1e-3)
    fresh = TabulatedBounds(model.copy(), BOAT_DOMAIN).bounds(lo, hi, 3.0)
    np.testing.assert_allclose(after[0], fresh[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(after[1], fresh[1], rtol=0, atol=1e-12)
    assert wb.table is tb  # the WBounds reads its engine's tables (no copy)
    # a refit (fit) and a replaced GP are detected too
    X, y = model.gps[0].X, model.gps[0].y
    model.gps[0].fit(X[:3], y[:3])
    refit = wb(lo, hi)
    ref = TabulatedBounds(model.copy(), BOAT_DOMAIN).bounds(lo, hi, 3.0)
    np.testing.assert_allclose(refit[0], ref[0], atol=1e-12)
    model.gps[1] = GaussianProcess(1.0, 0.5, 1e-2)  # new hyperparameters, no data
    w_lo, w_hi = wb(lo, hi)
    assert w_lo[1] == pytest.approx(-3.0 * math.sqrt(0.5), rel=1e-9)
    assert w_hi[1] == pytest.approx(3.0 * math.sqrt(0.5), rel=1e-9)


def test_data_version_counter():
    gp = GaussianProcess(1.0, 1.0, 1e-2)
    assert gp.data_version == 0
    gp.fit([[0.0], [1.0]], [0.0, 1.0])
    assert gp.data_version == 1
    gp.add_observation([2.0], 0.5)
    assert gp.data_version == 2
    c = gp.copy()
    assert c.data_version == 2
    c.add_observation([3.0], 0.1)
    assert c.data_version == 3 and gp.data_version == 2


# --------------------------------------------------------------------------- hook
def test_sound_bounds_facade_domain_and_engines():
    model = _boat_model(n_extra=8, seed=1)
    lo, hi = np.array([0.0, 0.0, 1.0, 2.0]), np.array([0.0, 0.0, 2.0, 3.5])
    fast = sound_bounds(model, domain=BOAT_DOMAIN, beta=2.0, beta_hi=3.0)
    exp = TabulatedBounds(model, BOAT_DOMAIN).bounds(lo, hi, 2.0, 3.0)
    got = fast(lo, hi)
    np.testing.assert_array_equal(got[0], exp[0])
    np.testing.assert_array_equal(got[1], exp[1])
    # per-component domains (GP input coordinates) give the same tables as the full-state box
    per = sound_bounds(model, domain=[Box([-6.0], [16.0]), Box([-8.0], [18.0])], beta=2.0, beta_hi=3.0)
    np.testing.assert_array_equal(per(lo, hi)[0], got[0])
    np.testing.assert_array_equal(per(lo, hi)[1], got[1])
    # without a domain: interval_bounds per component
    old = sound_bounds(model, beta=2.0, beta_hi=3.0)(lo, hi)
    ref = disturbance_bounds(model, lo, hi, 2.0, 3.0, "sound")
    np.testing.assert_array_equal(old[0], ref[0])
    ref0 = interval_bounds(model.gps[0], [1.0], [2.0], (2.0, 3.0))
    assert old[0][0] == ref0[0] and old[1][0] == ref0[1]
    # the two sound bounds agree within the documented slack
    s_lo, s_hi = TabulatedBounds(model, BOAT_DOMAIN).slack(2.0, 3.0)
    assert np.all(old[0] - s_lo <= got[0]) and np.all(got[1] <= old[1] + s_hi)
    # CasADi corners: the tables refuse them by name; the domain-free façade is symbolic
    L, U = ca.SX.sym("L", 4), ca.SX.sym("U", 4)
    with pytest.raises(TypeError, match="numpy corners"):
        fast(L, U)
    sym_lo, sym_hi = sound_bounds(model, beta=2.0, beta_hi=3.0)(L, U)
    f = ca.Function("f", [L, U], [sym_lo, sym_hi])
    out = f(lo, hi)
    sym_ref = disturbance_bounds(model, lo, hi, 2.0, 3.0, "sound", n_points=11)  # the symbolic default grid
    np.testing.assert_allclose(np.array(out[0]).ravel(), sym_ref[0], rtol=1e-9)
    np.testing.assert_allclose(np.array(out[1]).ravel(), sym_ref[1], rtol=1e-9)
    # options of the tabulated engine pass through, others are rejected
    coarse = sound_bounds(model, domain=BOAT_DOMAIN, beta=2.0, beta_hi=3.0, spacing=0.05)
    assert coarse.table.n_nodes[0] < fast.table.n_nodes[0]
    c_lo, c_hi = coarse(lo, hi)
    g_lo, g_hi = _dense(model, lo, hi, 2.0, 3.0, np.random.default_rng(1))
    assert np.all(c_lo <= g_lo) and np.all(c_hi >= g_hi)
    with pytest.raises(TypeError, match="n_points"):
        sound_bounds(model, domain=BOAT_DOMAIN, beta=2.0, n_points=5)
    # method="paper" still receives the (full-state) domain, projected per component
    paper = IntervalBounds(model, beta_lo=3.0, method="paper", domain=BOAT_DOMAIN, t=10.0, tau=400.0)(lo, hi)
    assert np.all(paper[0] < paper[1])


def test_tube_with_tabulated_bounds_is_close_to_interval_tube():
    """The boat tube of one plan: tabulated and interval-based sound bounds give nearly the
    same tube (they are both guaranteed; the table is at most slack looser per call)."""
    from verimpc.models import boat

    model = _boat_model(n_extra=10, seed=3)
    system = boat()
    box0 = Box([0.0, 0.0, -1.1, 13.9], [0.2, 0.1, -0.9, 14.1])
    u = np.tile([30.0, 0.05], (3, 1))
    t_fast = embedding_tube(system, box0, u, 0.2, sound_bounds(model, domain=BOAT_DOMAIN, beta=3.0), substeps=4)
    t_ref = embedding_tube(system, box0, u, 0.2, sound_bounds(model, beta=3.0), substeps=4)
    assert t_fast.success and t_ref.success
    width_fast = t_fast.upper - t_fast.lower
    width_ref = t_ref.upper - t_ref.lower
    assert np.all(width_fast >= 0)
    assert np.max(np.abs(width_fast - width_ref)) < 0.05 * (1.0 + np.max(width_ref))


# --------------------------------------------------------------------------- validation
def test_validation_errors():
    model = _model(0)
    with pytest.raises(TypeError, match="model"):
        TabulatedBounds("model", DOMAIN)
    with pytest.raises(TypeError, match="domain"):
        TabulatedBounds(model, (DOMAIN.lower, DOMAIN.upper))
    with pytest.raises(ValueError, match="one Box per"):
        TabulatedBounds(model, [Box([-1.0], [1.0])])
    with pytest.raises(ValueError, match="component 1 has dimension 1"):
        TabulatedBounds(model, [Box([-1.0], [1.0]), Box([-1.0], [1.0])])
    with pytest.raises(ValueError, match="dimension"):
        TabulatedBounds(model, Box([0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="positive width"):
        TabulatedBounds(model, Box([-1.0, 2.0, -1.0, 0.0], [1.0, 2.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="finite"):
        TabulatedBounds(model, Box([-1.0, -np.inf, -1.0, 0.0], [1.0, 1.0, 1.0, 1.0], allow_inf=True))
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="spacing"):
            TabulatedBounds(model, DOMAIN, spacing=bad)
    with pytest.raises(TypeError, match="spacing"):
        TabulatedBounds(model, DOMAIN, spacing="fine")
    with pytest.raises(ValueError, match="outside"):
        TabulatedBounds(model, DOMAIN, outside="clip")
    with pytest.raises(ValueError, match="sparse"):
        TabulatedBounds(model, DOMAIN, range_query="sparse")  # component 1 is 2-D
    tb = TabulatedBounds(model, DOMAIN, max_nodes=500)
    assert all(n <= 500 for n in tb.n_nodes)
    with pytest.raises(ValueError, match="NaN"):
        tb.bounds([0.0, np.nan, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="at least 3"):
        tb.bounds([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="beta_lo"):
        tb.bounds(np.zeros(4), np.ones(4), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="beta_hi"):
        tb.bounds(np.zeros(4), np.ones(4), 1.0, float("inf"))


def test_max_nodes_coarsening_stays_sound():
    model = _model(21)
    tb = TabulatedBounds(model, DOMAIN, max_nodes=200)
    assert tb.n_nodes[1] <= 200 and tb.n_nodes[0] <= 200
    rng = np.random.default_rng(2)
    for _ in range(5):
        lo = rng.uniform(DOMAIN.lower, DOMAIN.upper)
        hi = np.minimum(lo + rng.uniform(0, 1.5, 4), DOMAIN.upper)
        w_lo, w_hi = tb.bounds(lo, hi, 2.0)
        g_lo, g_hi = _dense(model, lo, hi, 2.0, 2.0, rng)
        assert np.all(w_lo <= g_lo) and np.all(w_hi >= g_hi)


# --------------------------------------------------------------------------- threads
def test_single_threaded_blas_limits_and_restores():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from verimpc._threads import limit_threads, single_threaded_blas

    with single_threaded_blas():  # (the first block also registers casadi's OpenBLAS)
        pass
    before = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
    with single_threaded_blas():
        inside = [p["num_threads"] for p in threadpoolctl.threadpool_info()]
        assert all(n == 1 for n in inside)
    assert [p["num_threads"] for p in threadpoolctl.threadpool_info()] == before
    with pytest.raises(RuntimeError):
        with single_threaded_blas():
            raise RuntimeError("boom")
    assert [p["num_threads"] for p in threadpoolctl.threadpool_info()] == before
    with pytest.raises(ValueError, match="positive integer"):
        with limit_threads(0):
            pass


def test_single_threaded_blas_limits_the_openblas_of_the_casadi_wheel():
    """The casadi wheel's own OpenBLAS (which MUMPS, so Ipopt, calls) is limited too, also
    when the first Ipopt solver is built inside the block, and restored after it."""
    import ctypes
    import os

    import casadi as ca

    threadpoolctl = pytest.importorskip("threadpoolctl")
    from verimpc._threads import single_threaded_blas

    path = os.path.join(os.path.dirname(ca.__file__), "libcasadi-tp-openblas.so.0")
    if not os.path.exists(path):
        pytest.skip("this casadi build has no bundled OpenBLAS")
    lib = ctypes.CDLL(path)
    before = lib.openblas_get_num_threads()
    with single_threaded_blas():
        x = ca.SX.sym("x")
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}
        sol = ca.nlpsol("threads_probe", "ipopt", {"x": x, "f": (x - 1) ** 2}, opts)(x0=0.0)
        assert float(sol["x"]) == pytest.approx(1.0)
        pools = [p for p in threadpoolctl.threadpool_info() if p["prefix"] == "libcasadi-tp-openblas"]
        assert len(pools) == 1, pools  # loaded once, under the name MUMPS links against
        assert pools[0]["num_threads"] == 1
        assert lib.openblas_get_num_threads() == 1
    assert lib.openblas_get_num_threads() == before
