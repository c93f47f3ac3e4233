"""Benchmark of the Ipopt iteration monitor's entry point: DM arguments (``eval``, the way
before) against raw buffers (``eval_buffer``, now), side by side in one process (not a test;
timings depend on the machine's load).

The monitor (:class:`verimpc.mpc.solvers.IterationMonitor`) is called by Ipopt once per
iteration.  Through ``eval`` CasADi wraps the six inputs (x, f, g and the multipliers) as DMs
and the monitor converts x and g back to numpy: about 0.3 ms per call on this machine, against
2-3 ms for a whole warm iteration.  Through ``eval_buffer`` it reads the solver's buffers
directly.  The decisions are the same (same iterates, same arithmetic), so the runs must agree
exactly: the benchmark checks costs, iteration counts and modes and fails otherwise.

Rows:

* ``mc``: the multirotor Monte Carlo (Pessimism and Opt2, Algorithms 2-3) over ``--seeds``
  with one controller per entry point, the runs of a seed alternating which goes first; the
  median and mean solve per step and the mean monitor time per solve (``t_wall_callback_fun``
  without in-solve certificates);
* ``boat``, ``icy_vehicle``, ``wind_multirotor``: Algorithm 1 (``--steps`` steps), the
  median step and the monitor's ms per solving step.

Measured 2026-12-25 12:52-12:56 (load 1.5-2.8 on 2 cores, another session compiling;
``--seeds 501-530 --steps 12``; DM -> buffers): Monte Carlo (428 solves) wall 43.5 -> 40.1 s,
median solve 35.2 -> 34.4 ms, mean 81.6 -> 74.7 ms, monitor 10.3 -> 7.3 ms per solve; monitor ms
per solving step boat 145 -> 122, icy vehicle 336 -> 353, wind multirotor 495 -> 418 (most of it
is judging iterates, the same work either way); identical costs, iterations and modes in every
row.  An earlier A/B (seeds 501-510, 12:51, load 1.9): median solve 30.1 -> 26.1 ms.

Run: ``nice -n 5 python benchmarks/bench_monitor.py [--seeds 501-520]
[--problems mc,boat,icy_vehicle,wind_multirotor] [--steps 12]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

import numpy as np

from verimpc.mpc.solvers import IterationMonitor


@contextlib.contextmanager
def dm_entry():
    """Monitors constructed inside take Ipopt's callback through ``eval`` (DM arguments):
    CasADi reads ``has_eval_buffer`` when a Callback is constructed."""
    original = IterationMonitor.has_eval_buffer
    IterationMonitor.has_eval_buffer = lambda self: False
    try:
        yield
    finally:
        IterationMonitor.has_eval_buffer = original


def _monitor_ms(results) -> float:
    """Mean monitor time per solve (ms), in-solve certificate questions excluded."""
    vals = [r.timings.get("t_wall_callback_fun", 0.0) - r.timings.get("t_accept", 0.0) for r in results]
    return 1e3 * float(np.mean(vals)) if vals else float("nan")


def bench_mc(seeds: list[int]) -> dict:
    from verimpc.algorithms.strategies import CostAwareController, run_strategy
    from verimpc.models.multirotor_scenario import multirotor_problem

    template = multirotor_problem(seed=seeds[0])

    def controller() -> CostAwareController:
        ctrl = CostAwareController(template)
        for kind in ("gp", "true"):  # build every NLP now, inside the entry-point switch
            for rule in ("final", "any"):
                ctrl.mpc(kind, rule)
        return ctrl

    with dm_entry():
        old = controller()
    ctrls = {"eval (DM)": old, "eval_buffer": controller()}
    out = {k: {"times": [], "wall": 0.0, "costs": [], "its": [], "results": []} for k in ctrls}
    for seed in seeds:
        problem = multirotor_problem(seed=seed)
        order = list(ctrls) if seed % 2 else list(reversed(ctrls))
        for label in order:
            for strat in ("Pessimism", "Opt2"):
                t0 = time.perf_counter()
                run = run_strategy(problem, strat, controller=ctrls[label])
                d = out[label]
                d["wall"] += time.perf_counter() - t0
                d["times"] += list(run.solve_times)
                d["costs"].append(run.cost)
                d["its"] += [r.iterations for r in run.results]
                d["results"] += list(run.results)
    return out


def bench_algorithm1(name: str, steps: int) -> dict:
    from bench_mpc import _problem  # (this directory is on the path when run as a script)

    from verimpc.algorithms import Algorithm1Controller, run_algorithm1

    problem = _problem(name)
    with dm_entry():
        old = Algorithm1Controller(problem)
    ctrls = {"eval (DM)": old, "eval_buffer": Algorithm1Controller(problem)}
    out = {}
    for label, ctrl in ctrls.items():
        solves: list = []
        for mpc in (ctrl.goal, ctrl.explore, ctrl.nominal):
            if mpc is None:
                continue

            def solve(*args, _orig=mpc.solve, **kwargs):
                res = _orig(*args, **kwargs)
                solves.append((res.iterations, dict(res.timings)))
                return res

            mpc.solve = solve
        res = run_algorithm1(problem, max_steps=steps, controller=ctrl, assume_safe=name != "boat")
        solving = [r.step_time for r in res.records if r.goal_status or r.explore_status]
        mon = sum(tm.get("t_wall_callback_fun", 0.0) - tm.get("t_accept", 0.0) for _i, tm in solves)
        out[label] = {
            "median": float(np.median(solving)) if solving else float("nan"),
            "monitor_ms_per_step": 1e3 * mon / max(len(solving), 1),
            "its": [i for i, _tm in solves],
            "modes": "".join(m[0] for m in res.modes),
        }
    return out


def main(argv=None) -> int:
    from verimpc.experiments import parse_seeds

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="501-520")
    ap.add_argument("--problems", default="mc,boat,icy_vehicle,wind_multirotor")
    ap.add_argument("--steps", type=int, default=12)
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    same = True
    for name in [p.strip() for p in args.problems.split(",") if p.strip()]:
        if name == "mc":
            seeds = parse_seeds(args.seeds)
            out = bench_mc(seeds)
            print(f"multirotor Monte Carlo, seeds {args.seeds} x (Pessimism, Opt2):")
            for label, d in out.items():
                print(
                    f"  {label:12s} wall {d['wall']:6.2f} s  solve median {1e3 * np.median(d['times']):6.2f} ms"
                    f"  mean {1e3 * np.mean(d['times']):6.2f} ms  monitor {_monitor_ms(d['results']):5.2f} ms/solve"
                    f"  solves {len(d['times'])}"
                )
            a, b = out.values()
            ok = a["costs"] == b["costs"] and a["its"] == b["its"]
        else:
            out = bench_algorithm1(name, args.steps)
            print(f"{name}, Algorithm 1, {args.steps} steps:")
            for label, d in out.items():
                print(
                    f"  {label:12s} step median {d['median']:6.3f} s  monitor {d['monitor_ms_per_step']:6.1f} ms/step"
                    f"  modes {d['modes']}  iterations {sum(d['its'])}"
                )
            a, b = out.values()
            ok = a["its"] == b["its"] and a["modes"] == b["modes"]
        print(f"  same outcomes: {ok}")
        same = same and ok
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
