"""check_theorem2_steps at the exact bounds of its steps, and check_theorem2's bookkeeping.

Scripted plans (as in tests/test_power_checks_steps.py) on X_G = [1, 2], x0 = 0.5,
g(x0) = 0.25, beta_MAX = 2: the documented tolerance is ``small = 1e-6 scale`` with
``scale = 1 + |x_G_lo| + |x_G_hi| + |x0 + g(x0)| = 4.75`` (with ``|x0 - g(x0)|`` it would be
4.25).  The plans have sigma = 0 (the expectations of (40)-(43) are then exact positive parts,
``E(lo - Y)^+ = (lo - m)^+``) and certified gaps 0 (``tol = small``), so each step below can
be put EXACTLY on its bound in binary64: every step is ``<=``/``>=`` and must hold there; a
strict comparison, a sign flip of a tolerance or a wrong scale breaks the tie.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import proofs_checks.theorem2 as theorem2
from verimpc.gp.posterior import GaussianProcess
from verimpc.scalar import ScalarPlan, ScalarProblem

_GP = GaussianProcess(1.0, 1.0, 1e-4).fit([0.0], [0.0])
X0, G0 = 0.5, 0.25
_PROBLEM = ScalarProblem(X0, (1.0, 2.0), _GP, 2.0, g0=G0)
SMALL = 1e-6 * (1.0 + 1.0 + 2.0 + abs(X0 + G0))
N = 2
BASE = {"u0": -0.75, "u1": 1.0, "cost": 3.0, "x1": 0.0, "mu1": 0.0, "sigma1": 0.0, "reaches_at": 2, "gap_bound": 0.0}


def _run(p=None, o=None, p_status="optimal", o_status="optimal", **kw):
    p = {**BASE, **(p or {})}
    o = {**BASE, **(o or {})}

    def planner(problems, strategy):
        kw_, st = (o, o_status) if strategy == "Optimism" else (p, p_status)
        return [ScalarPlan(strategy=strategy, status=st, **kw_) for _ in problems]

    return theorem2.check_theorem2_steps(n=N, sampler=lambda rng: (_PROBLEM, 0), planner=planner, **kw)


def _row(res, prefix):
    (key,) = [k for k in res.details["steps"] if k.startswith(prefix)]
    return res.details["steps"][key]


def _violations(res, prefix):
    return _row(res, prefix)["violations"]


def test_33_on_its_bound():
    """M = |u_P^1| = 1 (sigma 0), J_O^0 = 0, J_P^0 = 1 - small: J_P^0 - J_O^0 = M - tol exactly."""
    res = _run(p={"cost": 1.0 - SMALL}, o={"cost": 0.0})
    assert _violations(res, "(33)") == 0
    res = _run(p={"cost": np.nextafter(1.0 - SMALL, 0.0)}, o={"cost": 0.0})
    assert _violations(res, "(33)") == N


def test_33_with_min_on_its_bound():
    """sigma beta = 0.5 < |u1| = 1: the min-version reads J_P^0 - J_O^0 >= 0.5 - tol."""
    extra = "(33) with min instead of max (what the trimming argument gives)"
    res = _run(p={"sigma1": 0.25, "cost": 0.5 - SMALL}, o={"cost": 0.0})
    assert res.details["not_in_verdict"][extra] == {"instances_with_premise": N, "holds_fraction_given_premise": 1.0}
    res = _run(p={"sigma1": 0.25, "cost": np.nextafter(0.5 - SMALL, 0.0)}, o={"cost": 0.0})
    assert res.details["not_in_verdict"][extra]["holds_fraction_given_premise"] == 0.0


@pytest.mark.parametrize("edge", [1.0, 2.0])
def test_35_at_the_goal_faces(edge):
    """x_P^0[1] + mu = x_G_lo (premise 34 holds with equality) or = x_G_hi (its mirror): the
    proposed move is then 0 (sigma 0), and u1 = small is on the bound."""
    res = _run(p={"x1": edge, "u1": SMALL})
    row = _row(res, "(35)")
    assert row["instances_with_premise"] == N and row["violations"] == 0
    res = _run(p={"x1": edge, "u1": np.nextafter(SMALL, 1.0)})
    assert _violations(res, "(35)") == N


@pytest.mark.parametrize("who", ["p", "o"])
def test_38_on_its_bound(who):
    """x0 + u0 + g(x0) = 0.5 - 0.75 + 0.25 = 0 exactly: the planned x1 = small is on the bound."""
    res = _run(**{who: {"x1": SMALL}})
    assert _violations(res, "(38)") == 0
    res = _run(**{who: {"x1": np.nextafter(SMALL, 1.0)}})
    assert _violations(res, "(38)") == N


def test_38_needs_both_plans_feasible():
    res = _run(p_status="infeasible")
    assert _row(res, "(38)")["instances_with_premise"] == 0
    res = _run(o_status="infeasible")
    assert _row(res, "(38)")["instances_with_premise"] == 0
    assert np.isnan(res.details["mean E[J_O] - J_O^0 (Jensen: >= 0)"])


@pytest.mark.parametrize("edge", [1.0, 2.0])
def test_40_an_optimist_on_a_goal_face_is_inside(edge):
    assert _row(_run(o={"x1": edge}), "(40)")["instances_with_premise"] == 0
    assert _row(_run(o={"x1": 0.0}), "(40)")["instances_with_premise"] == N


def test_40_on_its_bound():
    """x_O[1] = 0.5, mu = 0.5: Y = 1 = x_G_lo, so E u^1 = 0 and u1 = small is on the bound."""
    res = _run(o={"x1": 0.5, "mu1": 0.5, "u1": SMALL})
    assert _row(res, "(40)")["instances_with_premise"] == N and _violations(res, "(40)") == 0
    assert _violations(_run(o={"x1": 0.5, "mu1": 0.5, "u1": np.nextafter(SMALL, 1.0)}), "(40)") == N


def test_41_equality_on_its_bound():
    """x_O[1] = 1.5 in X_G: E[J_O] = |u0| = small against J_O^0 = 0."""
    o = {"x1": 1.5, "u0": SMALL, "cost": 0.0}
    assert _violations(_run(o=o), "(41) E[J_O] = ") == 0
    assert _violations(_run(o={**o, "u0": np.nextafter(SMALL, 1.0)}), "(41) E[J_O] = ") == N


def test_41_inequality_on_its_bound():
    """E[J_O] = |u_O0| (x_O[1] in X_G) against J_P^0 - M + tol = 3 - 1 + small."""
    o = {"x1": 1.5, "u0": 2.0 + SMALL}
    assert _violations(_run(o=o), "(41) E[J_O] <=") == 0
    assert _violations(_run(o={**o, "u0": np.nextafter(2.0 + SMALL, 3.0)}), "(41) E[J_O] <=") == N


def test_43_on_its_bound():
    """x_P[1] in X_G: E[J_P] = |u_P0| against J_P^0 - M - small = 3 - 1 - small."""
    p = {"x1": 1.5, "u0": 2.0 - SMALL}
    assert _violations(_run(p=p), "(43)") == 0
    assert _violations(_run(p={**p, "u0": np.nextafter(2.0 - SMALL, 0.0)}), "(43)") == N


def test_44_per_instance_on_its_bound():
    key = "(44) per instance, conditional on the instance: E[J_O] <= E[J_P]"
    res = _run(p={"x1": 1.5, "u0": 0.0}, o={"x1": 1.5, "u0": SMALL})
    assert res.details["not_in_verdict"][key]["holds_fraction_given_premise"] == 1.0
    res = _run(p={"x1": 1.5, "u0": 0.0}, o={"x1": 1.5, "u0": np.nextafter(SMALL, 1.0)})
    assert res.details["not_in_verdict"][key]["holds_fraction_given_premise"] == 0.0


def test_the_jensen_figure_and_the_wall_time():
    t0 = time.perf_counter()
    res = _run(o={"x1": 1.5, "u0": 1.5, "cost": 2.0})  # E[J_O] - J_O^0 = 1.5 - 2
    assert res.details["mean E[J_O] - J_O^0 (Jensen: >= 0)"] == -0.5
    assert 0.0 <= res.wall_time <= time.perf_counter() - t0


def test_the_progress_bar_counts_both_strategies(capsys):
    _run()
    assert capsys.readouterr().err == ""
    _run(progress=True)
    err = capsys.readouterr().err
    assert f"0/{2 * N}" in err and f"/{2 * N + 1}" not in err and not err.endswith("\n")


@pytest.mark.parametrize("short", ["Pessimism", "Optimism"])
def test_a_planner_returning_too_few_plans_is_an_error(short):
    def planner(problems, strategy):
        plans = [ScalarPlan(strategy=strategy, status="optimal", **BASE) for _ in problems]
        return plans[:-1] if strategy == short else plans

    with pytest.raises(ValueError):
        theorem2.check_theorem2(n=3, sampler=lambda rng: (_PROBLEM, 0), planner=planner, realize=lambda *a: 1.0)
