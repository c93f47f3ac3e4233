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

Measured (see the figures below; ms, medians over every solve of 10 seeds):

(filled in by the measurements of this change)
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
