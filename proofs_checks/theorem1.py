"""Theorem 1 (with Lemmas 1-2): Algorithm 1 is persistently safe.

:func:`check_persistent_safety` audits an :class:`~verimpc.algorithms.Algorithm1Result`
step by step, independently of how the run was produced:

1. *Lemma 1 / 2, computed plans*: at a step whose mode is ``goal`` or ``explore`` the
   stored plan was computed at this step, its certified tube is present, avoids every
   unsafe box (re-checked here on the hulls of consecutive tube boxes) and its final
   box lies in the objective set (``X_goal`` for goal plans, ``X_safe`` for explore
   plans); the certified ``pi_safe`` tail that continues a plan avoids every unsafe box
   as well (re-checked the same way);
2. *Lemma 2, fallback*: at a ``fallback`` step the stored plan is exactly the previous
   stored plan shifted by one move with ``pi_safe`` appended, and it descends from a
   certified explore plan (whose tube ends in ``X_safe``) or from the initial
   all-``pi_safe`` plan started in ``X_safe``;
3. *the guarantee itself*: the true fine trajectory never enters the unsafe set, and
   (the high-probability part) the true state at every step lies in the certified tube
   of the plan it is executing, while that tube lasts.

A fallback step beyond the certified tube and ``pi_safe`` tail of its plan fails (2),
unless ``pi_safe`` has an invariance certificate that lets the fallback run for ever
(:func:`verimpc.algorithms.forever_fallback`: it holds forever, is a proof, and its
region contains the explore target and the initial box) and the plan's own final box
(the initial box for the initial plan) lies in the certified region, which is
re-checked here for every plan.

The result fails if any step violates (1)-(3).  Its details state the probability under
which the run's certificates hold: ``1 - eta`` when the problem's ``beta`` is ``beta_t``
of eq. (17), "none stated" for a fixed ``beta``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from verimpc.algorithms.invariance import boxes_in_union, forever_fallback
from verimpc.mpc import hull_separation

from .result import CheckResult

__all__ = ["check_persistent_safety", "check_theorem1", "check_theorem1_boat", "probability_statement"]

CLAIM = (
    "Algorithm 1 is persistently safe (Theorem 1, Lemmas 1-2): every stored plan either ends in X_safe "
    "(or X_goal) with a tube that avoids X_unsafe or is the pi_safe tail of one that did, and the true "
    "trajectory never enters X_unsafe"
)


def _same_plan(a: list, b: list) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if (x is None) != (y is None):
            return False
        if x is not None and not np.allclose(np.asarray(x, dtype=float), np.asarray(y, dtype=float), atol=0, rtol=0):
            return False
    return True


def _inside(box_lo: np.ndarray, box_hi: np.ndarray, x: np.ndarray, tol: float) -> bool:
    return bool(np.all(x >= box_lo - tol) and np.all(x <= box_hi + tol))


def check_persistent_safety(
    result: Any, problem: Any = None, *, tube_tol: float = 1e-6, name: str = "theorem1"
) -> CheckResult:
    """Audit an Algorithm 1 run against Theorem 1 (see the module docstring).

    Parameters
    ----------
    result : Algorithm1Result
    problem : SafeExplorationProblem, optional
        Defaults to ``result.problem``.
    tube_tol : float
        Tolerance for "the true state lies in the certified tube" (RK4 error).

    Returns
    -------
    CheckResult
        ``statistic`` = the smallest separation of a stored certified tube from the unsafe
        set (negative = a stored tube touches it); ``details`` lists every violation.
    """
    start = time.perf_counter()
    problem = problem if problem is not None else result.problem
    if problem is None:
        raise ValueError("problem is required when the result does not carry it")
    failures: list[str] = []
    min_sep = np.inf
    in_tube = 0
    tube_checks = 0
    forever_steps = 0
    records = list(result.records)
    forever, forever_why = forever_fallback(problem)
    region = problem.safety_certificate.region_boxes() if forever else []
    seen_tails: set[int] = set()
    prev = None
    for rec in records:
        k = rec.k
        tube = rec.plan_tube
        if rec.plan_origin == k:  # a plan computed (and certified) at this step
            if rec.mode not in ("goal", "explore") or rec.plan_kind != rec.mode:
                failures.append(f"step {k}: a new plan in mode {rec.mode!r} of kind {rec.plan_kind!r}")
            if tube is None:
                failures.append(f"step {k}: {rec.mode} plan without a certified tube")
            else:
                target = problem.goal_set if rec.plan_kind == "goal" else problem.safe_set
                final_lo, final_hi = tube.lower[-1], tube.upper[-1]
                if not (np.all(final_lo >= target.lower - tube_tol) and np.all(final_hi <= target.upper + tube_tol)):
                    failures.append(f"step {k}: the {rec.plan_kind} plan's final box is not in its objective set")
        elif rec.mode == "explore":
            failures.append(f"step {k}: explore mode with a plan computed at step {rec.plan_origin}")
        else:  # goal (executing a stored goal plan) or fallback: the previous plan, shifted
            expected = [None] * problem.D if prev is None else list(prev.plan[1:]) + [None]
            if not _same_plan(rec.plan, expected):
                failures.append(f"step {k}: {rec.mode} plan is not the previous plan shifted with pi_safe appended")
            if prev is not None and rec.plan_origin != prev.plan_origin:
                failures.append(f"step {k}: a shifted plan changed its origin")
            if rec.mode == "goal" and rec.plan_kind != "goal":
                failures.append(f"step {k}: goal mode without a goal plan")
            if rec.mode == "fallback" and rec.plan_kind == "goal":
                failures.append(f"step {k}: fallback after a goal plan (Algorithm 1 never falls back on one)")
            if rec.plan_origin < 0 and not problem.safe_set.contains(problem.x0):
                failures.append(f"step {k}: the initial pi_safe plan did not start in X_safe")
        # the certified tube must avoid the unsafe set
        if tube is not None and (rec.plan_origin == k):
            for j, unsafe in enumerate(problem.unsafe_sets):
                sep = float(hull_separation(tube.lower, tube.upper, unsafe).min())
                min_sep = min(min_sep, sep)
                if sep < 0:
                    failures.append(
                        f"step {k}: certified tube of the stored plan intersects unsafe set {j} (separation {sep:.4g})"
                    )
        # the certified pi_safe tail that continues the plan (what makes the fallback safe)
        # must avoid the unsafe set too: re-checked once per tail
        tail = getattr(rec, "tail_tube", None)
        if tail is not None and id(tail) not in seen_tails:
            seen_tails.add(id(tail))
            for j, unsafe in enumerate(problem.unsafe_sets):
                sep = float(hull_separation(tail.lower, tail.upper, unsafe).min())
                if sep < 0:
                    failures.append(
                        f"step {k}: the certified pi_safe tail of the plan of step {rec.plan_origin} intersects "
                        f"unsafe set {j} (separation {sep:.4g})"
                    )
        # the true state lies in the certified tube of the plan it executes: the plan's own
        # tube, then the certified pi_safe tail that continues it; beyond both the fallback
        # has no certificate (Assumption 1 is not verified for the authors' problems)
        if rec.plan_origin < 0 and tail is None and rec.mode == "fallback":
            # the initial all-pi_safe plan without a finite tail: only an invariance
            # certificate covers it
            if forever and _ends_in(rec, problem, region):
                forever_steps += 1
            else:
                failures.append(f"step {k}: the initial pi_safe plan has no certificate")
        if rec.plan_origin >= 0 or tail is not None:
            offset = k - rec.plan_origin if rec.plan_origin >= 0 else k
            checked = False
            if tube is not None and rec.plan_origin >= 0:
                per_move = (len(tube) - 1) // problem.D
                row = offset * per_move
                if row < len(tube):
                    checked = True
                    lo, hi = tube.lower[row], tube.upper[row]
            if not checked and tail is not None:
                base = problem.D if rec.plan_origin >= 0 else 0
                per = tail.substeps
                row = (offset - base) * per
                if 0 <= row < len(tail):
                    checked = True
                    lo, hi = tail.lower[row], tail.upper[row]
            if checked:
                tube_checks += 1
                if _inside(lo, hi, rec.state, tube_tol):
                    in_tube += 1
                else:
                    failures.append(f"step {k}: the true state left the certified tube of step {rec.plan_origin}")
            elif rec.mode == "fallback" and forever and _ends_in(rec, problem, region):
                forever_steps += 1  # pi_safe from the certified region: safe for ever
            elif rec.mode == "fallback":
                failures.append(
                    f"step {k}: fallback beyond the certified horizon of the plan of step {rec.plan_origin}"
                )
        prev = rec
    # the true trajectory
    traj_viol = 0
    for x in np.asarray(result.trajectory, dtype=float):
        if problem.in_unsafe(x) is not None:
            traj_viol += 1
    if traj_viol:
        failures.append(f"{traj_viol} trajectory samples lie in the unsafe set")
    if result.violations:
        failures.append(f"the run recorded {len(result.violations)} violations")
    modes = [r.mode for r in records]
    details = {
        "steps": len(records),
        "modes": {m: modes.count(m) for m in ("explore", "fallback", "goal")},
        "reached_goal": bool(result.reached_goal),
        "trajectory_samples": int(len(result.trajectory)),
        "state_in_certified_tube": f"{in_tube}/{tube_checks}",
        "fallback_certificate": ("holds forever: " if forever else "finite tails only: ") + forever_why,
        "fallback_steps_under_invariance": forever_steps,
        "probability": probability_statement(problem),
        "failures": failures[:50],
        "n_failures": len(failures),
    }
    return CheckResult(
        name=name,
        claim=CLAIM,
        equation="Theorem 1",
        success=not failures,
        statistic=float(min_sep),
        statistic_name="min separation of certified tubes from X_unsafe",
        n=len(records),
        wall_time=time.perf_counter() - start,
        details=details,
    )


def _ends_in(rec: Any, problem: Any, region: list) -> bool:
    """The plan the fallback continues ends in the certified region: the final box of its
    certified tube (the initial box for the initial plan)."""
    if rec.plan_origin < 0:
        b = problem.state_box(problem.x0)
        lo, hi = b.lower, b.upper
    elif rec.plan_tube is None:
        return False
    else:
        lo, hi = rec.plan_tube.lower[-1], rec.plan_tube.upper[-1]
    return bool(boxes_in_union(np.asarray(lo)[None], np.asarray(hi)[None], region)[0])


def probability_statement(problem: Any) -> str:
    """The probability under which a run's certificates hold: ``1 - eta`` with ``beta_t``
    of eq. (17) (``problem.beta_rule``), none stated with a fixed ``beta``."""
    rule = getattr(problem, "beta_rule", None)
    if rule is not None:
        return f"1 - eta = {1.0 - float(rule.eta):g} (beta_t of eq. 17)"
    return f"none stated (fixed beta = {float(problem.beta):g})"


def check_theorem1(
    problem: Any, *, max_steps: int = 100, seed: int = 0, name: str = "theorem1", run: Any = None, **run_options: Any
) -> CheckResult:
    """Run Algorithm 1 on ``problem`` (or audit a given ``run``) and check Theorem 1."""
    from verimpc.algorithms import run_algorithm1

    start = time.perf_counter()
    result = run if run is not None else run_algorithm1(problem, max_steps=max_steps, seed=seed, **run_options)
    check = check_persistent_safety(result, problem, name=name)
    check.seed = seed
    check.details["run_wall_time"] = float(result.wall_time)
    check.details["summary"] = result.summary()
    check.wall_time = time.perf_counter() - start
    return check


def check_theorem1_boat(quick: bool = True, seed: int = 0) -> CheckResult:
    """Theorem 1 on the boat of Sec. 8.1 with the station-keeping ``pi_safe`` and its
    invariance certificate (:func:`proofs_checks.assumption1.boat_station_problem`), so
    without ``assume_safe`` (``quick``: at most 15 steps; else up to 100; the run stops
    when the goal is reached).  The authors' braking ``pi_safe`` fails Assumption 1."""
    from .assumption1 import boat_station_problem

    return check_theorem1(boat_station_problem(), max_steps=15 if quick else 100, seed=seed, name="theorem1_boat")
