"""Benchmark of the Theorem 2 planner: instances of (31) solved per second.

For each strategy, random instances (:func:`verimpc.scalar.random_problem`) are solved

* one at a time with :func:`verimpc.scalar.plan` (one LP of 32 blocks, re-solved per
  branch-and-bound pass), and
* batched with :func:`verimpc.scalar.plan_many` (16 instance slots share one LP of 512
  blocks; a slot is refilled as soon as its instance is done).

Both re-solve LPs compiled once (cvxpy DPP, ``solver=cp.CLARABEL``): the script checks that
no LP is compiled during the timed runs (``_block_lp`` cache misses) and that every plan
closed its certified gap.  Target: >= 200 instances/s per strategy.  Run:
``python benchmarks/bench_scalar.py [--n 400] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from verimpc import scalar
from verimpc.scalar import STRATEGIES, plan, plan_many, random_problem


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400, help="instances per measurement (default 400)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    problems = [random_problem(rng).problem for _ in range(args.n)]

    t0 = time.perf_counter()
    for s in STRATEGIES:  # compile the two LP sizes once (not timed below)
        plan(problems[0], s)
        plan_many(problems[:16], s, batch=16)
    compile_time = time.perf_counter() - t0
    misses = scalar._block_lp.cache_info().misses

    print(
        f"scalar Theorem 2 planner, {args.n} random instances per row; LP compile + first solves: {compile_time:.2f} s"
    )
    print(
        f"{'strategy':12s} {'mode':26s} {'instances/s':>12s} {'ms/instance':>12s} "
        f"{'LP solves/inst':>15s} {'max gap':>9s}"
    )
    figures = {}
    for s in STRATEGIES:
        for mode, run in (
            ("plan (one at a time)", lambda: [plan(p, s) for p in problems]),
            ("plan_many (batch=16)", lambda: plan_many(problems, s, batch=16)),
        ):
            t0 = time.perf_counter()
            plans = run()
            dt = time.perf_counter() - t0
            if any(p.status != "optimal" for p in plans):
                raise SystemExit(f"{s}/{mode}: some plan did not close its gap")
            rate = len(plans) / dt
            figures[(s, mode)] = rate
            solves = np.mean([p.n_solves for p in plans])
            gap = max(p.gap_bound for p in plans)
            print(f"{s:12s} {mode:26s} {rate:12.0f} {1e3 * dt / len(plans):12.2f} {solves:15.2f} {gap:9.1e}")
    if scalar._block_lp.cache_info().misses != misses:
        raise SystemExit("an LP was recompiled during the timed runs (DPP re-solve expected)")
    print("no LP recompiled during the timed runs (DPP parameter re-solves only)")
    best = {s: max(v for (k, _m), v in figures.items() if k == s) for s in STRATEGIES}
    verdict = all(v >= 200 for v in best.values())
    print(
        "target >= 200 instances/s per strategy (best mode): "
        + ", ".join(f"{s} {v:.0f}/s" for s, v in best.items())
        + (" -> met" if verdict else " -> NOT met")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
