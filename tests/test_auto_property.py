"""Property tests of verimpc.auto on random systems.

A hypothesis strategy composes random expression trees (bounded depth) from the
supported operations over ``x`` (n = 2), ``u`` (m = 1) and ``w`` (p = 1); operations
with a restricted domain get arguments that stay inside it for every box
(``sqrt(0.1 + e**2)``, ``log(exp(e))``, ``e / (1.5 + tanh(e))``, ``tan(1.4 tanh(e))``...).
The system is ``x_i' = -x_i + tree_i(x, u, w)``.  For the three methods:

* condition (1): ``delta(x, u, w, x, w) = f(x, u, w)``;
* conditions (2)-(4) (natural method, every pair, comparable or not): raising
  ``x_j`` (j != i) or ``w`` and lowering ``xh`` or ``wh`` never lowers ``delta_i``;
  the Jacobian-based methods on ordered pairs;
* soundness: the embedding tube from a random box contains 200 true trajectories
  (``scipy.integrate.solve_ivp``, DOP853, rtol 1e-10) started in the box under
  disturbances inside the disturbance box (constant and time-varying).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from verimpc.auto import mixed_monotone
from verimpc.backend import backend_of
from verimpc.boxes import Box
from verimpc.reach import embedding_tube

N, M, P = 2, 1, 1
METHODS = ("natural", "jacobian", "best")

UNARY = (
    "neg",
    "sin",
    "cos",
    "atan",
    "tanh",
    "abs",
    "sq",
    "cube",
    "pow4",
    "exp",
    "sqrt",
    "log",
    "inv",
    "inv_neg",
    "pow_m2",
    "rpow",
    "tan",
    "sinh",
    "erf",
    "scale",
)
BINARY = ("add", "sub", "mul", "div", "fmin", "fmax", "pow")


def _pos(e, B, kind):
    """A positive expression (>= 0.1 on every box) built from ``e``."""
    if kind == 0:
        return 0.1 + e * e
    if kind == 1:
        return 1.0 + 0.9 * B.tanh(e)
    if kind == 2:
        return B.abs(e) + 0.1
    return B.exp(0.5 * B.sin(e))


def build(tree, x, u, w, B):
    """Evaluate a tree on backend ``B`` (numpy arrays or casadi SX)."""
    op = tree[0]
    if op == "x":
        return x[tree[1]]
    if op == "u":
        return u[0]
    if op == "w":
        return w[0]
    if op == "c":
        return tree[1]
    a = build(tree[2], x, u, w, B)
    k = tree[1]  # an integer parameter of the node (positivity wrapper, exponent...)
    if op in BINARY:
        b = build(tree[3], x, u, w, B)
        if op == "add":
            return a + b
        if op == "sub":
            return a - b
        if op == "mul":
            return a * b
        if op == "div":
            return a / _pos(b, B, k % 4)
        if op == "fmin":
            return B.minimum(a, b)
        if op == "fmax":
            return B.maximum(a, b)
        return _pos(a, B, k % 4) ** (0.8 * B.tanh(b))  # interval exponent
    if op == "neg":
        return -a
    if op == "scale":
        return (k % 5 - 2.5) * a
    fn = {"sin": B.sin, "cos": B.cos, "atan": B.arctan, "tanh": B.tanh, "abs": B.abs, "erf": B.erf}
    if op in fn:
        return fn[op](a)
    if op == "sq":
        return a**2
    if op == "cube":
        return a**3
    if op == "pow4":
        return a**4
    if op == "exp":
        return B.exp(B.sin(a) + 0.3 * a) if k % 2 else B.exp(B.tanh(a))
    if op == "sqrt":
        return B.sqrt(_pos(a, B, k % 4))
    if op == "log":
        return B.log(_pos(a, B, k % 4))
    if op == "inv":
        return 1.0 / _pos(a, B, k % 4)
    if op == "inv_neg":
        return 1.0 / (-_pos(a, B, k % 4))
    if op == "pow_m2":
        return (-_pos(a, B, k % 4)) ** -2
    if op == "rpow":
        return _pos(a, B, k % 4) ** (0.5, 1.5, -0.5, 1.0 / 3.0, 2.5)[k % 5]
    if op == "tan":
        return B.tan(1.4 * B.tanh(a))
    if op == "sinh":
        return B.sinh(0.5 * a)
    raise AssertionError(op)


def _ops_backend(B):
    """numpy/casadi namespaces with ``sinh`` (not in verimpc.backend)."""
    import types

    import casadi as ca

    extra = {"sinh": np.sinh if B.name == "numpy" else ca.sinh}
    return types.SimpleNamespace(**vars(B), **extra)


def field_of(trees):
    def f(x, u, w):
        B = _ops_backend(backend_of(x, u, w))
        xs, us, ws = B.split(x, N), B.split(u, M), B.split(w, P)
        return B.stack([-xs[i] + build(trees[i], xs, us, ws, B) for i in range(N)])

    return f


leaf = st.one_of(
    st.tuples(st.just("x"), st.integers(0, N - 1)),
    st.just(("u", 0)),
    st.just(("w", 0)),
    st.tuples(st.just("c"), st.floats(-2.0, 2.0, allow_nan=False).map(lambda v: round(v, 3))),
)


def trees(depth):
    """An operation node whose arguments are leaves or (depth - 1)-trees."""
    sub = leaf if depth <= 1 else st.one_of(trees(depth - 1), leaf)
    return st.one_of(
        st.tuples(st.sampled_from(UNARY), st.integers(0, 9), sub),
        st.tuples(st.sampled_from(BINARY), st.integers(0, 9), sub, sub),
    )


def _uses_interval_leaf(tree):
    if tree[0] in ("x", "w"):
        return True
    return any(_uses_interval_leaf(t) for t in tree[2:] if isinstance(t, tuple))


@st.composite
def random_systems(draw):
    ts = [draw(trees(3)) for _ in range(N)]
    assume(any(_uses_interval_leaf(t) for t in ts))
    lower = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(N)])
    width = np.array([draw(st.floats(0.0, 0.6)) for _ in range(N)])
    w_lo = draw(st.floats(-1.0, 1.0))
    w_width = draw(st.floats(0.0, 0.6))
    inputs = np.array([[draw(st.floats(-1.0, 1.0))] for _ in range(2)])
    return ts, Box(lower, lower + width), Box([w_lo], [w_lo + w_width]), inputs


def _tame(f):
    """Reject fields that are too steep for a meaningful short-horizon test."""
    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 3, (400, N))
    u = rng.uniform(-1, 1, (400, M))
    w = rng.uniform(-1.5, 1.5, (400, P))
    with np.errstate(all="ignore"):
        v = f(x, u, w)
    return bool(np.all(np.isfinite(v)) and np.max(np.abs(v)) < 40.0)


H, SUBSTEPS, STEPS_PER = 0.25, 5, 4
TRAJ = 200


def true_trajectories(f, box0, wbox, inputs, seed):
    """TRAJ trajectories sampled at the tube's times: initial states in the box (its
    corners first), disturbances constant or sinusoidal inside the disturbance box."""
    rng = np.random.default_rng(seed)
    corners = box0.vertices()
    x0 = np.vstack([corners, box0.sample(rng, TRAJ - len(corners))])
    c, r = wbox.center, 0.5 * wbox.width
    amp = rng.uniform(-1, 1, (TRAJ, P))
    amp[: TRAJ // 2] = np.sign(amp[: TRAJ // 2])  # constant, at the bounds
    omega = np.where(np.arange(TRAJ)[:, None] < TRAJ // 2, 0.0, rng.uniform(0.5, 20.0, (TRAJ, P)))
    phase = rng.uniform(0, 2 * math.pi, (TRAJ, P))
    out = [x0]
    state = x0.ravel()
    for k, u in enumerate(inputs):
        t0 = k * H
        t_eval = t0 + H * np.arange(1, SUBSTEPS + 1) / SUBSTEPS

        def rhs(t, y, u=u):
            xs = y.reshape(TRAJ, N)
            w = c + r * np.where(omega == 0.0, amp, np.sin(omega * t + phase))
            return f(xs, np.broadcast_to(u, (TRAJ, M)), w).ravel()

        sol = solve_ivp(rhs, (t0, t0 + H), state, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
        assert sol.success
        out.extend(sol.y.T.reshape(SUBSTEPS, TRAJ, N))
        state = sol.y[:, -1]
    return np.stack(out)  # (K*SUBSTEPS + 1, TRAJ, N)


@settings(
    max_examples=150,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
)
@given(random_systems())
def test_random_systems_condition_one_and_soundness(case):
    ts, box0, wbox, inputs = case
    f = field_of(ts)
    assume(_tame(f))
    systems = {m: mixed_monotone(f, N, M, P, method=m) for m in METHODS}
    rng = np.random.default_rng(1)
    x = rng.uniform(-2, 2, (300, N))
    u = rng.uniform(-1, 1, (300, M))
    w = rng.uniform(-1.5, 1.5, (300, P))
    fx = f(x, u, w)
    trajectories = true_trajectories(f, box0, wbox, inputs, seed=2)
    for method, system in systems.items():
        # condition (1), numpy batch and floats
        np.testing.assert_allclose(system.delta(x, u, w, x, w), fx, rtol=1e-9, atol=1e-9)
        one = system.delta(list(x[0]), list(u[0]), list(w[0]), list(x[0]), list(w[0]))
        np.testing.assert_allclose(one, fx[0], rtol=1e-9, atol=1e-9)
        # soundness of the embedding tube; RK4 is not validated, so the tolerance is
        # the Richardson estimate of its error (step halved) plus 1e-7
        tube = embedding_tube(system, box0, inputs, H, wbox, substeps=SUBSTEPS, steps_per_substep=2 * STEPS_PER)
        coarse = embedding_tube(system, box0, inputs, H, wbox, substeps=SUBSTEPS, steps_per_substep=STEPS_PER)
        err_lo = np.abs(tube.lower - coarse.lower)[:, None, :]
        err_hi = np.abs(tube.upper - coarse.upper)[:, None, :]
        # a tube that blows up (non-finite, or RK4 no longer resolving it) is a valid but
        # useless enclosure: not a soundness question, so the example is discarded
        assume(tube.success and coarse.success and max(np.max(err_lo), np.max(err_hi)) < 1e-3)
        tol = 1e-7 * (1.0 + np.abs(trajectories))
        assert np.all(trajectories >= tube.lower[:, None, :] - tol - err_lo), method
        assert np.all(trajectories <= tube.upper[:, None, :] + tol + err_hi), method
    # the best method is never looser than either construction
    z = _ordered_boxes(np.random.default_rng(3), 200)
    lo_n = systems["natural"].delta(*z)
    lo_j = systems["jacobian"].delta(*z)
    lo_b = systems["best"].delta(*z)
    np.testing.assert_allclose(lo_b, np.maximum(lo_n, lo_j), rtol=1e-12, atol=1e-12)


def _ordered_boxes(rng, k):
    x = rng.uniform(-2, 2, (k, N))
    xh = x + rng.uniform(0, 1, (k, N))
    w = rng.uniform(-1.5, 1.5, (k, P))
    wh = w + rng.uniform(0, 1, (k, P))
    u = rng.uniform(-1, 1, (k, M))
    return x, u, w, xh, wh


def _check_monotone(system, x, u, w, xh, wh, rng):
    base = system.delta(x, u, w, xh, wh)
    k = x.shape[0]
    for i in range(N):
        mask = np.ones(N)
        mask[i] = 0.0  # x_i is the face variable: unconstrained
        dx = rng.uniform(0, 0.5, (k, N)) * mask * rng.integers(0, 2, (k, N))
        dxh = rng.uniform(0, 0.5, (k, N)) * mask * rng.integers(0, 2, (k, N))
        dw = rng.uniform(0, 0.5, (k, P)) * rng.integers(0, 2, (k, P))
        dwh = rng.uniform(0, 0.5, (k, P)) * rng.integers(0, 2, (k, P))
        moved = system.delta(x + dx, u, w + dw, xh - dxh, wh - dwh)
        yield base[:, i], moved[:, i], (x + dx, xh - dxh, w + dw, wh - dwh)


@settings(max_examples=100, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(ts=st.lists(trees(3), min_size=N, max_size=N))
def test_random_systems_monotone(ts):
    """Conditions (2)-(4): the natural method on arbitrary pairs (comparable or not),
    the Jacobian-based methods on moves that keep the pairs ordered."""
    f = field_of(ts)
    assume(_tame(f))
    rng = np.random.default_rng(4)
    k = 300
    x = rng.uniform(-2, 2, (k, N))
    xh = rng.uniform(-2, 2, (k, N))
    w = rng.uniform(-1.5, 1.5, (k, P))
    wh = rng.uniform(-1.5, 1.5, (k, P))
    u = rng.uniform(-1, 1, (k, M))
    natural = mixed_monotone(f, N, M, P)
    for before, after, _ in _check_monotone(natural, x, u, w, xh, wh, rng):
        assert np.all(after >= before - 1e-9 * (1 + np.abs(before)))
    x, u, w, xh, wh = _ordered_boxes(rng, k)
    for method in ("jacobian", "best"):
        system = mixed_monotone(f, N, M, P, method=method)
        for before, after, (x2, xh2, w2, wh2) in _check_monotone(system, x, u, w, xh, wh, rng):
            ordered = np.all(x2 <= xh2, axis=1) & np.all(w2 <= wh2, axis=1)
            assert np.all((after >= before - 1e-9 * (1 + np.abs(before)))[ordered]), method
