"""Benchmarks of the tabulated sound GP bounds (verimpc.gp.TabulatedBounds).

Run: ``.venv/bin/python benchmarks/bench_gp_tabulated.py [--blas-threads N]``.

Boat model (``verimpc.models.boat_problem().disturbance_model()``, domain
``problem.gp_domain``), observations of the true river at random states:

* table rebuild time at t = 10, 50, 200 observations per GP (both components);
* time per query for boxes of width 0.1, 1 and 5 m: tabulated (sparse table and numpy
  slicing) vs ``verimpc.gp.sound_bounds`` without a domain (the
  interval_bounds grid), with the looseness against a dense evaluation (4001 points);
* one ``verify_plan``-sized tube (5 moves x 24 RK4 steps = 480 bound calls).

BLAS is limited to one thread by default (``--blas-threads 0`` keeps the library default).
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np
from _timing import best_of  # noqa: E402  (benchmarks/_timing.py)

from verimpc._threads import limit_threads
from verimpc.boxes import Box
from verimpc.gp import TabulatedBounds, sound_bounds
from verimpc.models import boat_problem
from verimpc.reach import embedding_tube


def xy_domain(problem):
    """The (x, y) corners of the boat's GP domains (g_x on x, g_y on y)."""
    gx, gy = problem.gp_domain
    return np.array([gx.lower[0], gy.lower[0]]), np.array([gx.upper[0], gy.upper[0]])


def boat_model(problem, n_obs, rng):
    """The boat's learner with ``n_obs`` observations per GP (3 initial + random)."""
    m = problem.disturbance_model()
    lo, hi = xy_domain(problem)
    for _ in range(max(n_obs - m.gps[0].n_observations, 0)):
        x, y = rng.uniform(lo, hi)
        state = np.array([0.0, 0.0, x, y])
        m.observe(state, problem.true_disturbance(state))
    return m


def bench_rebuild(problem, rng):
    lo, hi = xy_domain(problem)
    print(f"table rebuild (boat, both components, domain x {lo[0]:g}..{hi[0]:g}, y {lo[1]:g}..{hi[1]:g}):")
    for spacing in (None, 0.005):
        for t in (10, 50, 200):
            m = boat_model(problem, t, rng)
            tb = TabulatedBounds(m, problem.gp_domain, spacing=spacing)
            times = []
            for _ in range(5):
                tb._components[0].version = tb._components[1].version = None  # force a rebuild
                t0 = time.perf_counter()
                tb.refresh()
                tb.bounds(np.zeros(4), np.zeros(4), 3.0)  # + the per-beta cell tables
                times.append(time.perf_counter() - t0)
            label = "default 0.01 l" if spacing is None else f"{spacing} l"
            print(
                f"  spacing {label:>14}, t = {m.gps[0].n_observations:3d}: nodes {tb.n_nodes}, "
                f"rebuild {min(times) * 1e3:7.2f} ms (posterior tables {tb.rebuild_time * 1e3:6.2f} ms)"
            )


def bench_queries(problem, rng):
    m = boat_model(problem, 50, rng)
    dom = problem.gp_domain
    xy_lo, xy_hi = xy_domain(problem)
    tab = {q: TabulatedBounds(m, dom, range_query=q) for q in ("sparse", "slice")}
    fast = {q: t.w_bounds(3.0) for q, t in tab.items()}
    old = sound_bounds(m, beta=3.0)
    print("per query (boat, t = 50, beta = 3, 20 random boxes per width, numpy corners):")
    for width in (0.1, 1.0, 5.0):
        boxes = []
        for _ in range(20):
            lo = np.array([0.0, 0.0, *rng.uniform(xy_lo + 0.5, xy_hi - width - 0.5)])
            boxes.append((lo, lo + np.array([0.2, 0.1, width, width])))
        t_fast = {
            q: best_of(lambda f=f: [f(a, b) for a, b in boxes], repeat=5, number=5) / len(boxes)
            for q, f in fast.items()
        }
        t_old = best_of(lambda: [old(a, b) for a, b in boxes], repeat=3) / len(boxes)
        gap_fast, gap_old = 0.0, 0.0
        for a, b in boxes:
            pts = np.tile(a, (4001, 1))
            pts[:, 2] = np.linspace(a[2], b[2], 4001)
            pts[:, 3] = np.linspace(a[3], b[3], 4001)
            mu, s = m.predict(pts)
            g_lo, g_hi = (mu - 3 * s).min(0), (mu + 3 * s).max(0)
            f_lo, f_hi = fast["sparse"](a, b)
            o_lo, o_hi = old(a, b)
            gap_fast = max(gap_fast, float(np.max(np.r_[g_lo - f_lo, f_hi - g_hi])))
            gap_old = max(gap_old, float(np.max(np.r_[g_lo - o_lo, o_hi - g_hi])))
        print(
            f"  width {width:3.1f} m: tabulated sparse {t_fast['sparse'] * 1e6:7.1f} us, "
            f"slice {t_fast['slice'] * 1e6:7.1f} us; method='sound' (interval grid) {t_old * 1e3:8.3f} ms "
            f"(x{t_old / t_fast['sparse']:7.0f}); looseness max: tabulated {gap_fast:.4f}, interval {gap_old:.4f}"
        )
    s_lo, _ = tab["sparse"].slack(3.0)
    print(f"  documented worst-case extra looseness (TabulatedBounds.slack, beta = 3): {np.round(s_lo, 4).tolist()}")


def bench_tube(problem, rng):
    print("verify_plan-sized tube (boat, D = 5 moves, 24 RK4 steps per move = 480 bound calls):")
    system = problem.system
    u = np.tile([40.0, 0.05], (5, 1))
    box0 = Box.from_point(problem.x0, [0.1, 0.1, 0.05, 0.05])
    for t in (10, 200):
        m = boat_model(problem, t, rng)
        fast = sound_bounds(m, domain=problem.gp_domain, beta=3.0)
        fast(box0.lower, box0.upper)  # build the table outside the timing
        t_fast = best_of(lambda: embedding_tube(system, box0, u, problem.h, fast, substeps=24), repeat=3)
        old = sound_bounds(m, beta=3.0)
        t_old = best_of(lambda: embedding_tube(system, box0, u, problem.h, old, substeps=24), repeat=1)
        tf = embedding_tube(system, box0, u, problem.h, fast, substeps=24)
        to = embedding_tube(system, box0, u, problem.h, old, substeps=24)
        wf, wo = tf.final_box.width[2:], to.final_box.width[2:]
        print(
            f"  t = {t:3d}: tabulated {t_fast * 1e3:7.2f} ms, method='sound' without domain {t_old * 1e3:8.1f} ms; "
            f"final (x, y) widths tabulated {np.round(wf, 4).tolist()} vs interval {np.round(wo, 4).tolist()}"
        )
        m.observe(np.array([0.0, 0.0, 0.3, 14.2]), problem.true_disturbance(np.array([0.0, 0.0, 0.3, 14.2])))
        t0 = time.perf_counter()
        fast(box0.lower, box0.upper)
        print(f"           first call after one observe (lazy rebuild): {(time.perf_counter() - t0) * 1e3:.2f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blas-threads", type=int, default=1, help="BLAS threads (0 = library default)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    problem = boat_problem()
    ctx = limit_threads(args.blas_threads) if args.blas_threads > 0 else contextlib.nullcontext()
    print(f"BLAS threads limited to {args.blas_threads}" if args.blas_threads > 0 else "BLAS threads: default")
    with ctx:
        bench_rebuild(problem, rng)
        bench_queries(problem, rng)
        bench_tube(problem, rng)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
