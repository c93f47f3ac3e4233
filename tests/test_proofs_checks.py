"""Tests of the proofs_checks package and the ``verimpc check`` command.

Every check runs in a small version (it must pass on the real library) and is fed a broken
implementation (it must then fail)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy import stats

import proofs_checks
from proofs_checks import CheckResult, CheckSpec, clopper_pearson, exit_code, mean_ci, registry, run_check, run_checks
from proofs_checks.monotonicity import check_decomposition, check_embedding_monotone
from proofs_checks.order import check_order
from proofs_checks.runner import format_table, write_results
from proofs_checks.soundness import check_gp_soundness, check_tube_soundness, derivative_tail_constants
from proofs_checks.theorem2 import check_theorem2, check_theorem2_steps, expected_u1
from verimpc.boxes import Box
from verimpc.gp.posterior import GaussianProcess
from verimpc.models import boat, planar_multirotor
from verimpc.reach import embedding_tube
from verimpc.scalar import plan_many
from verimpc.system import MixedMonotoneSystem


# ============================================================================ result / statistics
def test_clopper_pearson_matches_scipy():
    for k, n in [(0, 10), (3, 10), (10, 10), (17, 250)]:
        ref = stats.binomtest(k, n).proportion_ci(confidence_level=0.99, method="exact")
        assert clopper_pearson(k, n) == pytest.approx((ref.low, ref.high), abs=1e-9)


def test_mean_ci_matches_scipy():
    x = np.random.default_rng(0).normal(1.0, 2.0, 50)
    m, se, ci = mean_ci(x, 0.99)
    ref = stats.t.interval(0.99, 49, loc=x.mean(), scale=stats.sem(x))
    assert m == pytest.approx(x.mean()) and se == pytest.approx(stats.sem(x))
    assert ci == pytest.approx(ref)


def test_check_result_json_and_status():
    r = CheckResult(
        name="x",
        claim="claim (1)",
        equation="(1)",
        success=True,
        statistic=math.inf,
        ci=(0.0, math.nan),
        n=3,
        seed=1,
        details={"a": np.float64(2.0), "b": np.array([1, 2]), "c": (math.inf, -math.inf)},
    )
    d = json.loads(json.dumps(r.to_dict()))
    assert d["status"] == "passed" and d["statistic"] == "inf" and d["ci"] == [0.0, "nan"]
    assert d["details"] == {"a": 2.0, "b": [1, 2], "c": ["inf", "-inf"]}
    na = CheckResult.not_available("y", "c", "(2)", "missing")
    assert na.status == "not-available" and not na.success and not na.counts_as_failure
    with pytest.raises(ValueError):
        CheckResult(name="z", claim="c", equation="(3)", success=False, status="maybe")
    assert CheckResult(name="z", claim="c", equation="(3)", success=True, status="error").success is False


# ============================================================================ registry / runner
def _failing_check(*, quick=False, seed=0):
    return CheckResult(name="f", claim="always false", equation="(0)", success=False, statistic=1.0, n=1, seed=seed)


def _passing_check(*, quick=False, seed=0, n=None):
    return CheckResult(name="p", claim="always true", equation="(0)", success=True, statistic=0.0, n=n or 5, seed=seed)


def _crashing_check(*, quick=False, seed=0):
    raise RuntimeError("boom")


def test_registry_entries_are_well_formed():
    names = proofs_checks.names()
    assert len(names) == len(set(names))
    for spec in registry.REGISTRY:
        module, _, func = spec.target.partition(":")
        assert module.startswith("proofs_checks.") and func.startswith("check_")
    assert {"order", "theorem2", "theorem2_proof", "theorem1_boat", "optimism"} <= set(names)
    with pytest.raises(KeyError, match="unknown check"):
        proofs_checks.get("nope")


def test_runner_statuses_and_exit_code(monkeypatch):
    here = __name__
    table = (
        CheckSpec("p", f"{here}:_passing_check", "(0)", "passes"),
        CheckSpec("missing_module", "proofs_checks.does_not_exist:check_x", "(9)", "not built yet"),
        CheckSpec("missing_function", "proofs_checks.order:check_nothing", "(9)", "not built yet"),
        CheckSpec("f_nongating", f"{here}:_failing_check", "(0)", "fails, reported only", gating=False),
    )
    monkeypatch.setattr(registry, "REGISTRY", table)
    res = run_checks(quick=True, seed=3, n=7)
    assert [r.status for r in res] == ["passed", "not-available", "not-available", "failed"]
    assert res[0].n == 7 and res[0].seed == 3 and res[0].name == "p"
    assert "does_not_exist" in res[1].details["reason"]
    assert exit_code(res) == 0  # not available and non-gating failures do not fail the run
    text = format_table(res)
    assert "NOT AVAILABLE" in text and "FAIL (non-gating)" in text and "neither passed nor failed" in text
    monkeypatch.setattr(registry, "REGISTRY", table + (CheckSpec("f", f"{here}:_failing_check", "(0)", "fails"),))
    assert exit_code(run_checks(["p", "f"])) == 1
    crash = run_check(CheckSpec("c", f"{here}:_crashing_check", "(0)", "crashes"))
    assert crash.status == "error" and crash.counts_as_failure and "boom" in crash.details["error"]


def test_write_results(tmp_path):
    res = [_passing_check(), CheckResult.not_available("na", "later", "(5)", "no module")]
    jpath, mpath = write_results(res, tmp_path / "out", {"quick": True})
    data = json.loads(jpath.read_text())
    assert data["exit_code"] == 0 and [c["status"] for c in data["checks"]] == ["passed", "not-available"]
    md = mpath.read_text()
    assert "| check |" in md and "NOT AVAILABLE" in md and "always true" in md


def _theorem1_stub(*, quick=True, seed=0):
    """Stands in for ``check_theorem1_boat`` (same signature: no ``n``): records its arguments."""
    _theorem1_stub.calls.append({"quick": quick, "seed": seed})
    return CheckResult(
        name="theorem1_boat", claim="stub", equation="Thm. 1", success=True, statistic=0.0, n=1, seed=seed
    )


_theorem1_stub.calls = []


def test_cli_check_command(tmp_path, capsys, monkeypatch):
    """``verimpc check`` end to end on a real check (order) and a stub in place of the
    Theorem 1 run (the real one runs under ``slow``, below): options reach the checks
    (``--n`` only where accepted), results are written and printed, bad names give 2."""
    from verimpc.cli import main

    order = registry.get("order")
    stub = CheckSpec("theorem1_boat", f"{__name__}:_theorem1_stub", "Thm. 1", registry.get("theorem1_boat").claim)
    monkeypatch.setattr(registry, "REGISTRY", (order, stub))
    monkeypatch.setattr(_theorem1_stub, "calls", [])
    out = tmp_path / "res"
    assert main(["check", "--quick", "--only", "order,theorem1_boat", "--n", "300", "--out", str(out)]) == 0
    assert _theorem1_stub.calls == [{"quick": True, "seed": 0}]
    data = json.loads((out / "checks.json").read_text())
    status = {c["name"]: c["status"] for c in data["checks"]}
    assert status == {"order": "passed", "theorem1_boat": "passed"}
    assert data["checks"][0]["n"] == 300 and (out / "checks.md").exists()
    printed = capsys.readouterr().out
    assert "order" in printed and "claim" in printed and "wrote" in printed
    assert main(["check", "--only", "no_such_check", "--out", str(out)]) == 2
    assert main(["check", "--list"]) == 0


@pytest.mark.slow
def test_cli_check_command_with_the_real_theorem1_run(tmp_path):
    """The same command with the real Theorem 1 check of the boat: a real run's result
    (its details) is written as JSON and Markdown, and it passes."""
    from verimpc.cli import main

    out = tmp_path / "res"
    assert main(["check", "--quick", "--only", "order,theorem1_boat", "--n", "300", "--out", str(out)]) == 0
    data = json.loads((out / "checks.json").read_text())
    assert {c["name"]: c["status"] for c in data["checks"]} == {"order": "passed", "theorem1_boat": "passed"}
    assert "theorem1_boat" in (out / "checks.md").read_text()


def test_cli_exit_code_on_failure(tmp_path, monkeypatch):
    from verimpc.cli import main

    monkeypatch.setattr(registry, "REGISTRY", (CheckSpec("f", f"{__name__}:_failing_check", "(0)", "fails"),))
    assert main(["check", "--out", str(tmp_path)]) == 1
    assert json.loads((tmp_path / "checks.json").read_text())["exit_code"] == 1


# ============================================================================ eq. (1)
def test_order_check_passes():
    r = check_order(n=600, seed=1)
    assert r.success and r.statistic == 0.0 and r.n == 600
    assert 100 < r.details["pairs_nested"] < 500  # both cases are sampled


def test_order_check_fails_for_a_wrong_order():
    plain = lambda a, b: bool(np.all(np.asarray(a) <= np.asarray(b)))  # componentwise, not SE  # noqa: E731
    assert not check_order(n=600, se_leq=plain).success
    strict = lambda lo, hi, ilo, ihi: bool(np.all(ilo > lo) and np.all(ihi < hi))  # misses shared faces  # noqa: E731
    r = check_order(n=600, contains=strict)
    assert not r.success and r.details["inclusion_disagreements"] > 0 and r.details["se_leq_disagreements"] == 0


# ============================================================================ Sec. 5.1 and eq. (8)
def _with_delta(system: MixedMonotoneSystem, delta) -> MixedMonotoneSystem:
    """``system`` with another decomposition function (and no joint embedding, so that the
    tubes are built from ``delta``)."""
    extra = {"embedding": None} if "embedding" in {f.name for f in dataclasses.fields(system)} else {}
    return dataclasses.replace(system, delta=delta, **extra)


def _flipped(system: MixedMonotoneSystem) -> MixedMonotoneSystem:
    """The same system with w and wh swapped in delta (a flipped sign of the disturbance's role)."""
    return _with_delta(system, lambda x, u, w, xh, wh: system.delta(x, u, wh, xh, w))


def _cos_sign(system: MixedMonotoneSystem) -> MixedMonotoneSystem:
    """Boat delta with a flipped sign in the x row: ``-d_mul(...) + w_x`` instead of ``+d_mul(...) + w_x``."""

    def delta(x, u, w, xh, wh):
        d = np.array(system.delta(x, u, w, xh, wh), dtype=float)
        d[..., 2] = 2.0 * np.asarray(w)[..., 0] - d[..., 2]
        return d

    return _with_delta(system, delta)


@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_decomposition_check_passes(name):
    r = check_decomposition(system=name, n=3000, seed=2)
    assert r.success and r.statistic == 0.0
    assert set(r.details["conditions"]) >= {"(1) delta(x,u,w,x,w) = f(x,u,w)", "(3) d delta_i / d xh_j <= 0"}


def test_decomposition_check_fails_for_broken_deltas():
    r = check_decomposition(system=_flipped(boat()), n=3000)
    assert not r.success and r.details["conditions"]["(4) d delta_i / d wh_k <= 0"]["violations"] > 0
    r = check_decomposition(system=_cos_sign(boat()), n=3000)
    assert not r.success and r.details["conditions"]["(1) delta(x,u,w,x,w) = f(x,u,w)"]["violations"] > 0
    r = check_decomposition(system=_flipped(planar_multirotor()), n=3000)
    assert not r.success


@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_embedding_monotone_check_passes(name):
    r = check_embedding_monotone(system=name, n=12, seed=3)
    assert r.success and r.n > 0 and r.details["skipped_non_finite"] == 0


def test_embedding_monotone_check_fails_for_a_flipped_delta():
    assert not check_embedding_monotone(system=_flipped(boat()), n=12).success


# ============================================================================ eq. (9)
def _no_disturbance_tube(system, box0, inputs, h, w_bounds):
    """A broken tube: it skips the disturbance (uses w = 0)."""
    return embedding_tube(system, box0, inputs, h, Box(np.zeros(system.p), np.zeros(system.p)))


@pytest.mark.parametrize("name", ["boat", "multirotor"])
def test_tube_soundness_check_passes(name):
    r = check_tube_soundness(system=name, n=3, trajectories=4, seed=4)
    assert r.success and r.n == 12
    assert r.details["method"] == "validated" and r.details["tolerance on the tube (relative)"] == 0.0
    assert r.details["dense intersample states checked"] == 12 * 8 * 3


def test_tube_soundness_check_fails_without_the_disturbance():
    r = check_tube_soundness(system="boat", n=3, trajectories=4, tube_fn=_no_disturbance_tube)
    assert not r.success and r.statistic > 0.5


def _narrow_validated_tube(system, box0, inputs, h, w_bounds):
    """A slightly broken validated tube: bounds 10 % too narrow on each side."""
    shrink = 0.1 * w_bounds.width
    return embedding_tube(
        system, box0, inputs, h, Box(w_bounds.lower + shrink, w_bounds.upper - shrink), method="validated"
    )


def _sampled_only_tube(system, box0, inputs, h, w_bounds):
    """A broken validated tube whose enclosures are only the hulls of the two end boxes of
    each step (the former intersample heuristic)."""
    from verimpc.reach import StepEnclosures

    t = embedding_tube(system, box0, inputs, h, w_bounds, method="validated")
    t.enclosures = StepEnclosures(
        np.minimum(t.lower[:-1], t.lower[1:]), np.maximum(t.upper[:-1], t.upper[1:]), t.times[:-1], t.times[1:]
    )
    return t


def test_tube_soundness_check_fails_for_a_slightly_broken_validated_tube():
    r = check_tube_soundness(system="boat", n=6, trajectories=6, seed=1, tube_fn=_narrow_validated_tube)
    assert not r.success and r.statistic > 0.05


def test_tube_soundness_check_sees_intersample_states():
    """The multirotor turns between samples: hulls of the sample boxes miss true states."""
    domain = {"tube_u": (np.array([20.0, -10.0]), np.array([30.0, 10.0])), "h": 0.5, "K": 2}
    r = check_tube_soundness(system="multirotor", n=4, trajectories=6, seed=2, domain=domain, dense=40)
    assert r.success
    r = check_tube_soundness(
        system="multirotor", n=4, trajectories=6, seed=2, domain=domain, dense=40, tube_fn=_sampled_only_tube
    )
    assert not r.success and r.details["max_dense_excess (<= 0: inside)"] > 0


# ============================================================================ eq. (22)
def test_derivative_tail_constants_bound_the_sampled_sup():
    # (16): P(sup |g'| > L) <= a exp(-L^2 / b^2); check it against prior draws of g'
    sf2, ell, r = 5.0, 2.0, 14.0
    a, b = derivative_tail_constants(sf2, ell, r)
    x = np.linspace(0.0, r, 300)
    d = x[:, None] - x[None, :]
    K = sf2 / ell**2 * (1 - d**2 / ell**2) * np.exp(-0.5 * d**2 / ell**2)  # covariance of g'
    L = np.linalg.cholesky(K + 1e-9 * np.eye(x.size))
    sup = np.abs(L @ np.random.default_rng(0).standard_normal((x.size, 2000))).max(axis=0)
    for level in (2.0, 4.0, 6.0):
        assert np.mean(sup > level) <= min(1.0, a * math.exp(-(level**2) / b**2)) + 0.02


def test_gp_soundness_check_passes():
    r = check_gp_soundness(n=12, seed=5, boxes=6, t_max=3)
    assert r.status == "passed" and r.statistic == 0.0 and r.details["box_tests"] == 12 * 3 * 6


def test_gp_soundness_check_fails_with_broken_bounds():
    from verimpc.gp import interval_bounds

    no_sigma = lambda gp, lo, hi, beta, **kw: interval_bounds(gp, lo, hi, 0.0, **kw)  # noqa: E731
    r = check_gp_soundness(n=12, boxes=6, t_max=3, bounds=no_sigma)
    assert not r.success and r.ci[0] > 0.05
    r = check_gp_soundness(n=12, boxes=6, t_max=3, beta_fn=lambda *args: 0.0)
    assert not r.success


# ============================================================================ Theorem 2
def test_expected_u1_closed_form_matches_monte_carlo():
    rng = np.random.default_rng(0)
    for lo, hi, x1, mu, sd in [(2.0, 3.0, 0.0, 0.5, 1.0), (-1.0, 0.5, 1.0, 0.2, 0.7), (0.0, 0.1, -2.0, 1.0, 2.0)]:
        g = rng.normal(mu, sd, 400_000)
        u = np.clip(0.0, lo - x1 - g, hi - x1 - g)
        e, ea = expected_u1(lo, hi, x1, mu, sd)
        assert float(e) == pytest.approx(u.mean(), abs=0.01) and float(ea) == pytest.approx(np.abs(u).mean(), abs=0.01)
    assert expected_u1(0.0, 1.0, 0.5, 3.0, 1.0) == (0.0, 0.0)  # x1 in X_G: no second move


def _ignores_observations(problems, strategy):
    """A broken planner: the Optimist forgets every observation (GP without data, g0 := 0)."""
    if strategy != "Optimism":
        return plan_many(problems, strategy)
    blind = [dataclasses.replace(p, gp=GaussianProcess(1.0, 1.0, 1e-4).fit([p.x0], [0.0]), g0=0.0) for p in problems]
    return plan_many(blind, strategy)  # its predicted x[1] assumes g(x0) = 0


def _over_cautious(problems, strategy):
    """A broken 'Optimist' that doubles beta instead of relaxing it."""
    if strategy != "Optimism":
        return plan_many(problems, strategy)
    return [
        dataclasses.replace(pl, strategy="Optimism")
        for pl in plan_many([dataclasses.replace(p, beta_max=2 * p.beta_max) for p in problems], "Pessimism")
    ]


def test_theorem2_check_passes():
    r = check_theorem2(n=300, seed=6)
    assert r.success and r.ci[1] <= 0 and r.statistic < 0
    assert r.details["mean_J_O"] < r.details["mean_J_P"] and r.details["non_finite_costs"] == 0
    assert r.details["model_based_ci"][1] < 0


def test_theorem2_check_fails_for_a_planner_ignoring_observations():
    r = check_theorem2(n=300, seed=6, planner=_ignores_observations)
    assert not r.success and r.statistic > 0


def test_theorem2_check_fails_for_an_over_cautious_optimist():
    assert not check_theorem2(n=300, seed=6, planner=_over_cautious).success


def test_theorem2_steps_report():
    r = check_theorem2_steps(n=150, seed=7)
    steps = r.details["steps"]
    holds = {k: v["holds_fraction_given_premise"] for k, v in steps.items()}
    # steps that are true: (35) under (34), (38), (42), (43) and the min-version of (33)
    for key in ("(35)", "(38)", "(42)", "(43)"):
        (name,) = [k for k in holds if k.startswith(key)]
        assert holds[name] == 1.0, name
    assert (
        r.details["not_in_verdict"]["(33) with min instead of max (what the trimming argument gives)"][
            "holds_fraction_given_premise"
        ]
        == 1.0
    )
    # (33) as printed (with max) fails on most two-step instances: the check reports it
    (k33,) = [k for k in holds if k.startswith("(33)")]
    assert steps[k33]["instances_with_premise"] > 20 and holds[k33] < 0.5
    assert not r.success and r.statistic < 0.5
    # E[J_O] >= J_O^0 (Jensen), so (41) as an equality fails where sigma(x_O[1]) > 0
    assert r.details["mean E[J_O] - J_O^0 (Jensen: >= 0)"] > 0


def test_theorem2_steps_detect_a_broken_planner():
    r = check_theorem2_steps(n=150, seed=7, planner=_over_cautious)
    corrected = r.details["not_in_verdict"]["(33) with min instead of max (what the trimming argument gives)"]
    assert corrected["holds_fraction_given_premise"] < 1.0
    r = check_theorem2_steps(n=100, seed=7, planner=_ignores_observations)
    (k38,) = [k for k in r.details["steps"] if k.startswith("(38)")]
    assert r.details["steps"][k38]["violations"] > 0  # its predicted x[1] is not the true one


# ============================================================================ full-size versions
@pytest.mark.slow
def test_quick_suite_passes():
    res = run_checks(quick=True, seed=0)
    by = {r.name: r for r in res}
    assert exit_code(res) == 0
    for name in (
        "order",
        "decomposition_boat",
        "decomposition_multirotor",
        "embedding_order_boat",
        "tube_soundness_boat",
        "gp_soundness",
        "theorem2",
    ):
        assert by[name].success, name


@pytest.mark.slow
def test_theorem2_full_size():
    r = check_theorem2(n=5000, seed=11)
    assert r.success and r.n == 5000
