"""Algorithm 1 on the planar multirotor in a wind field (ref. [10] of the paper).

Runs Algorithm 1 on the true continuous-time multirotor (wind g_1(z), g_2(z) from the
authors' anchors; hover safety controller verified against Assumption 1), writes
``results/wind_multirotor.png`` — snapshots of the y-z plane with the wind arrows (walls and
the mid-air obstacle, safe and goal sets, the certified tube of the stored plan, the executed
path), the learned winds with their confidence bands against the altitude, and the altitude
history coloured by mode — and prints a one-line summary.  Headless (Agg).

Run: ``python examples/wind_multirotor.py [--quick] [--steps 100] [--seed 0] [--explore-cost paper|authors]
[--out results/wind_multirotor.png]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from proofs_checks.theorem1 import check_persistent_safety  # noqa: E402
from verimpc.algorithms import Algorithm1Controller, run_algorithm1  # noqa: E402
from verimpc.gp import DisturbanceModel, GaussianProcess  # noqa: E402
from verimpc.models import wind_multirotor_problem  # noqa: E402
from verimpc.plotting import (  # noqa: E402
    pick_snapshots,
    plot_algorithm1_step,
    plot_executed_path,
    plot_learned_disturbance,
    plot_mode_history,
    plot_sets,
    plot_solve_times,
    plot_wind_quiver,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="maximum control steps (default 100, --quick 1)")
    ap.add_argument(
        "--quick", action="store_true", help="a smoke run: 1 step, success without reaching the goal (no violation)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--explore-cost",
        choices=("paper", "authors"),
        default="paper",
        help="eq. (49) on the altitude (default) or the authors' eq. (48)",
    )
    ap.add_argument("--out", default="results/wind_multirotor.png")
    args = ap.parse_args(argv)
    args.steps = args.steps if args.steps is not None else (1 if args.quick else 100)

    problem = wind_multirotor_problem(explore_cost=args.explore_cost)
    t0 = time.perf_counter()
    controller = Algorithm1Controller(problem)
    build = time.perf_counter() - t0
    result = run_algorithm1(problem, max_steps=args.steps, seed=args.seed, controller=controller)
    check = check_persistent_safety(result)
    g1, g2 = problem.true_fields
    learned = DisturbanceModel(
        [
            GaussianProcess(*hyp).fit(X, y)
            for hyp, (X, y) in zip(problem.gp_hyperparameters, result.observations, strict=True)
        ],
        problem.disturbance_inputs,
        names=["g_1 (horizontal wind)", "g_2 (vertical wind)"],
    )

    view = ((-6.5, 6.5), (-3.0, 12.0))
    ys, zs = np.arange(-6.0, 6.5, 1.0), np.arange(-2.0, 12.5, 1.0)
    steps = pick_snapshots(result, 3)
    fig, axes = plt.subplots(2, 4, figsize=(17, 9.5))
    for ax, k in zip(axes[0][: len(steps)], steps, strict=True):
        plot_wind_quiver(g1, g2, ys, zs, ax=ax)
        plot_algorithm1_step(result, k, coords=(0, 2), ax=ax, view=view)
    last = axes[0][min(len(steps), 3)]
    plot_wind_quiver(g1, g2, ys, zs, ax=last)
    plot_sets(problem, (0, 2), ax=last, view=view)
    plot_executed_path(result, (0, 2), ax=last)
    last.set_title(f"executed path, {result.steps} steps")
    last.set_xlabel("y")
    last.set_ylabel("z")
    last.set_aspect("equal", adjustable="box")
    for ax in axes[0][len(steps) + 1 :]:
        ax.axis("off")
    axes[0][0].legend(loc="upper left", fontsize=7)
    grid = np.linspace(-3.0, 12.0, 301)
    for i, (ax, truth) in enumerate(zip(axes[1][:2], (g1, g2), strict=True)):
        plot_learned_disturbance(learned, i, grid, truth=truth, beta=problem.beta, ax=ax)
        ax.set_xlabel("z")
        ax.axvspan(problem.goal_set.lower[2], problem.goal_set.upper[2], color="tab:green", alpha=0.1)
        ax.axvspan(problem.safe_set.lower[2], problem.safe_set.upper[2], color="tab:blue", alpha=0.1)
        ax.set_title(f"learned {learned.names[i]} after {result.steps} steps")
    axes[1][0].legend(fontsize=7)
    plot_mode_history(result, 2, ax=axes[1][2])
    axes[1][2].axhspan(problem.goal_set.lower[2], problem.goal_set.upper[2], color="tab:green", alpha=0.1)
    axes[1][2].axhspan(problem.safe_set.lower[2], problem.safe_set.upper[2], color="tab:blue", alpha=0.1)
    axes[1][2].legend(fontsize=7)
    axes[1][2].set_title("altitude and Algorithm 1's mode")
    plot_solve_times(result, ax=axes[1][3], h=problem.h)
    fig.suptitle(result.summary(), fontsize=9)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(result.summary())
    print(
        f"modes: {' '.join(m[0] for m in result.modes)}; NLP build {build:.1f} s; run {result.wall_time:.1f} s; "
        f"Theorem 1 audit: {'passed' if check.success else 'FAILED'}"
    )
    print(f"figure written to {out}")
    return 0 if (result.reached_goal or args.quick) and not result.violations and check.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
