"""Benchmarks of the automatic decomposition functions (verimpc.auto).

Run: ``.venv/bin/python benchmarks/bench_auto.py [--K 20] [--quick]``.

For the boat (eqs. 45-46) and the planar multirotor (eqs. 50-51), hand-derived versus
automatic (``mixed_monotone``; natural, jacobian, best):

* build time of the automatic system (tracing, graph, code generation);
* numpy tube time: :func:`verimpc.reach.embedding_tube` (the float fast path),
  K moves of h = 0.2 s, 5 substeps;
* compiled tube: build time of :func:`verimpc.reach.embedding_tube_function`, number of
  SX instructions and evaluation time of the ``casadi.Function``;
* width ratio of the automatic tube to the hand-derived one (max and min over the
  tube, componentwise; <= 1 means at least as tight).

Targets: build < 2 s; compiled tube within 1.5x of the hand version's time.
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np
from _timing import best_of  # noqa: E402  (benchmarks/_timing.py)

from verimpc.auto import mixed_monotone
from verimpc.boxes import Box
from verimpc.models import boat, planar_multirotor
from verimpc.reach import embedding_tube, embedding_tube_function


def case(name, rng, K):
    if name == "boat":
        lo = np.array([2.0, 0.3, 1.0, -2.0])
        width = np.array([0.2, 0.1, 0.3, 0.3])
        inputs = np.column_stack([rng.uniform(0, 5, K), rng.uniform(-1, 1, K)])
    else:
        lo = np.array([0.0, 0.2, 1.0, -0.1, 0.05, 0.0])
        width = np.array([0.2, 0.1, 0.2, 0.1, 0.05, 0.1])
        inputs = np.column_stack([rng.uniform(8, 12, K), rng.uniform(-1, 1, K)])
    return Box(lo, lo + width), Box([-0.3, -0.2], [0.3, 0.4]), inputs


def run(name, make, K, repeat):
    rng = np.random.default_rng(0)
    box0, wbox, inputs = case(name, rng, K)
    hand = make()
    rows = []
    t_build = {}
    systems = {"hand": hand}
    for method in ("natural", "jacobian", "best"):
        t0 = time.perf_counter()
        systems[method] = mixed_monotone(hand.f, hand.n, hand.m, hand.p, method=method, name=f"{name} {method}")
        t_build[method] = time.perf_counter() - t0
    ref = embedding_tube(hand, box0, inputs, 0.2, wbox)
    params = ca.DM.zeros(0)
    for label, system in systems.items():
        t_np = best_of(lambda: embedding_tube(system, box0, inputs, 0.2, wbox), repeat=repeat)
        tube = embedding_tube(system, box0, inputs, 0.2, wbox)
        ratio = (tube.upper - tube.lower)[1:] / (ref.upper - ref.lower)[1:]
        t0 = time.perf_counter()
        F = embedding_tube_function(system, K, 0.2, wbox)
        t_fb = time.perf_counter() - t0
        t_eval = best_of(lambda: F(box0.lower, box0.upper, inputs, params), repeat=repeat, number=20)
        rows.append(
            (label, t_build.get(label, float("nan")), t_np, t_fb, F.n_instructions(), t_eval, ratio.max(), ratio.min())
        )
    hand_np, hand_eval, hand_ins = rows[0][2], rows[0][5], rows[0][4]
    print(f"\n{name} (K = {K}, h = 0.2 s, 5 substeps)")
    print(
        f"{'version':>9} {'build':>9} {'numpy tube':>12} {'x hand':>7} {'F build':>8} {'SX instr':>9} "
        f"{'x hand':>7} {'F eval':>9} {'x hand':>7} {'width ratio - 1 (max, min)':>28}"
    )
    for label, tb, tn, tfb, ins, te, rmax, rmin in rows:
        build = "-" if label == "hand" else f"{tb * 1e3:7.1f}ms"
        print(
            f"{label:>9} {build:>9} {tn * 1e3:10.2f}ms {tn / hand_np:6.2f}x {tfb:7.2f}s {ins:9d} "
            f"{ins / hand_ins:6.2f}x {te * 1e3:7.3f}ms {te / hand_eval:6.2f}x {rmax - 1:+10.2e}, {rmin - 1:+10.2e}"
        )
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--K", type=int, default=20, help="moves per tube")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args(argv)
    repeat = 3 if args.quick else 7
    for name, make in (("boat", boat), ("multirotor", planar_multirotor)):
        run(name, make, args.K, repeat)


if __name__ == "__main__":
    main()
