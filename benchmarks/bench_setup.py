"""Benchmark of the Python around the Ipopt call in a Monte Carlo solve (issue 13): the
per-call path and the fast path side by side in one process (not a test; timings depend
on the machine's load).

For each seed and strategy (Algorithms 2-3 on the multirotor, :func:`verimpc.algorithms.
run_strategy` with one :class:`~verimpc.algorithms.CostAwareController`), the closed loop
is run twice, once per mode, alternating which goes first from seed to seed (so a change
of load hits both):

* ``old``: :data:`verimpc.mpc.formulation.FAST_SETUP` off (every numeric CasADi call
  through ``Function.__call__`` and ``DM.full()``, nothing reused between calls);
* ``new``: the defaults.

It prints per strategy and mode the median and p95 solve time per step
(``StrategyRun.solve_times``, i.e. ``MPCResult.wall_time``), the median ``setup`` ms per
solve (``MPCResult.timings["setup"]``: starting points, parameters, judging the returned
point, the tube) and the median ``solver`` ms, and exits with status 1 when the two modes
differ in anything but time: the runs' costs, statuses and step counts, and per solve the
iterations, solver status, cost, betas and the inputs (bitwise).

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 PYTHONPATH=$PWD python benchmarks/bench_setup.py \\
        --seeds 501-510 --strategies Pessimism,Opt2

The runs are closed loops, not one repeated call, so it reports medians over every solve
instead of :func:`_timing.best_of`.  Measured 2026-12-25 on this 2-core machine, shared
with another session (ms; median and p95 solve per step, median ``setup`` and ``solver``
per solve; identical records in every pair):

    seeds    load  strategy   mode  solves  median    p95  setup  solver
    501-520  2.0   Pessimism  old      142    21.0   83.7   2.62    18.1
    501-520  2.0   Pessimism  new      142    19.6   66.5   1.56    17.8
    501-520  2.0   Opt2       old      146    18.8  102.2   2.37    16.0
    501-520  2.0   Opt2       new      146    17.6   93.7   1.44    16.1
    501-510  1.4   Pessimism  old       71    23.0  126.6   2.81    20.2
    501-510  1.4   Pessimism  new       71    20.4  109.4   1.66    18.7
    501-510  1.4   Opt2       old       70    29.1  105.9   3.51    26.6
    501-510  1.4   Opt2       new       70    26.9   96.7   2.03    25.3

The set-up fell by about 1 ms per solve and the median solve by 1.2-2.6 ms (``old`` keeps
``MPCSpec``'s cached ``implicit`` and input scaling, about 0.1 ms of the main branch's
set-up); what is left of ``setup`` is mostly the GP surrogate's refit to the step's new
data (about 0.5 ms), the rest of a solve is Ipopt with its NLP function evaluations.  The
campaign itself (``verimpc montecarlo multirotor --seeds 501-530 --strategies
Pessimism,Opt2``, the main branch and this one at the same time, one worker each, load 2)
gave medians of 24.3 / 24.4 ms (Pessimism) and 30.3 / 27.6 ms (Opt2) and the same 60
records: there the other processes' load moves the medians by more than the gain.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

import verimpc.mpc.formulation as formulation
from verimpc.algorithms.strategies import CostAwareController, run_strategy
from verimpc.experiments import parse_seeds, parse_strategies
from verimpc.models.multirotor_scenario import multirotor_problem

MODES = ("old", "new")


def set_mode(mode: str) -> None:
    """Switch every fast path of the solve's set-up on (``"new"``) or off (``"old"``)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    formulation.FAST_SETUP = mode == "new"


def fingerprint(run) -> tuple:
    """Everything of a closed-loop run but its timings."""
    per_solve = tuple(
        (
            r.iterations,
            r.solver_status,
            str(r.status),
            float(r.cost),
            float(r.beta_lo),
            float(r.beta_hi),
            float(r.constraint_violation),
            np.asarray(r.inputs, dtype=float).tobytes(),
        )
        for r in run.results
    )
    return (str(run.status), float(run.cost), len(run.results), per_solve)


def bench(seeds: list[int], strategies: list[str]) -> tuple[dict, list]:
    """``({(strategy, mode): {"solve": [...], "setup": [...], "solver": [...]}}, mismatches)``."""
    ctrl = CostAwareController(multirotor_problem(seed=seeds[0]))
    for mode in MODES:  # builds (and compiles) the NLPs; not timed
        set_mode(mode)
        run_strategy(multirotor_problem(seed=seeds[0]), strategies[0], controller=ctrl)
    times: dict = {}
    mismatches = []
    try:
        for strat in strategies:
            for j, seed in enumerate(seeds):
                prints = {}
                for mode in MODES if j % 2 == 0 else MODES[::-1]:
                    set_mode(mode)
                    run = run_strategy(multirotor_problem(seed=seed), strat, controller=ctrl)
                    prints[mode] = fingerprint(run)
                    slot = times.setdefault((strat, mode), {"solve": [], "setup": [], "solver": []})
                    slot["solve"] += [float(t) for t in run.solve_times]
                    slot["setup"] += [float(r.timings.get("setup", np.nan)) for r in run.results]
                    slot["solver"] += [float(r.timings.get("solver", np.nan)) for r in run.results]
                if prints["old"] != prints["new"]:
                    mismatches.append((strat, seed))
    finally:
        set_mode("new")
    return times, mismatches


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="501-510")
    parser.add_argument("--strategies", default="Pessimism,Opt2")
    args = parser.parse_args(argv)
    seeds, strategies = list(parse_seeds(args.seeds)), list(parse_strategies(args.strategies))
    t0 = time.perf_counter()
    times, mismatches = bench(seeds, strategies)
    print(f"seeds {args.seeds}, {time.perf_counter() - t0:.1f} s")
    print(f"{'strategy':10s} {'mode':4s} {'solves':>6s} {'median':>7s} {'p95':>7s} {'setup':>6s} {'solver':>7s}  (ms)")
    for (strat, mode), slot in times.items():
        solve = 1e3 * np.asarray(slot["solve"])
        print(
            f"{strat:10s} {mode:4s} {solve.size:6d} {statistics.median(solve):7.1f} "
            f"{np.percentile(solve, 95):7.1f} {1e3 * statistics.median(slot['setup']):6.2f} "
            f"{1e3 * statistics.median(slot['solver']):7.1f}"
        )
    if mismatches:
        print(f"FAIL: the modes differ in {len(mismatches)} runs: {mismatches[:10]}")
        return 1
    print(f"identical records in all {len(seeds) * len(strategies)} run pairs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
