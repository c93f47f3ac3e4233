"""Algorithm 1 on the vehicle on an icy road (ref. [10] of the paper).

Runs Algorithm 1 on the true continuous-time kinematic bicycle (one 2-D ice field gamma(X, Y)
drives the plant and the observations), writes ``results/icy_vehicle.png`` — snapshots of the
X-Y plane over the true ice field (obstacles and road edges, safe and goal sets, the certified
tube of the stored plan, the executed path), the learned field (GP mean, width of its 3-sigma
band) and the learned field with its confidence band along the executed path — and prints a
one-line summary.  Headless (Agg).

Run: ``python examples/icy_vehicle.py [--quick] [--steps 100] [--seed 0] [--out results/icy_vehicle.png]``.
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
from verimpc.gp import GaussianProcess  # noqa: E402
from verimpc.models import icy_vehicle_problem  # noqa: E402
from verimpc.models.icy_vehicle import GAMMA_RANGE, ICY_GP  # noqa: E402
from verimpc.plotting import (  # noqa: E402
    pick_snapshots,
    plot_algorithm1_step,
    plot_executed_path,
    plot_field_along_path,
    plot_gp_field,
    plot_scalar_field,
    plot_sets,
    plot_solve_times,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="maximum control steps (default 100, --quick 1)")
    ap.add_argument(
        "--quick", action="store_true", help="a smoke run: 1 step, success without reaching the goal (no violation)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/icy_vehicle.png")
    args = ap.parse_args(argv)
    args.steps = args.steps if args.steps is not None else (1 if args.quick else 100)

    problem = icy_vehicle_problem()
    t0 = time.perf_counter()
    controller = Algorithm1Controller(problem)
    build = time.perf_counter() - t0
    result = run_algorithm1(problem, max_steps=args.steps, seed=args.seed, controller=controller)
    check = check_persistent_safety(result)
    gamma = problem.true_fields[0]
    learned = GaussianProcess(*ICY_GP).fit(*result.observations[0])

    view = ((-2.5, 7.5), (-6.0, 6.0))
    xs, ys = np.linspace(*view[0], 81), np.linspace(*view[1], 81)
    steps = pick_snapshots(result, 3)
    fig, axes = plt.subplots(2, 4, figsize=(17, 8.4))
    for ax, k in zip(axes[0][: len(steps)], steps, strict=True):
        plot_scalar_field(gamma, xs, ys, ax=ax, levels=np.linspace(0, 0.25, 11), cmap="Blues", alpha=0.6)
        plot_algorithm1_step(result, k, coords=(0, 1), ax=ax, view=view)
    last = axes[0][len(steps)] if len(steps) < 4 else axes[0][3]
    plot_scalar_field(
        gamma,
        xs,
        ys,
        ax=last,
        levels=np.linspace(0, 0.25, 11),
        cmap="Blues",
        alpha=0.6,
        colorbar=True,
        label="true ice coefficient gamma",
    )
    plot_sets(problem, (0, 1), ax=last, view=view)
    plot_executed_path(result, (0, 1), ax=last)
    last.set_title(f"executed path, {result.steps} steps")
    last.set_aspect("equal", adjustable="box")
    for ax in axes[0][len(steps) + 1 :]:
        ax.axis("off")
    axes[0][0].legend(loc="lower left", fontsize=7)
    plot_gp_field(learned, xs, ys, what="mean", ax=axes[1][0], levels=np.linspace(-0.05, 0.25, 13))
    axes[1][0].set_title("learned gamma: GP mean")
    plot_gp_field(learned, xs, ys, what="band", beta=problem.beta, ax=axes[1][1], levels=np.linspace(0, 0.6, 13))
    axes[1][1].set_title("learned gamma: width of the 3-sigma band")
    for ax in axes[1][:2]:
        ax.plot(result.trajectory[:, 0], result.trajectory[:, 1], color="w", linewidth=1.0)
        ax.set_xlabel("X")
        ax.set_ylabel("Y")
        ax.set_aspect("equal", adjustable="box")
    path = result.trajectory[:, :2]
    plot_field_along_path(learned, path, truth=gamma, beta=problem.beta, clip=GAMMA_RANGE, ax=axes[1][2])
    axes[1][2].set_ylabel("gamma along the executed path")
    axes[1][2].set_title("learned field with its confidence band (clipped to [0, 0.8])")
    axes[1][2].legend(fontsize=7)
    plot_solve_times(result, ax=axes[1][3])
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
