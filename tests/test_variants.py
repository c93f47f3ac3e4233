"""Campaign variants: each switch does what it says, variants never mix, the comparison report.

Expected values are derived independently: the authors' sample points and GP posterior
from the formulas of their code (MATLAB colon, Cholesky posterior of a squared-exponential
kernel), the script break from a direct simulation of their lockstep loop, the statistics
from numpy/scipy."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from verimpc.algorithms.strategies import STRATEGIES, CostAwareController, run_strategy
from verimpc.boxes import Box
from verimpc.experiments import (
    PRESETS,
    SCRIPT_GROUPS,
    ConfigMismatchError,
    Variant,
    apply_script_break,
    campaign_dir,
    compare_report,
    expand_to_groups,
    load_runs,
    multirotor_campaign,
    paired_bootstrap,
    parse_variant,
)
from verimpc.experiments.report import MATLAB_CSV, load_matlab_costs
from verimpc.gp import DisturbanceModel, GaussianProcess, sound_bounds
from verimpc.models.multirotor_scenario import MULTIROTOR_GOAL, multirotor_problem
from verimpc.mpc import GPSurrogate, MPCStatus, verify_plan
from verimpc.mpc.authors import SampledGamma, authors_sample_points, exit_flag, sampled_gamma

STEPS = 2


# ---------------------------------------------------------------------------- names
def test_presets_and_names():
    assert list(PRESETS) == [
        "ours",
        "bounds=authors",
        "acceptance=authors",
        "solver=authors",
        "discretisation=authors",
        "failure=authors",
        "authors",
    ]
    assert PRESETS["ours"] == Variant() and PRESETS["ours"].sound
    assert PRESETS["authors"].changed == ("bounds", "acceptance", "solver", "discretisation", "failure")
    assert not PRESETS["bounds=authors"].sound and not PRESETS["acceptance=authors"].sound
    assert PRESETS["failure=authors"].sound
    pair = parse_variant("acceptance=authors+bounds=authors")
    assert pair == Variant(bounds="authors", acceptance="authors")
    assert pair.name == "bounds=authors+acceptance=authors" and parse_variant(pair.name) == pair
    assert parse_variant(pair.to_dict()) == pair
    with pytest.raises(dataclasses.FrozenInstanceError):
        pair.bounds = "ours"  # type: ignore[misc]


@pytest.mark.parametrize("bad", ["foo", "bounds", "bounds=theirs", "speed=authors", "bounds=authors+foo=1", ""])
def test_unknown_variant_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="valid variants: ours, bounds=authors") as info:
        parse_variant(bad)
    assert "authors" in str(info.value)
    with pytest.raises(ValueError, match="twice"):
        parse_variant("bounds=authors+bounds=ours")
    with pytest.raises(ValueError, match="must be 'ours' or 'authors'"):
        Variant(bounds="theirs")


def test_cli_unknown_variant_lists_the_valid_ones(tmp_path):
    cmd = [sys.executable, "-m", "verimpc", "montecarlo", "multirotor", "--variant", "optimistic", "--out", "x"]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "unknown variant 'optimistic'" in proc.stderr
    for name in PRESETS:
        assert name in proc.stderr
    assert not (tmp_path / "x").exists()  # nothing was run or written
    proc = subprocess.run(
        [sys.executable, "-m", "verimpc", "report", "multirotor", "--compare", "ours", "nope"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "unknown variant 'nope'" in proc.stderr


def test_campaign_dirs():
    assert campaign_dir("ours") == campaign_dir(Variant()) and str(campaign_dir("ours")).endswith("multirotor")
    assert campaign_dir("bounds=authors", "r").as_posix() == "r/bounds=authors"


# ---------------------------------------------------------------------------- the authors' bound
def _matlab_colon(a: float, step: float, b: float) -> list[float]:
    """MATLAB's ``a:step:b`` for step >= 0 (empty for a zero step)."""
    if step == 0:
        return []
    n = int(math.floor((b - a) / step + 1e-10))
    return [a + k * step for k in range(n + 1)]


def _posterior(X, y, Xq, sf=5.0, ell=2.0, sn=0.1):
    """Zero-mean GP posterior mean and std (the authors' fit_params: sf multiplies the kernel,
    sn^2 is added before the Cholesky factorisation)."""
    X, Xq = np.asarray(X, float), np.asarray(Xq, float)
    k = lambda a, b: sf * np.exp(-((a[:, None] - b[None, :]) ** 2) / (2 * ell**2))  # noqa: E731
    L = np.linalg.cholesky(k(X, X) + sn**2 * np.eye(X.size))
    alpha = np.linalg.solve(L.T, np.linalg.solve(L, np.asarray(y, float)))
    Ks = k(X, Xq)
    v = np.linalg.solve(L, Ks)
    return Ks.T @ alpha, np.sqrt(np.maximum(sf - np.sum(v**2, axis=0), 0.0))


@pytest.fixture(scope="module")
def known_model():
    """Two 1-D GPs on the coordinate z (index 2) of a 6-state system, with data."""
    X = np.array([0.0, 1.0, 2.0, 3.0, 4.5])
    y1 = np.array([-2.0, 0.5, 1.7, -0.3, -1.1])
    y2 = np.array([1.0, -0.4, 0.2, 0.9, 1.5])
    gps = []
    for y in (y1, y2):
        gp = GaussianProcess(2.0, 5.0, 0.01)
        gp.fit(X[:, None], y)
        gps.append(gp)
    return DisturbanceModel(gps, [(2,), (2,)]), X, (y1, y2)


def test_authors_sample_points_are_matlabs():
    for lo, hi in [(0.0, 1.0), (-3.3, 7.1), (2.0, 2.0 + 1e-9), (5.0, -1.0)]:
        a, b = min(lo, hi), max(lo, hi)
        expect = [a, *_matlab_colon(a, (b - a) / 10, b), b]
        got = authors_sample_points(lo, hi)
        assert got.shape == (13,) and np.allclose(got, expect, rtol=0, atol=1e-12)
        assert np.unique(np.round(got, 12)).size == 11
    assert np.array_equal(authors_sample_points(3.0, 3.0), [3.0, 3.0])  # degenerate: 2 identical points
    with pytest.raises(ValueError, match="finite"):
        authors_sample_points(0.0, np.inf)


@pytest.mark.parametrize(
    ("z_lo", "z_hi", "b_lo", "b_hi"), [(0.2, 3.7, 3.0, 3.0), (-2.0, 6.0, 0.7, 2.1), (1.3, 1.3, 3.0, 0.0)]
)
def test_sampled_gamma_is_the_13_point_min_max(known_model, z_lo, z_hi, b_lo, b_hi):
    model, X, ys = known_model
    lower = np.array([0.0, 0.0, z_hi, 0.0, 0.0, 0.0])  # unordered corners: the box is min/max
    upper = np.array([1.0, 1.0, z_lo, 1.0, 1.0, 1.0])
    pts = [z_lo, *_matlab_colon(z_lo, (z_hi - z_lo) / 10, z_hi), z_hi] if z_hi > z_lo else [z_lo, z_hi]
    w_lo, w_hi = sampled_gamma(model, lower, upper, b_lo, b_hi)
    for i, y in enumerate(ys):
        mu, sd = _posterior(X, y, pts, sf=5.0, ell=2.0, sn=0.1)
        assert math.isclose(w_lo[i], np.min(mu - b_lo * sd), rel_tol=1e-9, abs_tol=1e-9)
        assert math.isclose(w_hi[i], np.max(mu + b_hi * sd), rel_tol=1e-9, abs_tol=1e-9)


def test_sampled_gamma_is_not_sound(known_model):
    """Between two samples the extremum is missed: on a wide interval the sound bound (which
    holds at every point) is strictly wider than the authors' 13-point bound."""
    model, X, ys = known_model
    lower, upper = np.array([0, 0, -4.0, 0, 0, 0.0]), np.array([0, 0, 16.0, 0, 0, 0.0])
    w_lo, w_hi = sampled_gamma(model, lower, upper, 3.0, 3.0)
    dense = np.linspace(-4.0, 16.0, 20001)
    for i, y in enumerate(ys):
        mu, sd = _posterior(X, y, dense)
        true_lo, true_hi = np.min(mu - 3 * sd), np.max(mu + 3 * sd)
        assert w_lo[i] >= true_lo - 1e-9 and w_hi[i] <= true_hi + 1e-9
    mu1, sd1 = _posterior(X, ys[0], dense)
    assert w_lo[0] > np.min(mu1 - 3 * sd1) + 1e-3  # the sampled bound misses the true minimum
    s_lo, _s_hi = sound_bounds(model, beta=3.0)(lower, upper)
    assert s_lo[0] < w_lo[0] - 1e-3


def test_sampled_gamma_provider_in_casadi_matches_numpy(known_model):
    """The MPC's explicit provider (surrogate posterior, 11 distinct points) equals the 13-point
    bound on the exact posterior to the surrogate's fit accuracy, in numpy and in CasADi."""
    model, X, ys = known_model
    dom = Box([-1e3, -1e3, -6.0, -1e3, -1e3, -1e3], [1e3, 1e3, 12.0, 1e3, 1e3, 1e3])
    prov = SampledGamma(GPSurrogate(model, dom))
    prm = prov.values()
    lo_s, hi_s = ca.SX.sym("lo", 6), ca.SX.sym("hi", 6)
    b = ca.SX.sym("b", 2)
    fn = ca.Function("g", [lo_s, hi_s, b], list(prov.bounds(lo_s, hi_s, ca.DM(prm), b[0], b[1])))
    for z_lo, z_hi, b_lo, b_hi in [(0.2, 3.7, 3.0, 3.0), (-2.0, 6.0, 0.5, 2.5), (1.0, 1.0, 3.0, 3.0)]:
        lower = np.array([0, 0, z_lo, 0, 0, 0.0])
        upper = np.array([0, 0, z_hi, 0, 0, 0.0])
        expect = sampled_gamma(model, lower, upper, b_lo, b_hi)
        got_np = prov.bounds(lower, upper, prm, b_lo, b_hi)
        got_ca = [np.array(v).ravel() for v in fn(lower, upper, [b_lo, b_hi])]
        # the surrogate's own fit margins bound its error: |d mu| <= e_mu, |d sigma| <= sqrt(e_var)
        tol = []
        for i, comp in enumerate(prov.surrogate.components):
            _a, _b, e_mu, e_var, _M = comp.split(prov.surrogate._params(i, prm))
            tol.append(e_mu + max(b_lo, b_hi) * math.sqrt(e_var))
        for got in (got_np, got_ca):
            assert np.all(np.abs(got[0] - expect[0]) <= tol) and np.all(np.abs(got[1] - expect[1]) <= tol)


def test_controller_bounds_switch(known_model):
    problem = multirotor_problem(501)
    ours = CostAwareController(problem)
    theirs = CostAwareController(problem, bounds="authors")
    assert isinstance(ours._provider("gp"), GPSurrogate)
    assert isinstance(theirs._provider("gp"), SampledGamma)
    model = problem.disturbance_model()

    class Res:
        beta_lo, beta_hi = 3.0, 3.0

    pess = STRATEGIES["Pessimism"]
    lower, upper = np.array([-4.5, 0, 1.0, 0, 0, 0]), np.array([-4.5, 0, 6.0, 0, 0, 0])
    w_theirs = theirs.certificate_bounds(pess, model, Res())(lower, upper)
    w_ours = ours.certificate_bounds(pess, model, Res())(lower, upper)
    expect = sampled_gamma(model, lower, upper, 3.0, 3.0)
    assert np.allclose(w_theirs[0], expect[0]) and np.allclose(w_theirs[1], expect[1])
    assert np.all(w_ours[0] <= w_theirs[0] + 1e-12) and np.all(w_ours[1] >= w_theirs[1] - 1e-12)
    with pytest.raises(ValueError, match="bounds must be one of"):
        CostAwareController(problem, bounds="sampled")
    with pytest.raises(ValueError, match="acceptance must be one of"):
        CostAwareController(problem, acceptance="always")


# ---------------------------------------------------------------------------- acceptance
def test_exit_flag_mapping():
    def res(status, feasible=True, inputs=None):
        inputs = np.zeros((7, 2)) if inputs is None else inputs
        return type("R", (), {"status": status, "feasible": feasible, "inputs": inputs})()

    assert exit_flag(res("Solve_Succeeded")) == 1
    assert exit_flag(res("Feasible_Stagnated")) == 1
    assert exit_flag(res("Maximum_Iterations_Exceeded", feasible=False)) == 0
    assert exit_flag(res("Maximum_WallTime_Exceeded", feasible=False)) == 0
    assert exit_flag(res("Search_Direction_Becomes_Too_Small", feasible=True)) == 1
    assert exit_flag(res("Search_Direction_Becomes_Too_Small", feasible=False)) == -1
    assert exit_flag(res("Infeasible_Problem_Detected")) == -1
    assert exit_flag(res("Restoration_Failed")) == -1
    assert exit_flag(res("Solve_Succeeded", inputs=np.full((7, 2), np.nan))) == -1
    # an MPCResult: its solver's own string decides, not the summary status
    limit = type("R", (), {"status": MPCStatus.NOT_CONVERGED, "solver_status": "Maximum_Iterations_Exceeded"})
    limit.feasible, limit.inputs = False, np.zeros((7, 2))
    assert exit_flag(limit()) == 0


def test_authors_acceptance_applies_an_unverified_iteration_limit_plan():
    """With 2 Ipopt iterations the first solve stops at the iteration limit: ours refuses the
    plan (the run ends infeasible), the authors' rule applies it, and that plan indeed fails
    the independent certificate."""
    problem = multirotor_problem(501)
    runs = {}
    for acceptance in ("certified", "authors"):
        ctrl = CostAwareController(problem, acceptance=acceptance, mpc_options={"max_iter": 2})
        runs[acceptance] = run_strategy(problem, "Pessimism", controller=ctrl, max_steps=1, keep_plans=True)
    ours, theirs = runs["certified"], runs["authors"]
    assert ours.statuses == theirs.statuses == [MPCStatus.NOT_CONVERGED]
    assert ours.accepted == [False] and ours.failure == "infeasible" and ours.steps == 0
    assert theirs.accepted == [True] and theirs.steps == 1 and theirs.cost > 0
    plan = theirs.plans[0]["inputs"]
    assert np.isclose(theirs.step_costs[0], problem.move_cost(plan[0]))
    model = problem.disturbance_model()
    cert = verify_plan(
        problem.system,
        problem.state_box(problem.x0),
        plan,
        h=problem.h,
        substeps=problem.substeps,
        w_bounds=sound_bounds(model, domain=problem.gp_domain, beta=3.0),
        target_set=problem.goal_set,
        unsafe_sets=problem.unsafe_sets,
        input_box=problem.input_box,
        target_rule="final",
    )
    assert not cert.success


# ---------------------------------------------------------------------------- the script break
def _lockstep(group: list[dict], limit: int = 100) -> list[tuple[float, int, str]]:
    """The authors' loop, simulated directly: per iteration, each unfinished strategy in
    order either has no plan (its run ended 'infeasible' at this iteration: break all) or
    pays its next move; returns (cost, moves, label) per strategy."""
    paid = [0] * len(group)
    done = [False] * len(group)
    for i in range(limit):
        for k, r in enumerate(group):
            if done[k]:
                continue
            if i >= r["steps"] and r["failure"] == "infeasible":
                return [
                    (sum(g["step_costs"][: paid[j]]), paid[j], _label(g, paid[j], done[j], j == k))
                    for j, g in enumerate(group)
                ]
            paid[k] += 1
            if paid[k] == r["steps"] and r["reached"]:
                done[k] = True
        if all(done):
            break
    return [(sum(g["step_costs"][: paid[j]]), paid[j], _label(g, paid[j], done[j], False)) for j, g in enumerate(group)]


def _label(r: dict, paid: int, done: bool, culprit: bool) -> str:
    if culprit:
        return "infeasible"
    if done:
        return "reached"
    return "partial" if paid < r["steps"] or r["failure"] == "infeasible" else str(r["failure"])


def _record(name: str, costs: list[float], end: str) -> dict:
    if end == "reached" and not costs:
        costs = [1.0]  # a run reaches the goal after at least one move
    return {
        "seed": 501,
        "strategy": name,
        "cost": float(sum(costs)),
        "steps": len(costs),
        "reached": end == "reached",
        "failure": None if end == "reached" else end,
        "step_costs": list(costs),
        "accepted": [True] * len(costs),
        "solve_times": [0.1] * len(costs),
        "betas": [[3.0, 3.0]] * len(costs),
        "states": [[0.0] * 6] * (len(costs) + 1),
    }


run_spec = st.tuples(
    st.lists(st.floats(0.5, 50.0), min_size=0, max_size=8), st.sampled_from(["reached", "infeasible", "max-steps"])
)


@settings(deadline=None, max_examples=200)
@given(st.tuples(run_spec, run_spec, run_spec))
def test_script_break_equals_the_lockstep_loop(specs):
    group = [_record(n, c, e) for n, (c, e) in zip(SCRIPT_GROUPS[0], specs, strict=True)]
    limit = 1 + max(r["steps"] for r in group)  # an infeasible run ends before the step limit
    for r in group:
        if r["failure"] == "max-steps":  # a max-steps run stops at the shared step limit
            r["step_costs"] = (r["step_costs"] + [1.0] * limit)[:limit]
            r["steps"], r["cost"] = limit, float(sum(r["step_costs"]))
            r["states"] = [[0.0] * 6] * (limit + 1)
            r["accepted"], r["solve_times"] = [True] * limit, [0.1] * limit
    out = apply_script_break(group)
    expect = _lockstep(group, limit)
    for rec, (cost, moves, label) in zip(out, expect, strict=True):
        assert math.isclose(rec["cost"], cost, abs_tol=1e-9) and rec["steps"] == moves
        got = "reached" if rec["reached"] else rec["failure"]
        assert got == label, (group, out)
        assert len(rec["step_costs"]) == moves and len(rec["states"]) == moves + 1
        if rec["failure"] == "partial":
            assert rec["ended_by"] in SCRIPT_GROUPS[0] and rec["cost_unbroken"] >= rec["cost"]


def test_script_break_at_the_first_step_writes_zeros_and_one_step_costs():
    group = [
        _record("Opt3", [10.0, 11.0, 12.0], "reached"),
        _record("Opt2", [], "infeasible"),
        _record("Opt5", [9.0, 9.0], "reached"),
    ]
    opt3, opt2, opt5 = apply_script_break(group)
    assert (opt3["cost"], opt3["steps"], opt3["failure"], opt3["ended_by"]) == (10.0, 1, "partial", "Opt2")
    assert (opt2["cost"], opt2["failure"], opt2["ended_by"]) == (0.0, "infeasible", None)
    assert (opt5["cost"], opt5["steps"], opt5["failure"]) == (0.0, 0, "partial")
    assert opt5["cost_unbroken"] == 18.0 and opt5["reached_unbroken"] is True
    # the solver outcomes are cut with the moves
    solves = [{"exit_flag": k} for k in range(3)]
    cut = apply_script_break([{**group[0], "solves": solves}, group[1], group[2]])[0]
    assert cut["solves"] == solves[:1] and "solves" not in apply_script_break(group)[0]
    assert expand_to_groups(["Opt2", "Pessimism"]) == [SCRIPT_GROUPS[0], SCRIPT_GROUPS[1]]


def narrow_vy_goal(seed, **options):
    """The multirotor with the goal's v_y interval shrunk to [-0.3, 0.3]: Pessimism is
    infeasible at its first step."""
    problem = multirotor_problem(seed, **options)
    lo, hi = MULTIROTOR_GOAL.lower.copy(), MULTIROTOR_GOAL.upper.copy()
    lo[1], hi[1] = -0.3, 0.3
    return dataclasses.replace(problem, goal_set=Box(lo, hi))


def test_failure_authors_campaign_ends_the_script_group(tmp_path):
    """Pessimism infeasible at its first step: under failure=authors its script's Opt4 and
    Best record 0.00 (as the authors' seed 512), under ours Best runs on."""
    kwargs = dict(max_steps=STEPS, progress=False, problem_factory=narrow_vy_goal)
    ours = multirotor_campaign([501], ["Pessimism", "Best"], out=tmp_path / "ours", **kwargs)
    theirs = multirotor_campaign(
        [501], ["Pessimism", "Best"], out=tmp_path / "theirs", variant="failure=authors", **kwargs
    )
    o = {r["strategy"]: r for r in load_runs(ours)}
    t = {r["strategy"]: r for r in load_runs(theirs)}
    assert set(o) == {"Pessimism", "Best"} and set(t) == {"Pessimism", "Opt4", "Best"}  # the whole script
    assert all(r["variant"] == "failure=authors" for r in t.values())
    assert all(r["variant"] == "ours" for r in o.values())
    assert o["Pessimism"]["failure"] == t["Pessimism"]["failure"] == "infeasible"
    assert o["Best"]["steps"] >= 1 and o["Best"]["cost"] > 0
    for name in ("Opt4", "Best"):
        assert (t[name]["cost"], t[name]["steps"], t[name]["failure"]) == (0.0, 0, "partial")
        assert t[name]["ended_by"] == "Pessimism"
    assert t["Best"]["cost_unbroken"] == o["Best"]["cost"]
    config = json.loads((tmp_path / "theirs" / "config.json").read_text())
    assert config["settings"]["variant"]["name"] == "failure=authors"
    assert config["settings"]["variant"]["switches"]["failure"] == "authors"
    # resuming a finished group campaign runs nothing
    before = theirs.read_bytes()
    multirotor_campaign([501], ["Pessimism"], out=tmp_path / "theirs", variant="failure=authors", **kwargs)
    assert theirs.read_bytes() == before


# ---------------------------------------------------------------------------- resume never mixes
def test_variants_never_mix_on_resume(tmp_path):
    out = tmp_path / "c"
    kwargs = dict(max_steps=1, progress=False, mpc_options={"max_iter": 2})
    path = multirotor_campaign([501], ["Pessimism"], out=out, **kwargs)
    before = path.read_bytes()
    with pytest.raises(ConfigMismatchError, match="variant"):
        multirotor_campaign([501, 502], ["Pessimism"], out=out, variant="acceptance=authors", **kwargs)
    assert path.read_bytes() == before
    # a record of another variant smuggled into a campaign of this variant is refused too
    other = tmp_path / "other"
    p2 = multirotor_campaign([502], ["Pessimism"], out=other, variant="acceptance=authors", **kwargs)
    rec = json.loads(p2.read_text().splitlines()[0])
    assert rec["variant"] == "acceptance=authors"
    with open(path, "a") as fh:
        fh.write(json.dumps(rec) + "\n")
    with pytest.raises(ConfigMismatchError, match="never mix"):
        multirotor_campaign([501, 502], ["Pessimism"], out=out, **kwargs)


# ---------------------------------------------------------------------------- the comparison report
def test_paired_bootstrap_against_an_independent_resampling():
    rng = np.random.default_rng(11)
    a = rng.uniform(50, 200, 60)
    b = a + rng.normal(-8, 20, 60)
    res = paired_bootstrap(b, a, seed=3)
    d = b - a
    assert res["n"] == 60 and math.isclose(res["mean"], d.mean())
    assert math.isclose(res["se"], stats.sem(d))
    boot = np.random.default_rng(99).choice(d, size=(20000, d.size), replace=True).mean(axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    assert abs(res["ci"][0] - lo) < 0.15 * res["se"] + 0.5 and abs(res["ci"][1] - hi) < 0.15 * res["se"] + 0.5
    assert res == paired_bootstrap(b, a, seed=3)  # seeded
    assert paired_bootstrap([1.0, 2.0], [1.0, 2.0])["ci"] == [0.0, 0.0]


def _write_campaign(directory, variant: str, costs: dict, failed: dict | None = None) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    lines = []
    for name, per_seed in costs.items():
        for seed, c in per_seed.items():
            bad = (failed or {}).get((name, seed))
            lines.append(
                json.dumps(
                    {
                        "seed": seed,
                        "strategy": name,
                        "cost": float(c),
                        "reached": bad is None,
                        "failure": bad,
                        "steps": 5,
                        "config": "x",
                        "code": "c",
                        "variant": variant,
                    }
                )
            )
    (directory / "runs.jsonl").write_text("\n".join(lines) + "\n")


def test_compare_report_against_independent_statistics(tmp_path):
    m = load_matlab_costs(MATLAB_CSV)
    rng = np.random.default_rng(5)
    names = ("Pessimism", "Opt2", "Opt4", "Best")
    seeds = list(range(501, 601))
    # "authors": the authors' costs with multiplicative noise; "ours": unrelated low costs
    noisy = {n: {s: m[n][s].cost * rng.uniform(0.9, 1.1) for s in seeds} for n in names}
    low = {n: {s: rng.uniform(30, 90) for s in seeds} for n in names}
    _write_campaign(tmp_path / "root" / "authors", "authors", noisy, {("Opt2", 503): "partial"})
    _write_campaign(tmp_path / "root", "ours", low)
    res = compare_report(["ours", "authors"], root=tmp_path / "root", out=tmp_path / "cmp", seed=1)
    for path in (res["markdown"], res["csv"], res["summary"], *res["figures"].values()):
        assert path.exists()
    assert res["figures"]["authors"].read_bytes()[:4] == b"\x89PNG"
    t = res["results"]["authors"]["all runs"]
    both = [s for s in seeds if m["Pessimism"][s].reached]
    x = np.array([noisy["Pessimism"][s] for s in both])
    y = np.array([m["Pessimism"][s].cost for s in both])
    row = t["strategies"]["Pessimism"]
    assert row["agreement"]["n"] == len(both)
    assert math.isclose(row["agreement"]["rho"], stats.spearmanr(x, y).statistic)
    assert math.isclose(row["agreement"]["median_abs_diff"], np.median(np.abs(x - y)))
    assert math.isclose(row["stats"]["mean"], np.mean(list(noisy["Pessimism"].values())))  # all ours reached
    assert t["strategies"]["Opt2"]["partial"] == 1 and t["strategies"]["Opt2"]["reached"] == 99
    pairs = [s for s in seeds if s != 503]
    d = np.array([noisy["Opt2"][s] - noisy["Pessimism"][s] for s in pairs])
    p = t["paired"]["Opt2"]
    assert p["n"] == 99 and math.isclose(p["mean"], d.mean()) and p["ci"][0] < d.mean() < p["ci"][1]
    # the authors' side: the paired difference on their own costs (seeds where both reached)
    mp = t["matlab_paired"]["Opt2"]
    m_pairs = [s for s in seeds if m["Opt2"][s].reached and m["Pessimism"][s].reached]
    assert mp["n"] == len(m_pairs)
    assert math.isclose(mp["mean"], np.mean([m["Opt2"][s].cost - m["Pessimism"][s].cost for s in m_pairs]))
    # noisy copies of the authors' costs pass the acceptance, unrelated costs have rho ~ 0
    assert res["acceptance"]["passed"]
    assert abs(res["results"]["ours"]["all runs"]["strategies"]["Pessimism"]["agreement"]["rho"]) < 0.35
    md = res["markdown"].read_text()
    assert "## Variant `authors`" in md and "## Variant `ours`" in md and "PASSED" in md
    # with the filter: the seeds kept on both sides
    f = res["results"]["authors"]["authors' filter"]
    assert f["strategies"]["Pessimism"]["agreement"]["n"] <= len(both)
    # a directory holding another variant is refused
    with pytest.raises(ValueError, match="variant"):
        compare_report(["bounds=authors"], root=tmp_path / "root", dirs={"bounds=authors": tmp_path / "root"})
    # restricted to a few seeds: every number is over those seeds only, for every variant
    few = [505, 507, 520, 533, 560]
    sub = compare_report(["ours", "authors"], root=tmp_path / "root", out=tmp_path / "few", seeds=few, figures=False)
    for name, costs in (("ours", low), ("authors", noisy)):
        st_few = sub["results"][name]["all runs"]["strategies"]["Best"]["stats"]
        assert st_few["n"] == len(few) and math.isclose(st_few["mean"], np.mean([costs["Best"][s] for s in few]))


# ---------------------------------------------------------------------------- the Sec. 8.2 checks
def test_optimism_checks_name_their_variant():
    from proofs_checks.optimism import check_optimism, check_optimism_authors_conditions
    from proofs_checks.registry import get

    rng = np.random.default_rng(2)
    pes = rng.uniform(80, 250, 25)
    runs = [
        {"seed": 501 + i, "strategy": "Pessimism", "cost": pes[i], "reached": True, "failure": None} for i in range(25)
    ] + [
        {"seed": 501 + i, "strategy": "Opt2", "cost": pes[i] - 30 + rng.normal(0, 4), "reached": True}
        for i in range(25)
    ]
    ours = check_optimism(runs=runs)
    assert ours.name == "optimism" and ours.success
    assert ours.details["variant"]["name"] == "ours" and "sound" in ours.details["variant"]["planner"]
    assert ours.details["verdict"].startswith("[variant ours]")
    theirs = check_optimism_authors_conditions(runs=runs)
    assert theirs.name == "optimism_authors_conditions"
    assert theirs.details["variant"]["name"] == "authors"
    if theirs.status != "not-available":
        assert theirs.success and "not sound" in theirs.details["variant"]["planner"]
    assert not get("optimism_authors_conditions").gating and not get("optimism").gating


def test_quick_authors_check_runs_every_switch_but_the_solver(monkeypatch, tmp_path):
    """The quick authors' check cannot afford the 600-iteration SQP stand-in: it must run
    the other four switches, interpreted, and say so; the full check keeps ``authors``."""
    import verimpc.experiments as experiments
    from proofs_checks.optimism import check_optimism_authors_conditions

    seen = {}

    def fake_campaign(seeds, strategies, *, out, max_steps, progress, variant, mpc_options):
        seen.update(variant=variant, mpc_options=mpc_options, seeds=list(seeds), max_steps=max_steps)
        raise RuntimeError("stop here")

    monkeypatch.setattr(experiments, "multirotor_campaign", fake_campaign)
    with pytest.raises(RuntimeError, match="stop here"):
        check_optimism_authors_conditions(quick=True, out=tmp_path)
    assert seen["variant"].changed == ("bounds", "acceptance", "discretisation", "failure")
    assert seen["mpc_options"] == {"jit": False} and len(seen["seeds"]) == 3
    seen.clear()
    with pytest.raises(RuntimeError, match="stop here"):
        check_optimism_authors_conditions(quick=False, out=tmp_path)
    assert seen["variant"].name == "authors" and seen["mpc_options"] is None


# ---------------------------------------------------------------------------- the trapezoidal rule
def test_trapezoidal_step_matches_the_closed_form():
    """x' = a x + u + w on a box (a > 0: monotone), constant w bounds: the trapezoidal step
    x1 = (x0 (1 + a dt/2) + dt (u + w)) / (1 - a dt/2) for each corner, in numpy and CasADi."""
    from verimpc.mpc.authors import trapezoidal_gap, trapezoidal_step
    from verimpc.system import MixedMonotoneSystem
    from verimpc.wbounds import ConstantBounds

    a, dt = 1.7, 0.1

    def rate(x, u, w):  # numpy (..., 1) corners or CasADi columns; u is numpy (1,)
        return a * x + w + float(np.asarray(u).reshape(-1)[0])

    system = MixedMonotoneSystem(1, 1, 1, rate, lambda x, u, w, xh, wh: rate(x, u, w))
    bounds = ConstantBounds(np.array([-0.3]), np.array([0.4]))
    lo, hi, u = np.array([0.5]), np.array([1.25]), np.array([2.0])
    lo1, hi1 = trapezoidal_step(system, lo, hi, u, dt, bounds)
    expect = [(x * (1 + a * dt / 2) + dt * (u[0] + w)) / (1 - a * dt / 2) for x, w in ((0.5, -0.3), (1.25, 0.4))]
    assert np.allclose([lo1[0], hi1[0]], expect, rtol=1e-11)
    xs = [ca.SX.sym(k) for k in ("l", "h", "l1", "h1")]
    gap = trapezoidal_gap(system, xs[0], xs[1], xs[2], xs[3], u, dt, ConstantBounds(ca.DM(-0.3), ca.DM(0.4)))
    fn = ca.Function("gap", xs, list(gap))
    assert np.allclose([float(v) for v in fn(0.5, 1.25, *expect)], 0.0, atol=1e-12)
    # the explicit RK4 step of the same system differs from the implicit rule at O(dt^3)
    rk4 = lo[0] * math.exp(a * dt) + (u[0] - 0.3) * (math.exp(a * dt) - 1) / a
    assert 1e-6 < abs(rk4 - expect[0]) < 1e-3


# ---------------------------------------------------------------------------- discretisation=authors
def _small_mpc(options: dict, **kw):
    """A 2-move multirotor MPC with a known constant wind box (no GP), for the MPC-side
    switches."""
    from verimpc.models.multirotor import planar_multirotor as multirotor_system
    from verimpc.models.multirotor_scenario import MULTIROTOR_INPUTS
    from verimpc.mpc import ConstantDisturbance, InputForceCost, ReachMPC

    system = multirotor_system()
    wind = ConstantDisturbance(Box([-0.5, -0.2], [0.3, 0.4]))
    mpc = ReachMPC(
        system,
        wind,
        D=2,
        h=0.2,
        substeps=2,
        input_box=MULTIROTOR_INPUTS,
        target_set=None,
        cost=InputForceCost(0.5),
        beta=3.0,
        options={"jit": False, **options},
        **kw,
    )
    return system, wind, mpc


def test_trapezoidal_newton_step_solves_the_implicit_rule():
    """The NLP's rollout step (Newton from the Euler predictor) lands on the root of the
    trapezoidal residual that scipy's fsolve finds independently (multirotor embedding)."""
    from verimpc.models.multirotor import planar_multirotor as multirotor_system
    from verimpc.mpc.authors import trapezoidal_functions, trapezoidal_step
    from verimpc.wbounds import ConstantBounds

    system = multirotor_system()
    n = system.n
    xx, u, wp = ca.SX.sym("xx", 2 * n), ca.SX.sym("u", 2), ca.SX.sym("w", 4)
    step, gap = trapezoidal_functions(system, xx, u, wp, 0.1, ConstantBounds(wp[:2], wp[2:]), "t")
    lo = np.array([-4.5, 0.3, 3.0, -0.2, 0.1, 0.5])
    hi = lo + np.array([0.2, 0.1, 0.3, 0.2, 0.15, 0.1])
    uu, w = np.array([11.0, -2.0]), np.array([-0.5, -0.2, 0.3, 0.4])
    nxt = np.array(step(np.concatenate([lo, hi]), uu, w)).reshape(-1)
    ref_lo, ref_hi = trapezoidal_step(system, lo, hi, uu, 0.1, ConstantBounds(w[:2], w[2:]))
    assert np.allclose(nxt, np.concatenate([ref_lo, ref_hi]), atol=1e-9)
    assert np.max(np.abs(np.array(gap(np.concatenate([lo, hi]), uu, w, nxt)))) < 1e-9


def test_discretisation_switch_changes_the_prediction_model():
    """integrator="trapezoidal": the NLP's tube is the implicit rule iterated (scipy's
    fsolve per step, independently) and differs from the RK4 tube of the default."""
    from verimpc.mpc.authors import trapezoidal_step
    from verimpc.wbounds import ConstantBounds

    # smooth=0: the planning model's exact (kinked) minima / maxima, as in numpy
    system, wind, trap = _small_mpc({"integrator": "trapezoidal", "smooth": 0.0})
    _s, _w, rk4 = _small_mpc({"smooth": 0.0})
    box0 = Box([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0], [-4.4, 0.1, 3.1, 0.0, 0.05, 0.0])
    inputs = np.array([[12.0, 3.0], [8.0, -4.0]])
    tube_t, tube_r = trap.tube(box0, inputs), rk4.tube(box0, inputs)
    lo, hi = box0.lower.copy(), box0.upper.copy()
    bounds = ConstantBounds(wind.box.lower, wind.box.upper)
    ref = [np.concatenate([lo, hi])]
    for d in range(2):
        for _ in range(2):
            lo, hi = trapezoidal_step(system, lo, hi, inputs[d], 0.1, bounds)
            ref.append(np.concatenate([lo, hi]))
    got = np.hstack([tube_t.lower, tube_t.upper])
    assert np.allclose(got, np.array(ref), atol=1e-8)
    assert np.max(np.abs(got - np.hstack([tube_r.lower, tube_r.upper]))) > 1e-4


def test_mpc_option_combinations_are_checked():
    from verimpc.mpc import MPCOptions

    with pytest.raises(ValueError, match="integrator"):
        MPCOptions(integrator="trapezoidal", formulation="single-shooting")
    with pytest.raises(ValueError, match="integrator"):
        MPCOptions(integrator="euler")
    with pytest.raises(ValueError, match="derivatives"):
        MPCOptions(derivatives="finite-difference")  # needs the quasi-Newton Hessian
    assert MPCOptions(derivatives="finite-difference", hessian="limited-memory").derivatives == "finite-difference"


# ---------------------------------------------------------------------------- solver=authors
def test_finite_difference_derivatives_keep_the_nlp_interpreted(monkeypatch):
    """The differences are coloured by the Jacobian's sparsity, which CasADi cannot read
    through compiled block functions: with a compiler present (``VERIMPC_JIT`` unset or 1)
    the finite-difference NLP must still stay interpreted, and ``jit=True`` is refused."""
    from verimpc.mpc import MPCOptions

    monkeypatch.setenv("VERIMPC_JIT", "1")
    assert MPCOptions().compile is True
    fd = MPCOptions(derivatives="finite-difference", hessian="limited-memory")
    assert fd.compile is False
    assert fd.replace(jit=False).compile is False
    with pytest.raises(ValueError, match="jit"):
        MPCOptions(derivatives="finite-difference", hessian="limited-memory", jit=True)


def test_finite_difference_jacobian_matches_the_exact_one():
    """Forward differences on colour groups give the exact Jacobian to O(sqrt(eps)) with
    far fewer evaluations than one per column."""
    from verimpc.mpc.authors import finite_difference_functions

    _s, _w, mpc = _small_mpc({"integrator": "trapezoidal"})
    form = mpc.formulation
    funcs = form.functions()
    box0 = Box([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0], [-4.4, 0.1, 3.1, 0.0, 0.05, 0.0])
    pvec = mpc.parameters(box0)
    x = form.initial_point(np.array([[12.0, 3.0], [8.0, -4.0]]), pvec, np.zeros(0))
    x = x + 0.01 * np.random.default_rng(3).standard_normal(x.size)
    fd = finite_difference_functions(funcs["nlp"])
    f1, jf1, g1, jg1 = (np.array(ca.densify(v)) for v in fd["jac_fg"](x, pvec))
    f0, jf0, g0, jg0 = (np.array(ca.densify(v)) for v in funcs["jac_fg"](x, pvec))
    assert np.allclose(f1, f0) and np.allclose(g1, g0)
    scale = 1.0 + np.abs(jg0)
    assert np.max(np.abs(jg1 - jg0) / scale) < 1e-5
    assert np.max(np.abs(jf1.reshape(-1) - jf0.reshape(-1)) / (1 + np.abs(jf0.reshape(-1)))) < 1e-5
    assert fd["fd"].evaluations < form.n_x / 3


def test_solver_switch_sets_the_authors_sqp():
    from verimpc.mpc.authors import AUTHORS_SOLVER

    opts = PRESETS["solver=authors"].mpc_options()
    assert opts == AUTHORS_SOLVER
    assert opts["solver"] == "sqp" and opts["derivatives"] == "finite-difference" and opts["max_iter"] == 600
    assert opts["smooth"] == 0.0 and opts["smoothing"] == 0.0 and opts["warm_start"] == "none"
    assert PRESETS["solver=authors"].controller_options()["start"] == "last-move"
    assert PRESETS["ours"].controller_options()["start"] == "shifted"
    assert PRESETS["discretisation=authors"].mpc_options() == {"integrator": "trapezoidal"}
    assert PRESETS["authors"].mpc_options() == {**AUTHORS_SOLVER, "integrator": "trapezoidal"}


def _lastmv_run(max_iter: int, steps: int):
    """An Opt2 run under the authors' solver with the starts of every solve recorded."""
    from verimpc.mpc import ReachMPC
    from verimpc.mpc.authors import AUTHORS_SOLVER

    problem = multirotor_problem(501)
    ctrl = CostAwareController(
        problem,
        mpc_options={**AUTHORS_SOLVER, "max_iter": max_iter, "jit": False},
        acceptance="authors",
        start="last-move",
    )
    calls = []
    solve = ReachMPC.solve

    def spy(self, box0, *args, **kwargs):
        res = solve(self, box0, *args, **kwargs)
        calls.append((kwargs, res))
        return res

    ReachMPC.solve = spy
    try:
        run = run_strategy(problem, "Opt2", controller=ctrl, max_steps=steps)
    finally:
        ReachMPC.solve = solve
    return problem, ctrl, run, calls


def test_authors_solver_starts_from_the_last_applied_move():
    """start="last-move": one attempt from lastmv repeated, (0, 0) with betas (3, 0) first,
    then the move applied and its plan's betas; derivatives by finite differences."""
    problem, ctrl, run, calls = _lastmv_run(max_iter=4, steps=2)
    assert len(calls) == 2
    first, second = calls[0][0], calls[1][0]
    assert np.array_equal(first["warm_start"], np.zeros((problem.D, 2)))
    assert first["beta_start"] == (3.0, 0.0) and first["max_attempts"] == 1
    assert run.accepted[0]  # exit flag 0 (iteration limit) is used
    applied = calls[0][1].inputs[0]
    assert np.allclose(second["warm_start"], np.tile(applied, (problem.D, 1)))
    assert second["beta_start"] == (calls[0][1].beta_lo, calls[0][1].beta_hi)
    assert calls[0][1].solver_status == "Maximum_Iterations_Exceeded" and calls[0][1].attempts == 1
    solver = ctrl.mpc("gp", "final").solver
    assert solver.fd_callback is not None and solver.fd_callback.fd.evaluations > 0


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_authors_solver_first_step_with_600_iterations():
    """The full budget of the authors' SQP on the first step (the fast twin above runs 4):
    at most 600 iterations, one attempt, the plan used exactly when the exit flag is >= 0."""
    _problem, _ctrl, run, calls = _lastmv_run(max_iter=600, steps=1)
    res = calls[0][1]
    assert 0 < res.iterations <= 600 and res.attempts == 1
    assert run.accepted[0] == (exit_flag(res) >= 0)


# ---------------------------------------------------------------- the authors' SQP: QP solver, tolerances, stdout
def _tiny_sqp(qpsol: str, f_kind: str = "smooth", **changes):
    """An SQP of the authors' settings on a 2-variable NLP (one linear constraint)."""
    from verimpc.mpc import MPCOptions
    from verimpc.mpc.authors import AUTHORS_SOLVER
    from verimpc.mpc.solvers import NLPSolver

    x = ca.SX.sym("x", 2)
    if f_kind == "smooth":
        f = (x[0] - 1) ** 2 + 4 * (x[1] + 0.5) ** 2 + x[0] ** 4
    else:  # the authors' move cost max(|F1|, ...): kinked
        f = ca.fmax(ca.fabs(x[0] - 1), 4 * ca.fabs(x[1] + 0.5))
    opts = MPCOptions(**{**AUTHORS_SOLVER, "derivatives": "exact", "qpsol": qpsol, **changes})
    solver = NLPSolver({"nlp": {"x": x, "f": f, "g": x[0] + x[1]}}, 2, 1, opts, f"tiny_{qpsol}")
    out = solver.solve(
        np.array([3.0, 2.0]), np.zeros(0), np.full(2, -10.0), np.full(2, 10.0), np.array([-1.0]), np.array([1.0])
    )
    return solver, out


def test_authors_sqp_uses_daqp_and_fmincons_tolerances(monkeypatch):
    """The stand-in's QP solver is DAQP and fmincon's stopping tolerances reach sqpmethod."""
    from verimpc.mpc import solvers
    from verimpc.mpc.authors import AUTHORS_SOLVER, FMINCON_TOLERANCES

    assert AUTHORS_SOLVER["qpsol"] == "daqp"
    assert FMINCON_TOLERANCES == {"tol_pr": 1e-6, "tol_du": 1e-6, "min_step_size": 1e-6}
    assert AUTHORS_SOLVER["solver_options"] == FMINCON_TOLERANCES
    seen = []
    nlpsol = solvers.ca.nlpsol

    def spy(name, plugin, nlp, opts):
        seen.append((plugin, dict(opts)))
        return nlpsol(name, plugin, nlp, opts)

    monkeypatch.setattr(solvers.ca, "nlpsol", spy)
    _tiny_sqp("daqp")
    plugin, opts = seen[0]
    assert plugin == "sqpmethod" and opts["qpsol"] == "daqp" and opts["max_iter"] == 600
    assert opts["hessian_approximation"] == "limited-memory"
    for key, value in FMINCON_TOLERANCES.items():
        assert opts[key] == value


@pytest.mark.parametrize("f_kind", ["smooth", "kink"])
def test_sqp_iterates_do_not_depend_on_the_qp_solver_when_qps_are_feasible(f_kind):
    """With a positive definite BFGS Hessian a feasible QP has one solution, so DAQP and
    qpOASES give the same SQP iterates (here every QP is feasible: one linear constraint);
    they differ only on infeasible subproblems, where each returns its own point."""
    _s1, a = _tiny_sqp("daqp", f_kind)
    _s2, b = _tiny_sqp("qpoases", f_kind)
    assert a.status == b.status and a.iterations == b.iterations
    assert np.allclose(a.x, b.x, atol=1e-7)
    if f_kind == "smooth":  # the true minimiser: x1 = -1/2, 2 (x0 - 1) + 4 x0^3 = 0
        x0 = float(np.real(next(r for r in np.roots([4.0, 0.0, 2.0, -2.0]) if abs(r.imag) < 1e-12)))
        assert a.status == "Solve_Succeeded" and np.allclose(a.x, [x0, -0.5], atol=1e-5)


def test_qpoases_banner_reaches_stdout_without_quiet_stdout(capfd):
    """The control of the tests below: creating a qpOASES instance prints its banner on
    standard output (printLevel none notwithstanding)."""
    sp = {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(1, 2)}
    ca.conic("banner_probe", "qpoases", sp, {"printLevel": "none"})
    out, _err = capfd.readouterr()
    assert "qpOASES" in out


def test_quiet_stdout_keeps_c_output_off_stdout_and_logs_it(capfd, caplog):
    from verimpc.mpc.authors import quiet_stdout

    print("before the block")
    with caplog.at_level("DEBUG", logger="verimpc.mpc"):
        with quiet_stdout("probe"):
            ca.conic(
                "quiet_probe",
                "qpoases",
                {"h": ca.Sparsity.dense(2, 2), "a": ca.Sparsity.dense(1, 2)},
                {"printLevel": "none"},
            )
    print("after the block")
    out, _err = capfd.readouterr()
    assert out == "before the block\nafter the block\n"
    assert any("probe wrote to stdout" in r.getMessage() and "qpOASES" in r.getMessage() for r in caplog.records)


def test_authors_sqp_with_qpoases_prints_nothing(capfd):
    """An sqpmethod solver with qpOASES, created and solved: nothing on stdout."""
    _solver, out = _tiny_sqp("qpoases")
    assert out.status == "Solve_Succeeded"
    printed, _err = capfd.readouterr()
    assert printed == ""


def test_quiet_stdout_also_catches_writes_to_the_descriptor(capfd, caplog):
    """C code that writes to file descriptor 1 itself (printf, write) is caught as well."""
    import ctypes
    import os

    from verimpc.mpc.authors import quiet_stdout

    with caplog.at_level("DEBUG", logger="verimpc.mpc"):
        with quiet_stdout("raw"):
            os.write(1, b"raw descriptor write\n")
            ctypes.CDLL(None).printf(b"buffered printf\n")
    out, _err = capfd.readouterr()
    assert out == ""
    text = " ".join(r.getMessage() for r in caplog.records)
    assert "raw descriptor write" in text and "buffered printf" in text


# ---------------------------------------------------------------- the elastic stand-in: infeasible QP subproblems
def _two_var_nlp(kind: str):
    """Small NLPs whose first QP subproblem is or is not feasible (bounds [-3, 3]^2)."""
    x = ca.SX.sym("x", 2)
    if kind == "inconsistent":
        # 1 <= |x|^2 <= 1.2 and x0 x1 ~ 0: from (0.05, 0.05) the linearised ring needs
        # d0 + d1 >= 9.95, beyond the bounds: the first QP is infeasible; the NLP is not
        f = (x[0] - 2) ** 2 + x[1] ** 2
        g = ca.vertcat(x[0] ** 2 + x[1] ** 2 - 1.0, x[0] * x[1])
        return x, f, g, np.array([0.05, 0.05]), np.array([0.0, -0.01]), np.array([0.2, 0.01])
    if kind == "infeasible":  # x0 >= 4 with x0 <= 3: no feasible point at all
        f = x[0] ** 2 + x[1] ** 2
        g = ca.vertcat(x[0] - 4.0, x[0] + x[1])
        return x, f, g, np.array([0.5, 0.5]), np.array([0.0, -1.0]), np.array([np.inf, 1.0])
    f = (x[0] - 1) ** 2 + 4 * (x[1] + 0.5) ** 2 + x[0] ** 4  # one linear constraint: every QP feasible
    g = ca.vertcat(x[0] + x[1])
    return x, f, g, np.array([2.0, 2.0]), np.array([-1.0]), np.array([1.0])


def _stand_in(kind: str, elastic: bool):
    from verimpc.mpc import MPCOptions
    from verimpc.mpc.authors import AUTHORS_SOLVER, AUTHORS_SOLVER_PLAIN, ElasticNLPSolver, make_nlp_solver
    from verimpc.mpc.solvers import NLPSolver

    x, f, g, x0, lbg, ubg = _two_var_nlp(kind)
    base = AUTHORS_SOLVER if elastic else AUTHORS_SOLVER_PLAIN
    opts = MPCOptions(**{**base, "derivatives": "exact"})
    n_g = int(g.shape[0])
    solver = make_nlp_solver({"nlp": {"x": x, "f": f, "g": g}}, 2, n_g, opts, f"tiny_{kind}_{elastic}")
    assert isinstance(solver, ElasticNLPSolver if elastic else NLPSolver)
    out = solver.solve(x0, np.zeros(0), np.full(2, -3.0), np.full(2, 3.0), lbg, ubg)
    finite = bool(np.all(np.isfinite(out.x)))
    g_out = np.asarray(ca.Function("g", [x], [g])(out.x), dtype=float).reshape(-1) if finite else None
    viol = np.inf if g_out is None else max(0.0, float(np.max(lbg - g_out)), float(np.max(g_out - ubg)))
    viol = max(viol, float(np.max(np.abs(out.x) - 3.0, initial=0.0)))
    return out, viol


def _first_qp_is_infeasible(kind: str) -> bool:
    """The linearised constraints at x0 within the bounds, checked by an LP (scipy)."""
    from scipy.optimize import linprog

    x, _f, g, x0, lbg, ubg = _two_var_nlp(kind)
    G = ca.Function("G", [x], [g, ca.jacobian(g, x)])
    g0, J = (np.asarray(v, dtype=float) for v in G(x0))
    g0 = g0.reshape(-1)
    rows, rhs = [], []
    for i in range(g0.size):  # lbg <= g0 + J d <= ubg
        if np.isfinite(ubg[i]):
            rows.append(J[i]), rhs.append(ubg[i] - g0[i])
        if np.isfinite(lbg[i]):
            rows.append(-J[i]), rhs.append(g0[i] - lbg[i])
    steps = list(zip(-3.0 - x0, 3.0 - x0, strict=True))
    res = linprog(np.zeros(2), A_ub=np.array(rows), b_ub=np.array(rhs), bounds=steps)
    return res.status == 2  # infeasible


def test_elastic_stand_in_returns_a_plan_where_the_plain_one_diverges():
    """First QP infeasible (an LP says so): the plain stand-in diverges (iterates far outside
    the bounds, no feasible point, as on seed 504), the elastic one converges to the
    constrained minimiser (sqrt(1.2), 0) with zero slacks."""
    assert _first_qp_is_infeasible("inconsistent")
    plain, plain_viol = _stand_in("inconsistent", elastic=False)
    assert plain.status != "Solve_Succeeded" and plain_viol > 1.0
    out, viol = _stand_in("inconsistent", elastic=True)
    assert out.status == "Solve_Succeeded" and viol < 1e-8
    assert np.allclose(out.x, [math.sqrt(1.2), 0.0], atol=1e-6)
    assert out.stats["elastic_slack"] <= 1e-6 and out.x.size == 2 and out.lam_g.size == 2


def test_elastic_stand_in_never_marks_an_infeasible_end_point_feasible():
    """No feasible point exists: the elastic solve ends at the least-violation point with a
    slack of 1 and reports fmincon's exit flag -2, whatever sqpmethod said."""
    from types import SimpleNamespace

    from verimpc.mpc.authors import NO_FEASIBLE_POINT

    out, viol = _stand_in("infeasible", elastic=True)
    assert out.status == NO_FEASIBLE_POINT
    assert math.isclose(out.stats["elastic_slack"], 1.0, rel_tol=1e-5) and viol > 0.99
    assert out.stats["elastic_status"] in ("Solve_Succeeded", "Search_Direction_Becomes_Too_Small")
    res = SimpleNamespace(solver_status=out.status, status="not-converged", inputs=out.x[None, :], feasible=False)
    assert exit_flag(res) == -2
    # even a feasible-looking status with the slack-free point re-judged infeasible is not used
    tiny_step = "Search_Direction_Becomes_Too_Small"
    res = SimpleNamespace(solver_status=tiny_step, status="not-converged", inputs=out.x[None, :], feasible=False)
    assert exit_flag(res) == -1


def test_elastic_stand_in_agrees_with_the_plain_one_when_every_qp_is_feasible():
    assert not _first_qp_is_infeasible("feasible")
    a, _ = _stand_in("feasible", elastic=False)
    b, viol = _stand_in("feasible", elastic=True)
    assert a.status == b.status == "Solve_Succeeded" and viol < 1e-8
    assert np.allclose(a.x, b.x, atol=1e-6)


def test_plain_stand_in_stays_available_as_a_switch():
    from verimpc.mpc import MPCOptions
    from verimpc.mpc.authors import AUTHORS_SOLVER, AUTHORS_SOLVER_PLAIN, ELASTIC_PENALTY

    plain = parse_variant("solver=authors-plain")
    assert plain.name == "solver=authors-plain" and parse_variant(plain.name) == plain
    assert plain.mpc_options() == AUTHORS_SOLVER_PLAIN and "elastic" not in AUTHORS_SOLVER_PLAIN
    assert plain.controller_options()["start"] == "last-move"
    assert AUTHORS_SOLVER == {**AUTHORS_SOLVER_PLAIN, "elastic": ELASTIC_PENALTY}
    mixed = parse_variant("bounds=authors+solver=authors-plain")
    assert mixed.name == "bounds=authors+solver=authors-plain" and mixed.changed == ("bounds", "solver")
    assert parse_variant("authors").name == "authors"
    with pytest.raises(ValueError, match="valid variants"):
        parse_variant("bounds=authors-plain")
    with pytest.raises(ValueError, match="'ours', 'authors' or 'authors-plain'"):
        Variant(solver="plain")
    with pytest.raises(ValueError, match="elastic must be a positive penalty with solver='sqp'"):
        MPCOptions(elastic=1e3)  # Ipopt
    with pytest.raises(ValueError, match="elastic"):
        MPCOptions(solver="sqp", elastic=-1.0)


def test_finite_difference_gradient_reaches_sqpmethod_in_place():
    """sqpmethod copies the gradient output of jac_fg into a dense vector: the finite
    differences must hand it a dense column.  On an NLP whose objective depends on the
    last variable only (a sparse gradient), the SQP with differenced derivatives finds the
    minimiser of 2 (x2 - 1) + 0.4 x2^3 = 0 and leaves x0, x1 at the start (a sparse row
    put the derivative on x0: x0 ran to its bound 5 and x2 stayed at 0.5)."""
    from verimpc.mpc import MPCOptions
    from verimpc.mpc.authors import AUTHORS_SOLVER_PLAIN, finite_difference_functions
    from verimpc.mpc.solvers import NLPSolver

    x = ca.SX.sym("x", 3)
    f = (x[2] - 1) ** 2 + 0.1 * x[2] ** 4
    g = ca.vertcat(x[0] + x[1] + x[2], x[0] - x[1])
    nlp = ca.Function("nlp", [x, ca.SX.sym("p", 0)], [f, g], ["x", "p"], ["f", "g"])
    fd = finite_difference_functions(nlp)
    assert fd["jac_fg"].sparsity_out(1).shape == (3, 1) and fd["jac_fg"].sparsity_out(1).is_dense()
    opts = MPCOptions(**{**AUTHORS_SOLVER_PLAIN, "derivatives": "finite-difference"})
    solver = NLPSolver({"nlp": nlp, "hess_lag_full": None}, 3, 2, opts, "sparse_gradient")
    box, rows = np.full(3, 5.0), np.full(2, 10.0)
    out = solver.solve(np.full(3, 0.5), np.zeros(0), -box, box, -rows, rows)
    root = float(np.real(next(r for r in np.roots([0.4, 0.0, 2.0, -2.0]) if abs(r.imag) < 1e-12)))
    assert out.status == "Solve_Succeeded"
    assert np.allclose(out.x, [0.5, 0.5, root], atol=1e-5)


@pytest.mark.parametrize("elastic", [False, True])
def test_the_sqp_stand_ins_take_the_solver_interface_and_refuse_a_deadline(elastic):
    """Both SQP stand-ins (``NLPSolver`` on sqpmethod, ``ElasticNLPSolver``) take the solver
    interface's ``deadline``/``clock`` (``ReachMPC.attempt`` passes them to any solver) and,
    having no iteration monitor, refuse a deadline; without one they solve as before."""
    import time

    from verimpc.mpc import MPCOptions
    from verimpc.mpc.authors import AUTHORS_SOLVER, AUTHORS_SOLVER_PLAIN, make_nlp_solver

    x, f, g, x0, lbg, ubg = _two_var_nlp("consistent")
    opts = MPCOptions(**{**(AUTHORS_SOLVER if elastic else AUTHORS_SOLVER_PLAIN), "derivatives": "exact"})
    solver = make_nlp_solver({"nlp": {"x": x, "f": f, "g": g}}, 2, 1, opts, f"tiny_deadline_{elastic}")
    args = (x0, np.zeros(0), np.full(2, -3.0), np.full(2, 3.0), lbg, ubg)
    with pytest.raises(ValueError, match="deadline needs the Ipopt iteration monitor"):
        solver.solve(*args, deadline=time.perf_counter() + 10.0, clock=time.perf_counter)
    assert solver.solve(*args, deadline=None, clock=time.perf_counter).status == "Solve_Succeeded"
