"""Case-study models (Sec. 8, eqs. 45-46 and 50-51) and their true disturbance fields.

The decomposition functions are checked against the four conditions of Sec. 5.1 on
random pairs ``(x, xh)``, ``(w, wh)`` of the whole space (ordered or not, with ties):

1. ``delta(x, u, w, x, w) = f(x, u, w)``;
2. ``d delta_i / d x_j >= 0`` for ``i != j``;
3. ``d delta_i / d xh_j <= 0`` for all ``i, j``;
4. ``d delta_i / d w_k >= 0`` and ``d delta_i / d wh_k <= 0``;

by central finite differences and by monotone sampling (a finite move of one
coordinate up: a monotone function's difference quotient has the right sign for every
step, so no smoothness is needed).  The joint embeddings (both halves of eq. (7) in
one pass, used by the tubes) must equal the per-half deltas on every backend.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from decomposition_conditions import assert_sign_conditions  # tests/decomposition_conditions.py
from hypothesis import given
from hypothesis import strategies as st

from verimpc import Box, MixedMonotoneSystem, embedding_rhs, embedding_tube
from verimpc.models import GRAVITY, MEAN_FLOW, boat, boat_river, multirotor_wind, planar_multirotor
from verimpc.models.fields import BOAT_GP, MULTIROTOR_GP

SYSTEMS = {"boat": boat(), "multirotor": planar_multirotor()}
# half-widths of the sampling ranges of x, u and w per system (whole space, generous)
RANGES = {
    "boat": (np.array([8.0, 12.0, 20.0, 20.0]), np.array([60.0, 2.0]), np.array([5.0, 5.0])),
    "multirotor": (np.array([10.0, 10.0, 10.0, 10.0, 12.0, 10.0]), np.array([60.0, 20.0]), np.array([6.0, 6.0])),
}


def random_args(name, rng, N):
    """(x, u, w, xh, wh), each (N, .): independent whole-space pairs, with ties
    (xh_j = x_j), zeros and exactly ordered pairs injected."""
    sx, su, sw = RANGES[name]
    n, p = sx.size, sw.size
    x = rng.uniform(-1, 1, (N, n)) * sx
    xh = rng.uniform(-1, 1, (N, n)) * sx
    u = rng.uniform(-1, 1, (N, su.size)) * su
    w = rng.uniform(-1, 1, (N, p)) * sw
    wh = rng.uniform(-1, 1, (N, p)) * sw
    tie = rng.random((N, n)) < 0.15
    xh[tie] = x[tie]
    x[rng.random((N, n)) < 0.05] = 0.0
    u[rng.random(u.shape) < 0.05] = 0.0
    k = N // 5  # ordered pairs x <= xh (the tube's own case)
    xh[:k] = x[:k] + np.abs(xh[:k] - x[:k]) * 0.1
    wtie = rng.random((N, p)) < 0.15
    wh[wtie] = w[wtie]
    return x, u, w, xh, wh


# ---------------------------------------------------------------------- condition (1)
@pytest.mark.parametrize("name", SYSTEMS)
def test_condition_1_delta_on_diagonal_is_f(name):
    system = SYSTEMS[name]
    rng = np.random.default_rng(10)
    x, u, w, _, _ = random_args(name, rng, 20000)
    np.testing.assert_allclose(system.delta(x, u, w, x, w), system.f(x, u, w), rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", SYSTEMS)
def test_vector_field_matches_equations(name):
    """f is eq. (45) / the authors' eq. (50) (theta' = omega, omega' = u2), written out
    here independently, on numpy, floats and CasADi."""
    system = SYSTEMS[name]
    rng = np.random.default_rng(11)
    x, u, w, _, _ = random_args(name, rng, 200)
    if name == "boat":
        v, psi = x[:, 0], x[:, 1]
        want = np.column_stack(
            [-v + u[:, 0], 0.15 * v * u[:, 1], v * np.cos(psi) + w[:, 0], -v * np.sin(psi) - MEAN_FLOW + w[:, 1]]
        )
    else:
        th = x[:, 4]
        want = np.column_stack(
            [
                x[:, 1],
                -u[:, 0] * np.sin(th) + w[:, 0],
                x[:, 3],
                u[:, 0] * np.cos(th) - GRAVITY + w[:, 1],
                x[:, 5],
                u[:, 1],
            ]
        )
    np.testing.assert_allclose(system.f(x, u, w), want, rtol=1e-14, atol=1e-12)
    X, U, W = ca.SX.sym("x", system.n), ca.SX.sym("u", system.m), ca.SX.sym("w", system.p)
    F = ca.Function("f", [X, U, W], [system.f(X, U, W)]).map(200)
    np.testing.assert_allclose(np.asarray(F(x.T, u.T, w.T)).T, want, rtol=1e-13, atol=1e-12)
    for i in range(0, 200, 20):
        np.testing.assert_allclose(system.f(list(x[i]), list(u[i]), list(w[i])), want[i], atol=1e-12)


@pytest.mark.parametrize("name", SYSTEMS)
@given(data=st.data())
def test_condition_1_property(name, data):
    system = SYSTEMS[name]
    sx, su, sw = RANGES[name]
    vec = lambda s: np.array([data.draw(st.floats(-float(b), float(b))) for b in s])  # noqa: E731
    x, u, w = vec(sx), vec(su), vec(sw)
    np.testing.assert_allclose(system.delta(x, u, w, x, w), system.f(x, u, w), rtol=1e-13, atol=1e-12)


# ------------------------------------------------------------------ conditions (2)-(4)
@pytest.mark.parametrize("name", SYSTEMS)
def test_sign_conditions_finite_differences(name):
    system = SYSTEMS[name]
    rng = np.random.default_rng(12)
    args = random_args(name, rng, 20000)
    assert_sign_conditions(system, *args, step=1e-6)


@pytest.mark.parametrize("name", SYSTEMS)
def test_sign_conditions_monotone_sampling(name):
    system = SYSTEMS[name]
    rng = np.random.default_rng(13)
    args = random_args(name, rng, 20000)
    assert_sign_conditions(system, *args, step=rng.uniform(0.0, 4.0, 20000))


@pytest.mark.parametrize("name", SYSTEMS)
@given(data=st.data())
def test_sign_conditions_property(name, data):
    """Hypothesis draws whole-space pairs (any order, ties likely) and a step."""
    system = SYSTEMS[name]
    sx, su, sw = RANGES[name]

    def vec(s):
        return np.array([data.draw(st.one_of(st.floats(-float(b), float(b)), st.just(0.0))) for b in s])

    x, u, w = vec(sx), vec(su), vec(sw)
    xh = np.where([data.draw(st.booleans()) for _ in sx], x, vec(sx))
    wh = np.where([data.draw(st.booleans()) for _ in sw], w, vec(sw))
    step = data.draw(st.one_of(st.just(1e-7), st.floats(0.0, 5.0)))
    assert_sign_conditions(system, x[None], u[None], w[None], xh[None], wh[None], step)


# ------------------------------------------------------------------------ tightness
ANGLE = {"boat": 1, "multirotor": 4}


def _sampled_range(system, name, lo, hi, u, wlo, whi, i, fixed):
    """min and max of f_i over the box with coordinate i fixed at ``fixed`` and
    w in [wlo, whi], by brute force: a 2001-point grid on the angle, both ends of every
    other coordinate (f is affine or bilinear in them)."""
    n, p = system.n, system.p
    axes = []
    for j in range(n):
        if j == i:
            axes.append(np.array([fixed]))
        elif j == ANGLE[name]:
            axes.append(np.linspace(lo[j], hi[j], 2001))
        else:
            axes.append(np.unique([lo[j], hi[j]]))
    axes += [np.unique([wlo[k], whi[k]]) for k in range(p)]
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([m.ravel() for m in mesh], axis=-1)
    vals = system.f(pts[:, :n], u, pts[:, n:])[:, i]
    step = (hi[ANGLE[name]] - lo[ANGLE[name]]) / 2000
    return vals.min(), vals.max(), step


@pytest.mark.parametrize("name", SYSTEMS)
def test_deltas_are_tight_on_ordered_boxes(name):
    """On an ordered box the lower half of eq. (7) is the exact minimum of f_i over the
    box with x_i at its lower end (the upper half: the maximum with x_i at its upper
    end) — the tight decomposition of eqs. (46) and (51), not merely a valid one."""
    system = SYSTEMS[name]
    sx, su, sw = RANGES[name]
    rng = np.random.default_rng(16)
    for trial in range(15):
        lo = rng.uniform(-1, 1, system.n) * sx / 2
        wid = rng.uniform(0, 1, system.n) * np.where(trial % 5 == 0, 10.0, 2.0)
        hi = lo + wid * (rng.random(system.n) < 0.8)
        u = rng.uniform(-1, 1, system.m) * su
        wlo = rng.uniform(-1, 1, system.p) * sw
        whi = wlo + rng.uniform(0, 2, system.p)
        low, high = embedding_rhs(system, lo, hi, u, wlo, whi)
        np.testing.assert_allclose(low, system.delta(lo, u, wlo, hi, whi), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(high, system.delta(hi, u, whi, lo, wlo), rtol=1e-13, atol=1e-12)
        curv = float(np.max(np.abs(np.r_[lo, hi, u])))  # bounds |d^2 f / d angle^2|
        for i in range(system.n):
            smin, _, step = _sampled_range(system, name, lo, hi, u, wlo, whi, i, lo[i])
            _, smax, _ = _sampled_range(system, name, lo, hi, u, wlo, whi, i, hi[i])
            slack = curv * step**2 / 8 + 1e-12 * (1 + abs(smin) + abs(smax))
            assert smin - slack <= low[i] <= smin + 1e-12 * (1 + abs(smin)), (name, i, low[i], smin)
            assert smax - 1e-12 * (1 + abs(smax)) <= high[i] <= smax + slack, (name, i, high[i], smax)


# ----------------------------------------------------------------- joint embeddings
def _per_half(system, x, xh, u, w, wh):
    return system.delta(x, u, w, xh, wh), system.delta(xh, u, wh, x, w)


@pytest.mark.parametrize("name", SYSTEMS)
def test_joint_embedding_equals_per_half_deltas(name):
    """``system.embedding`` (used by the tubes) equals eq. (7) built from ``delta`` on the
    whole space, on numpy (batched), floats and CasADi."""
    system = SYSTEMS[name]
    assert system.embedding is not None
    rng = np.random.default_rng(14)
    x, u, w, xh, wh = random_args(name, rng, 20000)
    lo_ref, hi_ref = _per_half(system, x, xh, u, w, wh)
    lo, hi = embedding_rhs(system, x, xh, u, w, wh)
    np.testing.assert_allclose(lo, lo_ref, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(hi, hi_ref, rtol=1e-13, atol=1e-12)
    for i in range(0, 20000, 50):
        lo_s, hi_s = embedding_rhs(system, list(x[i]), list(xh[i]), list(u[i]), list(w[i]), list(wh[i]))
        np.testing.assert_allclose(lo_s, lo_ref[i], rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(hi_s, hi_ref[i], rtol=1e-13, atol=1e-12)
    n, m, p = system.n, system.m, system.p
    X, XH, U = ca.SX.sym("x", n), ca.SX.sym("xh", n), ca.SX.sym("u", m)
    W, WH = ca.SX.sym("w", p), ca.SX.sym("wh", p)
    J = ca.Function("J", [X, XH, U, W, WH], list(embedding_rhs(system, X, XH, U, W, WH))).map(2000)
    lo_c, hi_c = J(x[:2000].T, xh[:2000].T, u[:2000].T, w[:2000].T, wh[:2000].T)
    np.testing.assert_allclose(np.asarray(lo_c).T, lo_ref[:2000], rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(np.asarray(hi_c).T, hi_ref[:2000], rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", SYSTEMS)
@given(data=st.data())
def test_joint_embedding_property(name, data):
    system = SYSTEMS[name]
    sx, su, sw = RANGES[name]

    def vec(s):
        return np.array([data.draw(st.one_of(st.floats(-float(b), float(b)), st.just(0.0))) for b in s])

    x, u, w = vec(sx), vec(su), vec(sw)
    xh = np.where([data.draw(st.booleans()) for _ in sx], x, vec(sx))
    wh = vec(sw)
    lo_ref, hi_ref = _per_half(system, x, xh, u, w, wh)
    for args in ((x, xh, u, w, wh), tuple(list(a) for a in (x, xh, u, w, wh))):
        lo, hi = embedding_rhs(system, *args)
        np.testing.assert_allclose(lo, lo_ref, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(hi, hi_ref, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", SYSTEMS)
def test_tube_with_joint_embedding_equals_tube_from_delta(name):
    """The same tube with and without the joint embedding (decomposition only)."""
    system = SYSTEMS[name]
    plain = MixedMonotoneSystem(system.n, system.m, system.p, system.f, system.delta, name="plain")
    rng = np.random.default_rng(15)
    lo = rng.uniform(-1, 1, system.n)
    box0 = Box(lo, lo + rng.uniform(0, 0.5, system.n))
    wbox = Box([-1.0, -2.0], [0.5, 1.0])
    U = rng.uniform(-3, 3, (4, system.m))
    a = embedding_tube(system, box0, U, 0.2, wbox, substeps=4)
    b = embedding_tube(plain, box0, U, 0.2, wbox, substeps=4)
    np.testing.assert_allclose(a.lower, b.lower, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.upper, b.upper, rtol=1e-12, atol=1e-12)


def test_models_metadata():
    b, q = SYSTEMS["boat"], SYSTEMS["multirotor"]
    assert (b.n, b.m, b.p) == (4, 2, 2) and b.state_names == ("v", "psi", "x", "y")
    assert (q.n, q.m, q.p) == (6, 2, 2) and q.state_names == ("y", "v_y", "z", "v_z", "theta", "omega")
    assert MEAN_FLOW == 6.0 and GRAVITY == 9.81
    # other constants are honoured
    x, u, w = np.zeros(4), np.zeros(2), np.zeros(2)
    assert boat(mean_flow=2.0).f(x, u, w)[3] == -2.0
    assert planar_multirotor(gravity=1.5).f(np.zeros(6), u, w)[3] == -1.5


# --------------------------------------------------------------------- true fields
def _gp_mean_closed_form(X, y, hyper, s):
    """Independent GP posterior mean: K_*^T (K + sn^2 I)^{-1} y (docs/reference/case_studies.md §0)."""
    ell, sf, sn2 = hyper
    k = lambda a, b: sf * np.exp(-((a[:, None] - b[None, :]) ** 2) / (2 * ell**2))  # noqa: E731
    alpha = np.linalg.solve(k(X, X) + sn2 * np.eye(X.size), y)
    return k(np.asarray(s, dtype=float), X) @ alpha


def test_boat_river_reference_values():
    """docs/reference/case_studies.md §1: g_x on [-2, 12] in [-3.00 (x≈9.9), 3.22 (x≈0.55)], g_y on
    [-5, 15] in [-3.00 (y=-5), 3.23 (y≈-1.85)]; the initial observations."""
    gx, gy = boat_river()
    xs = np.linspace(-2, 12, 140001)
    vx = gx(xs)
    assert vx.min() == pytest.approx(-3.00, abs=5e-3) and abs(xs[vx.argmin()] - 9.9) < 0.1
    assert vx.max() == pytest.approx(3.22, abs=5e-3) and abs(xs[vx.argmax()] - 0.55) < 0.05
    ys = np.linspace(-5, 15, 200001)
    vy = gy(ys)
    assert vy.min() == pytest.approx(-3.00, abs=5e-3) and ys[vy.argmin()] == -5.0
    assert vy.max() == pytest.approx(3.23, abs=5e-3) and abs(ys[vy.argmax()] + 1.85) < 0.05
    np.testing.assert_allclose(gx(np.array([-1.0, 0.0, 1.0])), [1.670, 3.000, 3.075], atol=5e-4)
    np.testing.assert_allclose(gy(np.array([13.0, 14.0, 15.0])), [2.000, 1.063, 0.426], atol=5e-4)


def test_boat_river_anchors_and_closed_form():
    gx, gy = boat_river()
    X = np.array([10, 5, 2, 0, -2, -7, -10.0])
    Y = np.array([-3, -1, 2, 3, 0, 1, -2.0])
    # the sheet says "within 1e-4"; the exact GP mean (closed form below) misses the
    # anchors by up to 1.75e-4 (g_x at 0) and 2.2e-4 (g_y at -5)
    np.testing.assert_allclose(gx(X), Y, atol=2.5e-4)
    s = np.linspace(-15, 20, 701)
    np.testing.assert_allclose(gx(s), _gp_mean_closed_form(X, Y, BOAT_GP, s), atol=1e-10)
    Xy = np.array([-3, 0, 2, 5, -5, 7, 9, 11, 13.0])
    Yy = np.array([2, 1, -2, -2, -3, -1, 1, 3, 2.0])
    np.testing.assert_allclose(gy(Xy), Yy, atol=2.5e-4)
    np.testing.assert_allclose(gy(s), _gp_mean_closed_form(Xy, Yy, BOAT_GP, s), atol=1e-10)
    assert BOAT_GP == pytest.approx((2.0, 3.0, 1e-4))
    # the CasADi version of the field gives the same numbers
    z = ca.SX.sym("z")
    G = ca.Function("g", [z], [gx(z)]).map(s.size)
    np.testing.assert_allclose(np.asarray(G(s[None, :])).ravel(), gx(s), atol=1e-12)


def test_multirotor_wind_seed_501():
    """docs/reference/case_studies.md §2: seed 501 anchors and g_1(3) ≈ -5.05; MATLAB's rng(seed) is
    numpy's RandomState(seed) (RandomState(5489) = MATLAB default: 0.8147, 0.9058, 0.1270)."""
    np.testing.assert_allclose(np.random.RandomState(5489).rand(3), [0.8147, 0.9058, 0.1270], atol=5e-5)
    g1, g2 = multirotor_wind(501)
    np.testing.assert_allclose(g1.values, [-2.340, 0.103, -3.530, -3.868, 2.071, 1.247, -0.349, -1.462], atol=5e-4)
    np.testing.assert_allclose(g2.values, [1.562, 1.389, -1.038, 1.316, 0.592, 0.593, 0.715, -0.305], atol=5e-4)
    assert float(g1(3.0)) == pytest.approx(-5.05, abs=5e-3)
    Z = np.arange(-2.0, 13.0, 2.0)
    s = np.linspace(-5, 15, 401)
    np.testing.assert_allclose(g1(s), _gp_mean_closed_form(Z, g1.values, MULTIROTOR_GP, s), atol=1e-10)
    np.testing.assert_allclose(g2(s), _gp_mean_closed_form(Z, g2.values, MULTIROTOR_GP, s), atol=1e-10)
    assert MULTIROTOR_GP == pytest.approx((2.0, 5.0, 1e-2))
    # reproducible, and a different seed gives a different field
    h1, _ = multirotor_wind(501)
    np.testing.assert_array_equal(h1(s), g1(s))
    o1, _ = multirotor_wind(502)
    assert np.max(np.abs(o1(s) - g1(s))) > 0.1


@pytest.mark.parametrize("seed", [0, -1, 1.5, "501"])
def test_multirotor_wind_bad_seed(seed):
    with pytest.raises(ValueError, match="seed must be a positive integer"):
        multirotor_wind(seed)


def test_angles_beyond_two_pi_in_models():
    """Decompositions stay tight for angle intervals wider than 2*pi: the x-velocity
    bound of the boat then spans v * [-1, 1]."""
    system = SYSTEMS["boat"]
    x = np.array([2.0, -4.0, 0.0, 0.0])
    xh = np.array([2.0, 4.0, 0.0, 0.0])
    u, w = np.zeros(2), np.zeros(2)
    lo, hi = embedding_rhs(system, x, xh, u, w, w)
    assert lo[2] == -2.0 and hi[2] == 2.0
    assert lo[3] == pytest.approx(-2.0 - MEAN_FLOW) and hi[3] == pytest.approx(2.0 - MEAN_FLOW)
    assert math.isclose(lo[1], 0.0) and math.isclose(hi[1], 0.0)
