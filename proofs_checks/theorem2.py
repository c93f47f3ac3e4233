"""Theorem 2 (Sec. 7.1): on system (28), Optimism costs less than Pessimism in expectation.

* :func:`check_theorem2` — the claim (44), ``E[J_O] <= E[J_P]``, over ``N >= 2000`` random
  instances (``g`` drawn from the GP prior, :func:`verimpc.scalar.random_problem`) with the
  realised costs of the proof's protocol (eqs. 37-39); paired mean difference, standard error
  and a 99 % Student-t interval; pass iff the upper end is ``<= 0``.
* :func:`check_theorem2_steps` — the per-instance steps of the proof, as far as they can be
  checked on one instance: (33), (35) under premise (34), (38), (40), (41), (42), (43).  The
  expectations in (40)-(43) are over ``g(x[1]) ~ N(mu(x1), sigma(x1)^2)`` (the GP posterior,
  the paper's model) and computed in closed form.  Reported: for each step the fraction of
  instances where its premise holds and, among those, where it holds.

The implementations under test are arguments: ``planner(problems, strategy) -> plans``,
``realize(problem, plan, g_true) -> cost`` and ``sampler(rng) -> (problem, g_true)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.stats import norm

from verimpc.scalar import ScalarPlan, ScalarProblem, plan_many, random_problem, realized_cost

from .result import CheckResult, clopper_pearson, mean_ci

__all__ = ["check_theorem2", "check_theorem2_steps", "expected_u1"]

CLAIM_44 = (
    "E[J_O] <= E[J_P]: the Optimistic strategy incurs lower expected cost than the Pessimistic one (Theorem 2, eq. 44)"
)
CLAIM_STEPS = "per-instance steps (33), (35), (38), (40)-(43) of the proof of Theorem 2"


def _plan_both(problems: list[ScalarProblem], planner: Callable, progress: bool, chunk: int = 250) -> tuple[list, list]:
    from tqdm import tqdm

    P: list[ScalarPlan] = []
    Opt: list[ScalarPlan] = []
    with tqdm(total=2 * len(problems), desc="theorem 2 plans", disable=not progress, leave=False) as bar:
        for i in range(0, len(problems), chunk):
            part = problems[i : i + chunk]
            P.extend(planner(part, "Pessimism"))
            bar.update(len(part))
            Opt.extend(planner(part, "Optimism"))
            bar.update(len(part))
    return P, Opt


def expected_u1(goal_lo: Any, goal_hi: Any, x1: Any, mu: Any, sd: Any) -> tuple[np.ndarray, np.ndarray]:
    """``E[u^1[1]]`` and ``E|u^1[1]|`` when ``g(x1) ~ N(mu, sd^2)`` (closed form; vectorised).

    ``u^1[1] = clip(0, x_G_lo - Y, x_G_hi - Y)`` with ``Y = x1 + g(x1)`` (eq. 37), so with
    ``m = x1 + mu``: ``E[(lo - Y)^+] = (lo - m) Phi(z) + sd phi(z)``, ``z = (lo - m) / sd`` and
    likewise for ``E[(Y - hi)^+]``.  Zero when ``x1 in X_G`` (the goal is reached at k = 1)."""
    lo, hi, x1, mu, sd = (np.asarray(v, dtype=float) for v in (goal_lo, goal_hi, x1, mu, sd))
    m = x1 + mu
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # sd = 0 takes the other branch
        s = np.maximum(sd, 1e-300)
        z1, z2 = (lo - m) / s, (m - hi) / s
        below = np.where(sd > 0, (lo - m) * norm.cdf(z1) + sd * norm.pdf(z1), np.maximum(lo - m, 0.0))
        above = np.where(sd > 0, (m - hi) * norm.cdf(z2) + sd * norm.pdf(z2), np.maximum(m - hi, 0.0))
    reached = (x1 >= lo) & (x1 <= hi)
    return np.where(reached, 0.0, below - above), np.where(reached, 0.0, below + above)


def _mean_or_nan(values: np.ndarray) -> float:
    """The mean of the non-NaN entries of ``values``; NaN when there are none (what
    ``np.nanmean`` returns, without its "Mean of empty slice" warning)."""
    kept = np.asarray(values, dtype=float)
    kept = kept[~np.isnan(kept)]
    return float(kept.mean()) if kept.size else float("nan")


def _arrays(problems: Sequence[ScalarProblem], plans: Sequence[ScalarPlan]) -> dict[str, Any]:
    f = lambda attr: np.array([getattr(p, attr) for p in plans], dtype=float)  # noqa: E731
    return {
        "u0": f("u0"),
        "u1": f("u1"),
        "cost": f("cost"),
        "x1": f("x1"),
        "mu1": f("mu1"),
        "sigma1": f("sigma1"),
        "gap": f("gap_bound"),
        "reaches_at": f("reaches_at"),
        "feasible": np.array([p.feasible for p in plans]),
        "status": [p.status for p in plans],
    }


def check_theorem2(
    *,
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    progress: bool = False,
    planner: Callable[[list, str], list] = plan_many,
    realize: Callable[[ScalarProblem, ScalarPlan, Any], float] = realized_cost,
    sampler: Callable[[np.random.Generator], Any] = random_problem,
    level: float = 0.99,
) -> CheckResult:
    """Check (44): ``E[J_O] - E[J_P] <= 0`` with a paired ``level`` confidence interval.

    Parameters
    ----------
    quick : bool
        ``N = 2000`` instances (the minimum of the claim's test) instead of 20 000.
    seed : int
    n : int, optional
        Number of instances (tests use fewer; the registry default is ``>= 2000``).
    progress : bool
    planner : callable ``(problems, strategy) -> list of ScalarPlan``
        Default :func:`verimpc.scalar.plan_many`.
    realize : callable ``(problem, plan, g_true) -> float``
        The proof's protocol (eqs. 37-39); default :func:`verimpc.scalar.realized_cost`.
    sampler : callable ``rng -> (problem, g_true)``
        Default :func:`verimpc.scalar.random_problem`.
    level : float
        Confidence level of the interval (0.99).
    """
    start = time.perf_counter()
    N = int(n) if n is not None else (2_000 if quick else 20_000)
    rng = np.random.default_rng(seed)
    instances = [sampler(rng) for _ in range(N)]
    problems = [inst[0] for inst in instances]
    P, Opt = _plan_both(problems, planner, progress)
    JP = np.array([realize(pr, pl, inst[1]) for pr, pl, inst in zip(problems, P, instances, strict=True)], dtype=float)
    JO = np.array(
        [realize(pr, pl, inst[1]) for pr, pl, inst in zip(problems, Opt, instances, strict=True)], dtype=float
    )
    finite = np.isfinite(JP) & np.isfinite(JO)
    D = JO - JP
    mean, se, ci = mean_ci(D, level) if np.all(finite) else (math.nan, math.nan, (math.nan, math.nan))
    passed = bool(np.all(finite) and ci[1] <= 0.0)
    # model-based (Rao-Blackwellised) version: E[J | instance] under the GP posterior
    a_P, a_O = _arrays(problems, P), _arrays(problems, Opt)
    glo = np.array([p.goal_lo for p in problems])
    ghi = np.array([p.goal_hi for p in problems])
    _, eP = expected_u1(glo, ghi, a_P["x1"], a_P["mu1"], a_P["sigma1"])
    _, eO = expected_u1(glo, ghi, a_O["x1"], a_O["mu1"], a_O["sigma1"])
    D_model = (np.abs(a_O["u0"]) + eO) - (np.abs(a_P["u0"]) + eP)
    m_mean, m_se, m_ci = (
        mean_ci(D_model, level) if np.all(np.isfinite(D_model)) else (math.nan, math.nan, (math.nan, math.nan))
    )
    return CheckResult(
        name="theorem2",
        claim=CLAIM_44,
        equation="(44)",
        success=passed,
        statistic=mean,
        statistic_name="mean paired difference J_O - J_P of realised costs",
        ci=ci,
        ci_level=level,
        n=N,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "mean_J_O": float(np.mean(JO)) if np.all(finite) else math.nan,
            "mean_J_P": float(np.mean(JP)) if np.all(finite) else math.nan,
            "standard_error": se,
            "non_finite_costs": int(np.count_nonzero(~finite)),
            "fraction_J_O_lt_J_P": float(np.mean(JO < JP - 1e-9)),
            "fraction_J_O_gt_J_P": float(np.mean(JO > JP + 1e-9)),
            "model_based_mean_difference": m_mean,
            "model_based_standard_error": m_se,
            "model_based_ci": m_ci,
            "pessimist_reaches_at_2": float(np.mean(a_P["reaches_at"] == 2)),
            "optimist_reaches_at_2": float(np.mean(a_O["reaches_at"] == 2)),
            "plan_status_counts": {
                s: int(sum(x == s for x in a_P["status"] + a_O["status"]))
                for s in sorted(set(a_P["status"] + a_O["status"]))
            },
            "max_certified_gap": float(np.nanmax(np.concatenate([a_P["gap"], a_O["gap"]]))),
            "ci_method": f"Student-t, level {level}, paired over instances",
        },
    )


def check_theorem2_steps(
    *,
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    progress: bool = False,
    planner: Callable[[list, str], list] = plan_many,
    sampler: Callable[[np.random.Generator], Any] = random_problem,
) -> CheckResult:
    """Check the per-instance steps of the proof of Theorem 2.

    Steps (premise -> claim; ``M = max{sigma(x_P^0[1]) beta_MAX, |u_P^0[1]|}``):

    * (33) Pessimist feasible with a two-step plan -> ``J_P^0 - J_O^0 >= M``;
    * (35) ... and (34) ``x_P^0[1] + mu <= x_G_lo`` (or the mirror case) ->
      ``u_P^0[1] = x_G_lo - (x_P^0[1] + mu - sigma beta_MAX)``;
    * (38) every feasible plan: the planned ``x^0[1]`` equals ``x0 + u^0[0] + g(x0)``;
    * (40) Optimist two-step with ``x_O[1]`` outside ``X_G`` -> ``E[u_O^0[1] - u_O^1[1]] = 0``;
    * (41) ``E[J_O] = J_O^0`` (every feasible Optimist plan) and, with a two-step Pessimist,
      ``E[J_O] <= J_P^0 - M``;
    * (42) two-step Pessimist -> ``E[|u_P^0[1]| - |u_P^1[1]|] <= M``;
    * (43) two-step Pessimist -> ``E[J_P] >= J_P^0 - M``.

    Step (42) follows from ``M >= |u_P^0[1]|`` and ``E|u_P^1[1]| >= 0`` alone, so on a correct
    implementation it cannot fail; its row guards the computed expectation (a negative
    ``E|u_P^1[1]|`` from :func:`expected_u1` fails it) and is kept because the proof states it.

    Tolerances: the certified gaps of the two plans plus ``1e-6 (1 + |scale|)``.  Also
    reported (not part of the verdict): (33) with ``min`` in place of ``max``, which is what
    the trimming argument of the proof establishes.  Pass iff every step holds wherever its
    premise holds.

    Parameters
    ----------
    quick : bool
        500 instances instead of 5 000.
    seed, n, progress, planner, sampler : as in :func:`check_theorem2`.
    """
    start = time.perf_counter()
    N = int(n) if n is not None else (500 if quick else 5_000)
    rng = np.random.default_rng(seed)
    instances = [sampler(rng) for _ in range(N)]
    problems = [inst[0] for inst in instances]
    P, Opt = _plan_both(problems, planner, progress)
    a_P, a_O = _arrays(problems, P), _arrays(problems, Opt)
    glo = np.array([p.goal_lo for p in problems])
    ghi = np.array([p.goal_hi for p in problems])
    x0 = np.array([p.x0 for p in problems])
    g0 = np.array([p.g0 for p in problems])
    beta = np.array([p.beta_max for p in problems])
    scale = 1.0 + np.abs(glo) + np.abs(ghi) + np.abs(x0 + g0)
    small = 1e-6 * scale
    with np.errstate(invalid="ignore"):
        tol = np.nan_to_num(a_P["gap"], nan=np.inf) + np.nan_to_num(a_O["gap"], nan=np.inf) + small
        JP0, JO0 = a_P["cost"], a_O["cost"]
        sb = a_P["sigma1"] * beta
        uP1 = np.abs(a_P["u1"])
        M = np.maximum(sb, uP1)
        two_P = a_P["feasible"] & (a_P["reaches_at"] == 2)
        EuO, EabsO = expected_u1(glo, ghi, a_O["x1"], a_O["mu1"], a_O["sigma1"])
        _EuP, EabsP = expected_u1(glo, ghi, a_P["x1"], a_P["mu1"], a_P["sigma1"])
        EJO = np.abs(a_O["u0"]) + EabsO
        EJP = np.abs(a_P["u0"]) + EabsP
        mP = a_P["x1"] + a_P["mu1"]
        case34 = two_P & (mP <= glo)
        case34m = two_P & (mP >= ghi)
        u35 = np.where(case34, glo - (mP - sb), ghi - (mP + sb))
        outside_O = ~((a_O["x1"] >= glo) & (a_O["x1"] <= ghi))
        feas_any = a_P["feasible"] & a_O["feasible"]
        steps = {
            "(33) J_P^0 - J_O^0 >= max{sigma beta_MAX, |u_P^0[1]|}": (two_P & a_O["feasible"], JP0 - JO0 >= M - tol),
            "(35) u_P^0[1] = x_G - (x_P^0[1] + mu -/+ sigma beta_MAX) under (34)": (
                case34 | case34m,
                np.abs(a_P["u1"] - u35) <= small,
            ),
            "(38) x^0[1] = x0 + u^0[0] + g(x0)": (
                feas_any,
                (np.abs(a_P["x1"] - (x0 + a_P["u0"] + g0)) <= small)
                & (np.abs(a_O["x1"] - (x0 + a_O["u0"] + g0)) <= small),
            ),
            "(40) E[u_O^0[1] - u_O^1[1]] = 0": (
                a_O["feasible"] & (a_O["reaches_at"] == 2) & outside_O,
                np.abs(a_O["u1"] - EuO) <= small,
            ),
            "(41) E[J_O] = J_O^0": (a_O["feasible"], np.abs(EJO - JO0) <= small),
            "(41) E[J_O] <= J_P^0 - max{...}": (two_P & a_O["feasible"], EJO <= JP0 - M + tol),
            "(42) E[|u_P^0[1]| - |u_P^1[1]|] <= max{...}": (two_P, uP1 - EabsP <= M + small),
            "(43) E[J_P] >= J_P^0 - max{...}": (two_P, EJP >= JP0 - M - small),
        }
        corrected = (two_P & a_O["feasible"], JP0 - JO0 >= np.minimum(sb, uP1) - tol)
        per_instance_44 = (feas_any, EJO <= EJP + tol)
    table = {}
    worst_name, worst_frac, worst_ci = None, 1.0, (1.0, 1.0)
    for name, (premise, holds) in steps.items():
        k_prem = int(np.count_nonzero(premise))
        k_hold = int(np.count_nonzero(premise & holds))
        frac = k_hold / k_prem if k_prem else math.nan
        table[name] = {
            "premise_fraction": k_prem / N,
            "instances_with_premise": k_prem,
            "holds_fraction_given_premise": frac,
            "violations": k_prem - k_hold,
            "ci_holds_fraction": clopper_pearson(k_hold, k_prem) if k_prem else None,
        }
        if k_prem and frac < worst_frac:
            worst_name, worst_frac, worst_ci = name, frac, clopper_pearson(k_hold, k_prem)
    passed = all(v["violations"] == 0 for v in table.values()) and any(
        v["instances_with_premise"] for v in table.values()
    )

    def summary(premise, holds):
        k = int(np.count_nonzero(premise))
        return {
            "instances_with_premise": k,
            "holds_fraction_given_premise": (int(np.count_nonzero(premise & holds)) / k) if k else math.nan,
        }

    return CheckResult(
        name="theorem2_proof",
        claim=CLAIM_STEPS,
        equation="(33)-(43)",
        success=passed,
        statistic=worst_frac,
        statistic_name=f"smallest fraction of premise instances in which a step holds: {worst_name}",
        ci=worst_ci,
        n=N,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "steps": table,
            "not_in_verdict": {
                "(33) with min instead of max (what the trimming argument gives)": summary(*corrected),
                "(44) per instance, conditional on the instance: E[J_O] <= E[J_P]": summary(*per_instance_44),
            },
            "mean E[J_O] - J_O^0 (Jensen: >= 0)": _mean_or_nan(np.where(a_O["feasible"], EJO - JO0, np.nan)),
            "expectations": "over g(x1) ~ N(mu(x1), sigma(x1)^2) of the learner's GP, closed form",
        },
    )
