"""Tests that fail on one-token changes of the core math: boxes, embedding systems, tubes.

Expected values come from closed forms (matrix exponentials of the linear embedding
system, explicit corner enumeration) or from evaluating the definition row by row,
never from the implementation under test.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from verimpc import Box, MixedMonotoneSystem, embedding_tube, se_leq
from verimpc.boxes import as_vector
from verimpc.models import boat, planar_multirotor
from verimpc.system import embedding_rhs
from verimpc.testing import (
    LinearSystem,
    assert_decomposition_conditions,
    assert_encloses,
    assert_tube_contains,
    boxes,
    linear_systems,
    nested_boxes,
)


# ============================================================================ boxes
def test_as_vector_scalars_inf_and_names():
    assert as_vector(2.5, "x").tolist() == [2.5]  # a scalar is a 1-vector
    with pytest.raises(ValueError, match="speed contains ±inf at index 1"):
        as_vector([0.0, np.inf], "speed")  # inf refused by default
    assert np.isinf(as_vector([np.inf], "x", allow_inf=True)[0])
    with pytest.raises(TypeError, match="gain must be a numeric vector, got dict"):
        as_vector({"a": 1}, "gain")


@given(nested_boxes())
def test_contains_and_contains_box_on_nested_boxes(pair):
    outer, inner = pair
    assert outer.contains_box(inner) and outer.intersects(inner)
    assert outer.contains(inner.center) and all(outer.contains(v) for v in inner.vertices())
    # a point just outside every face is outside, and inside once the tolerance covers it
    for i in range(outer.n):
        for side, sign in ((outer.lower, -1.0), (outer.upper, 1.0)):
            p = outer.center.copy()
            p[i] = side[i] + sign * 0.01
            assert not outer.contains(p)
            assert outer.contains(p, tol=0.011) and not outer.contains(p, tol=0.009)


def test_contains_tolerance_on_the_lower_face():
    b = Box([0.0, 0.0], [1.0, 1.0])
    assert b.contains([0.5, 0.5]) is True and b.contains([2.0, 0.5]) is False  # plain bools for one point
    assert Box.from_point([1.0, 2.0]) == Box([1.0, 2.0], [1.0, 2.0])  # default radius 0
    assert Box.from_point([1.0, 2.0], [0.5, 1.0]) == Box([0.5, 1.0], [1.5, 3.0])
    assert b.contains([-0.05, 0.5], tol=0.1)
    assert not b.contains([-0.05, 0.5], tol=0.01)
    assert b.contains(np.array([[-0.05, 0.5], [2.0, 0.5]]), tol=0.1).tolist() == [True, False]


def test_box_equality_hash_and_immutability():
    a, b, c = Box([0, 0], [1, 1]), Box([0, 0], [1, 2]), Box([0, 0], [1, 1])
    assert a == c and hash(a) == hash(c)
    assert a != b and Box([0, 1], [1, 1]) != a  # same lower corner or same upper corner is not enough
    assert len({hash(Box([0.0], [float(k)])) for k in range(1, 6)}) == 5
    for arr in (a.lower, a.upper):
        with pytest.raises(ValueError):
            arr[0] = 5.0


def test_unbounded_boxes_survive_constructions_and_pickling():
    half = Box([-np.inf, 0.0], [np.inf, 1.0], allow_inf=True)
    assert half.hull(Box([0.0, 0.0], [1.0, 2.0])).upper.tolist() == [np.inf, 2.0]
    assert half.inflate(1.0).lower.tolist() == [-np.inf, -1.0]
    assert half.project([0]).upper.tolist() == [np.inf]
    assert Box.from_embedding([-np.inf, 0.0, np.inf, 1.0]) == half
    for clone in (pickle.loads(pickle.dumps(half)), copy.deepcopy(half), copy.copy(half)):
        assert clone == half and isinstance(clone, Box)


def test_vertices_are_all_corners_once():
    b = Box([0.0, 10.0, 100.0], [1.0, 20.0, 200.0])
    v = b.vertices()
    assert v.shape == (8, 3)
    expected = {(x, y, z) for x in (0.0, 1.0) for y in (10.0, 20.0) for z in (100.0, 200.0)}
    assert {tuple(r) for r in v} == expected


@given(boxes(), st.floats(0.0, 3.0))
def test_inflate_hull_and_embedding_round_trip(box, amount):
    big = box.inflate(amount)
    np.testing.assert_allclose(big.width, box.width + 2 * amount, rtol=1e-12, atol=1e-12)
    assert big.contains_box(box) and Box.from_embedding(box.to_embedding()) == box
    other = Box(box.lower + 1.0, box.upper + 2.0)
    h = box.hull(other)
    np.testing.assert_array_equal(h.lower, box.lower)
    np.testing.assert_array_equal(h.upper, box.upper + 2.0)


def test_se_leq_is_the_reverse_inclusion_of_eq_1():
    outer, inner = Box([0.0, 0.0], [4.0, 4.0]), Box([1.0, 0.0], [2.0, 4.0])  # shares two faces
    assert se_leq(outer.to_embedding(), inner.to_embedding())
    assert not se_leq(inner.to_embedding(), outer.to_embedding())
    assert se_leq([1, 2], [1, 2])  # integer input, equal vectors
    batch = se_leq(np.array([outer.to_embedding(), inner.to_embedding()]), inner.to_embedding())
    assert batch.tolist() == [True, True]


# ============================================================================ embedding_rhs (7)
def _rowwise_halves(system, x, xh, u, w_lo, w_hi):
    lo = np.array([system.delta(x[i], u[i], w_lo[i], xh[i], w_hi[i]) for i in range(len(x))])
    hi = np.array([system.delta(xh[i], u[i], w_hi[i], x[i], w_lo[i]) for i in range(len(x))])
    return lo, hi


@pytest.mark.parametrize("model", [boat, planar_multirotor])
def test_generic_embedding_rhs_on_batches_matches_the_definition(model):
    """A system WITHOUT a joint embedding takes the batched numpy path of embedding_rhs:
    both halves must equal eq. (7) evaluated row by row (the upper half swaps the roles
    of (x, w_lo) and (xh, w_hi))."""
    base = model()
    generic = MixedMonotoneSystem(base.n, base.m, base.p, base.f, base.delta, name="generic")
    rng = np.random.default_rng(0)
    N = 7
    x = rng.normal(size=(N, base.n))
    xh = x + rng.uniform(0.0, 0.5, size=(N, base.n))
    u = rng.normal(size=(N, base.m))
    w_lo = rng.normal(size=(N, base.p))
    w_hi = w_lo + rng.uniform(0.0, 0.5, size=(N, base.p))
    lo, hi = embedding_rhs(generic, x, xh, u, w_lo, w_hi)
    exp_lo, exp_hi = _rowwise_halves(base, x, xh, u, w_lo, w_hi)
    np.testing.assert_allclose(lo, exp_lo, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(hi, exp_hi, rtol=1e-13, atol=1e-13)
    # the model's own joint embedding agrees with the generic path
    if base.embedding is not None:
        jl, jh = embedding_rhs(base, x, xh, u, w_lo, w_hi)
        np.testing.assert_allclose(jl, exp_lo, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(jh, exp_hi, rtol=1e-12, atol=1e-12)


@given(linear_systems(n=3))
@settings(max_examples=15)
def test_generic_embedding_rhs_of_linear_systems_is_the_split_matrix(lin: LinearSystem):
    sysm = lin.system()
    Ap = np.diag(np.diag(lin.A)) + np.clip(lin.A - np.diag(np.diag(lin.A)), 0, None)
    Am = np.clip(lin.A - np.diag(np.diag(lin.A)), None, 0)
    x, xh = np.array([[0.1, -0.2, 0.3]]), np.array([[0.5, 0.2, 0.4]])
    u, wl, wh = np.array([[0.7]]), np.array([[-0.3]]), np.array([[0.2]])
    lo, hi = embedding_rhs(sysm, x, xh, u, wl, wh)
    Ep, Em = np.clip(lin.E, 0, None), np.clip(lin.E, None, 0)
    np.testing.assert_allclose(lo[0], Ap @ x[0] + Am @ xh[0] + lin.B @ u[0] + Ep @ wl[0] + Em @ wh[0], atol=1e-12)
    np.testing.assert_allclose(hi[0], Ap @ xh[0] + Am @ x[0] + lin.B @ u[0] + Ep @ wh[0] + Em @ wl[0], atol=1e-12)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, 3))
    assert_decomposition_conditions(
        sysm, X, rng.normal(size=(5, 1)), rng.normal(size=(5, 1)), X + 0.3, rng.normal(size=(5, 1))
    )


# ============================================================================ tubes (9)
@given(linear_systems(), st.data())
@settings(max_examples=20)
def test_embedding_tube_equals_the_closed_form_of_the_linear_embedding(lin: LinearSystem, data):
    """For x' = A x + B u + E w the embedding system (7) is linear, so its solution is a
    matrix exponential: the RK4 tube must match it to O(dt^4) at every recorded row, for
    both corners (a sign, a swapped pair or a dropped disturbance term is off by O(1))."""
    box0 = data.draw(boxes(lin.n, bound=2.0, max_width=1.0))
    w = data.draw(boxes(1, bound=1.0, max_width=1.0))
    u = np.array([[0.5], [-1.0]])
    h, substeps = 0.4, 8
    tube = embedding_tube(lin.system(), box0, u, h, w, substeps=substeps)
    lo1, hi1 = lin.exact_tube(box0, u[0], w, tube.times[: substeps + 1])
    mid = Box(lo1[-1], hi1[-1])
    lo2, hi2 = lin.exact_tube(mid, u[1], w, tube.times[: substeps + 1])
    exp_lo = np.vstack([lo1, lo2[1:]])
    exp_hi = np.vstack([hi1, hi2[1:]])
    np.testing.assert_allclose(tube.lower, exp_lo, atol=2e-6)
    np.testing.assert_allclose(tube.upper, exp_hi, atol=2e-6)


def test_linear_tube_contains_true_trajectories_and_is_tight_when_cooperative():
    """A cooperative system (Metzler A, E >= 0) has an exact embedding: the corners of the
    tube ARE trajectories (from the lower corner with w_lo, the upper with w_hi)."""
    lin = LinearSystem(np.array([[-1.0, 0.5], [0.2, -0.3]]), np.array([[1.0], [0.0]]), np.array([[1.0], [0.5]]))
    box0, w = Box([0.0, 0.0], [1.0, 0.5]), Box([-0.2], [0.3])
    u = np.array([[0.4]])
    tube = embedding_tube(lin.system(), box0, u, 1.0, w, substeps=10)
    from scipy.integrate import solve_ivp

    def traj(x0, wv):
        sol = solve_ivp(
            lambda t, x: lin.A @ x + lin.B @ u[0] + lin.E @ [wv],
            (0, 1.0),
            x0,
            t_eval=tube.times,
            rtol=1e-11,
            atol=1e-12,
        )
        return sol.y.T

    corners_lo = traj(box0.lower, w.lower[0])
    corners_hi = traj(box0.upper, w.upper[0])
    np.testing.assert_allclose(tube.lower, corners_lo, atol=1e-6)
    np.testing.assert_allclose(tube.upper, corners_hi, atol=1e-6)
    rng = np.random.default_rng(3)
    states = np.array([traj(box0.sample(rng, 1)[0], rng.uniform(-0.2, 0.3)) for _ in range(5)])
    assert_tube_contains(tube, states, tol=1e-7)


def test_assert_encloses_reports_the_worst_violation():
    assert_encloses([0.0, 0.0], [0.5, 1.0], [1.0, 1.0])
    with pytest.raises(AssertionError, match="leave their bounds by 0.5 at index \\(1,\\)"):
        assert_encloses([0.0, 0.0], [0.5, 1.5], [1.0, 1.0])


# ============================================================================ Tube API and the CasADi tube
def test_tube_rows_boxes_and_status():
    from verimpc import Tube

    lo = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 1.0], [3.0, 1.5], [4.0, 2.0]])
    tube = Tube(lower=lo, upper=lo + 1.0, times=np.arange(5) * 0.1, h=0.2, substeps=2, inputs=np.zeros((2, 1)))
    assert tube.success and tube.status == "ok" and tube.n == 2 and len(tube) == 5
    assert tube.box(2) == Box([2.0, 1.0], [3.0, 2.0]) and tube.final_box == Box([4.0, 2.0], [5.0, 3.0])
    assert [b.lower[0] for b in tube.boxes()] == [0.0, 1.0, 2.0, 3.0, 4.0]
    ctrl = tube.at_control_steps()  # rows 0, 2, 4 (substeps = 2)
    np.testing.assert_array_equal(ctrl.lower[:, 0], [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(ctrl.times, [0.0, 0.2, 0.4])
    assert ctrl.substeps == 1 and ctrl.h == 0.2
    states = lo + 0.5
    states[3] = [4.05, 2.0]  # leaves row 3 by 0.05 along x1
    assert tube.contains_states(states).tolist() == [True, True, True, False, True]
    assert tube.contains_states(states, tol=0.06).all()
    below = lo + 0.5
    below[1] = [0.95, 0.5]  # leaves row 1 by 0.05 below its lower corner
    assert tube.contains_states(below).tolist() == [True, False, True, True, True]
    assert tube.contains_states(below, tol=0.06).all() and not tube.contains_states(below, tol=0.04).all()
    bad = Tube(lower=lo, upper=lo - 0.1, times=np.arange(5) * 0.1, h=0.2, substeps=2, inputs=np.zeros((2, 1)))
    assert not bad.success and bad.status == "unordered" and "row 0, component 0" in bad.message
    assert bad.box(1) == Box([0.9, 0.4], [1.0, 0.5])  # a swapped row is still read as a box
    nan = Tube(
        lower=np.where(lo == 2.0, np.nan, lo),
        upper=lo + 1,
        times=np.arange(5) * 0.1,
        h=0.2,
        substeps=2,
        inputs=np.zeros((2, 1)),
    )
    assert not nan.success and nan.status == "non-finite"
    with pytest.raises(ValueError, match="one entry per tube row"):
        Tube(lower=lo, upper=lo, times=np.arange(4), h=0.2, substeps=2, inputs=np.zeros((2, 1)))
    with pytest.raises(ValueError, match="one shape"):
        Tube(lower=lo, upper=lo[:, :1], times=np.arange(5), h=0.2, substeps=2, inputs=np.zeros((2, 1)))


def test_steps_per_substep_refines_the_integration_only():
    lin = LinearSystem(np.array([[-1.0, -0.5], [0.8, -0.2]]), np.array([[1.0], [0.5]]), np.array([[0.3], [-0.7]]))
    box0, w = Box([0.0, 0.2], [0.5, 0.4]), Box([-0.1], [0.2])
    u = np.array([[1.0], [-0.5], [0.2]])
    fine = embedding_tube(lin.system(), box0, u, 0.6, w, substeps=3, steps_per_substep=4)
    ref = embedding_tube(lin.system(), box0, u, 0.6, w, substeps=12)
    assert len(fine) == 10 and fine.substeps == 3
    np.testing.assert_allclose(fine.lower, ref.lower[::4], atol=1e-13)
    np.testing.assert_allclose(fine.upper, ref.upper[::4], atol=1e-13)
    np.testing.assert_allclose(fine.times, np.arange(10) * 0.2)


def test_casadi_tube_function_equals_the_numpy_tube_for_every_bound_kind():
    from verimpc import embedding_tube_function
    from verimpc.wbounds import ParamBounds

    lin = LinearSystem(np.array([[-1.0, -0.5], [0.8, -0.2]]), np.array([[1.0], [0.5]]), np.array([[0.3], [-0.7]]))
    sysm = lin.system()
    box0, w = Box([0.0, 0.2], [0.5, 0.4]), Box([-0.1], [0.2])
    u = np.array([[1.0], [-0.5]])
    ref = embedding_tube(sysm, box0, u, 0.4, w, substeps=4)

    def run(fn, params=()):
        lo, hi = fn(box0.lower, box0.upper, u, np.asarray(params, dtype=float))
        return np.asarray(lo), np.asarray(hi)

    for fn, params in (
        (embedding_tube_function(sysm, 2, 0.4, w, substeps=4), ()),
        (embedding_tube_function(sysm, 2, 0.4, None, substeps=4), (-0.1, 0.2)),  # params = (w_lo, w_hi)
        (
            embedding_tube_function(sysm, 2, 0.4, ParamBounds(lambda lo, hi, p: (p[0], p[1])), substeps=4, n_params=2),
            (-0.1, 0.2),
        ),
    ):
        lo, hi = run(fn, params)
        np.testing.assert_allclose(lo, ref.lower, atol=1e-12)
        np.testing.assert_allclose(hi, ref.upper, atol=1e-12)

    # state-dependent bounds (eq. 11): |w| <= 0.1 + 0.1 |x1| over the box, numpy == CasADi
    def wb_np(lo, hi):
        r = 0.1 + 0.1 * np.maximum(np.abs(lo[0]), np.abs(hi[0]))
        return np.array([-r]), np.array([r])

    def wb_ca(lo, hi):
        import casadi as ca

        r = 0.1 + 0.1 * ca.fmax(ca.fabs(lo[0]), ca.fabs(hi[0]))
        return -r, r

    ref2 = embedding_tube(sysm, box0, u, 0.4, wb_np, substeps=4)
    lo, hi = run(embedding_tube_function(sysm, 2, 0.4, wb_ca, substeps=4))
    np.testing.assert_allclose(lo, ref2.lower, atol=1e-12)
    np.testing.assert_allclose(hi, ref2.upper, atol=1e-12)
    narrow = embedding_tube(sysm, box0, u, 0.4, Box([-0.1], [0.1]), substeps=4)  # r >= 0.1: a wider tube
    assert np.all(ref2.upper - ref2.lower >= narrow.upper - narrow.lower - 1e-12)
    assert np.any(ref2.upper - ref2.lower > narrow.upper - narrow.lower + 1e-6)
    with pytest.raises(ValueError, match="K must be a positive integer"):
        embedding_tube_function(sysm, 0, 0.4, w)
    with pytest.raises(ValueError, match="symbolic"):
        embedding_tube_function(sysm, 1, 0.4, w, symbolic="DM")


def test_embedding_tube_argument_checks_name_the_argument():
    sysm = LinearSystem(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]])).system()
    box0, w = Box([0.0], [1.0]), Box([0.0], [0.0])
    with pytest.raises(ValueError, match="box0 has dimension 2"):
        embedding_tube(sysm, Box([0, 0], [1, 1]), [[0.0]], 0.1, w)
    with pytest.raises(ValueError, match="w_bounds has dimension 2"):
        embedding_tube(sysm, box0, [[0.0]], 0.1, Box([0, 0], [1, 1]))
    with pytest.raises(ValueError, match="steps_per_substep must be a positive integer"):
        embedding_tube(sysm, box0, [[0.0]], 0.1, w, steps_per_substep=0)
    with pytest.raises(ValueError, match="inputs must contain at least one move"):
        embedding_tube(sysm, box0, np.zeros((0, 1)), 0.1, w)
    assert embedding_tube(sysm, box0, [0.5, 0.5], 0.1, w).inputs.shape == (2, 1)  # (K,) for m = 1


def test_tube_defaults():
    from verimpc import embedding_tube_function

    lin = LinearSystem(np.array([[-1.0, -0.5], [0.8, -0.2]]), np.array([[1.0], [0.5]]), np.array([[0.3], [-0.7]]))
    sysm = lin.system()
    box0, w = Box([0.0, 0.2], [0.5, 0.4]), Box([-0.1], [0.2])
    # defaults: 5 recorded points per move, one RK4 step between them
    tube = embedding_tube(sysm, box0, [[1.0], [0.0]], 0.5, w)
    assert len(tube) == 11 and tube.substeps == 5 and 0.0 <= tube.wall_time < 60.0
    fine = embedding_tube(sysm, box0, [[1.0], [0.0]], 0.5, w, substeps=5, steps_per_substep=1)
    np.testing.assert_array_equal(tube.lower, fine.lower)
    fn = embedding_tube_function(sysm, 2, 0.5, w)
    assert fn.numel_in(3) == 0  # no parameters by default
    lo, _hi = fn(box0.lower, box0.upper, np.array([[1.0], [0.0]]), np.zeros(0))
    np.testing.assert_allclose(np.asarray(lo), tube.lower, atol=1e-12)


def test_a_math_domain_error_is_a_non_finite_tube_and_other_errors_propagate():
    import math

    def f(x, u, w):
        return [math.sqrt(x[0])]

    def delta(x, u, w, xh, wh):
        return [math.sqrt(x[0]) + u[0]]

    sysm = MixedMonotoneSystem(1, 1, 1, f, delta)
    tube = embedding_tube(sysm, Box([0.5], [1.0]), [[-10.0]], 1.0, Box([0.0], [0.0]), substeps=4)
    assert not tube.success and tube.status == "non-finite"  # sqrt of a negative corner

    def broken(x, u, w, xh, wh):
        raise ValueError("a bug in delta")

    with pytest.raises(ValueError, match="a bug in delta"):
        embedding_tube(MixedMonotoneSystem(1, 1, 1, f, broken), Box([0.5], [1.0]), [[0.0]], 1.0, Box([0.0], [0.0]))


def test_tube_messages_point_at_the_first_bad_row_and_infinite_rows_still_give_boxes():
    from verimpc import Tube

    lo = np.zeros((3, 1))
    hi = np.array([[0.0], [-0.5], [1.0]])  # row 0 a point, row 1 inverted
    t = Tube(lower=lo, upper=hi, times=np.arange(3.0), h=1.0, substeps=1, inputs=np.zeros((2, 1)))
    assert (
        t.status == "unordered" and t.message == "lower > upper at row 1, component 0; check the decomposition function"
    )
    assert Tube(
        lower=lo, upper=lo - 5e-10, times=np.arange(3.0), h=1.0, substeps=1, inputs=np.zeros((2, 1))
    ).success  # within the 1e-9 slack
    inf = Tube(
        lower=lo,
        upper=np.array([[0.0], [np.inf], [1.0]]),
        times=np.arange(3.0),
        h=1.0,
        substeps=1,
        inputs=np.zeros((2, 1)),
    )
    assert (
        inf.status == "non-finite"
        and inf.message == "the tube contains NaN or inf: the embedding diverged; reduce h or the initial box"
    )
    assert inf.box(1).upper[0] == np.inf
    assert (
        Tube(
            lower=lo, upper=hi, times=np.arange(3.0), h=1.0, substeps=1, inputs=np.zeros((2, 1)), message="custom"
        ).message
        == "custom"
    )


def test_casadi_tube_function_with_extra_parameters_and_finer_steps():
    from verimpc import embedding_tube_function

    lin = LinearSystem(np.array([[-1.0, -0.5], [0.8, -0.2]]), np.array([[1.0], [0.5]]), np.array([[0.3], [-0.7]]))
    sysm = lin.system()
    box0, w = Box([0.0, 0.2], [0.5, 0.4]), Box([-0.1], [0.2])
    u = np.array([[1.0], [-0.5]])
    ref = embedding_tube(sysm, box0, u, 0.4, w, substeps=2, steps_per_substep=3)
    fn = embedding_tube_function(sysm, 2, 0.4, None, substeps=2, steps_per_substep=3, n_params=4)
    lo, hi = fn(box0.lower, box0.upper, u, np.array([-0.1, 0.2, 7.0, 7.0]))  # (w_lo, w_hi) first, then extras
    np.testing.assert_allclose(np.asarray(lo), ref.lower, atol=1e-12)
    np.testing.assert_allclose(np.asarray(hi), ref.upper, atol=1e-12)


def test_checked_coordinates_drop_unbounded_and_covering_intervals():
    from verimpc.boxes import checked_coordinates

    unsafe = Box([-np.inf, 2.0, -np.inf, 0.0], [np.inf, 3.0, 5.0, 10.0], allow_inf=True)
    assert checked_coordinates(unsafe).tolist() == [1, 2, 3]  # x0 is unbounded on both sides
    ref = Box([0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 4.0, 9.0])
    # x2: (-inf, 5] covers [0, 4]; x3: [0, 10] covers [1, 9]; x1: [2, 3] does not cover [0, 1]
    assert checked_coordinates(unsafe, ref).tolist() == [1]
    edge = Box([0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 5.0, 9.0])  # faces coincide (x2 above, x3 below): covered
    assert checked_coordinates(unsafe, edge).tolist() == [1]
    assert checked_coordinates(unsafe, Box([0.0, 0.0, -1.0, -0.5], [1.0, 1.0, 4.0, 9.0])).tolist() == [1, 3]
