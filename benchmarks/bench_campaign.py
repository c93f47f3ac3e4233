"""Benchmark of the multirotor Monte Carlo campaign.

Measures, on a few seeds (default 501-503) x every strategy (27 runs):

* the median MPC solve time per closed-loop step of Pessimism and Opt2 (target < 0.2 s = h),
  from the one-worker run (no core contention between the runs themselves);
* the campaign throughput (runs per minute) with 1 worker (in process) and with 2 loky
  workers, each after a warm-up that builds the NLPs of every worker (a one-off cost per
  process, reported separately), and the parallel efficiency ``T1 / (2 T2)`` (target >= 0.85);
* the worker utilisation (busy fraction of the 2 workers) and the slowdown of a single run
  with 2 workers (core contention: efficiency = utilisation / slowdown);
* a machine reference: the efficiency of two CPU-bound pure-Python processes run at once
  (before and after; 1.0 = two free cores; the machine is shared, so this is often lower);
* the projected wall time of the full 100-seed x 9-strategy campaign on 2 workers
  (``900 T2 / runs``, target < 60 min).

Every run is the real closed loop (``multirotor_campaign`` into temporary directories); the
script checks that the two worker counts produced identical records.  The machine is
shared: the load average is printed before and after.  Run:
``python benchmarks/bench_campaign.py [--seeds 501-503] [--strategies all]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from verimpc.experiments import load_runs, multirotor_campaign, parse_seeds, parse_strategies, record_content
from verimpc.experiments.campaign import _controller, campaign_settings, run_task
from verimpc.models.multirotor_scenario import multirotor_problem

_SPIN = (
    "import time; t = time.perf_counter(); s = 0\n"
    "for i in range(12_000_000): s += i * i\n"
    "print(time.perf_counter() - t)"
)


def _spin_efficiency() -> float:
    """How well this machine runs two CPU-bound processes at once right now: the time of a
    pure-Python loop alone over its time when two run concurrently (1.0 = two free cores)."""

    def spin(n):
        procs = [subprocess.Popen([sys.executable, "-c", _SPIN], stdout=subprocess.PIPE, text=True) for _ in range(n)]
        return max(float(p.communicate()[0]) for p in procs)

    return spin(1) / spin(2)


def _campaign(seeds, strategies, workers, out) -> float:
    t0 = time.perf_counter()
    multirotor_campaign(seeds, strategies, workers=workers, out=out, progress=False)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="501-503", help="seeds of the timed runs (default 501-503)")
    ap.add_argument("--strategies", default="all")
    ap.add_argument("--warmup-seed", type=int, default=600, help="seed of the warm-up runs (not timed)")
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    strategies = parse_strategies(args.strategies)
    n_runs = len(seeds) * len(strategies)
    spin_before = _spin_efficiency()
    print(
        f"multirotor campaign benchmark: {len(seeds)} seeds x {len(strategies)} strategies = {n_runs} runs; "
        f"load average before {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs"
    )

    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        tmp = Path(tmp)
        # ---- NLP build (one-off per process) and warm-up of this process
        settings = campaign_settings()
        t0 = time.perf_counter()
        ctrl = _controller(settings, multirotor_problem)
        for kind in ("gp", "true"):
            for rule in ("final", "any"):
                ctrl.mpc(kind, rule)
        build = time.perf_counter() - t0
        print(f"NLP build (4 NLPs, once per worker process): {build:.1f} s")
        run_task(args.warmup_seed, "Pessimism", settings)

        # ---- 1 worker (in process)
        t1 = _campaign(seeds, strategies, 1, tmp / "w1")
        recs1 = load_runs(tmp / "w1")
        # ---- 2 loky workers (warm-up campaign first so both workers have built their NLPs)
        _campaign([args.warmup_seed], strategies, 2, tmp / "warm")
        t2 = _campaign(seeds, strategies, 2, tmp / "w2")
        recs2 = load_runs(tmp / "w2")
    same = sorted(json.dumps(record_content(r), sort_keys=True) for r in recs1) == sorted(
        json.dumps(record_content(r), sort_keys=True) for r in recs2
    )

    print(f"{'strategy':<10}{'runs':>6}{'steps':>7}{'median solve/step':>19}{'max solve':>11}{'mean run':>10}")
    for name in strategies:
        rs = [r for r in recs1 if r["strategy"] == name]
        times = [t for r in rs for t in r["solve_times"]]
        print(
            f"{name:<10}{len(rs):>6}{sum(r['steps'] for r in rs):>7}{statistics.median(times):>17.3f} s"
            f"{max(times):>9.3f} s{statistics.mean(r['wall_time'] for r in rs):>8.2f} s"
        )
    med = {
        n: statistics.median([t for r in recs1 if r["strategy"] == n for t in r["solve_times"]])
        for n in ("Pessimism", "Opt2")
        if n in strategies
    }
    rate1, rate2 = 60 * n_runs / t1, 60 * n_runs / t2
    eff = t1 / (2 * t2)
    full = 900 * t2 / n_runs / 60 + build / 60
    print(f"1 worker : {t1:6.1f} s  {rate1:5.1f} runs/min")
    print(f"2 workers: {t2:6.1f} s  {rate2:5.1f} runs/min   parallel efficiency T1/(2 T2) = {eff:.2f}")
    busy = sum(r["wall_time"] for r in recs2) / (2 * t2)
    slow = sum(r["wall_time"] for r in recs2) / sum(r["wall_time"] for r in recs1)
    print(
        f"           worker utilisation (sum of run times / (2 T2)) = {busy:.2f}; a run takes {slow:.2f} x as "
        "long with 2 workers (core contention, e.g. other processes on the machine)"
    )
    spin_after = _spin_efficiency()
    spin = 0.5 * (spin_before + spin_after)
    print(
        f"           machine reference: two CPU-bound pure-Python processes run with efficiency {spin_before:.2f} "
        f"(before) / {spin_after:.2f} (after); campaign efficiency relative to it = {eff / spin:.2f}"
    )
    print(f"projected full campaign (100 seeds x 9 strategies, 2 workers): {full:.1f} min")
    print(f"identical records with 1 and 2 workers: {same}; load average after {os.getloadavg()[0]:.2f}")
    ok_step = all(v < 0.2 for v in med.values())
    print(
        "targets: median step < 0.2 s: "
        + ", ".join(f"{k} {v:.3f} s" for k, v in med.items())
        + f" [{'met' if ok_step else 'NOT met'}]; full campaign < 60 min: {full:.1f} min "
        f"[{'met' if full < 60 else 'NOT met'}]; efficiency >= 0.85: {eff:.2f} [{'met' if eff >= 0.85 else 'NOT met'}]"
    )
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
