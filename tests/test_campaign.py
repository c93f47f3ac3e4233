"""The resumable multirotor Monte Carlo campaign and its report.

Fast settings throughout (max_steps = 2, two seeds); the full campaign is run by
``verimpc montecarlo multirotor`` (see benchmarks/bench_campaign.py for its timing)."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from verimpc.boxes import Box
from verimpc.experiments import (
    ConfigMismatchError,
    authors_filter,
    load_matlab_costs,
    load_runs,
    multirotor_campaign,
    multirotor_report,
    parse_seeds,
    parse_strategies,
    record_content,
    run_task,
)
from verimpc.experiments.campaign import campaign_settings
from verimpc.experiments.report import MATLAB_CSV
from verimpc.models.multirotor_scenario import MULTIROTOR_GOAL, multirotor_problem
from verimpc.mpc.solvers import CONVERGED_STATUSES

SEEDS = [501, 502]
STRATS = ["Pessimism", "Opt2"]
STEPS = 2
MATLAB = MATLAB_CSV  # the authors' costs, shipped as package data


def _contents(path) -> list[str]:
    return sorted(json.dumps(record_content(r), sort_keys=True) for r in load_runs(path))


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The 2-seed x 2-strategy campaign run in this process (the reference numbers)."""
    out = tmp_path_factory.mktemp("reference")
    path = multirotor_campaign(SEEDS, STRATS, out=out, max_steps=STEPS, progress=False)
    return out, path


# ---------------------------------------------------------------------------- parsing
def test_parse_seeds_and_strategies():
    assert parse_seeds("501-503") == [501, 502, 503]
    assert parse_seeds("501,505-507, 501") == [501, 505, 506, 507]
    assert parse_seeds([3, 1, 3]) == [3, 1]
    assert parse_seeds(np.int64(7)) == [7]
    for bad in ("", "0", "5-3", "a-b", "501,x"):
        with pytest.raises(ValueError):
            parse_seeds(bad)
    with pytest.raises(TypeError):
        parse_seeds([1.5])
    assert parse_strategies("all") == ["Pessimism", "Opt5", "Opt4", "Opt3", "Opt2", "Opt1", "Opt05", "Opt01", "Best"]
    assert parse_strategies("Opt2, Pessimism,Opt2") == ["Opt2", "Pessimism"]
    with pytest.raises(ValueError, match="unknown strategy"):
        parse_strategies("Opt7")


# ---------------------------------------------------------------------------- end to end + resume
def test_campaign_end_to_end(reference):
    out, path = reference
    lines = _lines(path)
    recs = [json.loads(x) for x in lines]
    assert len(recs) == len(SEEDS) * len(STRATS)
    assert {(r["seed"], r["strategy"]) for r in recs} == {(s, n) for s in SEEDS for n in STRATS}
    config = json.loads((out / "config.json").read_text())
    assert config["settings"]["max_steps"] == STEPS and set(config["strategies"]) == set(STRATS)
    assert all(r["config"] == config["config_hash"] for r in recs)
    for r in recs:
        assert r["steps"] <= STEPS and len(r["step_costs"]) == r["steps"]
        assert math.isclose(r["cost"], sum(r["step_costs"]), rel_tol=1e-5, abs_tol=1e-4)
        assert np.asarray(r["states"]).shape == (r["steps"] + 1, 6)
        assert np.allclose(r["states"][0], [-4.5, 0, 3, 0, 0, 0])
        # every solve's outcome is recorded: status, exit flag, iterations, violation, feasibility
        assert len(r["solves"]) == len(r["solve_times"]) == len(r["accepted"])
        for s in r["solves"]:
            assert set(s) == {"status", "solver_status", "exit_flag", "iterations", "violation", "feasible", "attempts"}
            assert s["iterations"] >= 1 and s["attempts"] >= 1 and s["exit_flag"] in (-2, -1, 0, 1)
            assert s["feasible"] == (s["violation"] is not None and s["violation"] <= 1e-6)
            assert (s["status"] == "converged") == (s["solver_status"] in CONVERGED_STATUSES and s["feasible"])
            if s["solver_status"] == "Maximum_Iterations_Exceeded":
                assert s["exit_flag"] == 0
        if r["strategy"] == "Opt2":  # every accepted plan's betas satisfy its chance constraint (scipy's Phi)
            for b_lo, b_hi in r["betas"]:
                assert stats.norm.cdf(b_hi) - stats.norm.cdf(-b_lo) >= 0.2 - 1e-5
        else:
            assert all(b == [3.0, 3.0] for b in r["betas"])
    # re-running a finished campaign runs nothing and leaves the file untouched
    before = path.read_bytes()
    multirotor_campaign(SEEDS, STRATS, out=out, max_steps=STEPS, progress=False)
    assert path.read_bytes() == before
    # another configuration into the same directory is refused with a clear error
    with pytest.raises(ConfigMismatchError, match="max_steps"):
        multirotor_campaign(SEEDS, STRATS, out=out, max_steps=STEPS + 1, progress=False)
    assert path.read_bytes() == before


def test_killed_campaign_resumes_to_identical_results(reference, tmp_path):
    ref_out, _ = reference
    out = tmp_path / "killed"
    path = out / "runs.jsonl"
    cmd = [
        sys.executable,
        "-c",
        "import sys; from verimpc.cli import main; sys.exit(main(sys.argv[1:]))",
        "montecarlo",
        "multirotor",
        "--seeds",
        "501-502",
        "--strategies",
        ",".join(STRATS),
        "--max-steps",
        str(STEPS),
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 90
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and path.read_bytes().count(b"\n") >= 1:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the campaign finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    written = path.read_bytes().count(b"\n")
    assert 1 <= written < len(SEEDS) * len(STRATS)
    # a kill in the middle of a write leaves a truncated last line
    partial = json.dumps(json.loads(_lines(path)[0]))[:40]
    with open(path, "a") as fh:
        fh.write(partial)
    assert len(load_runs(out)) == written  # the truncated line is ignored when reading
    multirotor_campaign(SEEDS, STRATS, out=out, max_steps=STEPS, progress=False)
    lines = _lines(path)
    assert path.read_bytes().endswith(b"\n")
    keys = [(json.loads(x)["seed"], json.loads(x)["strategy"]) for x in lines]
    assert len(keys) == len(set(keys)) == len(SEEDS) * len(STRATS), "lost or duplicated tasks"
    assert _contents(out) == _contents(ref_out), "resumed results differ from the uninterrupted campaign"


# ---------------------------------------------------------------------------- backends
def test_loky_and_dask_backends_give_the_same_numbers(reference, tmp_path):
    pytest.importorskip("distributed")
    ref_out, _ = reference
    multirotor_campaign(
        SEEDS, STRATS, out=tmp_path / "loky", max_steps=STEPS, workers=2, backend="loky", progress=False
    )
    multirotor_campaign(
        SEEDS, STRATS, out=tmp_path / "dask", max_steps=STEPS, workers=2, backend="dask", progress=False
    )
    ref = _contents(ref_out)
    assert len(ref) == len(SEEDS) * len(STRATS)
    assert _contents(tmp_path / "loky") == ref
    assert _contents(tmp_path / "dask") == ref


def test_reused_controller_matches_a_fresh_one():
    """A worker's cached controller (template seed 501, used before) gives the same Best
    run on seed 502 as a controller built for seed 502 alone."""
    from verimpc.algorithms.strategies import CostAwareController, run_strategy

    settings = campaign_settings(max_steps=STEPS)
    run_task(501, "Pessimism", settings)  # the cached controller has been used already
    cached = run_task(502, "Best", settings)
    problem = multirotor_problem(502)
    fresh = run_strategy(problem, "Best", controller=CostAwareController(problem), max_steps=STEPS).to_record()
    for key in ("cost", "steps", "reached", "failure", "step_costs", "states", "accepted"):
        assert cached[key] == fresh[key], key


# ---------------------------------------------------------------------------- the wind of seed 501
def test_wind_of_seed_501_matches_the_sheet():
    problem = multirotor_problem(501)
    g1, g2 = problem.true_fields
    sheet_g1 = [-2.340, 0.103, -3.530, -3.868, 2.071, 1.247, -0.349, -1.462]
    sheet_g2 = [1.562, 1.389, -1.038, 1.316, 0.592, 0.593, 0.715, -0.305]
    assert np.allclose(g1.values, sheet_g1, atol=5e-4)
    assert np.allclose(g2.values, sheet_g2, atol=5e-4)
    # the true disturbance is the GP posterior mean through the anchors (closed form here:
    # sf = 5, l = 2, sn = 0.1 at z = -2, 0, ..., 12); g_1(3) ~ -5.05 as the sheet says
    z_a = np.arange(-2.0, 13.0, 2.0)
    K = 5.0 * np.exp(-0.5 * ((z_a[:, None] - z_a[None, :]) / 2.0) ** 2) + 0.01 * np.eye(8)
    for z in (-1.3, 0.0, 3.0, 7.7, 11.0):
        k = 5.0 * np.exp(-0.5 * ((z - z_a) / 2.0) ** 2)
        expect = [k @ np.linalg.solve(K, sheet_g1), k @ np.linalg.solve(K, sheet_g2)]
        got = problem.true_disturbance(np.array([0.0, 0.0, z, 0.0, 0.0, 0.0]))
        assert np.allclose(got, expect, atol=5e-3)
    assert abs(float(g1(3.0)) + 5.05) < 0.01
    # the initial observations are the exact values at z = 0, 1, 2, 3
    (X1, y1), (X2, y2) = problem.initial_observations
    assert np.allclose(X1.ravel(), [0, 1, 2, 3]) and np.allclose(y1, [float(g1(z)) for z in (0, 1, 2, 3)])


# ---------------------------------------------------------------------------- infeasibility
def narrow_vy_goal(seed, **options):
    """The multirotor with the goal's v_y interval shrunk to [-0.3, 0.3]: narrower than the
    Pessimistic tube's v_y width (infeasible), but reachable with the true wind."""
    problem = multirotor_problem(seed, **options)
    lo, hi = MULTIROTOR_GOAL.lower.copy(), MULTIROTOR_GOAL.upper.copy()
    lo[1], hi[1] = -0.3, 0.3
    return dataclasses.replace(problem, goal_set=Box(lo, hi))


def test_infeasible_strategy_is_recorded_and_does_not_stop_the_others(tmp_path):
    path = multirotor_campaign(
        [501], ["Pessimism", "Best"], out=tmp_path, max_steps=STEPS, progress=False, problem_factory=narrow_vy_goal
    )
    recs = {r["strategy"]: r for r in load_runs(path)}
    assert set(recs) == {"Pessimism", "Best"}
    pes, best = recs["Pessimism"], recs["Best"]
    assert pes["failure"] == "infeasible" and not pes["reached"]
    assert pes["steps"] == 0 and pes["cost"] == 0.0 and pes["accepted"] == [False]
    assert best["steps"] >= 1 and best["accepted"][0] and best["failure"] != "infeasible"
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["settings"]["problem"]["factory"].endswith(":narrow_vy_goal")


# ---------------------------------------------------------------------------- the report
def _fake(seed, strategy, cost, reached=True, failure=None):
    return {
        "seed": seed,
        "strategy": strategy,
        "cost": cost,
        "reached": reached,
        "failure": failure,
        "steps": 5,
        "config": "x",
        "code": "c",
    }


def test_report_statistics_against_scipy(tmp_path):
    rng = np.random.default_rng(3)
    seeds = list(range(501, 521))
    pes = rng.uniform(60, 250, len(seeds))
    opt = pes + rng.normal(-10, 30, len(seeds))
    best = np.minimum(pes, opt) - rng.uniform(1, 20, len(seeds))
    best[3] = pes[3] + 5.0  # Best not the smallest: dropped by the filter
    opt4 = pes + 30.0
    records = []
    for i, s in enumerate(seeds):
        records += [
            _fake(s, "Pessimism", pes[i]),
            _fake(s, "Opt2", opt[i]),
            _fake(s, "Best", best[i]),
            _fake(s, "Opt4", opt4[i]),
        ]
    records[4 * 7 + 1] = _fake(seeds[7], "Opt2", 12.0, False, "max-steps")  # failed: excluded
    records[4 * 9 + 3] = _fake(seeds[9], "Opt4", 0.0, False, "infeasible")  # cost 0: dropped by the filter
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    res = multirotor_report(tmp_path, matlab_csv=None)
    assert res["matlab_comparison"] is None and "skipped" in res["note"]
    assert res["cdf"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = {r["strategy"]: r for r in res["rows"]["all runs"]}
    ok = np.array([i != 7 for i in range(len(seeds))])
    assert rows["Opt2"]["reached"] == len(seeds) - 1 and rows["Opt2"]["max_steps"] == 1
    assert math.isclose(rows["Opt2"]["stats"]["mean"], opt[ok].mean())
    assert math.isclose(rows["Opt2"]["stats"]["std"], np.std(opt[ok], ddof=1))
    assert math.isclose(rows["Opt2"]["stats"]["median"], np.median(opt[ok]))
    assert math.isclose(rows["Opt2"]["mean_all"], np.mean(np.where(ok, opt, 12.0)))
    t = stats.ttest_rel(opt[ok], pes[ok])
    pr = rows["Opt2"]["paired"]
    assert pr["n"] == ok.sum() and math.isclose(pr["t"], t.statistic) and math.isclose(pr["p"], t.pvalue)
    assert math.isclose(pr["se"], np.std(opt[ok] - pes[ok], ddof=1) / math.sqrt(ok.sum()))
    kept = res["rows"]["authors' filter"]
    keep_seeds = [s for i, s in enumerate(seeds) if i not in (3, 9)]
    assert json.loads((tmp_path / "summary.json").read_text())["kept_seeds"] == keep_seeds
    f = {r["strategy"]: r for r in kept}
    sel = np.array([i not in (3, 9) for i in range(len(seeds))])
    assert f["Pessimism"]["stats"]["n"] == sel.sum()
    assert math.isclose(f["Pessimism"]["stats"]["mean"], pes[sel].mean())
    table = (tmp_path / "table1.md").read_text()
    assert "18 of 20 seeds kept" in table and "| Opt2 |" in table


def test_matlab_costs_failures_and_filter(tmp_path):
    m = load_matlab_costs(MATLAB)
    assert len(m["Pessimism"]) == 100
    # seed 542: Opt01 infeasible at its first step, so Opt05 and Opt1 (same script) are partial
    assert m["Opt01"][542].failure == "infeasible"
    assert m["Opt1"][542].failure == "partial" and m["Opt05"][542].failure == "partial"
    assert m["Pessimism"][542].reached and m["Opt2"][542].reached
    # seed 512: Opt4 and Best infeasible, Pessimism's 48.88 is a one-step partial cost
    assert m["Pessimism"][512].failure == "partial" and m["Opt4"][512].failure == "infeasible"
    kept, dropped = authors_filter(m)
    assert 512 in dropped and 553 in dropped and 542 in kept
    # the filter, recomputed independently from the raw CSV
    import csv

    with open(MATLAB) as fh:
        rows = list(csv.DictReader(fh))
    expect = [
        int(r["seed"])
        for r in rows
        if min(float(r["Opt4"]), float(r["Pes"]), float(r["Best"])) >= 1e-3
        and float(r["Best"]) <= min(float(r["Opt4"]), float(r["Pes"]))
    ]
    assert kept == expect
    # a campaign file with these very costs compares to MATLAB with zero differences
    recs = [
        _fake(s, name, o.cost, o.reached, None if o.reached else "infeasible")
        for name, runs in m.items()
        for s, o in runs.items()
    ]
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    res = multirotor_report(tmp_path, matlab_csv=MATLAB, figures=False)
    summary = json.loads(res["summary"].read_text())
    for a in summary["matlab"]["agreement"]["all runs"]:
        assert a["median_diff"] == 0.0 and a["within_10pct"] == 1.0
    ours = {r["strategy"]: r for r in summary["ours"]["authors' filter"]}
    theirs = {r["strategy"]: r for r in summary["matlab"]["rows"]["authors' filter"]}
    assert ours["Opt2"]["stats"] == theirs["Opt2"]["stats"]
    assert "matlab_comparison.md" in str(res["matlab_comparison"])


# ---------------------------------------------------------------------------- the Sec. 8.2 check
def test_check_optimism_on_given_runs():
    from proofs_checks.optimism import check_optimism

    rng = np.random.default_rng(7)
    pes = rng.uniform(80, 250, 30)
    cheaper = [_fake(501 + i, "Pessimism", pes[i]) for i in range(30)] + [
        _fake(501 + i, "Opt2", pes[i] - 20 + rng.normal(0, 5)) for i in range(30)
    ]
    res = check_optimism(runs=cheaper)
    d = np.array([r["cost"] for r in cheaper[30:]]) - pes
    t = stats.ttest_rel(d + pes, pes)
    assert res.success and res.n == 30 and math.isclose(res.statistic, d.mean())
    assert math.isclose(res.details["paired_vs_pessimism"]["Opt2"]["t"], t.statistic)
    half = stats.t.ppf(0.995, 29) * np.std(d, ddof=1) / math.sqrt(30)
    assert np.allclose(res.ci, (d.mean() - half, d.mean() + half))
    # no real difference (noise only): the 99 % interval covers 0 and the check does not pass
    same = cheaper[:30] + [_fake(501 + i, "Opt2", pes[i] + rng.normal(0, 5)) for i in range(30)]
    res = check_optimism(runs=same)
    assert not res.success and res.ci[0] < 0 < res.ci[1]
    # failed runs are excluded from the pairs
    failed = cheaper[:30] + [_fake(501 + i, "Opt2", 1.0, False, "max-steps") for i in range(30)]
    res = check_optimism(runs=failed)
    assert not res.success and res.n == 0 and "fewer than 2" in res.details["reason"]


def test_a_campaign_in_the_deterministic_real_time_mode(reference, tmp_path):
    """``step_iterations`` (every run with an Ipopt iteration budget per period): part of the
    settings only when given (the default settings, and so the config hash, are unchanged),
    refused into a directory of another budget, every solve within the budget, the same
    records when run again, and a clear error for a bad budget or a solver without the
    Ipopt monitor."""
    out, _path = reference
    assert "step_iterations" not in campaign_settings(max_steps=STEPS)
    settings = campaign_settings(max_steps=STEPS, step_iterations=5)
    assert settings["step_iterations"] == 5
    with pytest.raises(ConfigMismatchError, match="step_iterations"):
        multirotor_campaign(SEEDS, STRATS, out=out, max_steps=STEPS, progress=False, step_iterations=5)
    first = run_task(501, "Pessimism", settings)
    assert "error" not in first, first.get("error")
    assert first["solves"] and all(s["iterations"] <= 5 for s in first["solves"])
    assert any(s["solver_status"] == "Deadline_Reached" for s in first["solves"])
    again = run_task(501, "Pessimism", settings)
    assert record_content(first) == record_content(again)
    for bad in (0, -1, 2.5):
        with pytest.raises(ValueError, match="step_iterations"):
            campaign_settings(max_steps=STEPS, step_iterations=bad)
    with pytest.raises(ValueError, match="monitor"):
        campaign_settings(max_steps=STEPS, step_iterations=5, variant="solver=authors")
