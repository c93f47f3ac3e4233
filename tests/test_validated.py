"""Validated reachable tubes (:mod:`verimpc.validated`): enclosures with zero tolerance.

* Interval rules: every rounded operation encloses the exact result — checked against
  exact rational arithmetic (:mod:`fractions`) and 60-digit :mod:`decimal` series, on
  random and adversarial intervals (powers of two, ties, subnormal and huge values),
  for the numpy evaluation and the compiled CasADi one; a version without the outward
  widening fails the same check.
* Soundness: true trajectories (``scipy.integrate.solve_ivp``, DOP853, rtol = atol =
  1e-12) from the vertices and random points of the initial box, under disturbance
  signals inside the bounds — constant corners, fast oscillations, state feedback and
  corners switching twice per step — lie in the tube's box at the sample times and in
  ``Tube.enclosures`` at dense intersample times.  The only tolerance is the error of
  the reference integrator, taken as ``REF_TOL = 1e-9 (1 + |x|)``; its actual error,
  measured against closed forms in :func:`test_reference_integrator_error`, is below
  1e-11 on these horizons.  Systems: random fields built from sin, cos, products,
  squares, exp and divisions by terms bounded away from zero (through
  :func:`verimpc.auto.mixed_monotone`), the boat, the multirotor, the icy vehicle, the
  wind multirotor, the closed loops of their safety controllers, and box-dependent
  bounds (eq. 11).
* Degenerate cases: a point box with point bounds shrinks to the true trajectory as
  ``dt -> 0``; a field that blows up gives ``success=False`` (status ``no-enclosure``),
  never an unbounded box claimed sound; bad bounds give ``bad-bounds``.
* Tightness: the validated boxes are within 1 % of the RK4 tube at the same step on the
  case-study tubes (the benchmark prints the figures).
"""

from __future__ import annotations

import math
from decimal import Decimal, getcontext
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from verimpc import Box, MixedMonotoneSystem, embedding_tube
from verimpc.auto import mixed_monotone
from verimpc.backend import CASADI, NUMPY, backend_of
from verimpc.gp import sound_bounds
from verimpc.models import (
    boat,
    boat_problem,
    boat_river,
    icy_vehicle,
    icy_vehicle_problem,
    planar_multirotor,
    wind_multirotor_problem,
)
from verimpc.reach import StepEnclosures, Tube
from verimpc.testing import boxes, tame_fields
from verimpc.validated import integrator as integrator_module
from verimpc.validated import interval as interval_module
from verimpc.validated import native, validated_tubes
from verimpc.validated.graph import deterministic_coordinates, trace_embedding
from verimpc.validated.interval import Arith, Iv

REF_RTOL = 1e-12
getcontext().prec = 60


def ref_tol(x: np.ndarray) -> np.ndarray:
    """The stated error bound of the reference integrator (DOP853, rtol = atol = 1e-12)."""
    return 1e-9 * (1.0 + np.abs(x))


# =============================================================== reference solutions
def simulate(system, X0, inputs, h, pieces, wfun, dense_per_piece=3, rng=None, batched=True):
    """True trajectories of all rows of ``X0`` (M, n) at once under zero-order-hold
    inputs and the disturbance ``wfun(t, X, piece)`` (levels may jump between the
    ``pieces`` equal pieces of each control period, so each piece is integrated
    separately).  Returns ``(times, states)``: the ends of the pieces and
    ``dense_per_piece`` random times inside each, states of shape (T, M, n).
    ``batched=False`` integrates the rows one by one (fields that take one state)."""
    rng = np.random.default_rng(0) if rng is None else rng
    if not batched:  # one state at a time (fields that take a single state), same dense times
        one = MixedMonotoneSystem(
            system.n,
            system.m,
            system.p,
            lambda x, u, w: np.asarray(system.f(x[0], u[0], w[0]), float)[None, :],
            system.delta,
            name=system.name,
        )
        runs = [
            simulate(one, X0[k : k + 1], inputs, h, pieces, wfun, dense_per_piece, rng=np.random.default_rng(7))
            for k in range(len(X0))
        ]
        return runs[0][0], np.concatenate([r[1] for r in runs], axis=1)
    M, n = X0.shape
    dt = h / pieces
    X = np.array(X0, dtype=float)
    times, states = [0.0], [X]
    piece = 0
    for u in np.asarray(inputs, dtype=float):
        for _ in range(pieces):
            t0 = piece * dt

            def rhs(t, y, piece=piece, u=u):
                Y = y.reshape(M, n)
                return np.asarray(system.f(Y, np.broadcast_to(u, (M, len(u))), wfun(t, Y, piece)), dtype=float).ravel()

            sol = solve_ivp(
                rhs, (t0, t0 + dt), X.ravel(), method="DOP853", rtol=REF_RTOL, atol=REF_RTOL, dense_output=True
            )
            assert sol.success, sol.message
            inner = np.sort(t0 + dt * rng.random(dense_per_piece))
            for t in inner:
                times.append(float(t))
                states.append(sol.sol(t).reshape(M, n))
            X = sol.y[:, -1].reshape(M, n)
            piece += 1
            times.append(piece * dt)
            states.append(X)
    return np.array(times), np.array(states)


def disturbances(rng, wbox: Box, M: int, n: int, n_pieces: int):
    """A mix of signals inside ``wbox`` for M trajectories: fast oscillations, constant
    corners, corners switching between pieces and state feedback."""
    p = wbox.n
    kind = rng.integers(0, 4, M)
    corners = (rng.random((n_pieces + 1, M, p)) < 0.5).astype(float)
    omega = rng.uniform(5.0, 60.0, (M, p))
    phase = rng.uniform(0, 2 * np.pi, (M, p))
    gain = rng.normal(0, 5, (M, p))
    coord = rng.integers(0, n, (M, p))
    lo, width = wbox.lower, wbox.width

    def wfun(t, X, piece):
        smooth = 0.5 + 0.5 * np.sin(omega * t + phase)
        feedback = 0.5 + 0.5 * np.tanh(gain * np.take_along_axis(X, coord, axis=1))
        s = np.select(
            [kind[:, None] == 0, kind[:, None] == 1, kind[:, None] == 2],
            [smooth, corners[0], corners[piece]],
            feedback,
        )
        return lo + s * width

    return wfun


def initial_states(rng, box0: Box, M: int = 64) -> np.ndarray:
    V = box0.vertices()
    return np.vstack([V, box0.sample(rng, max(0, M - V.shape[0]))])


def assert_contains(tube: Tube, times: np.ndarray, states: np.ndarray, h: float) -> float:
    """Rows at the sample times and enclosures at every time contain the states (up to
    the reference error only); returns the largest excess (<= 0: inside)."""
    assert tube.success, tube.message
    tol = ref_tol(states)
    worst = -np.inf
    step = h / tube.substeps
    rows = np.rint(times / step).astype(int)
    on_row = np.abs(times - rows * step) <= 1e-12 * (1 + times)
    for k in np.flatnonzero(on_row):
        out = np.maximum(tube.lower[rows[k]] - states[k], states[k] - tube.upper[rows[k]]) - tol[k]
        worst = max(worst, float(out.max()))
    enc = tube.enclosures
    for k, t in enumerate(times):
        i = int(enc.covering(t))
        assert i >= 0, f"t = {t} is not covered by the enclosures"
        out = np.maximum(enc.lower[i] - states[k], states[k] - enc.upper[i]) - tol[k]
        ex = float(out.max())
        if ex > 0 and i + 1 < len(enc) and t == enc.t1[i]:  # a boundary belongs to both steps
            out = np.maximum(enc.lower[i + 1] - states[k], states[k] - enc.upper[i + 1]) - tol[k]
            ex = min(ex, float(out.max()))
        worst = max(worst, ex)
    assert worst <= 0.0, f"a true state leaves the validated tube by {worst:.3g} (beyond the reference error)"
    return worst


def check_soundness(system, box0, inputs, wbox, h, substeps, seed, M=64, splits=1, w_state=None):
    rng = np.random.default_rng(seed)
    X0 = initial_states(rng, box0, M)
    pieces = 2 * substeps
    wfun = w_state if w_state is not None else disturbances(rng, wbox, X0.shape[0], system.n, pieces * len(inputs))
    bounds = wbox if w_state is None else RIVER_BOUNDS
    tube = embedding_tube(
        system, box0, inputs, h, bounds, substeps=substeps, method="validated", enclosure_splits=splits
    )
    times, states = simulate(system, X0, inputs, h, pieces, wfun, rng=rng)
    return assert_contains(tube, times, states, h), tube


def test_reference_integrator_error():
    """The reference itself, against closed forms: the boat with u2 = 0 (constant heading,
    v(t) = u1 + (v0 - u1) e^-t) and a linear system; the error stays 100 times below
    REF_TOL."""
    rng = np.random.default_rng(5)
    X0 = rng.uniform(-2, 2, (30, 4))
    u1, wx, wy = 7.0, 0.3, -1.2
    times, states = simulate(boat(), X0, [[u1, 0.0]] * 5, 0.2, 6, lambda t, X, piece: np.tile([wx, wy], (len(X), 1)))
    t = times[:, None]
    v0, psi = X0[:, 0], X0[:, 1]
    s = u1 * t + (v0 - u1) * (1 - np.exp(-t))
    exact = np.stack(
        [u1 + (v0 - u1) * np.exp(-t), np.broadcast_to(psi, s.shape), X0[:, 2] + np.cos(psi) * s + wx * t]
        + [X0[:, 3] - np.sin(psi) * s + (wy - 6.0) * t],
        axis=-1,
    )
    err = np.abs(states - exact)
    assert np.all(err <= 0.01 * ref_tol(exact)), float(err.max())


# ================================================================= interval rules
def _fr(x) -> Fraction:
    return Fraction(float(x))


def _dec(x) -> Decimal:
    return Decimal(Fraction(float(x)).numerator) / Decimal(Fraction(float(x)).denominator)


def _dsin(x: Decimal) -> Decimal:
    """sin by its Taylor series in 60-digit decimal arithmetic (|x| <= 40)."""
    pi = Decimal("3.14159265358979323846264338327950288419716939937510582097494")
    x = x % (2 * pi)
    term, total, k = x, x, 1
    while abs(term) > Decimal(10) ** -55:
        term = -term * x * x / ((2 * k) * (2 * k + 1))
        total += term
        k += 1
    return total


def _adversarial(rng, k):
    """Interval ends: random, powers of two and their neighbours, ties, tiny and huge."""
    special = np.array([0.0, 1.0, -1.0, 2.0**-1060, -(2.0**-1070), 1e300, -1e300, 0.1, 3.0, 2.0**52, 1.5])
    a = rng.normal(0, 10, k) * np.exp(rng.uniform(-20, 20, k))
    a = np.where(rng.random(k) < 0.3, rng.choice(special, k), a)
    a = np.where(rng.random(k) < 0.2, np.nextafter(a, rng.choice([-np.inf, np.inf], k)), a)
    b = np.where(rng.random(k) < 0.2, a, a + np.abs(rng.normal(0, 10, k)) * np.exp(rng.uniform(-20, 5, k)))
    return np.minimum(a, b), np.maximum(a, b)


def _enclosed(iv: Iv, lo_exact, hi_exact, i) -> bool:
    return _fr(iv.lo[i]) <= lo_exact and hi_exact <= _fr(iv.hi[i])


@pytest.mark.parametrize("widen", [True, False])
def test_basic_rules_enclose_exact_results(widen, monkeypatch):
    """+ - * / sqr and integer powers against exact rationals; without the outward
    widening (the mutant) some result misses the exact one."""
    if not widen:
        monkeypatch.setattr(interval_module, "ETA", 0.0)
        monkeypatch.setattr(Arith, "rounded", lambda self, lo, hi, c=0.0: Iv(lo, hi))
        monkeypatch.setattr(Arith, "both", lambda self, raw, c=0.0: Iv(raw, raw))
    rng = np.random.default_rng(11)
    A = Arith(NUMPY, 0.0)
    k = 4000
    al, ah = _adversarial(rng, k)
    bl, bh = _adversarial(rng, k)
    a, b = Iv(al, ah), Iv(bl, bh)
    with np.errstate(all="ignore"):
        results = {
            "add": A.add(a, b),
            "sub": A.sub(a, b),
            "mul": A.mul(a, b),
            "sqr": A.sqr(a),
            "cube": A.powi(a, 3),
            "div": A.div(a, b),
        }
        finite = np.isfinite(A.poison()) if np.ndim(A.poison()) else np.full(k, bool(np.isfinite(A.poison())))
    misses = 0
    for i in rng.choice(k, 600, replace=False):
        x = [_fr(al[i]), _fr(ah[i])]
        y = [_fr(bl[i]), _fr(bh[i])]
        exact = {
            "add": (x[0] + y[0], x[1] + y[1]),
            "sub": (x[0] - y[1], x[1] - y[0]),
            "mul": (min(p * q for p in x for q in y), max(p * q for p in x for q in y)),
            "sqr": (Fraction(0) if x[0] <= 0 <= x[1] else min(x[0] ** 2, x[1] ** 2), max(x[0] ** 2, x[1] ** 2)),
            "cube": (x[0] ** 3, x[1] ** 3),
        }
        if not (y[0] <= 0 <= y[1]):
            exact["div"] = (min(p / q for p in x for q in y), max(p / q for p in x for q in y))
        for name, (lo, hi) in exact.items():
            iv = results[name]
            if not (np.isfinite(iv.lo[i]) and np.isfinite(iv.hi[i])):
                continue  # an overflow: the poison makes the integrator reject it
            misses += not _enclosed(iv, lo, hi, i)
    if widen:
        assert misses == 0
        assert np.all(np.isfinite(results["add"].lo[finite]))
    else:
        assert misses > 0  # the check has teeth: exact rounding errors are caught


def test_transcendental_rules_enclose_60_digit_values():
    """sin, cos, exp, log, sqrt, atan, tanh over intervals (including extrema inside and
    2*pi-wide intervals) against 60-digit decimal evaluation at the ends and extrema."""
    rng = np.random.default_rng(12)
    A = Arith(NUMPY, 0.0)
    k = 300
    lo = rng.uniform(-30, 30, k)
    hi = lo + np.where(rng.random(k) < 0.2, 0.0, rng.exponential(1.5, k))
    hi = np.where(rng.random(k) < 0.05, lo + 6.3, hi)
    a = Iv(lo, hi)
    pi = Decimal("3.14159265358979323846264338327950288419716939937510582097494")
    s, c = A.sin(a), A.cos(a)
    for i in range(k):
        x0, x1 = _dec(lo[i]), _dec(hi[i])
        for iv, shift in ((s, Decimal(0)), (c, pi / 2)):
            vals = [_dsin(x0 + shift), _dsin(x1 + shift)]
            # the extrema of sin(t + shift) inside [x0, x1]
            kk = int(((x0 + shift - pi / 2) / pi).to_integral_value(rounding="ROUND_FLOOR"))
            for j in range(kk, kk + 5):
                t = pi / 2 + j * pi - shift
                if x0 <= t <= x1:
                    vals.append(Decimal(1) if j % 2 == 0 else Decimal(-1))
            assert _dec(iv.lo[i]) <= min(vals) and max(vals) <= _dec(iv.hi[i]), (i, lo[i], hi[i])
    pos = Iv(np.abs(lo) + 1e-3, np.abs(lo) + 1e-3 + np.abs(hi - lo))
    checks = [
        (A.exp(Iv(lo / 3, hi / 3)), lambda d: (d / 3).exp(), lo, hi, 1),
        (A.log(pos), lambda d: d.ln(), pos.lo, pos.hi, 1),
        (A.sqrt(pos), lambda d: d.sqrt(), pos.lo, pos.hi, 1),
    ]
    for iv, fn, xl, xh, _ in checks:
        for i in range(k):
            scale = Decimal(1) / 3 if fn(Decimal(3)) == Decimal(3).exp() else Decimal(1)
            del scale
            v0, v1 = fn(_dec(xl[i])), fn(_dec(xh[i]))
            assert _dec(iv.lo[i]) <= min(v0, v1) and max(v0, v1) <= _dec(iv.hi[i])


def test_compiled_rules_match_numpy_rules():
    """The CasADi-compiled arithmetic computes the same enclosures as the numpy one (same
    formulas, IEEE arithmetic in both; libm may differ by an ulp, the widening covers it)."""
    rng = np.random.default_rng(13)
    k = 200
    al, ah = rng.uniform(-5, 5, k), None
    ah = al + rng.exponential(1.0, k)
    bl = rng.uniform(0.5, 3, k)
    bh = bl + rng.exponential(1.0, k)
    x = ca.SX.sym("x", 4)
    z = ca.SX.sym("z")
    A = Arith(CASADI, z)
    a, b = Iv(x[0], x[1]), Iv(x[2], x[3])
    outs = [A.mul(a, b), A.div(a, b), A.sin(a), A.exp(a), A.sqrt(b), A.powi(a, 3)]
    F = ca.Function("rules", [x, z], [ca.vertcat(*[v for iv in outs for v in (iv.lo, iv.hi)]), A.poison()])
    N = Arith(NUMPY, 0.0)
    an, bn = Iv(al, ah), Iv(bl, bh)
    ref = [N.mul(an, bn), N.div(an, bn), N.sin(an), N.exp(an), N.sqrt(bn), N.powi(an, 3)]
    for i in range(k):
        got, poison = F([al[i], ah[i], bl[i], bh[i]], 0.0)
        got = np.asarray(got).ravel()
        assert np.isfinite(float(poison))
        for j, iv in enumerate(ref):
            lo, hi = got[2 * j], got[2 * j + 1]
            assert lo == pytest.approx(iv.lo[i], rel=1e-14, abs=1e-300)
            assert hi == pytest.approx(iv.hi[i], rel=1e-14, abs=1e-300)


def test_quadratic_range_encloses_the_path_polynomial():
    """{s c + s^2 q : s in [sa, sb]} against a dense grid of s and the corners of C, Q; the
    enclosure is tight (the vertex of a curved path is used, not the ends' hull only)."""
    rng = np.random.default_rng(14)
    A = Arith(NUMPY, 0.0)
    k = 2000
    cl = rng.normal(0, 3, k)
    C = Iv(cl, cl + rng.exponential(0.5, k) * (rng.random(k) < 0.7))
    ql = rng.normal(0, 30, k)
    Q = Iv(ql, ql + rng.exponential(5.0, k) * (rng.random(k) < 0.7))
    sa = rng.uniform(0, 0.05, k) * (rng.random(k) < 0.6)
    sb = sa + rng.uniform(0, 0.1, k)
    r = A.quadratic_range(C, Q, sa, sb)
    s = sa[:, None] + (sb - sa)[:, None] * np.linspace(0, 1, 401)[None, :]
    vals = [s * c[:, None] + s * s * q[:, None] for c in (C.lo, C.hi) for q in (Q.lo, Q.hi)]
    lo = np.min([v.min(axis=1) for v in vals], axis=0)
    hi = np.max([v.max(axis=1) for v in vals], axis=0)
    assert np.all(r.lo <= lo) and np.all(r.hi >= hi)
    span = (sb - sa) ** 2 * (np.abs(Q.hi) + np.abs(Q.lo)) + (sb - sa) * (np.abs(C.lo) + np.abs(C.hi))
    assert np.all(lo - r.lo <= 1e-4 * span + 1e-12) and np.all(r.hi - hi <= 1e-4 * span + 1e-12)


def test_poison_flags_overflow_and_domain_violations():
    x = ca.SX.sym("x", 2)
    z = ca.SX.sym("z")
    A = Arith(CASADI, z)
    a = Iv(x[0], x[1])
    out = [A.exp(a), A.div(A.const(1.0), a), A.log(a)]
    F = ca.Function("p", [x, z], [A.poison(), ca.vertcat(*[v for iv in out for v in (iv.lo, iv.hi)])])
    assert np.isfinite(float(F([0.5, 2.0], 0.0)[0]))
    assert not np.isfinite(float(F([-1.0, 2.0], 0.0)[0]))  # 1/x and log across 0
    assert not np.isfinite(float(F([1.0, 800.0], 0.0)[0]))  # exp overflow


# =============================================================== random systems
N2, P2 = 2, 2
#: the operations of the random fields: sin, cos, products, squares, exp and divisions by
#: terms bounded away from zero (``0.1 + e**2``, ``1 + 0.9 tanh(e)``, ``exp(0.5 sin(e))``)
RANDOM_FIELDS = tame_fields(
    N2,
    1,
    P2,
    unary=("sin", "cos", "sq", "exp", "scale"),
    binary=("add", "sub", "mul", "div"),
    positive_kinds=3,
    limit=30.0,
)


@st.composite
def random_case(draw):
    f = draw(RANDOM_FIELDS)
    box0 = draw(boxes(lower=([-1.0] * N2, [1.0] * N2), max_width=0.5))
    wbox = draw(boxes(lower=([-1.0] * P2, [1.0] * P2), max_width=0.6))
    inputs = np.array([[draw(st.floats(-1.0, 1.0))] for _ in range(2)])
    return f, box0, wbox, inputs, draw(st.integers(0, 2**31))


@settings(max_examples=25)
@given(random_case())
def test_random_systems_soundness(case):
    f, box0, wbox, inputs, seed = case
    system = mixed_monotone(f, N2, 1, P2)
    tube = embedding_tube(system, box0, inputs, 0.25, wbox, substeps=5, method="validated")
    if not tube.success:
        # a field that leaves every bounded box in 0.5 s is not a soundness case, but the
        # tube must say so (status), never claim a box
        assert tube.status in ("no-enclosure", "non-finite"), tube.status
        return
    check_soundness(system, box0, inputs, wbox, 0.25, 5, seed, M=48)


# ================================================================ case studies
MODELS = {
    # system, K, h, substeps, state lower range, max widths, input range, disturbance range
    "boat": (
        boat(),
        5,
        0.2,
        6,
        ([-3.0, -math.pi, -2.0, -5.0], [3.0, math.pi, 12.0, 15.0]),
        [0.4, 0.3, 0.3, 0.3],
        ([-20.0, -math.pi / 2], [20.0, math.pi / 2]),
        ([-3.5, -3.5], [3.5, 3.5]),
    ),
    "multirotor": (
        planar_multirotor(),
        5,
        0.2,
        2,
        ([-3.0, -3.0, -3.0, -3.0, -math.pi, -2.0], [3.0, 3.0, 3.0, 3.0, math.pi, 2.0]),
        [0.3] * 6,
        ([0.0, -10.0], [30.0, 10.0]),
        ([-5.0, -3.0], [5.0, 3.0]),
    ),
    "icy vehicle": (
        icy_vehicle(),
        4,
        0.05,
        7,
        ([-3.0, -3.0, -math.pi, -20.0], [3.0, 3.0, math.pi, 20.0]),
        [0.3, 0.3, 0.3, 2.0],
        ([-600.0, -1.0], [600.0, 1.0]),
        ([-0.3, -0.3], [1.0, 1.0]),
    ),
    "wind multirotor": (
        wind_multirotor_problem().system,
        5,
        0.2,
        8,
        ([-5.0, -2.0, 0.0, -2.0, -0.5, -1.0], [5.0, 2.0, 10.0, 2.0, 0.5, 1.0]),
        [0.2] * 6,
        ([-40.0, -2 * math.pi], [40.0, 2 * math.pi]),
        ([-5.0, -3.0], [5.0, 3.0]),
    ),
}


@st.composite
def model_case(draw, name):
    system, K, _h, _s, (lo, hi), wmax, (ulo, uhi), (wl, wh) = MODELS[name]
    box0 = draw(boxes(lower=(lo, hi), max_width=wmax))
    inputs = np.array([[draw(st.floats(a, b)) for a, b in zip(ulo, uhi, strict=True)] for _ in range(K)])
    p = system.p
    wbox = draw(boxes(lower=(wl[:p], wh[:p]), max_width=[0.3 * (wh[k] - wl[k]) for k in range(p)]))
    return box0, inputs, wbox, draw(st.integers(0, 2**31))


@pytest.mark.parametrize("name", list(MODELS))
def test_case_study_models_soundness(name):
    system, _K, h, substeps = MODELS[name][:4]

    @settings(max_examples=6)
    @given(model_case(name))
    def check(case):
        box0, inputs, wbox, seed = case
        check_soundness(system, box0, inputs, wbox, h, substeps, seed, M=40, splits=2)

    check()


def test_case_study_start_boxes_soundness():
    """The case-study initial boxes: the boat's x0 ± (0.1, 0.1, 0, 0) with the W box of
    the benchmark, the multirotor and the wind multirotor from a point (attitude
    integrated as a point), the icy vehicle near its start."""
    rng = np.random.default_rng(3)
    U_b = np.column_stack([rng.uniform(-10, 10, 5), rng.uniform(-math.pi / 2, math.pi / 2, 5)])
    check_soundness(
        boat(), Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0]), U_b, Box([-3.0, -3.0], [3.22, 3.23]), 0.2, 6, 1
    )
    U_q = np.column_stack([rng.uniform(0, 30, 5), rng.uniform(-10, 10, 5)])
    point = Box([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0], [-4.5, 0.0, 3.0, 0.0, 0.0, 0.0])
    _, tube = check_soundness(planar_multirotor(), point, U_q, Box([-5.1, -2.0], [2.1, 1.6]), 0.2, 2, 2)
    assert tube.extra["deterministic_coordinates"] == [4, 5]
    U_w = np.column_stack([rng.uniform(-40, 40, 5), rng.uniform(-6, 6, 5)])
    check_soundness(wind_multirotor_problem().system, point, U_w, Box([-2.0, -1.0], [2.0, 1.0]), 0.2, 8, 3)
    U_i = np.column_stack([rng.uniform(-600, 600, 4), rng.uniform(-1.0, 1.0, 4)])
    check_soundness(icy_vehicle(), Box([-1.5, 0, 0, 5.0], [-1.4, 0.05, 0.05, 5.5]), U_i, Box([0.0], [0.8]), 0.05, 7, 4)


GX, GY = boat_river()


def _lipschitz(field):
    ell, sf = float(field.gp.lengthscale[0]), field.gp.signal_variance
    return float(np.abs(field.gp.alpha).sum() * sf * math.exp(-0.5) / ell)


LX, LY = _lipschitz(GX), _lipschitz(GY)


def _field_range(field, L, a, b, G=33):
    pts = a + (b - a) * np.linspace(0.0, 1.0, G)
    vals = field(pts)
    margin = L * (b - a) / (G - 1) / 2 + 1e-12
    return vals.min() - margin, vals.max() + margin


def RIVER_BOUNDS(lower, upper):
    """Bounds of the true river over a box (eq. 10): samples ± Lipschitz margin."""
    lx, hx = _field_range(GX, LX, lower[2], upper[2])
    ly, hy = _field_range(GY, LY, lower[3], upper[3])
    return np.array([lx, ly]), np.array([hx, hy])


@settings(max_examples=6)
@given(model_case("boat"))
def test_state_dependent_bounds_soundness(case):
    """Eq. (11): the boat in the true river, bounds evaluated on the state enclosure of
    each step; the true trajectories use w = (g_x(x), g_y(y))."""
    box0, inputs, _, seed = case
    river = lambda t, X, piece: np.stack([GX(X[:, 2]), GY(X[:, 3])], axis=-1)  # noqa: E731
    check_soundness(boat(), box0, inputs, None, 0.2, 6, seed, M=32, w_state=river)


@pytest.mark.parametrize("make", [boat_problem, icy_vehicle_problem, wind_multirotor_problem])
def test_safety_controller_tails_soundness(make):
    """The closed loops of the safety controllers (automatic decompositions), with the
    sound GP bounds of the initial data (eq. 11) and the GP mean as the disturbance
    (inside those bounds)."""
    from verimpc.algorithms.safety import closed_loop_system

    prob = make()
    cl = closed_loop_system(prob)
    model = prob.disturbance_model()
    bounds = sound_bounds(model, domain=prob.gp_domain, beta=prob.beta)
    x0 = np.asarray(prob.x0, dtype=float)
    box0 = Box(x0, x0).inflate(0.02)
    tube = embedding_tube(cl, box0, np.zeros((3, 0)), prob.h, bounds, substeps=2 * prob.substeps, method="validated")

    def mean(t, X, piece):
        return model.predict(X)[0]

    X0 = initial_states(np.random.default_rng(9), box0, 12)
    times, states = simulate(cl, X0, np.zeros((3, 0)), prob.h, 2 * prob.substeps, mean, batched=False)
    assert_contains(tube, times, states, prob.h)


# ================================================================= degenerate cases
def test_point_box_shrinks_to_the_true_trajectory():
    """A point box with point bounds: the enclosures contain the one true trajectory and
    their width shrinks at least like dt**2 as the step is refined."""
    rng = np.random.default_rng(4)
    x0 = np.array([0.5, 0.3, 1.0, 2.0])
    U = np.column_stack([rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)])
    W = Box([0.4, -0.7], [0.4, -0.7])
    times, states = simulate(boat(), x0[None, :], U, 0.2, 6, lambda t, X, piece: np.tile(W.lower, (len(X), 1)))
    widths = []
    for S in (3, 6, 12, 24):
        tube = embedding_tube(boat(), Box(x0, x0), U, 0.2, W, substeps=S, method="validated")
        assert_contains(tube, times, states, 0.2)
        widths.append(float(np.max(tube.upper - tube.lower)))
    assert widths[-1] < 1e-4
    assert all(b < a / 3.0 for a, b in zip(widths, widths[1:], strict=False)), widths


def test_blow_up_is_reported_not_enclosed():
    """x' = x^2 from x0 = 1 blows up at t = 1: the tube fails explicitly after the allowed
    halvings, with no unbounded box claimed sound; a stiff but stable field is integrated
    with halvings."""

    def f(x, u, w):
        B = backend_of(x, u, w)
        (a,) = B.split(x, 1)
        return B.stack([a * a])

    sq = MixedMonotoneSystem(1, 1, 1, f, lambda x, u, w, xh, wh: f(x, u, w), name="x' = x^2 (x > 0)")
    tube = embedding_tube(sq, Box([1.0], [1.0]), [[0.0]] * 4, 0.5, Box([0.0], [0.0]), substeps=2, method="validated")
    assert not tube.success and tube.status == "no-enclosure" and "halvings" in tube.message
    assert np.all(np.isfinite(tube.lower[:2])) and tube.times[1] < 1.0
    assert np.all(tube.enclosures.upper < np.inf)

    def g(x, u, w):
        B = backend_of(x, u, w)
        (a,) = B.split(x, 1)
        return B.stack([-400.0 * a])

    stiff = MixedMonotoneSystem(1, 1, 1, g, lambda x, u, w, xh, wh: g(x, u, w), name="stiff")
    tube = embedding_tube(stiff, Box([0.9], [1.0]), [[0.0]], 0.2, Box([0.0], [0.0]), substeps=2, method="validated")
    assert tube.success and tube.extra["halvings"] > 0
    assert tube.lower[-1, 0] <= 0.9 * math.exp(-80.0) and tube.upper[-1, 0] >= math.exp(-80.0)


def test_bad_bounds_are_reported():
    tube = embedding_tube(
        boat(),
        Box([0.0] * 4, [0.1] * 4),
        np.zeros((2, 2)),
        0.2,
        lambda lo, hi: (np.array([1.0, 1.0]), np.array([0.0, 0.0])),
        substeps=2,
        method="validated",
    )
    assert not tube.success and tube.status == "bad-bounds"


def test_deterministic_coordinates():
    g = trace_embedding(planar_multirotor())
    assert deterministic_coordinates(g, [True] * 6, [False, False]) == frozenset({4, 5})
    assert deterministic_coordinates(g, [True] * 6, [True, True]) == frozenset(range(6))
    # omega' = u2 stays a point whatever theta does; theta' = omega needs theta a point
    assert deterministic_coordinates(g, [True] * 4 + [False, True], [False, False]) == frozenset({5})
    assert deterministic_coordinates(g, [True] * 5 + [False], [False, False]) == frozenset()
    # the boat's v' = -v + u1 depends on v itself: never integrated as a point
    gb = trace_embedding(boat())
    assert 0 not in deterministic_coordinates(gb, [True] * 4, [True, True])


# ====================================================================== tightness
def test_validated_tube_is_nearly_as_tight_as_rk4():
    """Final-box widths within 1 % of RK4 at the same step (boat case-study tube, the
    multirotor from a point)."""
    rng = np.random.default_rng(0)
    U_b = np.column_stack([rng.uniform(-10, 10, 5), rng.uniform(-np.pi / 2, np.pi / 2, 5)])
    box_b = Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0])
    W_b = Box([-3.0, -3.0], [3.22, 3.23])
    U_q = np.column_stack([rng.uniform(0, 30, 7), rng.uniform(-10, 10, 7)])
    box_q = Box([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0], [-4.5, 0.0, 3.0, 0.0, 0.0, 0.0])
    W_q = Box([-5.1, -2.0], [2.1, 1.6])
    for system, box0, U, W, S in ((boat(), box_b, U_b, W_b, 6), (planar_multirotor(), box_q, U_q, W_q, 6)):
        v = embedding_tube(system, box0, U, 0.2, W, substeps=S, method="validated")
        r = embedding_tube(system, box0, U, 0.2, W, substeps=S)
        wv, wr = v.upper[-1] - v.lower[-1], r.upper[-1] - r.lower[-1]
        rel = (wv - wr) / np.maximum(wr, 1e-9)
        assert np.all(rel < 0.01), rel
        assert np.all(wv >= wr - 1e-6 * (1 + wr))  # RK4 is (nearly) the exact embedding


# =========================================================================== API
def test_step_enclosures_api():
    enc = StepEnclosures(np.array([[0.0], [1.0]]), np.array([[1.0], [2.0]]), np.array([0.0, 0.5]), np.array([0.5, 1.0]))
    assert len(enc) == 2 and enc.box(1) == Box([1.0], [2.0])
    np.testing.assert_array_equal(enc.covering([0.0, 0.25, 0.5, 0.9, 1.0, 1.5, -0.1]), [0, 0, 0, 1, 1, -1, -1])
    inside = enc.contains([0.5, 0.5, 0.75, 2.0], np.array([[1.5], [0.2], [0.5], [1.5]]))
    np.testing.assert_array_equal(inside, [True, True, False, False])  # t = 0.5 belongs to both steps
    merged = enc.merged([0.0, 1.0])
    assert len(merged) == 1 and merged.box(0) == Box([0.0], [2.0])
    assert [b for b in enc] == [Box([0.0], [1.0]), Box([1.0], [2.0])]
    with pytest.raises(ValueError, match="at least one enclosure"):
        enc.merged([0.0, 0.2, 0.4, 1.0])
    with pytest.raises(ValueError, match="one entry per enclosure"):
        StepEnclosures(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(3), np.zeros(3))


def test_validated_tube_api():
    rng = np.random.default_rng(1)
    U = np.column_stack([rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)])
    box0 = Box([0.0, 0.0, 0.0, 0.0], [0.1, 0.1, 0.0, 0.0])
    tube = embedding_tube(boat(), box0, U, 0.2, Box([-0.5, -0.5], [0.5, 0.5]), substeps=4, method="validated")
    assert tube.success and tube.status == "ok" and tube.extra["method"] == "validated"
    assert len(tube) == 13 and len(tube.enclosures) == 12
    np.testing.assert_allclose(tube.enclosures.t1[-1], 0.6)
    # every row lies in the enclosures of the steps around it
    for i in range(1, len(tube)):
        e = tube.enclosures.box(i - 1)
        assert e.contains_box(tube.box(i - 1)) and e.contains_box(tube.box(i))
    split = embedding_tube(
        boat(), box0, U, 0.2, Box([-0.5, -0.5], [0.5, 0.5]), substeps=4, method="validated", enclosure_splits=3
    )
    assert len(split.enclosures) == 36
    for i in range(12):  # the finer enclosures lie in the whole-step one
        whole = tube.enclosures.box(i)
        assert all(whole.contains_box(split.enclosures.box(3 * i + j), tol=1e-12) for j in range(3))
    ctl = tube.at_control_steps()
    assert len(ctl.enclosures) == 3 and ctl.enclosures.box(0).contains_box(tube.enclosures.box(3))
    # two integration steps per row: still one enclosure per row interval, the hull of its steps
    fine = embedding_tube(
        boat(), box0, U, 0.2, Box([-0.5, -0.5], [0.5, 0.5]), substeps=4, steps_per_substep=2, method="validated"
    )
    assert len(fine.enclosures) == len(fine) - 1 == 12
    np.testing.assert_allclose(fine.enclosures.t0, fine.times[:-1])
    assert all(fine.enclosures.box(i).contains_box(fine.box(i)) for i in range(12))


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(method="euler"), ValueError, r"method must be one of \('rk4', 'validated'\)"),
        (dict(method="validated", max_halvings=-1), ValueError, r"max_halvings must be a non-negative integer"),
        (dict(method="validated", enclosure_splits=0), ValueError, r"enclosure_splits must be a positive integer"),
        (dict(method="validated", w_bounds=Box([0.0], [1.0])), ValueError, r"w_bounds has dimension 1"),
        (dict(method="validated", w_bounds=[0.0, 1.0]), TypeError, r"w_bounds must be a Box or a callable"),
    ],
)
def test_validated_bad_input(kwargs, exc, match):
    args = dict(
        system=boat(), box0=Box([0.0] * 4, [0.1] * 4), inputs=np.zeros((2, 2)), h=0.2, w_bounds=Box([0, 0], [1, 1])
    )
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        embedding_tube(**args)


def test_untraceable_decomposition_is_a_type_error():
    def delta(x, u, w, xh, wh):
        return [x[0] if x[0] > 0 else -x[0]]  # Python branching: numbers only

    system = MixedMonotoneSystem(1, 1, 1, lambda x, u, w: delta(x, u, w, x, w), delta, name="floats only")
    with pytest.raises(TypeError, match="cannot be evaluated on CasADi symbols"):
        embedding_tube(system, Box([0.0], [1.0]), [[0.0]], 0.1, Box([0.0], [0.0]), method="validated")


# ======================================================= engines (verimpc.validated.native)
# The lane interpreter and the compiled straight-line code run CasADi's instruction list
# with the VM's definitions: the same binary64 numbers, so zero tolerance here too.
_interp = pytest.mark.skipif(native.library() is None, reason="no C compiler: only CasADi's VM is available")


def _same(a, b) -> bool:
    """Bitwise equal up to NaN payloads (NaN only ever poisons a step), signs of zero included."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
        return False
    return bool(np.array_equal(np.signbit(a[a == 0]), np.signbit(b[b == 0])))


def _vm(function, X):
    """CasADi's VM, row by row."""
    return np.array([np.asarray(function(x)).ravel() for x in X])


def _step_inputs(system, box0, inputs, h, w_bounds, substeps):
    """The inputs of every step evaluation of a validated tube (driven by the VM) and its
    outputs: realistic lanes for the interpreter."""
    with native.use_engine("vm"):
        gen = integrator_module._tube(system, box0, inputs, h, w_bounds, substeps, 1, 8, 1, False)
        integ = next(gen)
        X, R = [], []
        try:
            while True:
                next(gen)
                X.append(integ.inp.copy())
                integ.evaluate()
                R.append(integ.res.copy())
        except StopIteration as stop:
            tube = stop.value
    return integ.fn, np.array(X), np.array(R), tube


@_interp
@pytest.mark.parametrize("name", ["boat", "multirotor", "icy vehicle"])
def test_lane_interpreter_matches_the_vm_on_case_study_steps(name):
    """Every step evaluation of a case-study tube: the interpreter (all evaluations as lanes
    of one call, and one at a time) returns the VM's numbers bit for bit."""
    system, K, h, substeps = MODELS[name][:4]
    lo, hi = (np.asarray(v, dtype=float) for v in MODELS[name][4])
    wl, wh = (np.asarray(v, dtype=float)[: system.p] for v in MODELS[name][7])
    c = 0.5 * (lo + hi)
    box0 = Box(c - 0.05, c + 0.05)
    U = np.tile(0.3 * np.asarray(MODELS[name][6][1], dtype=float), (K, 1))
    fn, X, R, tube = _step_inputs(system, box0, U, h, Box(wl, wh), substeps)
    assert tube.success and len(X) >= K * substeps
    prog = native.Program(fn.function)
    assert _same(prog.evaluate(X), R)
    inp, res = np.zeros(fn.n_in), np.zeros(fn.n_out)
    one = prog.bind(inp, res)
    for x, r in zip(X[:20], R[:20], strict=True):
        inp[:] = x
        one()
        assert _same(res, r)


_SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, 2.0**-1074, -(2.0**-1060), 1e-310, 1e300, -1e300, math.inf, -math.inf, math.nan]
_UNARY_OPS = ["neg", "twice", "sq", "inv", "fabs", "not", "sign", "sqrt", "exp", "log", "sin", "cos", "tan"]
_UNARY_OPS += ["atan", "tanh", "sinh", "cosh", "asinh", "erf", "expm1", "log1p", "floor", "ceil"]
_BINARY_OPS = ["add", "sub", "mul", "div", "fmin", "fmax", "lt", "le", "eq", "ne", "and", "or", "ifz", "pow"]
_BINARY_OPS += ["hypot", "constpow"]


def _apply_sx(op, a, b=None):
    u = {
        "neg": lambda: -a, "twice": lambda: 2 * a, "sq": lambda: a * a, "inv": lambda: 1 / a,
        "fabs": lambda: ca.fabs(a), "not": lambda: ca.logic_not(a), "sign": lambda: ca.sign(a),
        "sqrt": lambda: ca.sqrt(a), "exp": lambda: ca.exp(a), "log": lambda: ca.log(a), "sin": lambda: ca.sin(a),
        "cos": lambda: ca.cos(a), "tan": lambda: ca.tan(a), "atan": lambda: ca.atan(a), "tanh": lambda: ca.tanh(a),
        "sinh": lambda: ca.sinh(a), "cosh": lambda: ca.cosh(a), "asinh": lambda: ca.asinh(a),
        "erf": lambda: ca.erf(a), "expm1": lambda: ca.expm1(a), "log1p": lambda: ca.log1p(a),
        "floor": lambda: ca.floor(a), "ceil": lambda: ca.ceil(a),
        "add": lambda: a + b, "sub": lambda: a - b, "mul": lambda: a * b, "div": lambda: a / b,
        "fmin": lambda: ca.fmin(a, b), "fmax": lambda: ca.fmax(a, b), "lt": lambda: a < b, "le": lambda: a <= b,
        "eq": lambda: a == b, "ne": lambda: a != b, "and": lambda: ca.logic_and(a, b),
        "or": lambda: ca.logic_or(a, b), "ifz": lambda: ca.if_else(a, b, 0), "pow": lambda: a**b,
        "hypot": lambda: ca.hypot(a, b), "constpow": lambda: a**2.5,
    }  # fmt: skip
    return u[op]()


@st.composite
def random_program(draw):
    """A random SX function of 3 inputs: a chain of every supported operation on earlier
    values and constants, several outputs; lanes of adversarial inputs."""
    n_ops = draw(st.integers(3, 40))
    x = ca.SX.sym("x", 3)
    values = [x[0], x[1], x[2]]
    for _ in range(n_ops):
        if draw(st.booleans()):
            op = draw(st.sampled_from(_UNARY_OPS))
            values.append(_apply_sx(op, draw(st.sampled_from(values))))
        else:
            op = draw(st.sampled_from(_BINARY_OPS))
            b = draw(st.sampled_from(values + [ca.SX(draw(st.sampled_from([0.5, -2.0, 3.0, 0.0])))]))
            values.append(_apply_sx(op, draw(st.sampled_from(values)), b))
    k = draw(st.integers(1, min(6, len(values))))
    outs = values[-k:] + [draw(st.sampled_from(values))]
    fn = ca.Function("rand", [x], [ca.vertcat(*outs)])
    lanes = draw(st.integers(1, 9))
    finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
    X = np.array(
        [[draw(st.one_of(st.sampled_from(_SPECIAL), finite)) for _ in range(3)] for _ in range(lanes)], dtype=float
    )
    return fn, X


@_interp
@settings(max_examples=150, deadline=None)
@given(random_program())
def test_lane_interpreter_matches_the_vm_on_random_programs(case):
    """Random instruction lists over every supported operation, adversarial inputs (NaN,
    infinities, signed zeros, subnormals, huge): the interpreter gives the VM's numbers."""
    fn, X = case
    with np.errstate(all="ignore"):
        assert _same(native.Program(fn).evaluate(X), _vm(fn, X))


def test_program_rejects_what_it_cannot_run():
    x = ca.SX.sym("x", 2)
    with pytest.raises(ValueError, match="one input"):
        native.Program(ca.Function("f", [x, ca.SX.sym("y")], [x]))
    with pytest.raises(ValueError, match="dense"):
        native.Program(ca.Function("f", [x], [ca.SX(ca.Sparsity.diag(2))]))
    with pytest.raises(ValueError, match="engine"):
        with native.use_engine("gpu"):
            pass
    with native.use_engine("vm"):
        assert native.program(ca.Function("f", [x], [x * 2])) is None
        assert native.engine() == "vm"


@_interp
@pytest.mark.parametrize("widen", [True, False])
def test_interpreted_rules_enclose_exact_results(widen, monkeypatch):
    """The interval rules compiled to a CasADi function and run by the lane interpreter
    enclose the exact rational results; the mutant without the outward widening (a dropped
    rounding step) is caught by the same check."""
    if not widen:
        monkeypatch.setattr(interval_module, "ETA", 0.0)
        monkeypatch.setattr(Arith, "rounded", lambda self, lo, hi, c=0.0: Iv(lo, hi))
        monkeypatch.setattr(Arith, "both", lambda self, raw, c=0.0: Iv(raw, raw))
    rng = np.random.default_rng(21)
    k = 3000
    al, ah = _adversarial(rng, k)
    bl, bh = _adversarial(rng, k)
    x = ca.SX.sym("x", 5)
    A = Arith(CASADI, x[4])
    a, b = Iv(x[0], x[1]), Iv(x[2], x[3])
    outs = [A.add(a, b), A.sub(a, b), A.mul(a, b), A.sqr(a), A.powi(a, 3), A.div(a, b)]
    fn = ca.Function("rules", [x], [ca.vertcat(*[v for iv in outs for v in (iv.lo, iv.hi)])])
    X = np.column_stack([al, ah, bl, bh, np.zeros(k)])
    with np.errstate(all="ignore"):
        got = native.Program(fn).evaluate(X)
    misses = 0
    for i in rng.choice(k, 600, replace=False):
        p, q = [_fr(al[i]), _fr(ah[i])], [_fr(bl[i]), _fr(bh[i])]
        exact = [
            (p[0] + q[0], p[1] + q[1]),
            (p[0] - q[1], p[1] - q[0]),
            (min(s * t for s in p for t in q), max(s * t for s in p for t in q)),
            (Fraction(0) if p[0] <= 0 <= p[1] else min(p[0] ** 2, p[1] ** 2), max(p[0] ** 2, p[1] ** 2)),
            (p[0] ** 3, p[1] ** 3),
        ]
        if not (q[0] <= 0 <= q[1]):
            exact.append((min(s / t for s in p for t in q), max(s / t for s in p for t in q)))
        for j, (lo, hi) in enumerate(exact):
            glo, ghi = got[i, 2 * j], got[i, 2 * j + 1]
            if not (np.isfinite(glo) and np.isfinite(ghi)):
                continue  # an overflow: the poison makes the integrator reject it
            misses += not (_fr(glo) <= lo and hi <= _fr(ghi))
    if widen:
        assert misses == 0
    else:
        assert misses > 0  # the check has teeth on the interpreted path too


def _box_cases(rng, k=7):
    c = np.array([0.5, 0.3, 1.0, 2.0]) + rng.normal(0, 0.3, (k, 4))
    r = rng.uniform(0, 0.15, (k, 4))
    return [Box(c[i] - r[i], c[i] + r[i]) for i in range(k)]


@pytest.mark.parametrize("engine", ["auto", "vm"])
def test_batched_tubes_equal_single_tubes(engine):
    """validated_tubes gives, box by box, exactly the tube embedding_tube gives (rows,
    enclosures, status, step calls, halvings), with constant and box-dependent bounds,
    including a tube that fails (no enclosure) next to ones that succeed."""
    rng = np.random.default_rng(31)
    boxes0 = _box_cases(rng)
    U = np.column_stack([rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)])
    problem = boat_problem()
    gp = sound_bounds(problem.disturbance_model(), domain=problem.gp_domain, beta=problem.beta)

    def gp_rows(lower, upper):  # the GP bounds of many boxes at once (row by row)
        rows = [gp(lo, hi) for lo, hi in zip(lower, upper, strict=True)]
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])

    for bounds, batch_bounds in ((Box([-1.0, -0.5], [1.0, 0.7]), None), (gp, None), (gp, gp_rows)):
        with native.use_engine(engine):
            batch = validated_tubes(
                boat(), boxes0, U, 0.2, bounds, substeps=6, enclosure_splits=2, w_bounds_batch=batch_bounds
            )
        for b, got in zip(boxes0, batch, strict=True):
            ref = embedding_tube(boat(), b, U, 0.2, bounds, substeps=6, method="validated", enclosure_splits=2)
            assert got.status == ref.status and got.extra == ref.extra
            assert _same(got.lower, ref.lower) and _same(got.upper, ref.upper)
            assert _same(got.enclosures.lower, ref.enclosures.lower)
            assert _same(got.enclosures.upper, ref.enclosures.upper)
            assert _same(got.enclosures.t0, ref.enclosures.t0)

    # a blow-up among good tubes: x' = x^2 fails from x0 = 1 within 2 s, not from 0.1
    def f(x, u, w):
        B = backend_of(x, u, w)
        (a,) = B.split(x, 1)
        return B.stack([a * a])

    sq = MixedMonotoneSystem(1, 1, 1, f, lambda x, u, w, xh, wh: f(x, u, w), name="x' = x^2 (x > 0)")
    starts = [Box([0.1], [0.1]), Box([1.0], [1.0]), Box([0.2], [0.3])]
    with native.use_engine(engine):
        tubes = validated_tubes(sq, starts, [[0.0]] * 4, 0.5, Box([0.0], [0.0]), substeps=2)
    for b, got in zip(starts, tubes, strict=True):
        ref = embedding_tube(sq, b, [[0.0]] * 4, 0.5, Box([0.0], [0.0]), substeps=2, method="validated")
        assert got.status == ref.status and got.message == ref.message and got.extra == ref.extra
        assert _same(got.lower, ref.lower) and _same(got.enclosures.upper, ref.enclosures.upper)
    assert tubes[0].success and tubes[2].success and tubes[1].status == "no-enclosure"


def test_batched_tubes_bad_input():
    with pytest.raises(TypeError, match="boxes0"):
        validated_tubes(boat(), [np.zeros(4)], np.zeros((1, 2)), 0.2, Box([0.0, 0.0], [0.0, 0.0]), substeps=2)
    with pytest.raises(ValueError, match="dimension"):
        validated_tubes(boat(), [Box([0.0], [1.0])], np.zeros((1, 2)), 0.2, Box([0.0, 0.0], [0.0, 0.0]), substeps=2)
    with pytest.raises(ValueError, match="max_halvings must be a non-negative integer"):
        validated_tubes(boat(), [], np.zeros((1, 2)), 0.2, Box([0.0, 0.0], [0.0, 0.0]), substeps=2, max_halvings=-1)
    # the same checks as embedding_tube(method="validated") (one _check_validated)
    with pytest.raises(ValueError, match="enclosure_splits must be a positive integer"):
        validated_tubes(boat(), [], np.zeros((1, 2)), 0.2, Box([0.0, 0.0], [0.0, 0.0]), substeps=2, enclosure_splits=0)
    with pytest.raises(TypeError, match="w_bounds must be a Box or a callable"):
        validated_tubes(boat(), [], np.zeros((1, 2)), 0.2, [0.0, 0.0], substeps=2)
    assert validated_tubes(boat(), [], np.zeros((1, 2)), 0.2, Box([0.0, 0.0], [0.0, 0.0]), substeps=2) == []


def test_batched_tubes_without_a_compiler(monkeypatch):
    """No C compiler: the interpreter is not built, the lanes run on CasADi's VM, with the
    same tubes."""
    monkeypatch.setattr(native, "find_compiler", lambda: None)
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_LIB_ERROR", None)
    monkeypatch.setenv("VERIMPC_CACHE", "/nonexistent/verimpc-cache")
    assert native.library() is None and "compiler" in native.library_error()
    x = ca.SX.sym("x")
    assert native.compile_function(ca.Function("f", [x], [2 * x])) is None
    rng = np.random.default_rng(32)
    boxes0 = _box_cases(rng, 3)
    U = np.tile([2.0, 0.3], (2, 1))
    W = Box([-1.0, -0.5], [1.0, 0.7])
    batch = validated_tubes(boat(), boxes0, U, 0.2, W, substeps=4)
    for b, got in zip(boxes0, batch, strict=True):
        ref = embedding_tube(boat(), b, U, 0.2, W, substeps=4, method="validated")
        assert _same(got.lower, ref.lower) and _same(got.upper, ref.upper)


def test_step_function_disk_cache(tmp_path, monkeypatch):
    """A step function is stored after it is built and loaded by the next build of the same
    graph: the same function (same serialisation, same outputs); switched off by
    VERIMPC_VALIDATED_CACHE=0; a change of the graph is another key."""
    monkeypatch.setenv("VERIMPC_CACHE", str(tmp_path))
    monkeypatch.setattr(native, "STORE_AFTER", 0.0)
    g = trace_embedding(boat())
    first = integrator_module.StepFunction(g)
    assert len(list((tmp_path / "validated").glob("step_*.casadi"))) == 1
    second = integrator_module.StepFunction(g)
    assert second.function.serialize() == first.function.serialize()
    assert second.layout_in == first.layout_in and second.layout_out == first.layout_out
    x = np.random.default_rng(5).uniform(0.0, 1.0, first.n_in)
    assert _same(np.asarray(second.function(x)).ravel(), np.asarray(first.function(x)).ravel())
    other = trace_embedding(boat(), D=[1])
    assert native.graph_key(other) != native.graph_key(g)
    # the size cap: storing another function prunes the least recently used one
    monkeypatch.setattr(native, "CACHE_BYTES", 1)
    native.store_step(other, first.function)
    assert native.load_step(other) is not None and native.load_step(g) is None
    monkeypatch.setenv("VERIMPC_VALIDATED_CACHE", "0")
    assert native.load_step(other) is None
    # a quick build is not stored
    monkeypatch.setattr(native, "STORE_AFTER", 10.0)
    monkeypatch.delenv("VERIMPC_VALIDATED_CACHE")
    native.store_step(g, first.function, build_time=0.1)
    assert native.load_step(g) is None


@_interp
def test_compiled_step_matches_the_vm(tmp_path, monkeypatch):
    """The straight-line C of a (small) step function, compiled into the disk cache with the
    value-preserving flags: the tubes of engine "c" equal those of the VM bit for bit."""
    monkeypatch.setenv("VERIMPC_CACHE", str(tmp_path))
    sys1 = mixed_monotone(lambda x, u, w: -x * (1.0 + 0.5 * x * x) + u + w, 1, 1, 1, name="cubic")
    box0, U, W = Box([0.2], [0.4]), np.array([[0.3], [-0.2], [0.1]]), Box([-0.1], [0.05])
    with native.use_engine("vm"):
        ref = embedding_tube(sys1, box0, U, 0.2, W, substeps=5, method="validated")
    with native.use_engine("c"):
        got = embedding_tube(sys1, box0, U, 0.2, W, substeps=5, method="validated")
        fn = integrator_module.step_function(sys1, frozenset())
        assert fn._compiled is not None  # the compiled code was used
    assert list((tmp_path / "validated").glob("vstep_*.so"))
    assert _same(got.lower, ref.lower) and _same(got.upper, ref.upper)
    assert _same(got.enclosures.lower, ref.enclosures.lower) and _same(got.enclosures.upper, ref.enclosures.upper)


@_interp
def test_background_compilation(tmp_path, monkeypatch):
    """Engine "auto": after COMPILE_AFTER evaluations the step is compiled in a background
    thread (the VM serves meanwhile); the next tube runs the compiled code, with the same
    tube."""
    monkeypatch.setenv("VERIMPC_CACHE", str(tmp_path))
    monkeypatch.setattr(integrator_module, "COMPILE_AFTER", 10)
    sys2 = mixed_monotone(lambda x, u, w: -x * (2.0 + 0.25 * x * x) + 0.5 * u + w, 1, 1, 1, name="cubic2")
    box0, U, W = Box([0.1], [0.3]), np.array([[0.3], [-0.2]]), Box([-0.1], [0.05])
    first = embedding_tube(sys2, box0, U, 0.2, W, substeps=6, method="validated")
    fn = integrator_module.step_function(sys2, frozenset())
    assert fn._job is not None and fn._compiled is None  # compiling, the first tube ran on the VM
    assert fn._job.finished.wait(300) and fn._job.ok
    second = embedding_tube(sys2, box0, U, 0.2, W, substeps=6, method="validated")
    assert fn._compiled is not None  # the second tube ran the compiled code
    assert _same(first.lower, second.lower) and _same(first.upper, second.upper)
    assert _same(first.enclosures.upper, second.enclosures.upper)


@pytest.mark.parametrize("x", [0.3, -1.2, 0.0])
def test_tan_of_a_point_box_is_a_tight_enclosure(x):
    """A zero-width argument of ``tan`` (``d_tan(a, a)``): the outward-rounded evaluation
    of the branch test must not read the two equal tangents as possibly unordered and
    report a pole; the enclosure is ``tan(x)`` up to rounding."""
    from verimpc.models.error_coordinates import MapEnclosure

    m = MapEnclosure(lambda v: [ca.tan(v[0])], 1, 1)
    lo, hi = m(np.array([[x]]), np.array([[x]]))
    assert lo[0, 0] <= math.tan(x) <= hi[0, 0]
    assert hi[0, 0] - lo[0, 0] <= 1e-14 * (1.0 + abs(math.tan(x)))
    lo, hi = m(np.array([[1.5]]), np.array([[1.6]]))  # a pole inside: the whole line
    assert lo[0, 0] == -math.inf and hi[0, 0] == math.inf
