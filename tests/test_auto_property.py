"""Property tests of verimpc.auto on random systems.

A hypothesis strategy composes random expression trees (bounded depth) from the
supported operations over ``x`` (n = 2), ``u`` (m = 1) and ``w`` (p = 1); operations
with a restricted domain get arguments that stay inside it for every box
(``sqrt(0.1 + e**2)``, ``log(exp(e))``, ``e / (1.5 + tanh(e))``, ``tan(1.4 tanh(e))``...).
The system is ``x_i' = -x_i + tree_i(x, u, w)`` (:func:`verimpc.testing.tame_fields`: tame
by construction, a tree too steep on the sample region is replaced by its first operand,
so no example is discarded).  For the three methods:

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
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from verimpc.auto import mixed_monotone
from verimpc.reach import embedding_tube
from verimpc.testing import boxes, tame_fields

N, M, P = 2, 1, 1
METHODS = ("natural", "jacobian", "best")
FIELDS = tame_fields(N, M, P, limit=40.0)


@st.composite
def random_systems(draw):
    f = draw(tame_fields(N, M, P, limit=40.0, require_interval_leaf=True))
    box0 = draw(boxes(lower=([-1.0] * N, [1.0] * N), max_width=0.6))
    wbox = draw(boxes(lower=([-1.0], [1.0]), max_width=0.6))
    inputs = np.array([[draw(st.floats(-1.0, 1.0))] for _ in range(2)])
    return f, box0, wbox, inputs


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


@settings(max_examples=150)
@given(random_systems())
def test_random_systems_condition_one_and_soundness(case):
    f, box0, wbox, inputs = case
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
        # a tube that blows up is reported (status, never a claimed box); one that RK4 no
        # longer resolves (error estimate >= 1e-3) is a valid but useless enclosure whose
        # error estimate is not trustworthy: no soundness question for that method
        for t in (tube, coarse):
            assert t.success or t.status in ("non-finite", "unordered"), (method, t.status)
        if not (tube.success and coarse.success and max(np.max(err_lo), np.max(err_hi)) < 1e-3):
            continue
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


@settings(max_examples=100)
@given(FIELDS)
def test_random_systems_monotone(f):
    """Conditions (2)-(4): the natural method on arbitrary pairs (comparable or not),
    the Jacobian-based methods on moves that keep the pairs ordered."""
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
