"""Algorithm 1 with the validated certificate next to the former RK4 one.

Runs Algorithm 1 on the boat (the run of ``examples/boat_river.py``: ``assume_safe``), the
icy-road vehicle and the wind multirotor of ref. [10] (``examples/icy_vehicle.py``,
``examples/wind_multirotor.py``: Assumption 1 verified first) twice — once with every
certificate (plans, pi_safe tails, the safety-controller check) on validated tubes, the
default, and once on RK4 tubes (:func:`verimpc.mpc.certificate.certificate_method`) — and
prints whether the goal was reached, the steps, the modes and the wall time side by side.
Each run is a fresh process (no cache or warm start carries over from one run to the next).
Slow (minutes): run it with ``nice``.

Run: ``python benchmarks/bench_certificates.py [--steps 100] [--only boat icy wind]``.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import time

from verimpc.algorithms import Algorithm1Controller, run_algorithm1
from verimpc.models import boat_problem, icy_vehicle_problem, wind_multirotor_problem
from verimpc.mpc.certificate import certificate_method

CASES = {
    "boat": (lambda: boat_problem(explore_cost="authors"), {"assume_safe": True}),  # as examples/boat_river.py
    "icy": (icy_vehicle_problem, {}),
    "wind": (wind_multirotor_problem, {}),
}


def _run(name: str, method: str, steps: int, seed: int) -> dict:
    make, options = CASES[name]
    problem = make()
    start = time.perf_counter()
    with certificate_method(method):
        try:
            res = run_algorithm1(
                problem, max_steps=steps, seed=seed, controller=Algorithm1Controller(problem), **options
            )
        except ValueError as exc:  # e.g. Assumption 1 not verified
            return {"reached": False, "steps": 0, "modes": str(exc)[:80], "time": time.perf_counter() - start}
    modes = collections.Counter(res.modes)
    return {
        "reached": bool(res.reached_goal),
        "violations": len(res.violations),
        "steps": len(res.modes),
        "modes": ", ".join(f"{k} {v}" for k, v in sorted(modes.items())),
        "time": time.perf_counter() - start,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="*", choices=list(CASES), default=list(CASES))
    parser.add_argument("--one", nargs=2, metavar=("CASE", "METHOD"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:  # a child process: one run, one JSON line
        print(json.dumps(_run(args.one[0], args.one[1], args.steps, args.seed)))
        return 0
    print(f"Algorithm 1, max {args.steps} steps, seed {args.seed}; load average {os.getloadavg()[0]:.2f}")
    print(f"{'case':<6}{'certificate':<12}{'goal':<6}{'viol.':<7}{'steps':<7}{'time':>9}  modes")
    for name in args.only:
        for method in ("rk4", "validated"):
            cmd = [sys.executable, __file__, "--one", name, method, "--steps", str(args.steps)]
            cmd += ["--seed", str(args.seed)]
            child = subprocess.run(cmd, capture_output=True, text=True, check=True)
            r = json.loads(child.stdout.strip().splitlines()[-1])
            print(
                f"{name:<6}{method:<12}{'yes' if r['reached'] else 'no':<6}{r.get('violations', '-')!s:<7}"
                f"{r['steps']:<7}{r['time']:>8.1f}s  {r['modes']}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
