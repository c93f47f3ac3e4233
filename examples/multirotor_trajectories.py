"""Fig. 2: the y-z paths of Pessimism, an Optimistic variant and Best for one wind seed.

Runs the three strategies in closed loop on seed 501 (default) and draws their true y-z
paths (lines, dots at the control instants) with the tube of each strategy's first plan
(thin boxes), the goal box, and beside it the wind profile g_1(z), g_2(z) with the
learner's initial GP mean +- 3 sigma (observations at z = 0, 1, 2, 3).  Writes
``results/multirotor_trajectories.png`` and prints the three costs.  Headless (Agg).

Run: ``python examples/multirotor_trajectories.py [--quick] [--seed 501] [--optimistic Opt2]
[--out results/multirotor_trajectories.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from verimpc.algorithms import STRATEGIES, CostAwareController, run_strategy  # noqa: E402
from verimpc.models.multirotor_scenario import multirotor_problem  # noqa: E402
from verimpc.plotting import plot_multirotor_paths, plot_wind_profile  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=501)
    ap.add_argument("--optimistic", default="Opt2", choices=[s for s in STRATEGIES if s.startswith("Opt")])
    ap.add_argument("--max-steps", type=int, default=None, help="cap on closed-loop steps (default 100, --quick 2)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 2 steps per strategy")
    ap.add_argument("--out", default="results/multirotor_trajectories.png")
    args = ap.parse_args(argv)
    if args.quick and args.max_steps is None:
        args.max_steps = 2

    problem = multirotor_problem(args.seed)
    controller = CostAwareController(problem)
    runs = {}
    for name in ("Pessimism", args.optimistic, "Best"):
        runs[name] = run_strategy(problem, name, controller=controller, max_steps=args.max_steps, keep_plans=True)
        r = runs[name]
        print(f"{name:10s} cost {r.cost:8.2f}  steps {r.steps:3d}  {r.status}")

    fig, (ax, ax_w) = plt.subplots(1, 2, figsize=(10.5, 5.2), gridspec_kw={"width_ratios": [2.3, 1]}, sharey=True)
    plot_multirotor_paths(runs, problem.goal_set, ax=ax, x0=problem.x0)
    ax.set_xlim(-6.5, 2.5)
    ax.set_ylim(-2.0, 12.0)
    ax.set_title(f"seed {args.seed}: true paths and first-plan tubes", fontsize=9)
    z_obs = problem.initial_observations[0][0].ravel()
    plot_wind_profile(problem.true_fields, (-2.0, 12.0), ax=ax_w, gps=problem.new_gps(), observations=z_obs)
    ax_w.set_title("wind g_1, g_2 (GP mean +- 3 sd dashed)", fontsize=9)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    print(f"figure written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
