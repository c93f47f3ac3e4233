"""Benchmark of the reachable-set MPC: the single-shooting and the multiple-shooting
formulation side by side in one run (not a test; timings depend on the machine's load).

Per case study of Algorithm 1 (boat, icy vehicle, wind multirotor) and per formulation:

* the NLP build time of the controller (goal, explore and nominal NLPs; the first build
  of the multiple-shooting NLPs also compiles their small functions, cached on disk
  afterwards: the status column says ``compiled``/``cached``/``interpreted``);
* the start of the run (``start s``: the sound GP bound tables, the certificate of the
  initial all-``pi_safe`` plan, and the validated integrator of the plan system, built
  before the first control period);
* the median and p95 wall time of a control step that solves (goal and explore solves
  and the certificates of their plans, i.e. ``Algorithm1Controller.make_step``), and the
  real-time factor ``median / h``;
* where a step's time goes: NLP function evaluations (objective, constraints and their
  derivatives, inside the solver), the iteration monitor (a Python callback judging each
  iterate's plan), the rest of the solver (linear algebra, iteration logic), starting
  points and result assembly, certificates (:func:`verimpc.mpc.verify_plan`, ``pi_safe``
  tails) and everything else (Python bookkeeping);
* the outcome: steps, modes, reached goal, violations;
* ``its``: median Ipopt iterations per solve, ``its/st``: median iterations per solving step.

Formulations: ``old`` (single shooting, :meth:`MPCOptions.legacy`), ``ms0`` (multiple
shooting with the monitor's first rules: patience counted over feasible iterates only,
no in-solve certificate), ``pre`` (the defaults before lazy judging, ``judge_every=1``;
in the campaign also without the in-solve certificate) and ``new`` (the defaults).

Then the multirotor Monte Carlo (Algorithms 2-3) with both formulations: the campaign
wall time over ``--campaign-seeds`` x ``--campaign-strategies`` on ``--workers``
processes, the median solve time per step of each strategy, and the mean cost.

Measured 2026-12-25 08:35 (load 6-7 on 2 cores; 12 steps; median / p95 step in s, build s,
its/step): boat old 2.79/5.47 (11.0 interpreted, 252) pre 0.62/0.62 (1.1, 110) new 0.65/0.65
(1.0, 110); icy old 2.83/3.20 (29.6, 231) pre 2.15/2.33 (4.1, 145) new 2.30/2.38 (7.2, 145); wind
old 1.78/2.37 (5.5, 179; no goal in 12 steps) pre 2.70/4.27 (1.2, 245) new 1.92/2.61 (2.2, 245);
same steps and modes for pre and new.  Lazy judging changes no iteration count there (their
solves mostly end unconverged, so every iterate is still judged); the monitor's ms per step fell
in 5 of 6 pairs over two runs (wind 491 -> 237, boat 122 -> 120 and 340 -> 238).  Monte Carlo
mean solve (functions / monitor / rest of Ipopt / start points, ms): Pessimism pre 32.7 / 33.7 /
84.0 / 6.1, new 16.1 / 6.8 / 34.0 / 7.3; Opt2 pre 15.4 / 16.5 / 41.5 / 3.7, new 13.0 / 8.5 / 35.7 /
7.9; certificates about 25 ms per step.

Targets (new formulation): boat median step <= 50 ms and p95 <= 200 ms; wind multirotor
<= 50 ms; icy vehicle <= 25 ms; multirotor median solve <= 20 ms; build <= 2 s.

``--iterations 10,20`` adds rows of the deterministic real-time mode
(``run_algorithm1(step_iterations=...)``, label ``new@<K>it``): the same run on any machine,
only its times depend on the machine.

``--budgets target,0.2`` adds rows of the real-time mode (``run_algorithm1(step_budget=...)``,
the ``new`` options; ``target`` = the problem's step-time target as the budget): label
``new@<ms>``.  Measured 2026-12-25 11:38 (load 1.2-1.4; 20 steps; median / p95 step in s,
outcome): boat none 0.78 / 0.78 (goal after 5), 50 ms 0.098 / 0.125 (no goal), 200 ms 0.23 / 0.25
(no goal), 500 ms 0.36 / 0.52 (goal after 6); icy none 1.97 / 2.49 (goal after 6), 25 ms 0.056 /
0.083 (no goal), 200 ms 0.22 / 0.23 (no goal), 500 ms 0.45 / 0.50 (goal after 16); wind none 1.21 /
1.82 (goal after 15), 50 ms 0.065 / 0.072 (no goal), 200 ms 0.22 / 0.23 (no goal), 500 ms 0.38 /
0.43 (goal after 16); no violation, every applied plan certified.  A budgeted run depends on
timing: over five runs per budget the goal was reached at 200 ms in 0 / 3 / 1 runs (boat / icy /
wind) and at 500 ms in 4 / 5 / 5 (docs/concepts/mpc.md).

Run: ``nice -n 5 python benchmarks/bench_mpc.py [--steps 12] [--problems boat,icy_vehicle,wind_multirotor]
[--formulations old,pre,new] [--budgets target,0.2] [--campaign-seeds 501-503] [--campaign-strategies Pessimism,Opt2]
[--workers 2]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from verimpc.algorithms import Algorithm1Controller, run_algorithm1
from verimpc.mpc import MPCOptions

FORMULATIONS = {
    # the closed loops' settings before multiple shooting (single shooting, L-BFGS, monitor)
    "old": MPCOptions.legacy(),
    # multiple shooting with the monitor rules it first had (patience counted over feasible
    # iterates only also in the goal MPC, no in-solve certificate): the "before" of the
    # early stops
    "ms0": MPCOptions(accept_every=0),
    # the defaults before lazy judging and the Monte Carlo's in-solve certificate (main at
    # 9b6445c): every iterate judged at once; the campaign asked no question inside a solve
    "pre": MPCOptions(judge_every=1),
    "new": MPCOptions(),
}
#: campaign options where they differ from FORMULATIONS (the Monte Carlo passes its
#: certificate into the solves only since lazy judging; before, accept_every had no effect there)
CAMPAIGN_OVERRIDES = {"pre": {"accept_every": 0}}
#: iteration budgets of the goal MPC and its nominal seed with the old settings, and the
#: goal MPC's stagnation rule of the options (the old rule) for old and ms0
OLD_GOAL = {"goal_max_iter": 100, "nominal_max_iter": 100, "goal_stagnation": None}
CONTROLLER = {"old": OLD_GOAL, "ms0": {"goal_stagnation": None}}


def _problem(name: str):
    import verimpc.models as models
    from proofs_checks.assumption1 import boat_station_problem

    # the boat with the station-keeping pi_safe and its invariance certificate (computed
    # once, outside the timings): it runs without assume_safe
    return {
        "boat": boat_station_problem,
        "icy_vehicle": models.icy_vehicle_problem,
        "wind_multirotor": models.wind_multirotor_problem,
    }[name]()


def _instrument(ctrl: Algorithm1Controller) -> list:
    """Record every MPC solve's timings (bench-only wrapper of the instances' ``solve``)."""
    log: list = []
    for mpc in (ctrl.goal, ctrl.explore, ctrl.nominal):
        if mpc is None:
            continue
        original = mpc.solve

        def solve(*args, _original=original, **kwargs):
            res = _original(*args, **kwargs)
            # copies: the closed loop may add other solves' times to a result afterwards
            log.append((res.wall_time, dict(res.timings), res.iterations))
            return res

        mpc.solve = solve
    return log


def _stat(values, q):
    a = np.asarray(values, dtype=float)
    return float(np.percentile(a, q)) if a.size else float("nan")


#: the step-time targets of issue 13 (s): the default ``--budgets`` of the real-time mode
TARGET_BUDGETS = {"boat": 0.05, "icy_vehicle": 0.025, "wind_multirotor": 0.05}


def _budgets(spec: str, name: str) -> list:
    """``--budgets``: '' (none), or comma-separated seconds and ``target`` (the problem's
    step-time target)."""
    out = []
    for item in (s.strip() for s in spec.split(",")):
        if item:
            out.append(TARGET_BUDGETS[name] if item == "target" else float(item))
    return out


def bench_problem(
    name: str, label: str, steps: int, budget: float | None = None, iterations: int | None = None
) -> dict:
    problem = _problem(name)
    options = FORMULATIONS[label]
    kwargs = CONTROLLER.get(label, {})
    t0 = time.perf_counter()
    ctrl = Algorithm1Controller(problem, mpc_options=options, **kwargs)
    build = time.perf_counter() - t0
    reports = [getattr(m.formulation, "compile_report", None) for m in (ctrl.goal, ctrl.explore, ctrl.nominal) if m]
    status = ",".join(sorted({r.status for r in reports if r is not None})) or "interpreted"
    solves = _instrument(ctrl)
    per_step = []
    original_make_step = ctrl.make_step

    def make_step(x, _orig=original_make_step):
        before = len(solves)
        rec = _orig(x)
        rec.bench_solves = solves[before:]
        return rec

    ctrl.make_step = make_step
    started: list = []
    original_start = ctrl.start

    def start(*args, _orig=original_start, **kwargs):
        t_start = time.perf_counter()
        _orig(*args, **kwargs)
        started.append(time.perf_counter() - t_start)

    ctrl.start = start
    res = run_algorithm1(
        problem,
        max_steps=steps,
        controller=ctrl,
        assume_safe=name != "boat",
        step_budget=budget,
        step_iterations=iterations,
    )
    split = {
        "functions": 0.0,
        "monitor": 0.0,
        "solver other": 0.0,
        "start points": 0.0,
        "certificates": 0.0,
        "other": 0.0,
    }
    for rec in res.records:
        if not (rec.goal_status or rec.explore_status):
            continue
        per_step.append(rec.step_time)
        fun = sum(v for _t, tm, _i in rec.bench_solves for k, v in tm.items() if k.startswith("t_wall_nlp"))
        solver = sum(tm.get("solver", 0.0) for _t, tm, _i in rec.bench_solves)
        # the monitor's callback time without its in-solve certificates (in verify_time)
        asked = sum(tm.get("t_accept", 0.0) for _t, tm, _i in rec.bench_solves)
        monitor = sum(tm.get("t_wall_callback_fun", 0.0) for _t, tm, _i in rec.bench_solves) - asked
        # everything outside the solver but the certificate questions between the attempts
        setup = sum(tm.get("setup", t - tm.get("solver", 0.0)) for t, tm, _i in rec.bench_solves)
        split["functions"] += fun
        split["monitor"] += monitor
        split["solver other"] += max(solver - fun - monitor - asked, 0.0)
        split["start points"] += setup
        # every certificate of the step (in-solve questions, questions between attempts, the plan's)
        split["certificates"] += rec.verify_time
        split["other"] += max(rec.step_time - (solver - asked) - setup - rec.verify_time, 0.0)
    total = sum(split.values()) or 1.0
    iters = [i for rec in res.records for _t, _tm, i in getattr(rec, "bench_solves", [])]
    solving = [rec for rec in res.records if rec.goal_status or rec.explore_status]
    step_iters = [sum(i for _t, _tm, i in rec.bench_solves) for rec in solving]
    return {
        "problem": name,
        "formulation": (
            f"{label}@{iterations}it"
            if iterations is not None
            else label
            if budget is None
            else f"{label}@{1e3 * budget:g}ms"
        ),
        "build": build,
        "start": sum(started),
        "status": status,
        "median": _stat(per_step, 50),
        "p95": _stat(per_step, 95),
        "h": problem.h,
        "solving_steps": len(per_step),
        "split": {k: v / total for k, v in split.items()},
        "split_ms": {k: 1e3 * v / max(len(per_step), 1) for k, v in split.items()},
        "iterations": float(np.median(iters)) if iters else float("nan"),
        "step_iterations": float(np.median(step_iters)) if step_iters else float("nan"),
        "summary": res.summary(),
        "modes": "".join(m[0] for m in res.modes),
    }


def bench_mc_split(label: str, seeds: str, strategies: str) -> dict:
    """Where a Monte Carlo solve's time goes (in this process, one worker): per strategy
    the median solve, the mean solve's function evaluations / monitor (without in-solve
    certificates) / rest of Ipopt (linear algebra, iteration logic) / starting points and
    result assembly, and the certificates per step (in-solve questions included), in ms."""
    import verimpc.algorithms.strategies as strategies_module
    from verimpc.experiments import parse_seeds, parse_strategies
    from verimpc.experiments.campaign import campaign_settings, run_task
    from verimpc.mpc import ReachMPC

    options = {**FORMULATIONS[label].to_dict(), **CAMPAIGN_OVERRIDES.get(label, {})}
    settings = campaign_settings(mpc_options=options)
    log: list = []
    cert: list = []
    real_solve, real_certify = ReachMPC.solve, strategies_module._certify

    def solve(self, *args, **kwargs):
        res = real_solve(self, *args, **kwargs)
        log.append((res.wall_time, dict(res.timings), res.iterations))
        return res

    def certify(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return real_certify(*args, **kwargs)
        finally:
            cert.append(time.perf_counter() - t0)

    out = {}
    ReachMPC.solve, strategies_module._certify = solve, certify
    try:
        run_task(600, "Pessimism", settings)  # builds the NLPs (not timed)
        for strat in parse_strategies(strategies):
            log.clear()
            cert.clear()
            steps = 0
            for seed in parse_seeds(seeds):
                rec = run_task(seed, strat, settings)
                steps += len(rec.get("solve_times", []))
            n = max(len(log), 1)
            fun = sum(v for _t, tm, _i in log for k, v in tm.items() if k.startswith("t_wall_nlp")) / n
            mon = sum(tm.get("t_wall_callback_fun", 0.0) - tm.get("t_accept", 0.0) for _t, tm, _i in log) / n
            sol = sum(tm.get("solver", 0.0) for _t, tm, _i in log) / n
            setup = sum(tm.get("setup", 0.0) for _t, tm, _i in log) / n
            acc = sum(tm.get("t_accept", 0.0) for _t, tm, _i in log) / n
            out[strat] = {
                "median": statistics.median([t for t, _tm, _i in log]) if log else float("nan"),
                "iterations": float(np.median([i for _t, _tm, i in log])) if log else float("nan"),
                "functions": fun,
                "monitor": mon,
                "solver other": max(sol - fun - mon - acc, 0.0),
                "start points": setup,
                "certificates/step": sum(cert) / max(steps, 1),
                "solves": len(log),
            }
    finally:
        ReachMPC.solve, strategies_module._certify = real_solve, real_certify
    return out


def bench_campaign(label: str, seeds: str, strategies: str, workers: int) -> dict:
    from verimpc.experiments import load_runs, multirotor_campaign

    options = {**FORMULATIONS[label].to_dict(), **CAMPAIGN_OVERRIDES.get(label, {})}
    with tempfile.TemporaryDirectory(prefix=f"bench_mpc_{label}_") as tmp:
        t0 = time.perf_counter()
        multirotor_campaign(seeds, strategies, workers=workers, out=Path(tmp), progress=False, mpc_options=options)
        wall = time.perf_counter() - t0
        runs = load_runs(Path(tmp))
    per = {}
    for r in runs:
        d = per.setdefault(r["strategy"], {"times": [], "costs": [], "reached": 0, "runs": 0})
        d["times"] += r["solve_times"]
        d["costs"].append(r["cost"])
        d["reached"] += bool(r["reached"])
        d["runs"] += 1
    return {"formulation": label, "wall": wall, "runs": len(runs), "per": per}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--problems", default="boat,icy_vehicle,wind_multirotor")
    ap.add_argument("--formulations", default="old,pre,new")
    ap.add_argument("--campaign-seeds", default="501-503", help="'' to skip the campaign")
    ap.add_argument("--campaign-strategies", default="Pessimism,Opt2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--budgets",
        default="",
        help="real-time mode rows of the 'new' formulation: step budgets in s and/or 'target' (e.g. 'target,0.2')",
    )
    ap.add_argument(
        "--iterations",
        default="",
        help="deterministic real-time rows of the 'new' formulation: Ipopt iterations per period (e.g. '10,20,40')",
    )
    args = ap.parse_args(argv)
    labels = [s.strip() for s in args.formulations.split(",") if s.strip()]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    head = (
        f"{'problem':16s} {'form':4s} {'build s':>8s} {'build':>11s} {'start s':>8s} {'step med':>9s} "
        f"{'step p95':>9s} {'RTF':>6s} {'its':>4s} {'its/st':>6s}  "
        "time split (functions / monitor / solver other / start points / certificates / other)"
    )
    print(head)
    rows = []
    for name in [p.strip() for p in args.problems.split(",") if p.strip()]:
        runs = [(label, None, None) for label in labels] + [("new", b, None) for b in _budgets(args.budgets, name)]
        runs += [("new", None, int(k)) for k in args.iterations.split(",") if k.strip()]
        for label, budget, iterations in runs:
            r = bench_problem(name, label, args.steps, budget, iterations)
            rows.append(r)
            sp = r["split"]
            print(
                f"{name:16s} {r['formulation']:4s} {r['build']:8.2f} {r['status']:>11s} {r['start']:8.2f} "
                f"{r['median']:9.3f} "
                f"{r['p95']:9.3f} {r['median'] / r['h']:6.2f} {r['iterations']:4.0f} {r['step_iterations']:6.0f}  "
                + " / ".join(f"{100 * sp[k]:.0f}%" for k in sp)
                + "  (ms per step: "
                + " / ".join(f"{r['split_ms'][k]:.0f}" for k in sp)
                + ")",
                flush=True,
            )
            print(f"{'':21s}{r['summary']}; modes {r['modes']}", flush=True)
    if args.campaign_seeds:
        print(f"multirotor campaign: seeds {args.campaign_seeds} x {args.campaign_strategies}, {args.workers} workers")
        for label in labels:
            c = bench_campaign(label, args.campaign_seeds, args.campaign_strategies, args.workers)
            parts = []
            for strat, d in c["per"].items():
                parts.append(
                    f"{strat} median solve {statistics.median(d['times']) * 1e3:.1f} ms, mean cost "
                    f"{statistics.mean(d['costs']):.2f}, reached {d['reached']}/{d['runs']}"
                )
            full = 900 * c["wall"] / max(c["runs"], 1) / 60
            print(
                f"  {label:4s} wall {c['wall']:7.1f} s for {c['runs']} runs (900 runs: {full:.1f} min); "
                + "; ".join(parts),
                flush=True,
            )
        print("multirotor solves in one process (ms: median solve, its; mean solve = functions / monitor / ")
        print("  solver other / start points; certificates per step incl. in-solve questions)")
        for label in labels:
            for strat, d in bench_mc_split(label, args.campaign_seeds, args.campaign_strategies).items():
                print(
                    f"  {label:4s} {strat:10s} median {1e3 * d['median']:6.1f} its {d['iterations']:4.0f}; mean "
                    f"{1e3 * d['functions']:5.1f} / {1e3 * d['monitor']:5.1f} / {1e3 * d['solver other']:5.1f} / "
                    f"{1e3 * d['start points']:5.1f}; certificates {1e3 * d['certificates/step']:5.1f} per step "
                    f"({d['solves']} solves)",
                    flush=True,
                )
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
