"""Theorem 2 on the scalar system (28): one instance and the cost distributions.

Left: one random instance (GP band ``mu +/- beta_MAX sigma``, the goal, the Pessimistic and
Optimistic plans of (31)).  Right: empirical CDFs of the incurred costs ``J_O`` and ``J_P``
(protocol of the proof, eqs. 37-39) over many instances with ``g`` drawn from the GP prior.
Writes ``results/theorem2.png`` (headless, Agg).  Run:
``python examples/scalar_theorem2.py [--quick] [--n 2000] [--seed 0] [--out results/theorem2.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from verimpc.plotting import plot_cost_cdf, plot_scalar_instance  # noqa: E402
from verimpc.scalar import STRATEGIES, plan, plan_many, random_problem, realized_cost  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=None, help="instances for the CDFs (default 2000, --quick 100)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 100 instances")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/theorem2.png")
    args = ap.parse_args(argv)
    args.n = args.n if args.n is not None else (100 if args.quick else 2000)

    rng = np.random.default_rng(args.seed)
    # an instance where the two strategies disagree, for the left panel
    for _ in range(200):
        shown = random_problem(rng)
        plans = {s: plan(shown.problem, s) for s in STRATEGIES}
        if plans["Optimism"].reaches_at == 2 and abs(plans["Optimism"].cost - plans["Pessimism"].cost) > 0.2:
            break
    instances = [random_problem(rng) for _ in range(args.n)]
    problems = [inst.problem for inst in instances]
    costs = {}
    for s in STRATEGIES:
        pls = plan_many(problems, s)
        triples = zip(problems, pls, instances, strict=True)
        costs[s] = np.array([realized_cost(p, pl, inst.g_true) for p, pl, inst in triples])
    d = costs["Optimism"] - costs["Pessimism"]
    se = d.std(ddof=1) / np.sqrt(d.size)

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    plot_scalar_instance(
        shown.problem, {"Pessimism": plans["Pessimism"], "Optimism": plans["Optimism"]}, ax=ax1, g_true=shown.g_true
    )
    ax1.set_title("one instance of (31)")
    plot_cost_cdf({"Optimism": costs["Optimism"], "Pessimism": costs["Pessimism"]}, ax=ax2)
    ax2.set_title(f"incurred costs, {args.n} instances\nE[J_O - J_P] = {d.mean():.3f} ± {2.576 * se:.3f} (99% CI)")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    print(
        f"E[J_O] = {costs['Optimism'].mean():.4f}, E[J_P] = {costs['Pessimism'].mean():.4f}, "
        f"mean difference {d.mean():.4f} (standard error {se:.4f}, n = {d.size})"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
