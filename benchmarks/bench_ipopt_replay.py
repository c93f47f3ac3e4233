"""Replay the Ipopt solves of a closed loop with other Ipopt options, side by side (issue 13;
not a test: the timings depend on the machine's load).

The closed loop is run once with the defaults, and every call of
:meth:`verimpc.mpc.solvers.NLPSolver.solve` is recorded: its NLP, start, parameters, bounds and
multipliers. Then each variant builds the same NLPs with the iteration monitor off and its
options added to ``MPCOptions.solver_options``, and solves every recorded problem again. The
variants alternate round by round, so a change of load hits all of them.

It prints, per variant and NLP, the solves, the Ipopt iterations, the milliseconds per
iteration (with the NLP function evaluations of that, ``t_wall_nlp_*``) and the largest
difference of the returned points from the first variant's. A variant with a difference of 0
gives the same iterates; any other difference means other iterates, and so other closed
loops.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD python benchmarks/bench_ipopt_replay.py \\
        --problem montecarlo --seeds 501-510 --rounds 3 \\
        --variants '{"default": {}, "amd": {"ipopt.mumps_pivot_order": 0}}'

To sample where the time goes, run it under ``perf record -D <ms>``, with a delay that skips the
recording run.

Measured 2026-12-25 on this 2-core machine at load 0.3-0.9 (ms per iteration averaged over the
rounds, of which NLP functions in brackets; iterations):

    problem (solves)            NLP          default            amd (pivot order 0)
    Monte Carlo, 501-510 (142)  gp_any       1.92 (0.43) 2943   1.63 (0.42) 2841
                                gp_final     1.01 (0.34) 2073   1.01 (0.34) 2190
    wind multirotor, 12 (45)    goal_mpc     2.76 (0.75) 3566   2.61 (0.70) 3640
                                explore_mpc  2.80 (0.77) 1758   2.53 (0.80) 1802
                                nominal_mpc  1.63 (0.49) 1864   1.36 (0.46) 1788

The Monte Carlo figures are over 3 rounds and the wind multirotor's over 2. ``pord`` (4) returns
the default's points exactly, as does ``amf`` (2), MUMPS's automatic choice here. AMD and QAMD (6)
return other points (largest differences 3-52), so they change the closed loops.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from verimpc._threads import single_threaded_blas
from verimpc.mpc import solvers as S


def _record(run) -> tuple[dict, list]:
    """Run ``run()`` with :class:`NLPSolver` recording its constructions and solves."""
    built: dict = {}
    solves: list = []
    init, solve = S.NLPSolver.__init__, S.NLPSolver.solve

    def spy_init(self, functions, n_x, n_g, options, name):
        init(self, functions, n_x, n_g, options, name)
        built[id(self)] = (functions, n_x, n_g, options, name)

    def spy_solve(self, x0, p, lbx, ubx, lbg, ubg, lam_x0=None, lam_g0=None, *args, **kwargs):
        out = solve(self, x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0, *args, **kwargs)
        lam = None if lam_x0 is None or lam_g0 is None else (np.array(lam_x0), np.array(lam_g0))
        arrays = [np.array(a, dtype=float) for a in (x0, p, lbx, ubx, lbg, ubg)]
        solves.append((id(self), arrays, lam))
        return out

    S.NLPSolver.__init__, S.NLPSolver.solve = spy_init, spy_solve  # type: ignore[method-assign]
    try:
        run()
    finally:
        S.NLPSolver.__init__, S.NLPSolver.solve = init, solve  # type: ignore[method-assign]
    return built, solves


def _closed_loop(args: argparse.Namespace):
    if args.problem == "montecarlo":
        from verimpc.algorithms.strategies import CostAwareController, run_strategy
        from verimpc.experiments import parse_seeds
        from verimpc.models.multirotor_scenario import multirotor_problem

        seeds = parse_seeds(args.seeds)

        def run() -> None:
            ctrl = None
            for seed in seeds:
                problem = multirotor_problem(seed=seed)
                ctrl = ctrl or CostAwareController(problem)
                for strategy in ("Pessimism", "Opt2"):
                    run_strategy(problem, strategy, controller=ctrl)

        return run
    from bench_mpc import _problem  # (this directory is on the path when run as a script)

    from verimpc.algorithms import run_algorithm1

    def run_a1() -> None:
        run_algorithm1(_problem(args.problem), max_steps=args.steps, assume_safe=args.problem != "boat")

    return run_a1


def _replay(rounds: int, variants: dict, solves: list, solvers: dict, built: dict, rows: dict, points: dict) -> None:
    """Solve every recorded problem with every variant, ``rounds`` times, the variants
    alternating: ``rows[variant, NLP] = [solves, iterations, seconds, function seconds]``
    and ``points[variant, k]`` the point of solve ``k``."""
    for _ in range(rounds):
        for name in variants:
            for k, (key, arrays, lam) in enumerate(solves):
                t = time.perf_counter()
                out = solvers[name, key].solve(*arrays, *(lam or (None, None)))
                row = rows.setdefault((name, built[key][4]), [0, 0, 0.0, 0.0])
                row[0] += 1
                row[1] += out.iterations
                row[2] += time.perf_counter() - t
                row[3] += sum(v for s, v in out.stats.items() if s.startswith("t_wall_nlp"))
                points[name, k] = out.x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="montecarlo", choices=["montecarlo", "boat", "icy_vehicle", "wind_multirotor"])
    ap.add_argument("--seeds", default="501-503", help="Monte Carlo seeds, e.g. 501-510 or 501,505-507")
    ap.add_argument("--steps", type=int, default=6, help="Algorithm 1 steps")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument(
        "--variants",
        default='{"default": {}, "amd": {"ipopt.mumps_pivot_order": 0}}',
        help="JSON: variant name -> Ipopt options added to MPCOptions.solver_options",
    )
    args = ap.parse_args(argv)
    variants = json.loads(args.variants)
    built, solves = _record(_closed_loop(args))
    print(f"{args.problem}: {len(solves)} solves of {len(built)} NLPs recorded")
    solvers = {
        (name, key): S.NLPSolver(f, nx, ng, o.replace(monitor=False, solver_options={**o.solver_options, **extra}), nm)
        for name, extra in variants.items()
        for key, (f, nx, ng, o, nm) in built.items()
    }
    rows: dict = {}  # (variant, NLP name) -> [solves, iterations, seconds, function seconds]
    points: dict = {}
    with single_threaded_blas():  # as the closed loops run
        _replay(args.rounds, variants, solves, solvers, built, rows, points)
    first = next(iter(variants))
    head = ("variant", "NLP", "solves", "its", "ms/it", "fn ms/it", "max|x - first|")
    print(f"{head[0]:10s} {head[1]:28s} {head[2]:>6s} {head[3]:>6s} {head[4]:>7s} {head[5]:>8s} {head[6]:>14s}")
    for (name, nlp), (n, its, sec, fsec) in sorted(rows.items()):
        mine = [k for k, (key, _a, _l) in enumerate(solves) if built[key][4] == nlp]
        dev = max(float(np.max(np.abs(points[name, k] - points[first, k]))) for k in mine)
        its = max(its, 1)
        print(f"{name:10s} {nlp:28s} {n:6d} {its:6d} {1e3 * sec / its:7.3f} {1e3 * fsec / its:8.3f} {dev:14.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
