"""Benchmark of building the Algorithm 1 controllers: with and without sharing structurally
identical functions across the NLPs of a process (:class:`verimpc.mpc.assembly.
FunctionCache`), side by side in one run (not a test; timings depend on the machine's load).

Per case study (boat with the station-keeping ``pi_safe``, icy vehicle, wind multirotor)
and per mode (``unshared``: ``VERIMPC_SHARE_FUNCTIONS=0``, every NLP builds its own
functions, as before the cache; ``shared``: the default), each build runs in a fresh
process (so each is a controller's first build in its process, and its peak memory is its
own) and prints the build time of ``Algorithm1Controller(problem)`` and of each NLP (goal,
explore, nominal: ``ReachMPC.build_time``), the compile status (``cached``: the compiled
functions were on disk; ``compiled``: this build compiled them), the peak resident memory
of the process and of its compiler processes, and the function cache's hits.  The modes
alternate, ``--repeat`` times; the first round (``--warmup``, not counted) fills the disk
cache of compiled functions of both modes (the two name their functions differently, so
each has its own libraries; with sharing, each shared block function is compiled with its
derivatives into a library of its own, which the second NLP of the controller finds on
disk).  ``--cold`` instead builds every controller with an empty compile cache (a
temporary directory): a first build on a machine, compile time included.

The target (issue 13): a build <= 2 s with a warm compile cache, peak memory <= 1 GB.

Run: ``nice -n 10 python benchmarks/bench_build.py [--problems boat,icy_vehicle,wind_multirotor]
[--repeat 3] [--no-warmup] [--cold]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

PROBLEMS = ("boat", "icy_vehicle", "wind_multirotor")
MODES = {"unshared": "0", "shared": "1"}


def child(name: str) -> dict:
    """One controller build in this process (the mode comes from the environment)."""
    from bench_mpc import _problem  # (this directory is on the path when run as a script)

    from verimpc.algorithms import Algorithm1Controller
    from verimpc.mpc.assembly import FUNCTIONS

    problem = _problem(name)  # (the boat's invariance certificate: outside the timing)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t0 = time.perf_counter()
    ctrl = Algorithm1Controller(problem)
    build = time.perf_counter() - t0
    mpcs = [m for m in (ctrl.goal, ctrl.explore, ctrl.nominal) if m is not None]
    reports = [getattr(m.formulation, "compile_report", None) for m in mpcs]
    return {
        "build": build,
        "nlps": {m.name: m.build_time for m in mpcs},
        "status": ",".join(sorted({r.status for r in reports if r is not None})) or "interpreted",
        "compile_s": sum(r.seconds for r in reports if r is not None),
        "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "rss_before_mb": rss_before,
        "compiler_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0,
        "hits": FUNCTIONS.hits,
        "shared": FUNCTIONS.enabled,
    }


def run_child(name: str, mode: str, cache_dir: str | None) -> dict:
    env = dict(os.environ, VERIMPC_SHARE_FUNCTIONS=MODES[mode], OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    if cache_dir is not None:
        env["VERIMPC_CACHE"] = cache_dir
    out = subprocess.run(
        [sys.executable, __file__, "--child", name], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-warmup", action="store_true")
    ap.add_argument("--cold", action="store_true", help="empty compile cache for every build")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child)))
        return
    names = [p for p in args.problems.split(",") if p]
    print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    results: dict = {(n, m): [] for n in names for m in MODES}
    for name in names:
        if not (args.no_warmup or args.cold):
            for mode in MODES:
                r = run_child(name, mode, None)
                print(
                    f"warm-up {name:16s} {mode:9s} {r['build']:6.2f} s ({r['status']}, compile {r['compile_s']:.1f} s)"
                )
        for _ in range(args.repeat):
            for mode in MODES:
                if args.cold:
                    with tempfile.TemporaryDirectory(prefix="verimpc_bench_build_") as tmp:
                        results[name, mode].append(run_child(name, mode, tmp))
                else:
                    results[name, mode].append(run_child(name, mode, None))
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print()
    head = f"{'problem':16s} {'mode':9s} {'build s (median, min-max)':>26s}  {'per NLP s (median)':40s} "
    print(head + f"{'status':>9s} {'peak MB':>8s} {'cc MB':>6s} {'hits':>5s}")
    for name in names:
        for mode in MODES:
            rs = results[name, mode]
            b = [r["build"] for r in rs]
            nlps = {k: statistics.median(r["nlps"][k] for r in rs) for k in rs[0]["nlps"]}
            per = " ".join(f"{k.replace('_mpc', '')} {v:.2f}" for k, v in nlps.items())
            status = ",".join(sorted({r["status"] for r in rs}))
            print(
                f"{name:16s} {mode:9s} {statistics.median(b):8.2f} ({min(b):.2f}-{max(b):.2f}){'':8s}  {per:40s} "
                f"{status:>9s} {max(r['rss_mb'] for r in rs):8.0f} {max(r['compiler_mb'] for r in rs):6.0f} "
                f"{statistics.median(r['hits'] for r in rs):5.0f}"
            )


if __name__ == "__main__":
    main()
