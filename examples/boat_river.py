"""Algorithm 1 on the boat crossing a river (Sec. 8.1, Fig. 3).

Runs Algorithm 1 on the true continuous-time boat, writes ``results/boat_river.png`` (four
snapshots: flow arrows, rocks and banks, safe and goal sets, the certified tube of the
stored plan and the executed path) and prints a one-line summary.  Headless (Agg).

Run: ``python examples/boat_river.py [--quick] [--steps 100] [--seed 0] [--explore-cost authors|paper]
[--out results/boat_river.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from verimpc.algorithms import run_algorithm1  # noqa: E402
from verimpc.models import MEAN_FLOW, boat_problem, boat_river  # noqa: E402
from verimpc.plotting import pick_snapshots, plot_algorithm1_step  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="maximum control steps (default 100, --quick 1)")
    ap.add_argument(
        "--quick", action="store_true", help="a smoke run: 1 step, success without reaching the goal (no violation)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--explore-cost",
        choices=("authors", "paper"),
        default="authors",
        help="exploration cost: the authors' eq. (48) (default) or eq. (49) as printed",
    )
    ap.add_argument("--out", default="results/boat_river.png")
    args = ap.parse_args(argv)
    args.steps = args.steps if args.steps is not None else (1 if args.quick else 100)

    problem = boat_problem(explore_cost=args.explore_cost)
    # the authors' braking pi_safe fails Assumption 1 from their safe set (see
    # verimpc.algorithms.verify_safety_controller): run anyway, with the fallback's pi_safe
    # tail certified for one period and every stored plan certified
    result = run_algorithm1(problem, max_steps=args.steps, seed=args.seed, assume_safe=True)
    gx, gy = boat_river()

    def flow(X, Y):
        return np.asarray(gx(X.ravel())).reshape(X.shape), np.asarray(gy(Y.ravel())).reshape(Y.shape) - MEAN_FLOW

    view = ((-3.0, 13.0), (-6.0, 16.0))
    grid = (np.arange(-2, 13, 1.0), np.arange(-6, 17, 1.0))
    steps = pick_snapshots(result, 4)
    fig, axes = plt.subplots(1, max(1, len(steps)), figsize=(4.2 * max(1, len(steps)), 5.2), squeeze=False)
    for i, (ax, k) in enumerate(zip(axes[0], steps, strict=True)):
        plot_algorithm1_step(
            result, k, coords=(2, 3), ax=ax, view=view, field=flow, field_grid=grid, full_path=i == len(steps) - 1
        )
    axes[0][0].legend(loc="lower left", fontsize=7)
    fig.suptitle(result.summary(), fontsize=8)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    print(result.summary())
    print(f"figure written to {out}")
    return 0 if (result.reached_goal or args.quick) and not result.violations else 1


if __name__ == "__main__":
    raise SystemExit(main())
