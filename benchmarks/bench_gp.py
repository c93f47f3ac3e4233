"""Benchmarks of the GP disturbance model (verimpc.gp).

Run: ``.venv/bin/python benchmarks/bench_gp.py [--blas-threads N]``.

* predict at 1000 points with 100 observations;
* add_observation (O(t^2) Cholesky update) vs a full refit (O(t^3)) at t = 50, 200, 800;
* interval_bounds per box: "sound" (default grid and 11 nodes) vs "sampled" (11 samples);

BLAS is limited to one thread by default (``--blas-threads 0`` keeps the library default):
on a small shared machine multi-threaded OpenBLAS makes these small linear-algebra
calls 10-50x slower.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from _timing import best_of  # noqa: E402  (benchmarks/_timing.py)

from verimpc.gp import DisturbanceModel, GaussianProcess, interval_bounds
from verimpc.models.fields import BOAT_GP, boat_river


def bench_predict(rng):
    X = rng.uniform(-5, 5, (100, 1))
    gp = GaussianProcess(2.0, 3.0, 1e-4).fit(X, np.sin(X[:, 0]))
    Q = rng.uniform(-6, 6, (1000, 1))
    t = best_of(lambda: gp.predict(Q), repeat=7, number=5)
    print(f"predict: 1000 points, t = 100 observations: {t * 1e3:.3f} ms")


def bench_updates(rng):
    print("add_observation vs refit (one new point at t observations):")
    rows = []
    for t in (50, 200, 800, 3200):
        X = rng.uniform(-20, 20, (t + 1, 1))
        y = np.sin(X[:, 0])
        base = GaussianProcess(2.0, 3.0, 1e-4).fit(X[:t], y[:t])

        def add():
            g = base.copy()
            g.add_observation(X[t], y[t])

        copy_t = best_of(base.copy, repeat=5, number=3)
        t_add = max(best_of(add, repeat=5, number=3) - copy_t, 1e-9)
        t_fit = best_of(lambda: GaussianProcess(2.0, 3.0, 1e-4).fit(X, y), repeat=5 if t < 3200 else 2, number=1)
        Kmat = 3.0 * np.exp(-0.5 * ((X[:, 0, None] - X[None, :, 0]) / 2.0) ** 2)
        t_chol = best_of(lambda: np.linalg.cholesky(Kmat + 1e-4 * np.eye(t + 1)), repeat=3, number=1)
        rows.append((t, t_add, t_fit))
        print(
            f"  t = {t:4d}: add_observation {t_add * 1e3:8.3f} ms   refit {t_fit * 1e3:8.3f} ms "
            f"(Cholesky alone {t_chol * 1e3:8.3f} ms)   ratio refit/add {t_fit / t_add:6.1f}"
            + ("   [extra size]" if t == 3200 else "")
        )
    for (t1, a1, f1), (t2, a2, f2) in zip(rows[1:], rows[2:], strict=True):
        print(
            f"  empirical exponents t = {t1} -> {t2}: add ~ t^{math.log(a2 / a1) / math.log(t2 / t1):.2f}, "
            f"refit ~ t^{math.log(f2 / f1) / math.log(t2 / t1):.2f}"
        )


def boat_model(n_obs, rng):
    gx, gy = boat_river()
    m = DisturbanceModel([GaussianProcess(*BOAT_GP), GaussianProcess(*BOAT_GP)], [2, 3], ["g_x", "g_y"])
    for _ in range(n_obs):
        x, y = rng.uniform([-2, -5], [12, 15])
        m.observe([0, 0, x, y], [float(gx(np.array([x]))), float(gy(np.array([y])))])
    return m


def bench_interval(rng):
    m = boat_model(30, rng)
    gp = m.gps[0]
    boxes = [(lo, lo + w) for lo, w in zip(rng.uniform(-2, 10, 50), rng.uniform(0.05, 2.0, 50), strict=True)]

    def run(method, **kw):
        return lambda: [interval_bounds(gp, [a], [b], 3.0, method=method, **kw) for a, b in boxes]

    t_sound = best_of(run("sound"), repeat=3) / len(boxes)
    t_sound11 = best_of(run("sound", n_points=11), repeat=3) / len(boxes)
    t_sampled = best_of(run("sampled"), repeat=3) / len(boxes)
    gaps = []
    for a, b in boxes:
        xs = np.linspace(a, b, 4001)
        mu, s = gp.predict(xs)
        true_lo = np.min(mu - 3 * s)
        gaps.append(
            (
                true_lo - interval_bounds(gp, [a], [b], 3.0)[0],
                true_lo - interval_bounds(gp, [a], [b], 3.0, n_points=11)[0],
                true_lo - interval_bounds(gp, [a], [b], 3.0, method="sampled")[0],
            )
        )
    g = np.array(gaps)
    print("interval_bounds per box (1-D, t = 33, beta = 3, 50 random boxes of width 0.05-2):")
    print(f"  sound (default grid, spacing 0.005 l): {t_sound * 1e3:.3f} ms; looseness max {g[:, 0].max():.4f}")
    print(f"  sound (11 nodes):                      {t_sound11 * 1e3:.3f} ms; looseness max {g[:, 1].max():.4f}")
    print(
        f"  sampled (11 samples, not guaranteed):  {t_sampled * 1e3:.3f} ms; "
        f"misses the true minimum by up to {-g[:, 2].min():.4f}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blas-threads", type=int, default=1, help="BLAS threads (0 = library default)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    if args.blas_threads > 0:
        from threadpoolctl import threadpool_limits

        threadpool_limits(args.blas_threads)
    print(f"BLAS threads limited to {args.blas_threads}" if args.blas_threads > 0 else "BLAS threads: default")
    bench_predict(rng)
    bench_updates(rng)
    bench_interval(rng)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
