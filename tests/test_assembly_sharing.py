"""Sharing structurally identical block functions across NLPs (verimpc.mpc.assembly.
FunctionCache): shared functions evaluate bitwise like unshared ones, structurally
different functions never share a key, the keys follow the code and the CasADi version,
and the cache stays bounded."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from verimpc.algorithms.algorithm1 import _problem_arguments
from verimpc.models import boat_problem
from verimpc.mpc import ExplorationCost, GoalDistanceCost, GPSurrogate, ReachMPC, assembly, codegen
from verimpc.mpc.assembly import FUNCTIONS, BlockNLP, FunctionCache, derivation_tag


def _boat_pair(**options):
    """The boat's goal and explore NLPs on one GP surrogate (as Algorithm 1 builds them),
    interpreted (no compiler needed)."""
    prob = boat_problem()
    sur = GPSurrogate(prob.disturbance_model(), prob.gp_domain, gap_margin=0.0)
    common = dict(_problem_arguments(prob), jit=False, **options)
    goal = ReachMPC(
        prob.system, sur, target_set=prob.goal_set, cost=GoalDistanceCost(prob.goal_center), name="g", **common
    )
    explore = ReachMPC(
        prob.system,
        sur,
        target_set=prob.explore_target,
        cost=ExplorationCost(prob.exploration_terms, prob.goal_center),
        name="e",
        **common,
    )
    return prob, goal, explore


def _evaluations(mpc: ReachMPC, prob, seed: int = 0) -> list[np.ndarray]:
    """Objective, constraints, gradient, Jacobian and Hessian nonzeros at random points."""
    form = mpc.formulation
    fns = form.functions()
    pvec = mpc.parameters(prob.state_box(prob.x0))
    x0 = form.initial_point(np.asarray(mpc._guesses[0]), pvec, np.zeros(form.n_beta))
    rng = np.random.default_rng(seed)
    out = [x0]
    for _ in range(2):
        x = x0 + 0.01 * rng.normal(size=x0.size)
        lam = rng.normal(size=form.lbg.size)
        f, g = fns["nlp"](x, pvec)
        out += [np.array(f), np.array(g), np.array(fns["grad_f"](x, pvec)[1])]
        out.append(np.array(fns["jac_g"](x, pvec)[1].nonzeros()))
        out.append(np.array(fns["hess_lag"](x, pvec, 1.3, lam).nonzeros()))
    return out


@pytest.fixture
def fresh_cache(monkeypatch):
    """An empty, enabled process cache for one test (the module's FUNCTIONS restored after)."""
    saved = (FUNCTIONS._functions.copy(), FUNCTIONS._derivatives.copy(), FUNCTIONS.enabled)
    FUNCTIONS.clear()
    FUNCTIONS.enabled = True
    yield FUNCTIONS
    FUNCTIONS.clear()
    FUNCTIONS._functions.update(saved[0])
    FUNCTIONS._derivatives.update(saved[1])
    FUNCTIONS.enabled = saved[2]


def test_goal_and_explore_share_their_common_blocks_and_evaluate_like_unshared(fresh_cache):
    prob, goal, explore = _boat_pair()
    by_name = lambda mpc: {b.name: b for b in mpc.formulation.blocks.blocks}  # noqa: E731
    bg, be = by_name(goal), by_name(explore)
    # the model's blocks are one function (and one set of derivatives) for both NLPs ...
    for name in ("dynamics", "avoid", "hull", "pin"):
        assert bg[name].fn is be[name].fn, name
        assert all(bg[name].derivatives[k][0] is be[name].derivatives[k][0] for k in ("jac", "grad", "hess"))
        assert not bg[name].fn.name().startswith(("g_", "e_"))
    assert goal.formulation.f_step is explore.formulation.f_step
    assert goal.formulation._pin_core()[0] is explore.formulation._pin_core()[0]  # (inside w_update)
    # ... the problem-specific ones are not
    assert bg["target"].fn is not be["target"].fn and bg["cost"].fn is not be["cost"].fn
    shared = [_evaluations(m, prob) for m in (goal, explore)]
    fresh_cache.enabled = False
    _prob, goal0, explore0 = _boat_pair()
    assert by_name(goal0)["pin"].fn is not by_name(explore0)["pin"].fn
    assert by_name(goal0)["pin"].fn.name() == "g_pin"  # the NLP's own names, as before the cache
    unshared = [_evaluations(m, prob) for m in (goal0, explore0)]
    for a, b in zip(shared, unshared, strict=True):
        for u, v in zip(a, b, strict=True):
            assert u.shape == v.shape and np.array_equal(u, v)  # bitwise


def _pair(c: float, c2: float = 3.0, op=ca.sin):
    x = ca.SX.sym("x", 2)
    return [x], [op(x[0]) * c + x[1] * c2]


def _block(c: float):
    x, vp = ca.SX.sym("x", 2), ca.SX.sym("vp", 0)
    return [x, vp], [ca.sin(x[0]) * c + x[1], x[0] ** 2]


def test_structurally_different_functions_never_share_a_key(fresh_cache):
    """Functions of the same stem, shapes and node count that differ in one constant by
    one ulp, in one operation, in the order of two constants or in the options get
    different keys (and different functions that evaluate differently): a key built from
    the name, sizes and node count would serve the first for all of them."""
    three = float(np.nextafter(3.0, 4.0))  # one ulp up
    variants = [_pair(2.0), _pair(2.0, three), _pair(2.0, op=ca.cos), _pair(3.0, 2.0)]
    fns = [fresh_cache.function("blk", "blk", ins, outs, {"cse": True}) for ins, outs in variants]
    coarse = {(f.n_nodes(), f.size_in(0), f.size_out(0)) for f in fns}
    assert len(coarse) == 1  # what a too-coarse key would see: all alike
    fns.append(fresh_cache.function("blk", "blk", *variants[0]))  # without options
    assert len({f.name() for f in fns}) == len(fns) and len(fresh_cache) == len(fns)
    values = [float(f(ca.DM([0.7, 0.3]))) for f in fns[:4]]
    assert len(set(values)) == 4  # they really compute different things
    # the same structure built again (other symbols, other Python objects) is a hit
    hits = fresh_cache.hits
    again = fresh_cache.function("other_name", "blk", *_pair(2.0, three), {"cse": True})
    assert again is fns[1] and fresh_cache.hits == hits + 1


def test_keys_follow_the_casadi_version_and_the_derivation_code(fresh_cache, monkeypatch):
    ins, outs = _pair(2.0)
    key = FunctionCache.key("blk", ins, outs, {"cse": True})
    monkeypatch.setattr(ca, "__version__", "0.0.0-other", raising=False)
    assert FunctionCache.key("blk", ins, outs, {"cse": True}) != key
    monkeypatch.undo()
    # a block on a cached function: its derivatives are cached under the derivation code
    x, vp = ca.SX.sym("x", 2), ca.SX.sym("vp", 0)
    fn = fresh_cache.function("blk", "blk", [x, vp], [ca.vertcat(ca.sin(x[0]) * x[1]), x[0] ** 2], {"cse": True})
    nlp = BlockNLP(2, 0, "t")
    nlp.add("b", fn, np.array([[0, 1]]))
    tag, derived = derivation_tag(), nlp.derived_functions()
    assert all(how.endswith(f"derivation={tag}") for _base, how in derived.values())
    lib_key = codegen._content_hash(nlp.small_functions(), "cc", (), derived, nlp.digests())
    first = fresh_cache.derivatives(fn, 1.0)
    assert fresh_cache.derivatives(fn, 1.0) is first

    original = assembly._derivative_functions

    def full_hessian(fn, f_weight):  # another version of the derivation code
        out = original(fn, f_weight)
        vx, vp = fn.sx_in()
        g, f = fn.call([vx, vp])
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.shape[0])
        hess = ca.hessian(lam_f * f_weight * f + ca.dot(lam_g, g), vx)[0]
        name = out["hess"][0].name()
        out["hess"] = (ca.Function(name, [vx, vp, lam_f, lam_g], [hess.nz[:]]), hess.sparsity())
        return out

    monkeypatch.setattr(assembly, "_derivative_functions", full_hessian)
    assert derivation_tag() != tag
    assert fresh_cache.derivatives(fn, 1.0) is not first  # never the other code's derivatives
    nlp2 = BlockNLP(2, 0, "t")
    nlp2.add("b", fn, np.array([[0, 1]]))
    derived2 = nlp2.derived_functions()
    assert codegen._content_hash(nlp2.small_functions(), "cc", (), derived2, nlp2.digests()) != lib_key
    assert nlp2.blocks[0].derivatives["hess"][1].nnz() > nlp.blocks[0].derivatives["hess"][1].nnz()


def test_the_cache_is_bounded_least_recently_used_first():
    cache = FunctionCache(maxsize=2, enabled=True)
    f1 = cache.function("a", "a", *_pair(1.0))
    f2 = cache.function("a", "a", *_pair(2.0))
    assert cache.function("a", "a", *_pair(1.0)) is f1  # f1 now most recent
    f3 = cache.function("a", "a", *_pair(3.0))
    assert len(cache) == 2 and cache.digest(f2) is None and cache.digest(f1) and cache.digest(f3)
    assert cache.function("a", "a", *_pair(2.0)) is not f2  # dropped: built again
    for _ in range(3):
        cache.derivatives(cache.function("b", "b", *_block(4.0 + _)), 1.0)
    assert len(cache._derivatives) <= 2
    with pytest.raises(ValueError, match="maxsize"):
        FunctionCache(maxsize=0)


def test_digest_is_only_for_functions_the_cache_handed_out():
    cache = FunctionCache(enabled=True)
    fn = cache.function("a", "a", *_pair(1.0))
    assert cache.digest(fn) == FunctionCache.key("a", *_pair(1.0))
    impostor = ca.Function(fn.name(), *_block(5.0))  # same name, another function
    assert cache.digest(impostor) is None
    # an uncached function's derivatives are built, not looked up
    assert cache.derivatives(impostor, 1.0)["jac"][0].name() == f"jac_{fn.name()}"


@pytest.mark.parametrize("share", [True, False])
def test_a_function_on_two_blocks_reaches_a_library_once(fresh_cache, monkeypatch, share):
    """A GP-surrogate NLP with a pi_safe tail puts one pinning function on the blocks
    ``pin`` and ``pin_tail``: it and its derivatives are listed once (a library takes
    distinct names), with or without sharing."""
    from verimpc.algorithms import closed_loop_system

    fresh_cache.enabled = share
    monkeypatch.setattr(codegen, "find_compiler", lambda: None)  # interpreted: no compile in a test
    prob = boat_problem()
    sur = GPSurrogate(prob.disturbance_model(), prob.gp_domain, gap_margin=0.0)
    mpc = ReachMPC(
        prob.system,
        sur,
        D=2,
        h=prob.h,
        substeps=2,
        input_box=prob.input_box,
        target_set=prob.explore_target,
        unsafe_sets=prob.unsafe_sets,
        cost=GoalDistanceCost(prob.goal_center),
        tail_system=closed_loop_system(prob),
        tail_moves=1,
        jit=True,
    )
    form = mpc.formulation
    blocks = {b.name: b for b in form.blocks.blocks}
    assert blocks["pin"].fn is blocks["pin_tail"].fn
    names = [f.name() for f in form.blocks.small_functions()]
    assert len(names) == len(set(names)) and form.compile_report.status == "interpreted"
    assert sum(name == blocks["pin"].fn.name() for name in names) == 1


def test_two_different_functions_of_one_name_are_refused():
    x, vp = ca.SX.sym("x", 1), ca.SX.sym("vp", 0)
    a = ca.Function("same", [x, vp], [ca.sin(x), ca.SX(0.0)])
    b = ca.Function("same", [x, vp], [ca.cos(x), ca.SX(0.0)])
    nlp = BlockNLP(2, 0, "t")
    nlp.add("a", a, np.array([[0]]))
    nlp.add("b", b, np.array([[1]]))
    with pytest.raises(ValueError, match="named 'same'"):
        nlp.small_functions()


def test_one_function_under_two_weights_has_two_hessians():
    x, vp = ca.SX.sym("x", 1), ca.SX.sym("vp", 0)
    fn = ca.Function("w", [x, vp], [ca.SX(0, 1), x**3])
    nlp = BlockNLP(2, 0, "t")
    nlp.add("a", fn, np.array([[0]]), f_weight=1.0)
    nlp.add("b", fn, np.array([[1]]), f_weight=0.5)
    names = [f.name() for f in nlp.small_functions()]
    assert {"hess_w_w1", "hess_w_w0p5"} <= set(names) and len(names) == len(set(names))
    h = nlp.build()["hess_lag"](ca.DM([2.0, 2.0]), ca.DM(0, 1), 1.0, ca.DM(0, 1))
    np.testing.assert_allclose(np.diag(np.array(ca.densify(h))), [12.0, 6.0])


def test_w_update_composition_is_bitwise_the_inlined_graph(fresh_cache):
    """The numeric pinning update (an MX composition of the move hull and the pinning
    core) evaluates bitwise like the single SX graph it replaced (the hull expressions
    inlined into the core, common subexpressions merged)."""
    prob, goal, _explore = _boat_pair()
    form = goal.formulation
    core, _labels = form._pin_core()
    n, s, p = form.n, form.spec.substeps, form.p
    blk, w = ca.SX.sym("rows", 2 * n, s + 1), ca.SX.sym("w", 2 * p)
    gp, b = ca.SX.sym("gp", form.spec.n_params), [ca.SX.sym("beta_lo"), ca.SX.sym("beta_hi")]
    _g, _pen, wn = core(ca.vertcat(*form._hull_exprs(blk)), w, gp, *b)
    inlined = ca.Function("w_update_sx", [blk, w, gp, *b], [wn], {"cse": True})
    pvec = goal.parameters(prob.state_box(prob.x0))
    rows, _wn, _tg = form.rollout(pvec, np.zeros((form.m, form.spec.D)), np.zeros((2 * p, form.spec.D)), None)
    rng = np.random.default_rng(3)
    gp_values = pvec[2 * n : 2 * n + form.spec.n_params]
    for _ in range(5):
        block = rows[:, : s + 1] + 0.05 * rng.normal(size=(2 * n, s + 1))
        args = [block, rng.normal(size=2 * p), gp_values, 3.0 * rng.uniform(), 3.0 * rng.uniform()]
        assert np.array_equal(np.array(form.f_pin(*args)), np.array(inlined(*args)))


@pytest.mark.parametrize("share", [True, False])
def test_compile_groups_partition_the_small_functions(fresh_cache, share):
    """With sharing, each shared block function goes with its derivatives into a library
    of its own (named by the function: the goal and explore NLPs compile it once), the
    rest into the NLP's library; without sharing, one library holds everything in the
    former order."""
    fresh_cache.enabled = share
    _prob, goal, explore = _boat_pair()
    for mpc in (goal, explore):
        form = mpc.formulation
        digests = form.blocks.digests()
        groups = form._compile_groups(digests)
        names = [f.name() for _stem, group, _rev in groups for f in group]
        expected = [f.name() for f in form.blocks.small_functions()] + [form._rollout.name()]
        assert sorted(names) == sorted(expected) and len(names) == len(set(names))
        stems = [stem for stem, _group, _rev in groups]
        assert stems[-1] == mpc.name and form._rollout in groups[-1][1]
        if not share:
            assert digests == {} and len(groups) == 1 and names == expected
            assert [f.name() for f in groups[0][2]] == [b.fn.name() for b in form.blocks.blocks]
            continue
        for stem, group, reverse in groups[:-1]:
            assert stem in digests and group[0].name() == stem and reverse == [group[0]]
            assert {f.name() for f in group} == {stem, f"jac_{stem}", f"grad_{stem}"} | {
                f.name() for f in group if f.name().startswith(f"hess_{stem}_w")
            }
    # the goal's and the explore's libraries of their common blocks are the same libraries
    common = {stem for stem, _g, _r in goal.formulation._compile_groups(goal.formulation.blocks.digests())[:-1]}
    other = {stem for stem, _g, _r in explore.formulation._compile_groups(explore.formulation.blocks.digests())[:-1]}
    assert (len(common & other) >= 4) is share
