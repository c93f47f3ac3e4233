"""A small planar-multirotor Monte Carlo (Sec. 8.2): campaign, Table 1 and the cost CDFs.

Runs (or resumes) a campaign of a few seeds (default 501-505, every strategy) into
``results/multirotor_example/`` and writes ``table1.md``, ``cdf.png`` (Fig. 4) and, when the
authors' per-seed costs are found, ``matlab_comparison.md`` and ``matlab_scatter.png``.
Headless; a few minutes on 2 cores.  The full campaign is
``verimpc montecarlo multirotor --seeds 501-600 --strategies all --workers 2``.

Run: ``python examples/multirotor_montecarlo.py [--quick] [--seeds 501-505] [--strategies all]
[--workers 2] [--max-steps N] [--out results/multirotor_example/] [--matlab PATH]``.
"""

from __future__ import annotations

import argparse
import time

from verimpc.experiments import multirotor_campaign, multirotor_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=None, help="seeds (ranges and comma lists; default 501-505, --quick 501)")
    ap.add_argument(
        "--strategies", default=None, help="'all' (default) or comma-separated names (--quick: Pessimism,Opt2)"
    )
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default 2, --quick 1)")
    ap.add_argument("--max-steps", type=int, default=None, help="cap on closed-loop steps (default 100, --quick 2)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: one seed, two strategies, 2 steps, one worker")
    ap.add_argument("--out", default="results/multirotor_example/")
    ap.add_argument("--matlab", default="auto", help="the authors' cost CSV (default: looked up; 'none' skips)")
    args = ap.parse_args(argv)
    quick = {"seeds": "501", "strategies": "Pessimism,Opt2", "workers": 1, "max_steps": 2}
    full = {"seeds": "501-505", "strategies": "all", "workers": 2, "max_steps": None}
    for key, value in (quick if args.quick else full).items():
        if getattr(args, key) is None:
            setattr(args, key, value)

    start = time.perf_counter()
    multirotor_campaign(args.seeds, args.strategies, workers=args.workers, out=args.out, max_steps=args.max_steps)
    res = multirotor_report(args.out, matlab_csv=None if args.matlab.lower() == "none" else args.matlab)
    print(res["table1"].read_text())
    if res["note"]:
        print(res["note"])
    written = [str(res[k]) for k in ("table1", "cdf", "matlab_comparison", "matlab_scatter") if res[k]]
    print(f"wrote {', '.join(written)} ({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
