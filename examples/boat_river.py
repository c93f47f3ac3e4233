"""Algorithm 1 on the boat crossing a river (Sec. 8.1, Fig. 3).

Runs Algorithm 1 on the true continuous-time boat, writes ``results/boat_river.png`` (four
snapshots: flow arrows, rocks and banks, safe and goal sets, the certified tube of the
stored plan and the executed path) and prints a one-line summary.  Headless (Agg).

By default the boat uses the station-keeping safety controller with its invariance
certificate (computed first, about 35 s): Assumption 1 is proved for all time, so the run
needs no ``assume_safe``.  ``--safety authors`` runs the authors' braking controller, which
fails Assumption 1, with ``assume_safe=True``.

``--beta eq17`` certifies with the paper's ``sqrt(beta_t)`` of eq. (17) (probability
``1 - eta``, ``--eta``) instead of the fixed 3, and prints how much wider the initial
``pi_safe`` tube is than with beta = 3.

Run: ``python examples/boat_river.py [--quick] [--steps 100] [--seed 0] [--explore-cost authors|paper]
[--safety station-keeping|authors] [--beta 3|eq17] [--eta 0.05] [--out results/boat_river.png]``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from proofs_checks.assumption1 import boat_station_problem  # noqa: E402
from proofs_checks.theorem1 import probability_statement  # noqa: E402
from verimpc.algorithms import run_algorithm1, safety_tail  # noqa: E402
from verimpc.gp import sound_bounds  # noqa: E402
from verimpc.models import MEAN_FLOW, boat_problem, boat_river  # noqa: E402
from verimpc.plotting import pick_snapshots, plot_algorithm1_step  # noqa: E402
from verimpc.problem import certificate_beta  # noqa: E402


def _widening(problem) -> str:
    """How much wider the eq. (17) tubes are: the initial all-``pi_safe`` tube from ``x0``
    (D periods, validated) with the certificates' ``sqrt(beta_t)`` and with beta = 3, its
    position widths compared at every period both tubes reach."""
    fixed = dataclasses.replace(problem, beta_rule=None, beta=3.0)
    tubes = {}
    for label, p in (("eq17", problem), ("3", fixed)):
        beta = certificate_beta(p)
        bounds = sound_bounds(p.disturbance_model(), domain=p.gp_domain, beta=beta)
        tubes[label] = (beta, safety_tail(p, p.state_box(p.x0), p.D, bounds))
    (b17, t17), (_b3, t3) = tubes["eq17"], tubes["3"]
    lines = [f"initial pi_safe tube: beta = {b17:.4g}: {t17.status}; beta = 3: {t3.status}"]
    if t17.tube is None or t3.tube is None:
        return lines[0]
    per = t3.tube.substeps
    for j in range(1, problem.D + 1):
        row = j * per
        if row >= min(len(t17.tube), len(t3.tube)):
            break
        w17 = t17.tube.upper[row] - t17.tube.lower[row]
        w3 = t3.tube.upper[row] - t3.tube.lower[row]
        if not (np.all(np.isfinite(w17[2:])) and np.all(np.isfinite(w3[2:]))):
            break  # a failed tube ends here
        lines.append(
            f"  t = {j * problem.h:.1f} s: x width {w17[2]:.4g} vs {w3[2]:.4g} ({w17[2] / w3[2]:.3g}x), "
            f"y width {w17[3]:.4g} vs {w3[3]:.4g} ({w17[3] / w3[3]:.3g}x)"
        )
    return "\n".join(lines)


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
    ap.add_argument(
        "--safety",
        choices=("station-keeping", "authors"),
        default="station-keeping",
        help="pi_safe: station keeping, certified forever (default), or the authors' braking (assume_safe)",
    )
    ap.add_argument("--beta", choices=("3", "eq17"), default="3", help="fixed beta = 3 or sqrt(beta_t) of eq. (17)")
    ap.add_argument("--eta", type=float, default=0.05, help="1 - eta: the probability of the eq. (17) bounds")
    ap.add_argument("--out", default="results/boat_river.png")
    args = ap.parse_args(argv)
    args.steps = args.steps if args.steps is not None else (1 if args.quick else 100)

    beta = {"beta": "eq17", "eta": args.eta} if args.beta == "eq17" else {}
    try:
        if args.safety == "station-keeping":
            # Assumption 1 for all time: the fallback may run indefinitely
            problem = boat_station_problem(explore_cost=args.explore_cost, **beta)
            result = run_algorithm1(problem, max_steps=args.steps, seed=args.seed)
        else:
            # the authors' braking pi_safe fails Assumption 1 from their safe set (see
            # verimpc.algorithms.verify_safety_controller): run anyway, with the fallback's
            # pi_safe tail certified for one period and every stored plan certified
            problem = boat_problem(explore_cost=args.explore_cost, **beta)
            result = run_algorithm1(problem, max_steps=args.steps, seed=args.seed, assume_safe=True)
    except ValueError as exc:  # refused: Assumption 1 or the initial plan not certified
        print(f"Algorithm 1 refused the problem: {exc}")
        if args.beta == "eq17":
            print(_widening(problem if "problem" in locals() else boat_problem(**beta)))
        return 1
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
    print(f"fallback covered for ever by pi_safe's invariance certificate: {result.fallback_forever}")
    betas = sorted({round(r.beta, 4) for r in result.records})
    print(f"certificates' beta: {betas}; their probability: {probability_statement(problem)}")
    if args.beta == "eq17":
        print(_widening(problem))
    print(f"figure written to {out}")
    return 0 if (result.reached_goal or args.quick) and not result.violations else 1


if __name__ == "__main__":
    raise SystemExit(main())
