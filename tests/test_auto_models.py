"""The automatic construction on the case studies (boat eqs. 45-46, multirotor 50-51).

The natural interval evaluation of the traced graph of ``f`` must reproduce the
hand-derived decomposition functions: the boat's ``d^{b1b2}(v, d_cos(psi))`` product
and the multirotor's ``d_scale(u1, d_sin(theta))`` (u1 exact).  So the automatic
tubes are exactly as tight as the hand ones (componentwise width ratio <= 1 + 1e-9,
numpy and compiled CasADi), the decompositions agree on the whole space, and the
automatic system drops into :func:`verimpc.reach.embedding_tube_function` and an
Ipopt problem (exact derivatives) unchanged.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from verimpc.auto import AutoDecomposition, mixed_monotone
from verimpc.boxes import Box
from verimpc.models import boat, planar_multirotor
from verimpc.reach import embedding_tube, embedding_tube_function
from verimpc.system import embedding_rhs

MODELS = {"boat": boat, "multirotor": planar_multirotor}
SCALES = {  # state, input, disturbance scales of random arguments
    "boat": (np.array([5.0, 4.0, 10.0, 10.0]), np.array([5.0, 2.0]), np.array([3.0, 3.0])),
    "multirotor": (np.array([5.0, 3.0, 5.0, 3.0, 2.0, 3.0]), np.array([20.0, 5.0]), np.array([3.0, 3.0])),
}


def _random_box_case(name, rng, K):
    sx, su, sw = SCALES[name]
    lo = rng.uniform(-0.5, 0.5, sx.size) * sx
    box0 = Box(lo, lo + rng.uniform(0.0, 0.6, sx.size))
    w_lo = rng.uniform(-0.5, 0.5, sw.size) * sw
    wbox = Box(w_lo, w_lo + rng.uniform(0.0, 1.0, sw.size))
    inputs = rng.uniform(-1, 1, (K, su.size)) * su
    if name == "multirotor":
        inputs[:, 0] = np.abs(inputs[:, 0])  # thrust
    inputs[rng.random(K) < 0.2, -1] = 0.0
    return box0, wbox, inputs


def _ratio(auto, hand):
    wa, wh = auto.upper - auto.lower, hand.upper - hand.lower
    return np.where(wh > 1e-12, wa / np.maximum(wh, 1e-300), 1.0 + np.abs(wa - wh))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_automatic_tube_as_tight_as_hand_derived(name):
    hand, auto = MODELS[name](), MODELS[name](auto=True)
    assert isinstance(auto.delta, AutoDecomposition) and "automatic" in auto.name
    rng = np.random.default_rng(21)
    for _ in range(8):
        box0, wbox, inputs = _random_box_case(name, rng, 5)
        t_hand = embedding_tube(hand, box0, inputs, 0.2, wbox, substeps=5)
        t_auto = embedding_tube(auto, box0, inputs, 0.2, wbox, substeps=5)
        assert t_hand.success and t_auto.success
        ratio = _ratio(t_auto, t_hand)
        assert np.max(ratio) <= 1 + 1e-9, np.max(ratio)
        np.testing.assert_allclose(t_auto.lower, t_hand.lower, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(t_auto.upper, t_hand.upper, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_compiled_automatic_tube_as_tight_as_hand_derived(name):
    hand, auto = MODELS[name](), MODELS[name](auto=True)
    rng = np.random.default_rng(22)
    K = 4
    F_hand = embedding_tube_function(hand, K, 0.2, w_bounds=None, substeps=3)
    F_auto = embedding_tube_function(auto, K, 0.2, w_bounds=None, substeps=3)
    for _ in range(6):
        box0, wbox, inputs = _random_box_case(name, rng, K)
        params = np.concatenate([wbox.lower, wbox.upper])
        lo_h, hi_h = F_hand(box0.lower, box0.upper, inputs, params)
        lo_a, hi_a = F_auto(box0.lower, box0.upper, inputs, params)
        wa, wh = np.array(hi_a - lo_a), np.array(hi_h - lo_h)
        assert np.max(wa / np.maximum(wh, 1e-300)) <= 1 + 1e-9
        np.testing.assert_allclose(np.array(lo_a), np.array(lo_h), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_automatic_decomposition_equals_hand_derived_everywhere(name):
    """Same values as eqs. (46)/(51) for arbitrary pairs, comparable or not (numpy
    batch, floats and CasADi), and the joint embedding equals the two halves."""
    hand, auto = MODELS[name](), MODELS[name](auto=True)
    sx, su, sw = SCALES[name]
    rng = np.random.default_rng(23)
    N = 5000
    x, xh = rng.uniform(-1, 1, (2, N, sx.size)) * sx
    u = rng.uniform(-1, 1, (N, su.size)) * su
    w, wh = rng.uniform(-1, 1, (2, N, sw.size)) * sw
    tie = rng.random((N, sx.size)) < 0.15
    xh[tie] = x[tie]
    u[rng.random(u.shape) < 0.05] = 0.0
    ref = hand.delta(x, u, w, xh, wh)
    np.testing.assert_allclose(auto.delta(x, u, w, xh, wh), ref, rtol=1e-12, atol=1e-12)
    lo, hi = embedding_rhs(auto, x, xh, u, w, wh)
    np.testing.assert_allclose(lo, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(hi, hand.delta(xh, u, wh, x, w), rtol=1e-12, atol=1e-12)
    for i in range(0, N, 250):
        one = auto.delta(x[i].tolist(), u[i].tolist(), w[i].tolist(), xh[i].tolist(), wh[i].tolist())
        np.testing.assert_allclose(one, ref[i], rtol=1e-12, atol=1e-12)
    F = auto.delta.casadi_function().map(N)
    got = np.array(F(x.T, u.T, w.T, xh.T, wh.T)).T
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_jacobian_and_best_methods_on_models(name):
    """``best`` is never looser than the natural method; all three methods are sound
    (a grid of the true f over the face lies within the bounds)."""
    f = MODELS[name]().f
    sx, su, sw = SCALES[name]
    n, m, p = sx.size, su.size, sw.size
    systems = {meth: mixed_monotone(f, n, m, p, method=meth) for meth in ("natural", "jacobian", "best")}
    rng = np.random.default_rng(24)
    N = 400
    x = rng.uniform(-0.5, 0.5, (N, n)) * sx
    xh = x + rng.uniform(0, 0.5, (N, n))
    w = rng.uniform(-0.5, 0.5, (N, p)) * sw
    wh = w + rng.uniform(0, 0.5, (N, p))
    u = rng.uniform(-1, 1, (N, m)) * su
    lows = {k: s.delta(x, u, w, xh, wh) for k, s in systems.items()}
    highs = {k: s.delta(xh, u, wh, x, w) for k, s in systems.items()}
    assert np.all(lows["best"] >= lows["natural"] - 1e-12) and np.all(highs["best"] <= highs["natural"] + 1e-12)
    assert np.all(lows["best"] >= lows["jacobian"] - 1e-12)
    # soundness against samples of the face boxes (x_i held at x_i / xh_i)
    for _ in range(30):
        t = rng.random((N, n))
        s_ = rng.random((N, p))
        y = x + t * (xh - x)
        v = w + s_ * (wh - w)
        for i in range(n):
            y_lo, y_hi = y.copy(), y.copy()
            y_lo[:, i], y_hi[:, i] = x[:, i], xh[:, i]
            f_lo, f_hi = f(y_lo, u, v)[:, i], f(y_hi, u, v)[:, i]
            for k in systems:
                assert np.all(lows[k][:, i] <= f_lo + 1e-9), (k, i)
                assert np.all(highs[k][:, i] >= f_hi - 1e-9), (k, i)


def test_casadi_function_input_and_mx():
    """``f`` given as a casadi.Function (SX or MX) gives the same system; the MX
    function is expanded; delta accepts MX arguments (a call node)."""
    base = boat()
    xs, us, ws = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("w", 2)
    F_sx = ca.Function("boat_f", [xs, us, ws], [base.f(xs, us, ws)])
    xm, um, wm = ca.MX.sym("x", 4), ca.MX.sym("u", 2), ca.MX.sym("w", 2)
    F_mx = ca.Function("boat_mx", [xm, um, wm], [F_sx(xm, um, wm) * 1.0])
    ref = mixed_monotone(base.f, 4, 2, 2)
    rng = np.random.default_rng(25)
    x, xh = rng.normal(size=(2, 50, 4))
    u, w, wh = rng.normal(size=(3, 50, 2))
    for F in (F_sx, F_mx):
        system = mixed_monotone(F, 4, 2, 2)
        assert system.name == f"{F.name()} (automatic)"
        np.testing.assert_allclose(system.f(x, u, w), base.f(x, u, w), rtol=1e-13)
        np.testing.assert_allclose(system.delta(x, u, w, xh, wh), ref.delta(x, u, w, xh, wh), rtol=1e-13)
    X, XH = ca.MX.sym("X", 4), ca.MX.sym("XH", 4)
    out = ref.delta(X, ca.MX(u[0]), ca.MX(w[0]), XH, ca.MX(wh[0]))
    assert isinstance(out, ca.MX)
    G = ca.Function("G", [X, XH], [out, ca.jacobian(out, X)])
    val, jac = G(x[0], xh[0])
    np.testing.assert_allclose(np.array(val).ravel(), ref.delta(x[0], u[0], w[0], xh[0], wh[0]), rtol=1e-13)
    assert np.all(np.isfinite(np.array(jac)))
    with pytest.raises(ValueError, match="elements"):
        mixed_monotone(F_sx, 3, 2, 2)


def test_automatic_system_in_an_ipopt_problem():
    """The automatic tube function has exact derivatives: Ipopt solves a small
    reach-a-target problem with it and finds the same optimum as with eq. (46)."""
    K, h = 3, 0.3
    box0 = Box([2.0, 0.1, 0.0, 0.0], [2.2, 0.2, 0.1, 0.1])
    wbox = Box([-0.2, -0.2], [0.2, 0.2])
    target = np.array([2.5, 0.4, 1.0, -2.0])
    results = []
    for system in (boat(), boat(auto=True)):
        F = embedding_tube_function(system, K, h, w_bounds=wbox, substeps=2)
        U = ca.MX.sym("U", K, 2)
        lo, hi = F(box0.lower, box0.upper, U, ca.DM.zeros(0))
        end = 0.5 * (lo[-1, :] + hi[-1, :]).T
        cost = ca.sumsqr(end - target) + 0.1 * ca.sumsqr(hi[-1, :] - lo[-1, :]) + 1e-3 * ca.sumsqr(U)
        nlp = {"x": ca.vec(U), "f": cost}
        solver = ca.nlpsol(
            "s", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10}
        )
        sol = solver(
            x0=np.full(2 * K, 0.5),
            lbx=np.tile([0.0, -1.0], (K, 1)).T.ravel(),
            ubx=np.tile([5.0, 1.0], (K, 1)).T.ravel(),
        )
        assert solver.stats()["success"], solver.stats()["return_status"]
        results.append((float(sol["f"]), np.array(sol["x"]).ravel()))
    assert results[1][0] == pytest.approx(results[0][0], rel=1e-8, abs=1e-10)
    np.testing.assert_allclose(results[1][1], results[0][1], atol=1e-5)
