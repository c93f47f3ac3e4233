"""Benchmark of the reachable-set MPC of Algorithm 1 (issue 4; not a test).

Prints, per problem: the time to build the NLPs (once per problem), the median and p95
Ipopt wall time per goal and per explore solve over a short closed-loop run, and the
real-time factor = median step time (goal + explore solves) / h.  Targets (boat): median
step under h = 0.2 s, stretch 50 ms.

Run: ``python benchmarks/bench_mpc.py [--steps 12] [--problems boat,icy_vehicle,wind_multirotor]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from verimpc.algorithms import Algorithm1Controller, run_algorithm1


def _problem(name: str):
    import verimpc.models as models  # noqa: PLC0415

    factory = {
        "boat": "boat_problem",
        "icy_vehicle": "icy_vehicle_problem",
        "wind_multirotor": "wind_multirotor_problem",
    }[name]
    return getattr(models, factory, None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--problems", default="boat,icy_vehicle,wind_multirotor")
    args = ap.parse_args(argv)
    print(
        f"{'problem':16s} {'build s':>8s} {'goal med':>9s} {'goal p95':>9s} {'expl med':>9s} {'expl p95':>9s} "
        f"{'step med':>9s} {'RTF':>6s} {'steps':>6s}"
    )
    for name in args.problems.split(","):
        factory = _problem(name.strip())
        if factory is None:
            print(f"{name:16s} not available")
            continue
        problem = factory()
        t0 = time.perf_counter()
        ctrl = Algorithm1Controller(problem)
        build = time.perf_counter() - t0
        res = run_algorithm1(problem, max_steps=args.steps, controller=ctrl, assume_safe=True)
        goal = np.array([r.goal_time for r in res.records if r.goal_status])
        expl = np.array([r.explore_time for r in res.records if r.explore_status])
        steps = np.array([r.solve_time for r in res.records if r.goal_status or r.explore_status])

        def stat(a, q):
            return float(np.percentile(a, q)) if a.size else float("nan")

        med = stat(steps, 50)
        print(
            f"{name:16s} {build:8.2f} {stat(goal, 50):9.3f} {stat(goal, 95):9.3f} {stat(expl, 50):9.3f} "
            f"{stat(expl, 95):9.3f} {med:9.3f} {med / problem.h:6.2f} {res.steps:6d}"
        )
        print(f"{'':16s} {res.summary()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
