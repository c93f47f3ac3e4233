"""Benchmark of the boat reachable tube.

Times one boat tube (K = 5 moves, substeps = 6, h = 0.2 s, constant disturbance box;
the case study of Sec. 8.1 / docs/reference/case_studies.md §1) computed

* by :func:`verimpc.reach.embedding_tube` (Python floats, the float-list fast path);
* by the compiled ``casadi.Function`` of :func:`verimpc.reach.embedding_tube_function`,
  called from Python with ``numpy`` arguments (``F(...)``: includes CasADi's argument
  conversion) and through ``Function.buffer()`` (the evaluation itself, no conversion);

and 1000 tubes (random initial boxes and inputs) batched:

* ``F.map(1000, "thread", 2)`` on the two cores;
* one vectorised numpy evaluation (``rk4_embedding_step`` on arrays of shape (1000, n)).

Every variant computes the real tube; the script checks that they agree (1e-12) before
printing.  Then the validated tube (:mod:`verimpc.validated`) next to RK4:

* its time for the same boat tube, and for :func:`verimpc.mpc.verify_plan` of a boat plan
  at the certificate's resolution (``refine`` 4, as Algorithm 1) and at the MPC's
  (``refine`` 1), with the constant W box and with the sound GP bounds of the boat's
  initial data (eq. 11; their evaluation dominates both certificates);
* its tightness: final-box widths against the RK4 tube at the same step and at 4x
  refinement, for this boat tube and the multirotor case study (point start, K = 7,
  2 points per move, the W box of the soundness tests).

Times are medians over repeated calls (``--repeat``), both wall-clock and
CPU time of this process (summed over threads): on a shared machine the wall time of
long calls includes time-slicing with other processes.  Run:
``python benchmarks/bench_reach.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from verimpc import Box, embedding_tube, embedding_tube_function
from verimpc.gp import sound_bounds
from verimpc.models import boat, boat_problem, planar_multirotor
from verimpc.mpc import verify_plan
from verimpc.reach import rk4_embedding_step

K, SUBSTEPS, H = 5, 6, 0.2
W_BOX = Box([-3.0, -3.0], [3.22, 3.23])  # range of the true river fields over the safe set


def _median_time(fn, repeat: int, inner: int = 1) -> tuple[float, float]:
    """Median wall time and median CPU time (this process, all threads) of ``fn()`` in
    seconds, ``inner`` calls per sample.  On a shared machine the CPU time is the
    robust figure for long calls (the wall time then includes time-slicing)."""
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(inner):
            fn()
        wall.append((time.perf_counter() - t0) / inner)
        cpu.append((time.process_time() - c0) / inner)
    return statistics.median(wall), statistics.median(cpu)


def _fmt(seconds: float) -> str:
    return f"{seconds * 1e3:.3f} ms" if seconds >= 1e-3 else f"{seconds * 1e6:.1f} us"


def _numpy_batch(system, lo, hi, inputs, dt):
    """The tube of every box in the batch at once: lo, hi (N, n), inputs (N, K, m)."""
    w_lo, w_hi = np.asarray(W_BOX.lower), np.asarray(W_BOX.upper)
    bounds = lambda lower, upper: (w_lo, w_hi)  # noqa: E731
    rows_lo, rows_hi = [lo], [hi]
    for k in range(inputs.shape[1]):
        u = inputs[:, k, :]
        for _ in range(SUBSTEPS):
            lo, hi = rk4_embedding_step(system, lo, hi, u, dt, bounds)
            rows_lo.append(lo)
            rows_hi.append(hi)
    return np.stack(rows_lo, axis=1), np.stack(rows_hi, axis=1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200, help="samples per timing (median)")
    parser.add_argument("--batch", type=int, default=1000, help="number of tubes in the batched runs")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    system = boat()
    box0 = Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0])  # x0 ± (0.1, 0.1, 0, 0)
    inputs = np.column_stack([rng.uniform(-10, 10, K), rng.uniform(-np.pi / 2, np.pi / 2, K)])

    t0 = time.perf_counter()
    F = embedding_tube_function(system, K, H, W_BOX, substeps=SUBSTEPS)
    build = time.perf_counter() - t0
    tube = embedding_tube(system, box0, inputs, H, W_BOX, substeps=SUBSTEPS)
    lo_ca, hi_ca = (np.asarray(v) for v in F(box0.lower, box0.upper, inputs, np.zeros(0)))
    err = max(np.abs(lo_ca - tube.lower).max(), np.abs(hi_ca - tube.upper).max())
    assert err < 1e-12 and tube.success, f"numpy and casadi tubes differ by {err}"

    t_np = _median_time(
        lambda: embedding_tube(system, box0, inputs, H, W_BOX, substeps=SUBSTEPS), max(20, args.repeat // 4)
    )
    t_call = _median_time(lambda: F(box0.lower, box0.upper, inputs, np.zeros(0)), args.repeat, 10)

    buf, evaluate = F.buffer()
    x_lo, x_hi = np.array(box0.lower), np.array(box0.upper)
    u_col = np.asfortranarray(inputs).ravel(order="F")  # CasADi is column-major
    out_lo = np.zeros((SUBSTEPS * K + 1) * system.n)
    out_hi = np.zeros_like(out_lo)
    for i, a in enumerate((x_lo, x_hi, u_col)):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(out_lo))
    buf.set_res(1, memoryview(out_hi))
    evaluate()
    assert np.abs(out_lo.reshape(system.n, -1).T - tube.lower).max() < 1e-12
    t_buf = _median_time(evaluate, args.repeat, 10)

    N = args.batch
    lo0 = np.column_stack(
        [rng.uniform(-1, 1, N), rng.uniform(-np.pi, np.pi, N), rng.uniform(-2, 12, N), rng.uniform(-5, 15, N)]
    )
    hi0 = lo0 + np.column_stack(
        [rng.uniform(0, 0.5, N), rng.uniform(0, 0.5, N), rng.uniform(0, 0.3, N), rng.uniform(0, 0.3, N)]
    )
    U = np.stack([rng.uniform(-10, 10, (N, K)), rng.uniform(-np.pi / 2, np.pi / 2, (N, K))], axis=-1)
    Fmap = F.map(N, "thread", 2)
    U_wide = np.hstack([U[i] for i in range(N)])  # (K, N*m): the mapped argument layout
    map_args = (lo0.T, hi0.T, U_wide, np.zeros((0, N)))
    lo_map, _hi_map = Fmap(*map_args)
    lo_map = np.asarray(lo_map)  # (K*S+1, N*n)
    dt = H / SUBSTEPS
    lo_b, hi_b = _numpy_batch(system, lo0, hi0, U, dt)
    for i in (0, N // 2, N - 1):
        ref = embedding_tube(system, Box(lo0[i], hi0[i]), U[i], H, W_BOX, substeps=SUBSTEPS)
        assert np.abs(lo_b[i] - ref.lower).max() < 1e-12 and np.abs(hi_b[i] - ref.upper).max() < 1e-12
        assert np.abs(lo_map[:, i * system.n : (i + 1) * system.n] - ref.lower).max() < 1e-12
    t_map = _median_time(lambda: Fmap(*map_args), max(5, args.repeat // 20))
    t_nb = _median_time(lambda: _numpy_batch(system, lo0, hi0, U, dt), max(5, args.repeat // 20))

    print(
        f"boat tube: K={K}, substeps={SUBSTEPS}, h={H}, constant w box; "
        f"casadi Function: {F.n_instructions()} SX instructions, built in {build:.2f} s; "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    print(f"{'variant':<46}{'wall/call':>12}{'CPU/call':>12}{'wall/tube':>12}{'CPU/tube':>12}")
    rows = [
        ("numpy/float embedding_tube (1 tube)", t_np, 1),
        ("casadi Function F(numpy args) (1 tube)", t_call, 1),
        ("casadi Function buffer() eval (1 tube)", t_buf, 1),
        (f"casadi F.map({N}, 'thread', 2)", t_map, N),
        (f"numpy batched rk4_embedding_step ({N})", t_nb, N),
    ]
    for label, (wall, cpu), count in rows:
        print(f"{label:<46}{_fmt(wall):>12}{_fmt(cpu):>12}{_fmt(wall / count):>12}{_fmt(cpu / count):>12}")
    print(f"targets: one casadi tube < 50 us, one numpy tube < 2 ms; numpy vs casadi max |diff| = {err:.1e}")
    _validated(system, box0, inputs, args.repeat)
    return 0


def _widths(tube):
    return tube.upper[-1] - tube.lower[-1]


def _validated(system, box0, inputs, repeat: int) -> None:
    """The validated tube next to RK4: speed of the tube and of verify_plan, tightness."""
    print()
    print("validated tubes (verimpc.validated) next to RK4")
    tube = embedding_tube(system, box0, inputs, H, W_BOX, substeps=SUBSTEPS, method="validated")  # builds
    assert tube.success, tube.message
    rows = [
        ("RK4 embedding_tube (boat tube)", lambda: embedding_tube(system, box0, inputs, H, W_BOX, substeps=SUBSTEPS)),
        (
            "validated embedding_tube (boat tube)",
            lambda: embedding_tube(system, box0, inputs, H, W_BOX, substeps=SUBSTEPS, method="validated"),
        ),
    ]
    problem = boat_problem()
    gp_bounds = sound_bounds(problem.disturbance_model(), domain=problem.gp_domain, beta=problem.beta)
    plan_box = problem.state_box(problem.x0).inflate(np.array([0.1, 0.1, 0.0, 0.0]))
    plan = np.tile([-3.0, 0.0], (problem.D, 1))  # back off the bank and drift: certified, ends in the safe set
    for bounds_name, bounds in (("W box", W_BOX), ("sound GP", gp_bounds)):
        for refine in (4, 1):
            for method in ("rk4", "validated"):
                cert = verify_plan(
                    problem.system,
                    plan_box,
                    plan,
                    h=problem.h,
                    substeps=problem.substeps,
                    w_bounds=bounds,
                    unsafe_sets=problem.unsafe_sets,
                    input_box=problem.input_box,
                    target_set=problem.safe_set,
                    refine=refine,
                    method=method,
                )
                label = f"verify_plan {method:<9} refine {refine}, {bounds_name}"

                def call(bounds=bounds, refine=refine, method=method):
                    return verify_plan(
                        problem.system,
                        plan_box,
                        plan,
                        h=problem.h,
                        substeps=problem.substeps,
                        w_bounds=bounds,
                        unsafe_sets=problem.unsafe_sets,
                        input_box=problem.input_box,
                        target_set=problem.safe_set,
                        refine=refine,
                        method=method,
                    )

                rows.append((f"{label} [{cert.status}]", call))
    print(f"{'variant':<58}{'wall/call':>12}{'CPU/call':>12}")
    for label, fn in rows:
        wall, cpu = _median_time(fn, max(5, repeat // 10))
        print(f"{label:<58}{_fmt(wall):>12}{_fmt(cpu):>12}")
    print("targets: validated boat tube <= 5 ms, verify_plan of a boat plan <= 10 ms")
    print()
    print("tightness: final-box width of the validated tube / RK4 tube - 1 (per state coordinate)")
    rng = np.random.default_rng(7)
    quad = planar_multirotor()
    q_box = Box([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0], [-4.5, 0.0, 3.0, 0.0, 0.0, 0.0])
    q_inputs = np.column_stack([rng.uniform(0, 30, 7), rng.uniform(-10, 10, 7)])
    q_w = Box([-5.1, -2.0], [2.1, 1.6])
    cases = (
        ("boat (K=5, 6/move)", system, box0, inputs, W_BOX, SUBSTEPS),
        ("multirotor (K=7, 2/move)", quad, q_box, q_inputs, q_w, 2),
    )
    for name, sys_, b0, u, w, sub in cases:
        for factor in (1, 4):
            r = embedding_tube(sys_, b0, u, H, w, substeps=sub * factor)
            v = embedding_tube(sys_, b0, u, H, w, substeps=sub * factor, method="validated")
            wr, wv = _widths(r), _widths(v)
            rel = np.where(wr > 1e-12, wv / np.where(wr > 1e-12, wr, 1.0) - 1.0, np.nan)
            cells = " ".join(f"{x:+.2e}" if np.isfinite(x) else "   (point)" for x in rel)
            print(f"{name:<26} step/{factor}: max {np.nanmax(rel):+.2e}   [{cells}]")
    print("targets: within 5 % of RK4 at the same step, 2 % at 4x refinement")
    # box-dependent bounds (eq. 11): the validated step evaluates them once, on the state
    # enclosure of the whole step; RK4 at every stage box
    for refine in (1, 4):
        tubes = {}
        for method in ("rk4", "validated"):
            cert = verify_plan(
                problem.system,
                plan_box,
                plan,
                h=problem.h,
                substeps=problem.substeps,
                w_bounds=gp_bounds,
                unsafe_sets=problem.unsafe_sets,
                input_box=problem.input_box,
                target_set=problem.safe_set,
                refine=refine,
                method=method,
            )
            tubes[method] = cert.tube
        wr, wv = _widths(tubes["rk4"]), _widths(tubes["validated"])
        rel = wv / np.where(wr > 1e-12, wr, 1.0) - 1.0
        cells = " ".join(f"{x:+.2e}" for x in rel)
        print(f"{'boat plan, sound GP bounds':<26} refine {refine}: max {rel.max():+.2e}   [{cells}]")


if __name__ == "__main__":
    raise SystemExit(main())
