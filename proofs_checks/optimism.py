"""Sec. 8.2 (Table 1, Fig. 4): on the planar-multirotor Monte Carlo, Optimism costs less
than Pessimism.

An empirical claim, checked as the paired comparison it is: over the seeds where both
strategies reached the goal, the mean of ``cost(Opt2) - cost(Pessimism)`` with its
standard error and a 99 % Student-t confidence interval.  The check passes iff the upper
end of that interval is below 0 (Opt2 is cheaper at 99 % confidence).  The same numbers
for the other Optimistic variants (Opt5 ... Opt01), and with the authors' filter
(docs/reference/case_studies.md §3) when the campaign has Opt4 and Best, are in ``details``.  For
reference, the authors' own data give -16.5 (SE 7.4) for Opt2 and |t| < 0.8 for the others,
i.e. not significant at 99 % either; so this check is registered as non-gating: it is
reported honestly, whatever it finds.

Source of the runs: the ``runs`` given, else ``<out>/runs.jsonl`` (default: the variant's
campaign directory, ``results/multirotor/`` for our planner) when it covers at least
:data:`MIN_SEEDS` seeds with both strategies, else a fresh campaign (quick: 3 seeds x
{Pessimism, Opt2} with at most :data:`QUICK_MAX_STEPS` steps per run, about half a minute;
full: 20 seeds x Pessimism and the seven Optimistic variants) in ``out`` or a temporary
directory.

Two registered checks use this function: ``optimism`` on our own planner (variant
``ours``: sound bounds, certified plans), and ``optimism_authors_conditions``
(:func:`check_optimism_authors_conditions`) on the authors' planner re-created by the
variant ``authors`` (:mod:`verimpc.experiments.variants`: their sampled bound, their
acceptance of unverified iteration-limit plans, their solver and discretisation, their
script ``break``), so a report shows the claim under both conditions.  ``details`` names
the variant and its switches.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

from .result import CheckResult, mean_ci

__all__ = ["check_optimism", "check_optimism_authors_conditions", "MIN_SEEDS", "QUICK_MAX_STEPS"]

CLAIM = (
    "Optimism costs less than Pessimism on the multirotor Monte Carlo (Sec. 8.2, Table 1): the paired mean "
    "difference cost(Opt2) - cost(Pessimism) is negative at 99 % confidence"
)
CLAIM_AUTHORS = (
    "Under the authors' planner (variant 'authors': their sampled GP bound, acceptance of unverified "
    "iteration-limit plans, SQP solver, trapezoidal discretisation and script break), Optimism costs less than "
    "Pessimism on the multirotor Monte Carlo (Sec. 8.2): cost(Opt2) - cost(Pessimism) < 0 at 99 % confidence"
)
EQUATION = "Sec. 8.2, Table 1"
MIN_SEEDS = 20
QUICK_MAX_STEPS = 15
VARIANTS = ("Opt5", "Opt4", "Opt3", "Opt2", "Opt1", "Opt05", "Opt01")
#: The paper's data (113 filtered runs): paired Opt2 - Pessimism.
PAPER = {"Opt2": {"mean": -16.5, "se": 7.4}, "others": "|t| < 0.8"}


def _paired(table: dict, name: str, seeds: Collection[int] | None, level: float) -> dict | None:
    ref, runs = table.get("Pessimism", {}), table.get(name, {})
    pairs = [s for s, o in runs.items() if o.reached and s in ref and ref[s].reached and (seeds is None or s in seeds)]
    if not pairs:
        return None
    d = [runs[s].cost - ref[s].cost for s in pairs]
    mean, se, ci = mean_ci(d, level)
    t = mean / se if se and math.isfinite(se) and se > 0 else math.nan
    return {
        "n": len(pairs),
        "mean": mean,
        "se": se,
        "t": t,
        "ci": list(ci),
        "reached": sum(o.reached for s, o in runs.items() if seeds is None or s in seeds),
        "runs": sum(1 for s in runs if seeds is None or s in seeds),
    }


def _matlab_reference(level: float) -> dict | str:
    """The same paired test on the authors' per-seed costs (seeds 501-600), when found."""
    from verimpc.experiments.report import authors_filter, find_matlab_csv, load_matlab_costs

    path = find_matlab_csv("auto")
    if path is None:
        return "not available (matlab_costs_seeds501-600.csv not found)"
    table = load_matlab_costs(path)
    kept, _ = authors_filter(table)
    return {
        "csv": str(path),
        "all": {n: _paired(table, n, None, level) for n in VARIANTS},
        "authors_filter": {
            "kept_seeds": len(kept),
            "paired_vs_pessimism": {n: _paired(table, n, set(kept), level) for n in VARIANTS},
        },
    }


def _covered(records: Sequence[dict]) -> int:
    seeds: dict[str, set] = {"Pessimism": set(), "Opt2": set()}
    for r in records:
        if r.get("strategy") in seeds:
            seeds[r["strategy"]].add(int(r["seed"]))
    return len(seeds["Pessimism"] & seeds["Opt2"])


def check_optimism(
    quick: bool = True,
    seed: int = 0,
    runs: Sequence[dict] | None = None,
    out: Any = None,
    level: float = 0.99,
    progress: bool = False,
    variant: Any = "ours",
    name: str = "optimism",
    claim: str = CLAIM,
    mpc_options: dict | None = None,
) -> CheckResult:
    """The Sec. 8.2 claim as a paired test (see the module docstring).

    Parameters
    ----------
    quick : bool
        Size of the campaign run when no results are available.
    seed : int
        Offset of the wind seeds of a fresh campaign (seeds ``501 + seed, ...``).
    runs : sequence of dict, optional
        Campaign records (``runs.jsonl`` lines) to use.
    out : path, optional
        Campaign directory read (and, when it lacks results, written); default
        ``results/multirotor/`` for reading and a temporary directory for a fresh campaign.
    level : float
        Confidence level of the interval (0.99).
    variant : Variant or str
        The campaign variant (:mod:`verimpc.experiments.variants`; default ``"ours"``).
    name, claim : str
        Name and claim of the result.
    mpc_options : dict, optional
        :class:`~verimpc.mpc.MPCOptions` fields of a fresh campaign (the variant's own
        switches still take precedence).

    Returns
    -------
    CheckResult
        ``statistic`` = mean paired difference Opt2 - Pessimism, ``ci`` its interval,
        ``n`` the number of pairs; ``details`` per variant and with the authors' filter.
    """
    from verimpc.experiments import campaign_dir as _campaign_dir
    from verimpc.experiments import load_runs, multirotor_campaign, parse_variant
    from verimpc.experiments.report import authors_filter, outcomes_from_records

    start = time.perf_counter()
    v = parse_variant(variant)
    try:
        v.check_available()
    except NotImplementedError as exc:
        res = CheckResult.not_available(name, claim, EQUATION, f"variant {v.name!r}: {exc}", seed=seed)
        res.details["variant"] = v.to_dict()
        return res
    source: str
    if runs is not None:
        records = list(runs)
        source = f"{len(records)} records given"
    else:
        campaign_dir = Path(out) if out is not None else _campaign_dir(v)
        existing = load_runs(campaign_dir) if (campaign_dir / "runs.jsonl").exists() else []
        existing = [r for r in existing if r.get("variant", "ours") == v.name]
        if _covered(existing) >= MIN_SEEDS:
            records = existing
            source = f"{campaign_dir / 'runs.jsonl'} ({len(records)} records)"
        else:
            if quick:
                seeds = [501 + int(seed) + k for k in range(3)]
                strategies, max_steps = ["Pessimism", "Opt2"], QUICK_MAX_STEPS
            else:
                seeds = [501 + int(seed) + k for k in range(MIN_SEEDS)]
                strategies, max_steps = ["Pessimism", *VARIANTS], None
            with tempfile.TemporaryDirectory(prefix="verimpc_optimism_") as tmp:
                target = Path(out) if out is not None else Path(tmp)
                path = multirotor_campaign(
                    seeds,
                    strategies,
                    out=target,
                    max_steps=max_steps,
                    progress=progress,
                    variant=v,
                    mpc_options=mpc_options,
                )
                records = [r for r in load_runs(path) if int(r["seed"]) in seeds and r["strategy"] in strategies]
            source = (
                f"fresh campaign (variant {v.name}): seeds {seeds[0]}-{seeds[-1]} x {', '.join(strategies)}"
                + (f", max_steps {max_steps}" if max_steps else "")
                + (f" in {out}" if out is not None else "")
            )
    table = outcomes_from_records(records)
    per_variant = {n: _paired(table, n, None, level) for n in VARIANTS if n in table}
    kept, _dropped = authors_filter(table)
    filtered = {n: _paired(table, n, set(kept), level) for n in VARIANTS if n in table} if kept else None
    main = per_variant.get("Opt2")
    seeds_all = sorted({int(r["seed"]) for r in records})
    details: dict[str, Any] = {
        "variant": {
            **v.to_dict(),
            "planner": "ours (sound GP bounds, certified plans)"
            if v.name == "ours"
            else "the authors' conditions re-created" + ("" if v.sound else " (not sound)"),
        },
        "source": source,
        "seeds": len(seeds_all),
        "level": level,
        "treatment": "paired over the seeds where both strategies reached the goal (failed runs excluded)",
        "paired_vs_pessimism": per_variant,
        "authors_filter": {"kept_seeds": len(kept), "paired_vs_pessimism": filtered}
        if filtered
        else "not applicable (needs Opt4, Pessimism and Best)",
        "pessimism_reached": sum(o.reached for o in table.get("Pessimism", {}).values()),
        "paper": PAPER,
    }
    details["matlab_data"] = _matlab_reference(level)
    if main is None or main["n"] < 2:
        details["reason"] = "fewer than 2 seeds where both Opt2 and Pessimism reached the goal"
        return CheckResult(
            name=name,
            claim=claim,
            equation=EQUATION,
            success=False,
            statistic=main["mean"] if main else math.nan,
            statistic_name="mean paired cost difference Opt2 - Pessimism",
            n=main["n"] if main else 0,
            seed=seed,
            ci_level=level,
            wall_time=time.perf_counter() - start,
            details=details,
        )
    passed = bool(main["ci"][1] < 0)
    details["verdict"] = (
        f"Opt2 - Pessimism = {main['mean']:.2f} (SE {main['se']:.2f}, t {main['t']:.2f}, n "
        f"{main['n']}); {int(level * 100)} % CI [{main['ci'][0]:.2f}, {main['ci'][1]:.2f}]: "
        + (
            "Opt2 is cheaper"
            if passed
            else "no significant difference at this level"
            if main["ci"][0] < 0
            else "Opt2 is more expensive"
        )
    )
    details["verdict"] = f"[variant {v.name}] " + details["verdict"]
    return CheckResult(
        name=name,
        claim=claim,
        equation=EQUATION,
        success=passed,
        statistic=main["mean"],
        statistic_name="mean paired cost difference Opt2 - Pessimism",
        ci=tuple(main["ci"]),
        ci_level=level,
        n=main["n"],
        seed=seed,
        wall_time=time.perf_counter() - start,
        details=details,
    )


def check_optimism_authors_conditions(
    quick: bool = True,
    seed: int = 0,
    runs: Sequence[dict] | None = None,
    out: Any = None,
    level: float = 0.99,
    progress: bool = False,
) -> CheckResult:
    """:func:`check_optimism` under the authors' planner (variant ``authors``).  Reported,
    never gating.

    The full version runs the ``authors`` variant.  The quick version runs 3 seeds with at
    most :data:`QUICK_MAX_STEPS` steps under every authors' switch except ``solver`` (their
    sampled bound, unverified acceptance, trapezoidal rule and script break) with the NLP
    interpreted: the SQP stand-in of ``solver=authors`` takes 1-6 minutes per solve on two
    cores (every solve runs to its 600 iterations), which no quick run can afford.  The
    result's details say which variant ran (``details["quick_scope"]``)."""
    from verimpc.experiments import parse_variant

    variant = parse_variant("authors")
    mpc_options = None
    if quick and runs is None:
        variant = variant.replace(solver="ours")
        mpc_options = {"jit": False}
    res = check_optimism(
        quick=quick,
        seed=seed,
        runs=runs,
        out=out,
        level=level,
        progress=progress,
        variant=variant,
        name="optimism_authors_conditions",
        claim=CLAIM_AUTHORS,
        mpc_options=mpc_options,
    )
    if mpc_options is not None:
        res.details["quick_scope"] = (
            f"quick: variant {variant.name} (every authors' switch but solver, whose SQP stand-in takes "
            "1-6 min per solve); run without --quick for the full 'authors' variant"
        )
    return res
