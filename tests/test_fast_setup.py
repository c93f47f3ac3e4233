"""The fast paths of a solve's set-up (issue 13): buffered CasADi calls, the tube read
from the judged point, the judging limits kept per ``lbg``.  Each gives the same numbers
as the per-call path (``verimpc.mpc.formulation.FAST_SETUP`` off), bitwise, and each
cache follows its inputs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_formulation import _boat_gp_mpc  # tests/test_formulation.py

import verimpc.mpc.formulation as formulation
from verimpc.models import boat_problem
from verimpc.mpc.formulation import NumericFunction


def _bits(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()


@pytest.fixture(scope="module")
def boat_mpc():
    mpc, _pvec0 = _boat_gp_mpc(beta=(0.0, 3.0), min_probability=0.5, terminal_penalty=1e3)
    return mpc, boat_problem()


def _pvec(mpc, prob, shift: float = 0.0) -> np.ndarray:
    box = prob.state_box(prob.x0)
    return mpc.parameters(type(box)(box.lower + shift, box.upper + shift))


def test_numeric_function_is_call_and_full_bitwise(monkeypatch):
    rng = np.random.default_rng(0)
    A = ca.MX.sym("A", 3, 4)
    v = ca.MX.sym("v", 5)
    s = ca.MX.sym("s")
    # a matrix result, a sparse one (structural zeros), a scalar, an empty one
    sparse = ca.MX(ca.Sparsity.diag(3), ca.diag(A[:, :3]) * s)
    fn = ca.Function("f", [A, v, s], [ca.sin(A) * s + ca.sum1(v), sparse, ca.dot(v, v) / s, ca.MX(2, 0)], {"cse": True})
    nf = NumericFunction(fn)
    for _ in range(3):
        a, b, c = rng.normal(size=(3, 4)), rng.normal(size=5), float(rng.normal())
        ref = [r.full() for r in fn(a, b, c)]
        for flag in (True, False):
            monkeypatch.setattr(formulation, "FAST_SETUP", flag)
            out = nf(a, b[None, :], c)  # (a vector either way round, as CasADi takes it)
            assert [o.shape for o in out] == [r.shape for r in ref]
            assert [_bits(o) for o in out] == [_bits(r) for r in ref]
            assert all(o.flags["C_CONTIGUOUS"] for o in out)
        # an empty argument stands for the input's default (0), as in a CasADi call
        ref = [r.full() for r in fn(np.zeros((3, 0)), b, c)]
        assert [_bits(o) for o in nf(np.zeros((3, 0)), b, c)] == [_bits(r) for r in ref]
    monkeypatch.setattr(formulation, "FAST_SETUP", True)
    with pytest.raises(ValueError, match="shape"):
        nf(np.zeros((4, 3)), np.zeros(5), 1.0)  # a transposed matrix is not silently reordered
    with pytest.raises(ValueError, match="size"):
        nf(np.zeros((3, 4)), np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="arguments"):
        nf(np.zeros((3, 4)), np.zeros(5))
    with pytest.raises(ValueError, match="dense"):
        NumericFunction(ca.Function("g", [ca.MX.sym("x", ca.Sparsity.diag(2))], [ca.MX(1.0)]))


def test_fast_setup_gives_the_per_call_numbers(boat_mpc, monkeypatch):
    # starting points, the shifted warm start, the judgement, the cost and the tube: the
    # same bits with and without the fast paths
    mpc, prob = boat_mpc
    form = mpc.formulation
    pvec = _pvec(mpc, prob)
    rng = np.random.default_rng(1)
    u = np.asarray(mpc._guesses[0]) + 0.3 * rng.normal(size=(mpc.D, mpc.system.m))
    lam_x, lam_g = rng.normal(size=form.n_x), rng.normal(size=form.lbg.size)
    lbx, ubx, lbg, _ = mpc._bounds((0.5, 2.5), 0.6)
    results = {}
    for flag in (False, True):
        monkeypatch.setattr(formulation, "FAST_SETUP", flag)
        x0 = form.initial_point(u, pvec, np.array([1.0, 2.0]))
        xs, lx, lg = form.shift(x0 + 0.05 * np.sin(np.arange(x0.size)), pvec, lam_x, lam_g)
        viol, f, point = mpc._judge(xs, pvec, lbx, ubx, lbg)
        tube = form.tube(point, pvec, u)
        results[flag] = [x0, xs, lx, lg, [viol, f], point, [mpc._cost_of(point, pvec)], tube.lower, tube.upper]
    assert [_bits(a) for a in results[True]] == [_bits(a) for a in results[False]]


def test_the_tube_is_read_from_the_judged_point_only(boat_mpc, monkeypatch):
    mpc, prob = boat_mpc
    form = mpc.formulation
    pvec = _pvec(mpc, prob)
    x0 = form.initial_point(np.asarray(mpc._guesses[0]), pvec, np.array([3.0, 3.0]))
    raw = x0 + 0.1 * np.cos(np.arange(x0.size))  # an iterate: its tube rows are not its rollout
    point, _f, _g = form.judged(raw, pvec)

    def integrated(xs, pv):
        monkeypatch.setattr(formulation, "FAST_SETUP", False)
        try:
            return form.tube(xs, pv, np.zeros((mpc.D, mpc.system.m)))
        finally:
            monkeypatch.setattr(formulation, "FAST_SETUP", True)

    def fast(xs, pv):
        return form.tube(xs, pv, np.zeros((mpc.D, mpc.system.m)))

    ref = integrated(point, pvec)
    got = fast(point, pvec)
    assert _bits(got.lower) == _bits(ref.lower) and _bits(got.upper) == _bits(ref.upper)
    # another point (the last judged one is still ``point``): integrated, not read from its rows
    other = fast(raw, pvec)
    assert _bits(other.lower) == _bits(integrated(raw, pvec).lower)
    assert not np.array_equal(other.lower[1:], raw[form.layout["s"]].reshape(-1, 2 * form.n)[:, : form.n])
    # the judged point under other parameters (another initial box): integrated from those
    pvec2 = _pvec(mpc, prob, shift=0.05)
    moved = fast(point, pvec2)
    assert _bits(moved.lower) == _bits(integrated(point, pvec2).lower)
    assert not np.array_equal(moved.lower, got.lower)


def test_judging_limits_follow_the_solves_lbg(boat_mpc):
    mpc, _prob = boat_mpc
    form = mpc.formulation
    chance = mpc.constraint_labels.index("chance")
    for p_min in (0.5, 0.9, 0.7):
        _lbx, _ubx, lbg, _ = mpc._bounds(None, p_min)
        lo, hi = mpc._judge_limits(lbg)
        assert lo[chance] == p_min
        finite = np.isfinite(form.judge_lbg)
        assert np.array_equal(lo[finite], lbg[finite]) and np.all(np.isneginf(lo[~finite]))
        assert np.array_equal(hi, np.where(np.isposinf(form.judge_ubg), np.inf, form.ubg))
    # the same array changed in place: new limits too
    lbg[chance] = 0.25
    assert mpc._judge_limits(lbg)[0][chance] == 0.25


def test_spec_input_scaling_is_kept_read_only(boat_mpc):
    mpc, prob = boat_mpc
    spec = mpc.spec
    half = np.where(prob.input_box.width > 0, 0.5 * prob.input_box.width, 1.0)
    assert np.array_equal(spec.u_half, half) and spec.u_half is spec.u_half
    assert not spec.u_half.flags.writeable
    centre = spec.u_center
    centre += 1.0  # a copy: the spec's centre is unchanged
    assert np.array_equal(spec.u_center, prob.input_box.center)
    assert spec.implicit is True


def test_ipopt_through_its_buffers_gives_the_same_solve(boat_mpc, monkeypatch):
    # a cold start cut by the iteration limit, then a primal-dual warm start from it: the
    # same iterates, multipliers, status and statistics with and without the buffers
    from verimpc.mpc.solvers import NLPSolver

    mpc, prob = boat_mpc
    form = mpc.formulation
    pvec = _pvec(mpc, prob)
    lbx, ubx, lbg, _ = mpc._bounds(None, 0.5)
    opts = mpc.options.replace(warm_start="primal-dual", max_iter=15)
    solver = NLPSolver(form.functions(), form.n_x, form.lbg.size, opts, "buffers")
    assert solver._warm is not None  # (primal-dual warm starts: the second solver is used)
    x0 = form.initial_point(np.asarray(mpc._guesses[0]), pvec, np.array([3.0, 3.0]))
    outs = {}
    for flag in (False, True, True):  # (twice through the buffers: they keep statistics)
        monkeypatch.setattr(formulation, "FAST_SETUP", flag)
        cold = solver.solve(x0, pvec, lbx, ubx, lbg, form.ubg)
        warm = solver.solve(cold.x, pvec, lbx, ubx, lbg, form.ubg, cold.lam_x, cold.lam_g)
        outs[flag] = (cold, warm)
    for a, b in zip(outs[False], outs[True], strict=True):
        assert (a.status, a.iterations, a.stats["warm"]) == (b.status, b.iterations, b.stats["warm"])
        assert [_bits(v) for v in (a.x, a.lam_x, a.lam_g)] == [_bits(v) for v in (b.x, b.lam_x, b.lam_g)]
        assert sorted(a.stats) == sorted(b.stats)
        # the counters of this solve, not summed over the buffer's solves
        counts = {k: v for k, v in a.stats.items() if k.startswith("n_call_")}
        assert counts and counts == {k: v for k, v in b.stats.items() if k.startswith("n_call_")}
        assert 0 < sum(v for k, v in b.stats.items() if k.startswith("t_wall_nlp")) < b.solve_time
    assert outs[True][1].stats["warm"] and outs[True][0].iterations > 0


def test_buffered_calls_follow_a_replaced_function(boat_mpc, monkeypatch):
    # the rollout is swapped for its compiled twin on the first ``functions()``: the kept
    # buffers belong to the function object, so a new object is evaluated, not the old one
    mpc, prob = boat_mpc
    form = mpc.formulation
    pvec = _pvec(mpc, prob)
    x0 = form.initial_point(np.asarray(mpc._guesses[0]), pvec, np.array([3.0, 3.0]))
    z = x0[form.layout["z"]].reshape(mpc.D, form.m).T
    _u, W, b, _aux, _ts = form.split(x0)
    rows = form.rollout(pvec, z, W, b)[0]
    cost = mpc._cost_of(x0, pvec)
    original, original_cost = form._rollout, form.cost_fn

    def doubled(fn):
        ins = fn.mx_in()
        return ca.Function(f"{fn.name()}_doubled", ins, [2 * v for v in fn.call(ins)])

    monkeypatch.setattr(form, "_rollout", doubled(original))
    monkeypatch.setattr(form, "cost_fn", doubled(original_cost))
    assert np.array_equal(form.rollout(pvec, z, W, b)[0], 2 * rows)
    assert mpc._cost_of(x0, pvec) == 2 * cost
    monkeypatch.setattr(form, "_rollout", original)
    monkeypatch.setattr(form, "cost_fn", original_cost)
    assert _bits(form.rollout(pvec, z, W, b)[0]) == _bits(rows) and mpc._cost_of(x0, pvec) == cost
