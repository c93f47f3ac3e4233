"""Bring your own system: a unicycle in ten lines of CasADi, checked, and driven by an open MPC loop.

1. the model ``x' = (v cos(theta) + w_x, v sin(theta) + w_y, omega)`` with a bounded drift ``w``
   (wind, current), written with CasADi;
2. its decomposition function, built by :func:`verimpc.auto.mixed_monotone`;
3. an embedding tube (:func:`verimpc.reach.embedding_tube`) drawn over true trajectories sampled
   with scipy's ``solve_ivp``;
4. the checks of :func:`proofs_checks.check_system` on it (domain: ``unicycle_domain.toml``);
5. a receding-horizon loop written out: a :class:`verimpc.mpc.ReachMPC` built once, then every
   step solve, certify (:func:`verimpc.mpc.verify_plan`), apply
   (:func:`verimpc.algorithms.simulate_step`) and observe, with min/median/max step times;
6. a deliberately wrong hand-written decomposition (a max where a min belongs), which the checks
   reject, with the counterexample printed and written to JSON.

Writes ``results/your_own_system.png`` and ``results/your_own_system_counterexamples.json``
(headless, Agg).  Run: ``python examples/your_own_system.py [--quick] [--steps 30] [--seed 0]
[--out results/your_own_system.png]``.  The factories work from the command line too::

    verimpc check --system examples/your_own_system.py:unicycle --domain examples/unicycle_domain.toml
    verimpc check --system examples/your_own_system.py:wrong_unicycle --domain examples/unicycle_domain.toml
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import casadi as ca  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from proofs_checks import check_system, format_table, load_domain, replay  # noqa: E402
from proofs_checks.counterexample import summary  # noqa: E402
from proofs_checks.result import jsonable  # noqa: E402
from verimpc.algorithms import simulate_step  # noqa: E402
from verimpc.auto import mixed_monotone  # noqa: E402
from verimpc.backend import backend_of  # noqa: E402
from verimpc.boxes import Box  # noqa: E402
from verimpc.decomposition import d_cos, d_scale, d_sin  # noqa: E402
from verimpc.mpc import ConstantDisturbance, GoalDistanceCost, ReachMPC, verify_plan  # noqa: E402
from verimpc.reach import embedding_tube  # noqa: E402
from verimpc.system import MixedMonotoneSystem  # noqa: E402

DOMAIN_FILE = Path(__file__).with_name("unicycle_domain.toml")
W = Box([-0.05, -0.05], [0.05, 0.05])  # the drift bounds (m/s)
U = Box([0.0, -1.5], [1.0, 1.5])  # speed v (m/s), turn rate omega (rad/s)
H, D, SUBSTEPS = 0.3, 6, 3  # control period (s), moves per plan, integration points per move
OBSTACLE = Box([1.6, -0.4, -np.inf], [2.4, 0.4, np.inf], allow_inf=True)  # any heading
GOAL = np.array([4.0, 0.0, 0.0])
X0 = np.array([0.0, 0.05, 0.0])
MEASUREMENT_RADIUS = np.array([0.01, 0.01, 0.01])  # the plan must be safe from the box x +- radius


# ------------------------------------------------------------------ 1. the model, in CasADi
def unicycle_dynamics() -> ca.Function:
    """``f(x, u, w)`` of the kinematic unicycle as a ``casadi.Function``."""
    x = ca.SX.sym("x", 3)  # position px, py and heading theta
    u = ca.SX.sym("u", 2)  # speed v and turn rate omega
    w = ca.SX.sym("w", 2)  # unknown drift (wind, current), bounded by W
    px_dot = u[0] * ca.cos(x[2]) + w[0]
    py_dot = u[0] * ca.sin(x[2]) + w[1]
    theta_dot = u[1]
    xdot = ca.vertcat(px_dot, py_dot, theta_dot)
    return ca.Function("unicycle", [x, u, w], [xdot], ["x", "u", "w"], ["xdot"])


# ------------------------------------------------------------------ 2. its decomposition
def unicycle() -> MixedMonotoneSystem:
    """The unicycle with its decomposition function built automatically (the factory of
    ``verimpc check --system examples/your_own_system.py:unicycle``)."""
    return mixed_monotone(
        unicycle_dynamics(),
        n=3,
        m=2,
        p=2,
        name="unicycle",
        state_names=("px", "py", "theta"),
        input_names=("v", "omega"),
        disturbance_names=("w_x", "w_y"),
    )


def wrong_unicycle() -> MixedMonotoneSystem:
    """The unicycle with a hand-written decomposition function that has a bug: the lower
    bound of ``v cos(theta)`` over the heading interval uses the MAXIMUM of ``cos`` there.
    ``d_cos(a, b)`` is the minimum of cos over ``[a, b]`` when ``a <= b`` (the maximum over
    ``[b, a]`` otherwise), so swapping its arguments swaps min and max."""

    def delta(x, u, w, xh, wh):
        B = backend_of(x, u, w, xh, wh)
        _px, _py, theta = B.split(x, 3)
        _pxh, _pyh, theta_h = B.split(xh, 3)
        v, omega = B.split(u, 2)
        w_x, w_y = B.split(w, 2)
        # right: d_scale(v, d_cos(theta, theta_h), d_cos(theta_h, theta)) + w_x
        d_px = d_scale(v, d_cos(theta_h, theta), d_cos(theta, theta_h)) + w_x  # the bug: min and max swapped
        d_py = d_scale(v, d_sin(theta, theta_h), d_sin(theta_h, theta)) + w_y
        return B.stack([d_px, d_py, omega])

    return MixedMonotoneSystem(3, 2, 2, unicycle().f, delta, name="unicycle with a swapped min/max")


# ------------------------------------------------------------------ 3. a tube over true trajectories
def true_drift(x: np.ndarray) -> np.ndarray:
    """The drift the plant really has (unknown to the controller, inside W)."""
    return 0.04 * np.array([np.sin(x[1] + 1.0), np.cos(0.7 * x[0])])


def sample_trajectories(system, box0, inputs, count, rng, points_per_move=10):
    """True trajectories from random initial states in ``box0`` (corners included) under
    random drifts in ``W`` (constant or oscillating in time), integrated with ``solve_ivp``;
    shape (count, K * points_per_move + 1, n)."""
    out = []
    for j in range(count):
        x = box0.vertices()[j % 2**box0.n] if j < 2**box0.n else box0.sample(rng, 1)[0]
        c = W.lower + rng.random(W.n) * W.width
        a = rng.random(W.n) * np.minimum(c - W.lower, W.upper - c) * (j % 2)  # every other one oscillates
        omega = rng.uniform(1.0, 10.0, W.n)
        traj = [x]
        for k, u in enumerate(inputs):
            t_eval = k * H + H * np.arange(1, points_per_move + 1) / points_per_move
            sol = solve_ivp(
                lambda t, s, u=u: np.asarray(system.f(s, u, c + a * np.sin(omega * t)), dtype=float),
                (k * H, (k + 1) * H),
                traj[-1],
                t_eval=t_eval,
                rtol=1e-9,
                atol=1e-11,
            )
            traj.extend(sol.y.T)
        out.append(np.array(traj))
    return np.array(out)


# ------------------------------------------------------------------ 5. the receding-horizon loop
def receding_horizon(system: MixedMonotoneSystem, steps: int) -> dict:
    """Drive the unicycle past the obstacle towards the goal: build the MPC once, then at
    every step solve, certify, apply, observe."""
    mpc = ReachMPC(
        system,
        ConstantDisturbance(W),  # known disturbance bounds: the tube of eq. (7) with constant [w, wh]
        D=D,
        h=H,
        substeps=SUBSTEPS,
        input_box=U,
        target_set=None,
        unsafe_sets=[OBSTACLE],
        cost=GoalDistanceCost(GOAL, weights=[1.0, 1.0, 0.0]),  # distance of the box centres to the goal
    )
    x = X0.copy()
    plan: list[np.ndarray] = []  # the moves left of the last certified plan
    log = {"states": [x], "fine": [x[None, :]], "step_times": [], "tubes": [], "certified": 0, "violations": 0}
    for k in range(steps):
        t0 = time.perf_counter()
        box0 = Box.from_point(x, MEASUREMENT_RADIUS)
        res = mpc.solve(box0)  # solve (warm-started from the previous plan)
        cert = verify_plan(  # certify: re-integrate finer, with the sound bounds, every constraint
            system, box0, res.inputs, h=H, substeps=SUBSTEPS, w_bounds=W, unsafe_sets=[OBSTACLE], input_box=U
        )
        if cert.success:
            plan = list(res.inputs)
            log["certified"] += 1
            log["tubes"].append(cert.tube)
        else:  # the rest of the last certified plan is still safe: its tube contains the true state
            plan = plan[1:]
        log["step_times"].append(time.perf_counter() - t0)
        if not plan:
            print(f"step {k}: no certified move left ({res.status}; {cert.message}); stopping")
            break
        x_next, _t, fine = simulate_step(system, true_drift, x, plan[0], H)  # apply the first move
        x = x_next  # observe: the new state is measured (exactly, here)
        log["states"].append(x)
        log["fine"].append(fine[1:])
        log["violations"] += sum(OBSTACLE.contains(s) for s in fine)
        print(
            f"step {k:2d}: {res.status:26s} {cert.status:9s} x = {np.array2string(x, precision=3)}  "
            f"{1e3 * log['step_times'][-1]:6.1f} ms"
        )
        if np.linalg.norm(x[:2] - GOAL[:2]) < 0.2:
            break
    log["states"], log["fine"] = np.array(log["states"]), np.vstack(log["fine"])
    log["reached"] = bool(np.linalg.norm(x[:2] - GOAL[:2]) < 0.2)
    return log


def _boxes(ax, lower, upper, coords=(0, 1), **kw):
    for lo, hi in zip(lower, upper, strict=True):
        (i, j) = coords
        ax.add_patch(Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j], fill=False, **kw))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sample sizes and a short loop (a few seconds)")
    ap.add_argument("--steps", type=int, default=None, help="receding-horizon steps (default 30, --quick 5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/your_own_system.png")
    args = ap.parse_args(argv)
    steps = args.steps if args.steps is not None else (5 if args.quick else 30)
    rng = np.random.default_rng(args.seed)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    system = unicycle()

    # 3. a tube from a small box, under a turning input sequence, over sampled true trajectories
    box0 = Box.from_point(X0, [0.05, 0.05, 0.1])
    inputs = np.array([[0.8, 0.6], [0.8, 0.6], [0.8, -0.3], [0.6, -0.9]])
    tube = embedding_tube(system, box0, inputs, H, W, substeps=10)
    trajs = sample_trajectories(system, box0, inputs, 12 if args.quick else 60, rng)
    inside = all(np.all(tube.contains_states(t, tol=1e-6)) for t in trajs)
    print(f"tube of {len(inputs)} moves: all {len(trajs)} sampled true trajectories inside: {inside}")

    # 4. the checks, on the domain of unicycle_domain.toml
    domain = load_domain(DOMAIN_FILE, system)
    if args.quick:
        domain = replace(domain, samples={"decomposition": 5000, "embedding_pairs": 20, "tubes": 6, "trajectories": 4})
    results = check_system(system, domain=domain, quick=True, seed=args.seed)
    print(format_table(results))
    checks_ok = all(r.status in ("passed", "not-applicable") for r in results)

    # 6. the wrong decomposition: rejected, with the smallest counterexample found
    wrong = wrong_unicycle()
    rejected = check_system(wrong, domain=domain, only=["decomposition", "tube_soundness"], seed=args.seed)
    counterexamples = {}
    for r in rejected:
        cex = r.details.get("counterexample")
        print(f"{wrong.name}, {r.name}: {r.status}")
        if cex is not None:
            again = replay(wrong, cex)  # re-evaluated from scratch
            print(f"  counterexample: {summary(cex)}\n  replayed: violates = {again['violates']}")
            counterexamples[r.name] = {"counterexample": cex, "replayed": again}
    cex_path = out.with_name(out.stem + "_counterexamples.json")
    cex_path.write_text(json.dumps(jsonable(counterexamples), indent=2) + "\n")
    wrong_rejected = all(r.status == "failed" for r in rejected) and all(
        c["replayed"]["violates"] for c in counterexamples.values()
    )

    # 5. the receding-horizon loop
    log = receding_horizon(system, steps)
    st = 1e3 * np.array(log["step_times"])
    print(
        f"{len(st)} steps, {log['certified']} certified plans, reached goal: {log['reached']}, samples in the "
        f"obstacle: {log['violations']}; step time (solve + certify) min/median/max "
        f"{st.min():.1f}/{np.median(st):.1f}/{st.max():.1f} ms"
    )

    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    ax = axes[0][0]
    _boxes(ax, tube.lower, tube.upper, color="tab:blue", linewidth=0.6, alpha=0.6)
    for t in trajs:
        ax.plot(t[:, 0], t[:, 1], color="k", linewidth=0.5, alpha=0.6)
    ax.set_title(f"embedding tube (blue) over {len(trajs)} true trajectories (solve_ivp)")
    ax.set_xlabel("px")
    ax.set_ylabel("py")
    ax.autoscale_view()
    ax = axes[0][1]
    ax.fill_between(tube.times, tube.lower[:, 2], tube.upper[:, 2], color="tab:blue", alpha=0.3, label="tube")
    times = np.linspace(0.0, len(inputs) * H, trajs.shape[1])
    for t in trajs:
        ax.plot(times, t[:, 2], color="k", linewidth=0.5, alpha=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("heading theta (rad)")
    ax.set_title("heading: tube and true trajectories")
    ax = axes[1][0]
    ax.add_patch(Rectangle((1.6, -0.4), 0.8, 0.8, color="tab:red", alpha=0.5, label="obstacle"))
    ax.add_patch(plt.Circle(GOAL[:2], 0.2, color="tab:green", alpha=0.4, label="goal"))
    for tb in log["tubes"][::2]:
        _boxes(ax, tb.lower[:: SUBSTEPS * 4], tb.upper[:: SUBSTEPS * 4], color="tab:blue", linewidth=0.4, alpha=0.5)
    ax.plot(log["fine"][:, 0], log["fine"][:, 1], color="k", linewidth=1.2, label="true path")
    ax.plot(log["states"][:, 0], log["states"][:, 1], "k.", markersize=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("px")
    ax.set_ylabel("py")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("receding horizon: certified tubes (blue), true path")
    ax = axes[1][1]
    ax.bar(np.arange(len(st)), st, color="tab:gray")
    ax.set_xlabel("step")
    ax.set_ylabel("solve + certify (ms)")
    ax.set_title(f"step times: min {st.min():.1f}, median {np.median(st):.1f}, max {st.max():.1f} ms")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(f"wrote {out} and {cex_path}")
    ok = inside and checks_ok and wrong_rejected and log["violations"] == 0 and (args.quick or log["reached"])
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
