"""Embedding systems and reachable tubes (eqs. 7-9, 11; Sec. 5.1).

* Monotonicity (8): a tube started inside another one's initial box, with a disturbance
  box inside the other's, stays inside it at every integration point.
* Soundness (9): true trajectories — integrated by ``scipy.integrate.solve_ivp``
  (DOP853, rtol = 1e-9, atol = 1e-11) from the vertices and random points of the
  initial box, under time-varying disturbances inside the box (smooth signals,
  piecewise-constant levels and corners switching twice per substep, and smooth state
  feedback) — lie in the tube at every substep.

  Tolerance: the tube is the RK4 solution of the embedding ODE, not a validated
  enclosure, so containment holds up to the RK4 global error of the tube.  That error
  depends on the dynamics, not only on the step: with ``dt = h / (substeps *
  steps_per_substep) = 1/30`` it is below 1e-7 for the boat, but 1.07e-6 for the
  multirotor with ``u = (7, 10)`` (found by hypothesis; at the case-study step
  ``dt = 0.1`` about 1e-4).  So a point may leave the returned tube by at most
  ``1e-6 + 2 * |T(dt) - T(dt/2)|`` (per row and coordinate): the fixed 1e-6 plus twice
  the Richardson estimate of the tube's own RK4 error (the true error is about 16/15 of
  the estimate).  A wrong decomposition is off by O(box width), whatever the step.
  The fourth-order convergence itself is checked separately.
* The numpy (float) tube equals the CasADi ``Function`` tube to 1e-12.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from verimpc import Box, MixedMonotoneSystem, Tube, embedding_tube, embedding_tube_function, se_leq
from verimpc.backend import backend_of
from verimpc.models import boat, boat_river, planar_multirotor
from verimpc.reach import check_inputs, rk4_embedding_step
from verimpc.testing import boxes
from verimpc.wbounds import ParamBounds

BOAT = boat()
QUAD = planar_multirotor()
SOUND_TOL = 1e-6
# expensive properties: no shrinking (a failure is reported as drawn, with its seed)

# (system, K, h, substeps, steps_per_substep) with dt = 1/30
CONFIGS = {"boat": (BOAT, 5, 0.2, 6, 1), "multirotor": (QUAD, 7, 0.2, 2, 3)}
# initial-box lower-corner ranges, widths, input ranges
STATE_RANGE = {
    "boat": ([-3.0, -math.pi, -2.0, -5.0], [3.0, math.pi, 12.0, 15.0], 0.5),
    "multirotor": ([-3.0, -3.0, -3.0, -3.0, -math.pi, -2.0], [3.0, 3.0, 3.0, 3.0, math.pi, 2.0], 0.3),
}
INPUT_RANGE = {"boat": ([-20.0, -math.pi / 2], [20.0, math.pi / 2]), "multirotor": ([-30.0, -10.0], [30.0, 10.0])}


# ------------------------------------------------------------------------- simulation
def simulate(system, X0, inputs, h, substeps, wfun, pieces_per_substep=2):
    """True trajectories of all rows of ``X0`` (M, n) at once (one vectorised ODE),
    zero-order-hold inputs, disturbance ``wfun(t, X, piece) -> (M, p)`` where ``piece``
    indexes intervals of length ``h / (substeps * pieces_per_substep)`` (levels may jump
    between pieces, so each piece is integrated separately).  Returns the states at
    the substep points, shape (K*substeps + 1, M, n)."""
    M, n = X0.shape
    dt = h / (substeps * pieces_per_substep)
    X = np.array(X0, dtype=float)
    rows = [X]
    piece = 0
    for k in range(inputs.shape[0]):
        u = inputs[k]
        for _ in range(substeps):
            for _ in range(pieces_per_substep):
                t0 = piece * dt

                def rhs(t, y, piece=piece):
                    Y = y.reshape(M, n)
                    return system.f(Y, u, wfun(t, Y, piece)).ravel()

                sol = solve_ivp(rhs, (t0, t0 + dt), X.ravel(), method="DOP853", rtol=1e-9, atol=1e-11)
                assert sol.success, sol.message
                X = sol.y[:, -1].reshape(M, n)
                piece += 1
            rows.append(X)
    return np.array(rows)


def test_simulator_against_closed_form():
    """The reference integrator itself: boat with u2 = 0 (psi constant) and constant w
    has v(t) = u1 + (v0 - u1) e^{-t}, x(t) = x0 + cos(psi) (u1 t + (v0 - u1)(1 - e^{-t})) + w_x t."""
    rng = np.random.default_rng(5)
    X0 = rng.uniform(-2, 2, (50, 4))
    u1, wx, wy = 7.0, 0.3, -1.2
    inputs = np.array([[u1, 0.0]] * 5)
    traj = simulate(BOAT, X0, inputs, 0.2, 6, lambda t, X, piece: np.tile([wx, wy], (X.shape[0], 1)))
    t = np.arange(31)[:, None] * (0.2 / 6)
    v0, psi = X0[:, 0], X0[:, 1]
    s = u1 * t + (v0 - u1) * (1 - np.exp(-t))
    np.testing.assert_allclose(traj[:, :, 0], u1 + (v0 - u1) * np.exp(-t), atol=1e-9)
    np.testing.assert_allclose(traj[:, :, 2], X0[:, 2] + np.cos(psi) * s + wx * t, atol=1e-9)
    np.testing.assert_allclose(traj[:, :, 3], X0[:, 3] - np.sin(psi) * s + (wy - 6.0) * t, atol=1e-9)


def disturbance_signals(rng, wbox, M, n_pieces, n):
    """A mix of disturbance signals inside ``wbox`` for M trajectories."""
    p = wbox.n
    kind = rng.integers(0, 4, M)
    levels = rng.random((n_pieces, M, p))
    corners = (rng.random((n_pieces, M, p)) < 0.5).astype(float)
    omega = rng.uniform(0.5, 30.0, (M, p))
    phase = rng.uniform(0, 2 * np.pi, (M, p))
    gain = rng.normal(0, 5, (M, p))
    coord = rng.integers(0, n, (M, p))
    lo, width = wbox.lower, wbox.width

    def wfun(t, X, piece):
        smooth = 0.5 + 0.5 * np.sin(omega * t + phase)
        feedback = 0.5 + 0.5 * np.tanh(gain * np.take_along_axis(X, coord, axis=1))
        s = np.select(
            [kind[:, None] == 0, kind[:, None] == 1, kind[:, None] == 2],
            [smooth, levels[piece], corners[piece]],
            feedback,
        )
        return lo + s * width

    return wfun


def initial_states(rng, box0, M=240):
    V = box0.vertices()
    return np.vstack([V, box0.sample(rng, max(0, M - V.shape[0]))])


def max_violation(tube, traj, fine=None):
    """Largest distance of a trajectory point outside its box (<= 0: inside), minus
    twice the Richardson estimate |tube - fine| of the tube's RK4 error when the tube
    ``fine`` (half the step) is given."""
    out_lo = tube.lower[:, None, :] - traj
    out_hi = traj - tube.upper[:, None, :]
    if fine is not None:
        out_lo = out_lo - 2 * np.abs(tube.lower - fine.lower)[:, None, :]
        out_hi = out_hi - 2 * np.abs(tube.upper - fine.upper)[:, None, :]
    return float(np.max(np.maximum(out_lo, out_hi)))


# ------------------------------------------------------------------------- strategies
def vec(lo, hi):
    return st.tuples(*[st.floats(a, b) for a, b in zip(lo, hi, strict=True)]).map(np.array)


@st.composite
def scenario(draw, name):
    """Whole random initial box (lower corner and widths, some zero), inputs, w box."""
    lo_r, hi_r, wmax = STATE_RANGE[name]
    system, K = CONFIGS[name][0], CONFIGS[name][1]
    box0 = draw(boxes(lower=(lo_r, hi_r), max_width=wmax))
    assert box0.n == system.n
    u_lo, u_hi = INPUT_RANGE[name]
    inputs = np.array([draw(vec(u_lo, u_hi)) for _ in range(K)])
    wbox = draw(boxes(lower=([-3.0, -3.0], [3.0, 3.0]), max_width=2.0))
    seed = draw(st.integers(0, 2**32 - 1))
    return box0, inputs, wbox, seed


# ------------------------------------------------------------------------ soundness (9)
def _soundness(name, box0, inputs, wbox, seed, tol=SOUND_TOL, steps_per_substep=None):
    system, K, h, S, sps = CONFIGS[name]
    sps = sps if steps_per_substep is None else steps_per_substep
    rng = np.random.default_rng(seed)
    X0 = initial_states(rng, box0)
    assert X0.shape[0] >= 200
    wfun = disturbance_signals(rng, wbox, X0.shape[0], K * S * 2, system.n)
    traj = simulate(system, X0, inputs, h, S, wfun)
    tube = embedding_tube(system, box0, inputs, h, wbox, substeps=S, steps_per_substep=sps)
    fine = embedding_tube(system, box0, inputs, h, wbox, substeps=S, steps_per_substep=2 * sps)
    assert tube.success and tube.lower.shape == (K * S + 1, system.n)
    viol = max_violation(tube, traj, fine)
    assert viol <= tol, f"a true trajectory leaves the tube by {viol:.3g} beyond the RK4 error estimate"
    return viol


@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_soundness_property(name):
    @settings(max_examples=30)
    @given(scenario(name))
    def check(sc):
        _soundness(name, *sc)

    check()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_soundness_property_long(name):
    @settings(max_examples=100)
    @given(scenario(name))
    def check(sc):
        _soundness(name, *sc)

    check()


def test_soundness_case_study_boxes():
    """The case-study initial boxes (docs/reference/case_studies.md §1-2) with the disturbance box of
    the true fields' range; the multirotor also at its own step dt = h/2, and the
    u = (7, 10) case hypothesis found (RK4 error 1.07e-6 at dt = 1/30)."""
    rng = np.random.default_rng(7)
    box_b = Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0])
    U_b = np.column_stack([rng.uniform(-30, 30, 5), rng.uniform(-math.pi / 2, math.pi / 2, 5)])
    _soundness("boat", box_b, U_b, Box([-3.0, -3.0], [3.22, 3.23]), 1)
    box_q = Box([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0], [-4.5, 0.0, 3.0, 0.0, 0.0, 0.0])
    U_q = np.column_stack([rng.uniform(0, 30, 7), rng.uniform(-10, 10, 7)])
    w_q = Box([-5.1, -2.0], [2.1, 1.6])
    _soundness("multirotor", box_q, U_q, w_q, 2)
    _soundness("multirotor", box_q.inflate(0.05), U_q, w_q, 3, steps_per_substep=1)
    U_7 = np.zeros((7, 2))
    U_7[-1] = [7.0, 10.0]
    zero = Box(np.zeros(6), np.zeros(6))
    assert _soundness("multirotor", zero, U_7, Box([0.0, 0.0], [0.0, 0.0]), 0) <= SOUND_TOL


def test_rk4_fourth_order_convergence():
    """The tube converges like dt**4 when the step is refined (the documented
    discretisation): halving the step divides the error by about 16."""
    rng = np.random.default_rng(8)
    for system, box0 in (
        (BOAT, Box([0.5, 0.2, 0.0, 0.0], [0.9, 0.6, 0.2, 0.1])),
        (QUAD, Box([0.0, 0.0, 0.0, 0.0, 0.1, -0.2], [0.2, 0.1, 0.1, 0.3, 0.3, 0.2])),
    ):
        U = rng.uniform(-3, 3, (3, 2)) + np.array([10.0, 0.0])
        wbox = Box([-1.0, -0.5], [0.0, 0.5])
        ref = embedding_tube(system, box0, U, 0.2, wbox, substeps=2, steps_per_substep=64)
        errs = []
        for sps in (1, 2, 4):
            t = embedding_tube(system, box0, U, 0.2, wbox, substeps=2, steps_per_substep=sps)
            errs.append(max(np.abs(t.lower - ref.lower).max(), np.abs(t.upper - ref.upper).max()))
        ratios = errs[0] / errs[1], errs[1] / errs[2]
        assert all(8.0 < r < 32.0 for r in ratios), (system.name, errs)


# ------------------------------------------------ soundness with state-dependent bounds
GX, GY = boat_river()


def _lipschitz(field):
    """A global Lipschitz constant of a GP-mean field sum_i a_i sf exp(-(s-s_i)^2/(2l^2)):
    |d/ds| of each term is at most sf * exp(-1/2) / l."""
    ell, sf = float(field.gp.lengthscale[0]), field.gp.signal_variance
    return float(np.abs(field.gp.alpha).sum() * sf * math.exp(-0.5) / ell)


LX, LY = _lipschitz(GX), _lipschitz(GY)


def _field_range(field, L, a, b, G=33):
    """A guaranteed enclosure of field over [a, b]: dense samples ± L * spacing / 2."""
    pts = a + (b - a) * np.linspace(0.0, 1.0, G)
    vals = field(pts)
    margin = L * (b - a) / (G - 1) / 2
    return vals.min() - margin, vals.max() + margin


def river_bounds(lower, upper):
    """(w_lo, w_hi) valid over the box [lower, upper] (eq. 10): w_x = g_x(x), w_y = g_y(y)."""
    lx, hx = _field_range(GX, LX, lower[2], upper[2])
    ly, hy = _field_range(GY, LY, lower[3], upper[3])
    return np.array([lx, ly]), np.array([hx, hy])


def test_river_bounds_enclose_field():
    rng = np.random.default_rng(9)
    for _ in range(50):
        a = rng.uniform(-5, 15)
        b = a + rng.uniform(0, 3)
        lo, hi = river_bounds(np.array([0, 0, a, a]), np.array([0, 0, b, b]))
        s = np.linspace(a, b, 20001)
        assert lo[0] <= GX(s).min() and GX(s).max() <= hi[0]
        assert lo[1] <= GY(s).min() and GY(s).max() <= hi[1]


@settings(max_examples=15)
@given(scenario("boat"))
def test_soundness_state_dependent_bounds(sc):
    """Eq. (11): the boat in the true river, bounds from the current box; the true
    trajectories use w = (g_x(x), g_y(y))."""
    box0, inputs, _, seed = sc
    system, K, h, S, sps = CONFIGS["boat"]
    X0 = initial_states(np.random.default_rng(seed), box0)
    traj = simulate(
        system,
        X0,
        inputs,
        h,
        S,
        lambda t, X, piece: np.stack([GX(X[:, 2]), GY(X[:, 3])], axis=-1),
        pieces_per_substep=1,
    )
    tube = embedding_tube(system, box0, inputs, h, river_bounds, substeps=S)
    fine = embedding_tube(system, box0, inputs, h, river_bounds, substeps=S, steps_per_substep=2)
    assert tube.success
    assert max_violation(tube, traj, fine) <= SOUND_TOL


# ------------------------------------------------------------------- monotonicity (8)
@st.composite
def nested(draw, name):
    """An outer scenario and an inner initial box / disturbance box inside it."""
    box0, inputs, wbox, seed = draw(scenario(name))
    rng = np.random.default_rng(seed)

    def inner(box):
        a = box.lower + rng.random(box.n) * box.width
        b = a + rng.random(box.n) * (box.upper - a)
        if draw(st.booleans()):
            b = a.copy()  # a point
        return Box(a, b)

    return box0, inner(box0), inputs, wbox, inner(wbox)


@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_embedding_flow_is_monotone(name):
    """Eq. (8): a <=_SE a' and c <=_SE c' imply Phi(t; a, u, c) <=_SE Phi(t; a', u, c')
    at every substep (checked on the RK4 tube, exactly)."""
    system, K, h, S, sps = CONFIGS[name]

    @settings(max_examples=60)
    @given(nested(name))
    def check(case):
        outer, inner, inputs, w_out, w_in = case
        assert se_leq(outer.to_embedding(), inner.to_embedding())
        assert se_leq(w_out.to_embedding(), w_in.to_embedding())
        T = embedding_tube(system, outer, inputs, h, w_out, substeps=S, steps_per_substep=sps)
        T_in = embedding_tube(system, inner, inputs, h, w_in, substeps=S, steps_per_substep=sps)
        a = np.hstack([T.lower, T.upper])
        b = np.hstack([T_in.lower, T_in.upper])
        # <=_SE at every row (and the outer tube's boxes contain the inner ones)
        assert np.all(se_leq(a - 1e-12 * np.r_[np.ones(system.n), -np.ones(system.n)] * (1 + np.abs(a)), b))
        assert all(T.box(i).contains_box(T_in.box(i), tol=1e-9) for i in range(len(T)))

    check()


# ------------------------------------------------------------- numpy == casadi tubes
def _casadi_tube(F, box0, inputs, params=()):
    lo, hi = F(box0.lower, box0.upper, inputs, np.asarray(params, dtype=float))
    return np.asarray(lo), np.asarray(hi)


@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_numpy_tube_equals_casadi_function(name):
    system, K, h, S, _ = CONFIGS[name]
    rng = np.random.default_rng(20)
    lo_r, hi_r, wmax = STATE_RANGE[name]
    lower = rng.uniform(lo_r, hi_r)
    box0 = Box(lower, lower + rng.uniform(0, wmax, system.n))
    u_lo, u_hi = INPUT_RANGE[name]
    inputs = rng.uniform(u_lo, u_hi, (K, system.m))
    wbox = Box([-1.5, -0.5], [0.7, 2.0])
    ref = embedding_tube(system, box0, inputs, h, wbox, substeps=S)
    # constant Box bounds
    F = embedding_tube_function(system, K, h, wbox, substeps=S)
    lo, hi = _casadi_tube(F, box0, inputs)
    np.testing.assert_allclose(lo, ref.lower, rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, ref.upper, rtol=0, atol=1e-12)
    assert F.name_in() == ["x0_lower", "x0_upper", "inputs", "params"] and F.name_out() == ["lower", "upper"]
    # w_bounds = None: the bounds are the parameter vector (w_lo, w_hi)
    G = embedding_tube_function(system, K, h, None, substeps=S)
    assert G.size1_in(3) == 2 * system.p
    lo, hi = _casadi_tube(G, box0, inputs, np.r_[wbox.lower, wbox.upper])
    np.testing.assert_allclose(lo, ref.lower, rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, ref.upper, rtol=0, atol=1e-12)
    # the MX flavour
    H = embedding_tube_function(system, K, h, wbox, substeps=S, symbolic="MX")
    lo, hi = _casadi_tube(H, box0, inputs)
    np.testing.assert_allclose(lo, ref.lower, rtol=0, atol=1e-12)
    # steps_per_substep > 1
    ref2 = embedding_tube(system, box0, inputs, h, wbox, substeps=S, steps_per_substep=2)
    F2 = embedding_tube_function(system, K, h, wbox, substeps=S, steps_per_substep=2)
    np.testing.assert_allclose(_casadi_tube(F2, box0, inputs)[1], ref2.upper, rtol=0, atol=1e-12)


def _param_bounds(lower, upper, prm):
    """State-dependent bounds of the form of eq. (11), one formula for both backends:
    a centre that follows sin of the box and a radius growing with its width."""
    B = backend_of(lower, upper, prm)
    lo = B.split(lower, 4)
    hi = B.split(upper, 4)
    P = B.split(prm, 3)
    c = [P[0] + 0.5 * B.sin(lo[2]), P[1] + 0.3 * B.cos(hi[3])]
    r = [P[2] + 0.2 * (hi[2] - lo[2]), P[2] + 0.1 * (hi[3] - lo[3]) + 0.05 * (hi[0] - lo[0])]
    return B.stack([c[0] - r[0], c[1] - r[1]]), B.stack([c[0] + r[0], c[1] + r[1]])


def test_numpy_tube_equals_casadi_function_callable_with_params():
    system, K, h, S, _ = CONFIGS["boat"]
    rng = np.random.default_rng(21)
    box0 = Box([0.2, -0.3, 1.0, 3.0], [0.6, 0.4, 1.5, 3.2])
    inputs = rng.uniform([-10, -1.5], [10, 1.5], (K, 2))
    F = embedding_tube_function(system, K, h, ParamBounds(_param_bounds), substeps=S, n_params=3)
    for prm in (np.array([0.1, -0.2, 0.3]), np.array([-1.0, 0.5, 0.05])):

        def bounds(lo, hi, prm=prm):  # noqa: B023  (numpy: parameters fixed)
            return _param_bounds(lo, hi, prm)

        ref = embedding_tube(system, box0, inputs, h, lambda lo, hi: bounds(lo, hi), substeps=S)
        lo, hi = _casadi_tube(F, box0, inputs, prm)
        assert ref.success
        np.testing.assert_allclose(lo, ref.lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(hi, ref.upper, rtol=0, atol=1e-12)
    # a two-argument callable of CasADi expressions (no parameters)
    G = embedding_tube_function(system, K, h, lambda lo, hi: _param_bounds(lo, hi, ca.DM([0.0, 0.0, 0.2])), substeps=S)
    ref = embedding_tube(
        system, box0, inputs, h, lambda lo, hi: _param_bounds(lo, hi, np.array([0.0, 0.0, 0.2])), substeps=S
    )
    np.testing.assert_allclose(_casadi_tube(G, box0, inputs)[0], ref.lower, rtol=0, atol=1e-12)
    # the parameter-reading variant is a type, not an arity: the numpy tube refuses it by name
    with pytest.raises(TypeError, match="ParamBounds"):
        embedding_tube(system, box0, inputs, h, ParamBounds(_param_bounds), substeps=S)


def test_batched_numpy_step_equals_single_tubes():
    """rk4_embedding_step broadcasts over leading axes (batches of boxes)."""
    system, K, h, S, _ = CONFIGS["boat"]
    rng = np.random.default_rng(22)
    N = 50
    lo = rng.uniform([-1, -3, -2, -5], [1, 3, 12, 15], (N, 4))
    hi = lo + rng.uniform(0, 0.5, (N, 4))
    U = rng.uniform([-10, -1.5], [10, 1.5], (N, 2))
    wbox = Box([-3.0, -3.0], [3.0, 3.0])
    bl, bh = lo, hi
    dt = h / S
    for _ in range(S):
        bl, bh = rk4_embedding_step(system, bl, bh, U, dt, lambda a, b: (wbox.lower, wbox.upper))
    for i in range(0, N, 7):
        t = embedding_tube(system, Box(lo[i], hi[i]), U[i : i + 1], h, wbox, substeps=S)
        np.testing.assert_allclose(bl[i], t.lower[-1], atol=1e-12)
        np.testing.assert_allclose(bh[i], t.upper[-1], atol=1e-12)


# -------------------------------------------------------------------------- Tube API
def test_tube_api():
    system, K, h, S, _ = CONFIGS["boat"]
    box0 = Box([0.0, 0.0, 0.0, 0.0], [0.1, 0.1, 0.0, 0.0])
    inputs = np.tile([5.0, 0.3], (K, 1))
    tube = embedding_tube(system, box0, inputs, h, Box([-0.5, -0.5], [0.5, 0.5]), substeps=S)
    N = K * S + 1
    assert len(tube) == N and tube.n == 4 and tube.status == "ok" and tube.success
    np.testing.assert_allclose(tube.times, np.arange(N) * h / S)
    assert tube.times[-1] == pytest.approx(K * h)
    boxes = tube.boxes()
    assert len(boxes) == N and boxes[0] == box0
    assert all(isinstance(b, Box) for b in boxes)
    np.testing.assert_array_equal(boxes[7].lower, tube.lower[7])
    assert tube.final_box == boxes[-1]
    ctl = tube.at_control_steps()
    assert len(ctl) == K + 1 and ctl.substeps == 1
    np.testing.assert_array_equal(ctl.lower, tube.lower[::S])
    np.testing.assert_array_equal(ctl.upper, tube.upper[::S])
    np.testing.assert_allclose(ctl.times, np.arange(K + 1) * h)
    np.testing.assert_array_equal(tube.inputs, inputs)
    assert tube.wall_time > 0
    inside = tube.contains_states(0.5 * (tube.lower + tube.upper))
    assert inside.shape == (N,) and inside.all()
    assert not tube.contains_states(tube.upper + 1.0).any()


def test_tube_status_unordered_and_non_finite():
    # an invalid "decomposition" (delta_0 increasing in xh_1, against condition (3)):
    # the lower corner of x_0 moves at speed upper_1 = 1, its upper corner at lower_1 = 0
    crossing = MixedMonotoneSystem(2, 1, 1, lambda x, u, w: [x[1], 0.0], lambda x, u, w, xh, wh: [xh[1], 0.0])
    tube = embedding_tube(crossing, Box([0.0, 0.0], [0.5, 1.0]), [[0.0]], 1.0, Box([0.0], [0.0]), substeps=5)
    assert not tube.success and tube.status == "unordered" and "lower > upper" in tube.message
    np.testing.assert_allclose(tube.lower[:, 0], tube.times)  # lower_0(t) = t crosses 0.5
    boxes = tube.boxes()  # still usable: each box is the hull of its corners
    assert all(b.lower[0] <= b.upper[0] for b in boxes)
    # a finite-time blow-up (x' = exp(x)) with a large step: overflow -> non-finite
    blowup = MixedMonotoneSystem(1, 1, 1, lambda x, u, w: [math.exp(x[0])], lambda x, u, w, xh, wh: [math.exp(x[0])])
    tube = embedding_tube(blowup, Box([5.0], [6.0]), [[0.0]], 50.0, Box([0.0], [0.0]), substeps=5)
    assert not tube.success and tube.status == "non-finite"
    # constructed directly
    t = Tube(
        lower=np.array([[0.0], [np.inf]]),
        upper=np.array([[1.0], [2.0]]),
        times=np.array([0.0, 1.0]),
        h=1.0,
        substeps=1,
        inputs=np.zeros((1, 1)),
    )
    assert t.status == "non-finite" and not t.success
    t = Tube(
        lower=np.array([[0.0], [3.0]]),
        upper=np.array([[1.0], [2.0]]),
        times=np.array([0.0, 1.0]),
        h=1.0,
        substeps=1,
        inputs=np.zeros((1, 1)),
    )
    assert t.status == "unordered" and "row 1" in t.message


def test_tube_constructor_bad_input():
    with pytest.raises(ValueError, match="lower and upper must be"):
        Tube(
            lower=np.zeros((3, 2)),
            upper=np.zeros((3, 3)),
            times=np.zeros(3),
            h=1.0,
            substeps=1,
            inputs=np.zeros((2, 1)),
        )
    with pytest.raises(ValueError, match="times must have one entry per tube row"):
        Tube(
            lower=np.zeros((3, 2)),
            upper=np.zeros((3, 2)),
            times=np.zeros(4),
            h=1.0,
            substeps=1,
            inputs=np.zeros((2, 1)),
        )


# ------------------------------------------------------------------------- bad input
W2 = Box([-1.0, -1.0], [1.0, 1.0])
BOX4 = Box([0.0] * 4, [0.1] * 4)
U5 = np.zeros((5, 2))


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(box0=Box([0.0] * 3, [1.0] * 3)), ValueError, r"box0 has dimension 3, the system has n = 4"),
        (dict(box0=([0.0] * 4, [1.0] * 4)), TypeError, r"box0 must be a Box"),
        (dict(inputs=np.zeros((5, 3))), ValueError, r"inputs must have shape \(K, 2\), got \(5, 3\)"),
        (dict(inputs=np.zeros(5)), ValueError, r"inputs must have shape \(K, 2\)"),
        (dict(inputs=np.zeros((0, 2))), ValueError, r"inputs must contain at least one move"),
        (dict(inputs=np.full((5, 2), np.nan)), ValueError, r"inputs must be finite"),
        (dict(h=0.0), ValueError, r"h must be a positive number, got 0.0"),
        (dict(h=-0.2), ValueError, r"h must be a positive number"),
        (dict(h=float("nan")), ValueError, r"h must be a positive number"),
        (dict(substeps=0), ValueError, r"substeps must be a positive integer, got 0"),
        (dict(substeps=2.5), ValueError, r"substeps must be a positive integer"),
        (dict(substeps=True), ValueError, r"substeps must be a positive integer"),
        (dict(steps_per_substep=0), ValueError, r"steps_per_substep must be a positive integer"),
        (dict(w_bounds=Box([0.0], [1.0])), ValueError, r"w_bounds has dimension 1, the system has p = 2"),
        (dict(w_bounds=[0.0, 1.0]), TypeError, r"w_bounds must be a Box or a callable"),
        (dict(system="boat"), TypeError, r"system must be a MixedMonotoneSystem"),
    ],
)
def test_embedding_tube_bad_input(kwargs, exc, match):
    args = dict(system=BOAT, box0=BOX4, inputs=U5, h=0.2, w_bounds=W2, substeps=3)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        embedding_tube(**args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(K=0), r"K must be a positive integer"),
        (dict(h=-1.0), r"h must be a positive number"),
        (dict(substeps=0), r"substeps must be a positive integer"),
        (dict(symbolic="DM"), r"symbolic must be 'SX' or 'MX'"),
        (dict(w_bounds=Box([0.0] * 3, [1.0] * 3)), r"w_bounds has dimension 3, the system has p = 2"),
    ],
)
def test_embedding_tube_function_bad_input(kwargs, match):
    args = dict(system=BOAT, K=2, h=0.2, w_bounds=W2, substeps=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        embedding_tube_function(**args)


def _f(x, u, w):
    return x


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        ((0, 1, 1, _f, _f), {}, ValueError, r"n must be at least 1"),
        ((-1, 1, 1, _f, _f), {}, ValueError, r"n must be a non-negative integer"),
        ((2, -1, 1, _f, _f), {}, ValueError, r"m must be a non-negative integer, got -1"),
        ((2, 1, 1.5, _f, _f), {}, ValueError, r"p must be a non-negative integer, got 1.5"),
        ((2, True, 1, _f, _f), {}, ValueError, r"m must be a non-negative integer, got True"),
        ((2, 1, 1, None, _f), {}, TypeError, r"f must be callable"),
        ((2, 1, 1, _f, 3.0), {}, TypeError, r"delta must be callable"),
        ((2, 1, 1, _f, _f), dict(embedding=1), TypeError, r"embedding must be None or callable"),
        ((2, 1, 1, _f, _f), dict(state_names=("a",)), ValueError, r"state_names must have 2 entries, got 1"),
        ((2, 1, 1, _f, _f), dict(input_names=("a", "b")), ValueError, r"input_names must have 1 entries"),
    ],
)
def test_mixed_monotone_system_bad_input(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        MixedMonotoneSystem(*args, **kwargs)


def test_system_shape_checks_and_check_inputs():
    with pytest.raises(ValueError, match=r"x must have last dimension 4"):
        BOAT.dynamics(np.zeros(3), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"wh must have last dimension 2"):
        BOAT.decomposition(np.zeros(4), np.zeros(2), np.zeros(2), np.zeros(4), np.zeros(3))
    np.testing.assert_allclose(
        BOAT.dynamics(np.ones(4), np.ones(2), np.zeros(2)), BOAT.f(np.ones(4), np.ones(2), np.zeros(2))
    )
    assert check_inputs([1.0, 2.0], 1).shape == (2, 1)
    with pytest.raises(ValueError, match=r"u_seq must have shape \(K, 2\)"):
        check_inputs(np.zeros((2, 3)), 2, name="u_seq")
