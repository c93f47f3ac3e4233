"""Sub-commands of the ``verimpc`` CLI: one ``add_<name>_arguments(parser)`` and one
``run_<name>(args) -> exit code`` per command, listed in :data:`verimpc.cli.COMMANDS`.

This module imports nothing from :mod:`verimpc.cli` (the table points here, not back).
Heavy imports happen inside the ``run_*`` functions so ``verimpc --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = [
    "CHECK_HELP",
    "MONTECARLO_HELP",
    "REPORT_HELP",
    "add_check_arguments",
    "run_check",
    "run_check_system",
    "add_montecarlo_arguments",
    "run_montecarlo",
    "add_report_arguments",
    "run_report",
]

CHECK_HELP = "run the executable checks of the paper's claims (proofs_checks) and write results/checks.{json,md}"
MONTECARLO_HELP = "run (or resume) the Monte Carlo campaign of Sec. 8.2: one JSON line per (seed, strategy)"
REPORT_HELP = "write Table 1, the cost CDFs (Fig. 4) and the comparison with the authors' MATLAB costs"
_VARIANT_HELP = (
    "campaign variant: 'ours' (default), one switch set to the authors' ('bounds=authors', 'acceptance=authors', "
    "'solver=authors', 'discretisation=authors', 'failure=authors'), 'authors' (all five), or switches joined by "
    "'+' (e.g. 'bounds=authors+acceptance=authors'); see verimpc.experiments.variants"
)


def _variant_or_error(spec: str):
    """The parsed variant, or None after printing the error (unknown name)."""
    from verimpc.experiments import parse_variant

    try:
        variant = parse_variant(spec)
        variant.check_available()
    except (ValueError, NotImplementedError) as exc:
        print(f"error: --variant: {exc}", file=sys.stderr)
        return None
    return variant


# ---------------------------------------------------------------------------- verimpc check
def add_check_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``verimpc check``."""
    p.add_argument("--quick", action="store_true", help="small sample sizes (the whole run takes a few minutes)")
    p.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        default=None,
        help="run only this check (repeatable, or comma-separated); see --list",
    )
    p.add_argument("--seed", type=int, default=0, help="seed passed to every check (default 0)")
    p.add_argument(
        "--n",
        type=int,
        default=None,
        metavar="N",
        help="sample count for the checks that take one (overrides their quick/full default)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output directory (default: results, with --system results/system)",
    )
    p.add_argument("--list", action="store_true", help="list the registered checks and exit")
    p.add_argument(
        "--system",
        metavar="MODULE:FACTORY",
        default=None,
        help="check your own system instead of the paper's claims: FACTORY() in MODULE (a dotted module or a "
        ".py file) returns a MixedMonotoneSystem (e.g. from verimpc.auto.mixed_monotone) or a "
        "SafeExplorationProblem; runs every check that applies to it",
    )
    p.add_argument(
        "--domain",
        metavar="FILE.toml",
        default=None,
        help="with --system: sampling ranges, h, K and sample counts (TOML; see proofs_checks.domain); "
        "default: the generic domain, reported",
    )


def run_check(args: argparse.Namespace) -> int:
    """Run ``verimpc check`` (with ``--system``: :func:`run_check_system`); returns the exit code."""

    from proofs_checks import exit_code, format_table, registry, run_checks, write_results
    from proofs_checks.runner import status_label

    if args.system is not None:
        return run_check_system(args)
    if args.domain is not None:
        print("error: --domain needs --system MODULE:FACTORY", file=sys.stderr)
        return 2
    out = "results" if args.out is None else args.out
    REGISTRY = registry.REGISTRY

    if args.list:
        for spec in REGISTRY:
            print(f"{spec.name:28s} {spec.equation:18s} {spec.claim}" + ("" if spec.gating else "  [non-gating]"))
        return 0
    names = None
    if args.only:
        names = [x.strip() for item in args.only for x in item.split(",") if x.strip()]
        known = {s.name for s in REGISTRY}
        unknown = [x for x in names if x not in known]
        if unknown:
            print(f"unknown check(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}", file=sys.stderr)
            return 2
    if args.n is not None and args.n < 1:
        print("--n must be a positive integer", file=sys.stderr)
        return 2
    total = len(names) if names is not None else len(REGISTRY)
    done = [0]
    start = time.perf_counter()

    def report(res) -> None:
        done[0] += 1
        print(f"[{done[0]}/{total}] {res.name}: {status_label(res)} ({res.wall_time:.1f} s)", flush=True)

    results = run_checks(
        names, quick=args.quick, seed=args.seed, n=args.n, progress=sys.stderr.isatty(), on_result=report
    )
    print()
    print(format_table(results))
    meta = {
        "quick": args.quick,
        "seed": args.seed,
        "n": args.n,
        "total_time_s": round(time.perf_counter() - start, 1),
    }
    jpath, mpath = write_results(results, out, meta)
    print(f"wrote {jpath} and {mpath}")
    return exit_code(results)


def run_check_system(args: argparse.Namespace) -> int:
    """Run ``verimpc check --system MODULE:FACTORY`` (:func:`proofs_checks.check_system`); returns the exit
    code: 0 when no applicable check failed, 1 when one did, 2 for bad input (a one-line message)."""
    import json

    from proofs_checks import exit_code, format_table, write_results
    from proofs_checks.check_system import (
        SYSTEM_CHECKS,
        SystemSpecError,
        check_system,
        load_object,
        not_applicable_reason,
        system_check_names,
    )
    from proofs_checks.counterexample import summary
    from proofs_checks.domain import default_domain, load_domain, problem_domain
    from proofs_checks.result import jsonable
    from proofs_checks.runner import status_label
    from verimpc.problem import SafeExplorationProblem

    def fail(message: str) -> int:
        print(f"error: {message}", file=sys.stderr)
        return 2

    if args.list:
        for c in SYSTEM_CHECKS:
            print(
                f"{c.name:16s} {c.equation:18s} {c.claim}  [needs a {'problem' if c.needs == 'problem' else 'system'}]"
            )
        return 0
    if args.n is not None:
        return fail("--n does not apply with --system; set sample counts in the [samples] table of the --domain file")
    names = None
    if args.only:
        names = [x.strip() for item in args.only for x in item.split(",") if x.strip()]
        unknown = [x for x in names if x not in system_check_names()]
        if unknown:
            return fail(f"unknown system check(s): {', '.join(unknown)}; known: {', '.join(system_check_names())}")
    try:
        obj = load_object(args.system)
    except SystemSpecError as exc:
        return fail(str(exc))
    is_problem = isinstance(obj, SafeExplorationProblem)
    system = obj.system if isinstance(obj, SafeExplorationProblem) else obj
    for name in names or []:
        reason = not_applicable_reason(name, obj)
        if reason is not None:
            return fail(f"check {name!r} does not apply to {args.system}: {reason}")
    base = problem_domain(obj) if is_problem else default_domain(system)
    if args.domain is not None:
        try:
            domain = load_domain(args.domain, system, base)
        except ValueError as exc:
            return fail(str(exc))
    else:
        domain = base
        print("no --domain given: using the default domain (pass --domain FILE.toml to choose the ranges)")
    kind = "SafeExplorationProblem" if is_problem else "MixedMonotoneSystem"
    print(f"checking {system.name!r} from {args.system} ({kind}, n = {system.n}, m = {system.m}, p = {system.p})")
    print(domain.describe())
    total = len(names) if names is not None else len(SYSTEM_CHECKS)
    done = [0]
    start = time.perf_counter()

    def report(res) -> None:
        done[0] += 1
        print(f"[{done[0]}/{total}] {res.name}: {status_label(res)} ({res.wall_time:.1f} s)", flush=True)

    try:
        results = check_system(
            obj,
            domain=domain,
            quick=args.quick,
            only=names,
            seed=args.seed,
            progress=sys.stderr.isatty(),
            on_result=report,
        )
    except (TypeError, ValueError) as exc:
        return fail(str(exc))
    print()
    print(format_table(results))
    out = Path("results/system" if args.out is None else args.out)
    written = []
    for r in results:
        cex = r.details.get("counterexample")
        if r.status == "failed" and cex is not None:
            print(f"counterexample of {r.name}: {summary(cex)}")
            path = out / f"counterexample_{r.name}.json"
            out.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(jsonable({"system": args.system, "check": r.name, **cex}), indent=2) + "\n")
            written.append(str(path))
    meta = {
        "system": args.system,
        "kind": kind,
        "domain": domain.source,
        "quick": args.quick,
        "seed": args.seed,
        "total_time_s": round(time.perf_counter() - start, 1),
    }
    jpath, mpath = write_results(results, out, meta)
    print(f"wrote {jpath}, {mpath}" + "".join(f", {w}" for w in written))
    return exit_code(results)


# ---------------------------------------------------------------------------- verimpc montecarlo
def add_montecarlo_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``verimpc montecarlo``."""
    p.add_argument("family", choices=["multirotor"], help="the case study (the planar multirotor of Sec. 8.2)")
    p.add_argument(
        "--seeds",
        default="501-600",
        help="seeds: ranges and comma lists, e.g. 501-600 or 501,505-507 (default 501-600, the authors' seeds)",
    )
    p.add_argument(
        "--strategies",
        default="all",
        help="'all' or comma-separated names among Pessimism, Opt5, "
        "Opt4, Opt3, Opt2, Opt1, Opt05, Opt01, Best (default all)",
    )
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    p.add_argument(
        "--backend",
        choices=["loky", "dask"],
        default="loky",
        help="local joblib/loky processes (default) or a dask.distributed cluster",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="scheduler address of a running dask cluster "
        "(implies --backend dask; without it --backend dask starts a LocalCluster of --workers)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output directory (runs.jsonl, config.json; default results/multirotor/ for --variant ours, "
        "results/multirotor/<variant>/ otherwise)",
    )
    p.add_argument("--variant", default="ours", metavar="NAME", help=_VARIANT_HELP)
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        metavar="N",
        help="cap on closed-loop steps per run (default: the problem's 100)",
    )
    p.add_argument(
        "--goal-relaxation",
        choices=["authors", "paper"],
        default="authors",
        help="goal constraint after the first step: the authors' hit_goal (default) or eq. (27)",
    )
    p.add_argument(
        "--step-iterations",
        type=int,
        default=None,
        metavar="K",
        help="deterministic real-time mode: at most K Ipopt iterations per control period "
        "(the best certified plan by then; same seed, same run on any machine)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_montecarlo(args: argparse.Namespace) -> int:
    """Run ``verimpc montecarlo``; returns the exit code."""

    from verimpc.experiments import (
        CampaignError,
        campaign_dir,
        expand_to_groups,
        load_runs,
        multirotor_campaign,
        parse_seeds,
        parse_strategies,
    )
    from verimpc.experiments.report import outcomes_from_records, summarize

    try:
        seeds = parse_seeds(args.seeds)
        strategies = parse_strategies(args.strategies)
    except (TypeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    variant = _variant_or_error(args.variant)
    if variant is None:
        return 2
    out = Path(args.out) if args.out is not None else campaign_dir(variant)
    if variant.failure == "authors":
        strategies = [s for g in expand_to_groups(strategies) for s in g]
    if args.workers < 1:
        print("error: --workers must be a positive integer", file=sys.stderr)
        return 2
    if args.step_iterations is not None and args.step_iterations < 1:
        print("error: --step-iterations must be a positive integer", file=sys.stderr)
        return 2
    backend = "dask" if args.dask else args.backend
    options = {} if args.goal_relaxation == "authors" else {"goal_relaxation": args.goal_relaxation}
    print(
        f"multirotor campaign (variant {variant.name}): {len(seeds)} seeds x {len(strategies)} strategies "
        f"into {out} ({backend}, {args.workers} worker(s))",
        flush=True,
    )
    start = time.perf_counter()
    status = 0
    try:
        path = multirotor_campaign(
            seeds,
            strategies,
            workers=args.workers,
            backend=backend,
            address=args.dask,
            out=out,
            progress=not args.no_progress,
            max_steps=args.max_steps,
            problem_options=options or None,
            variant=variant,
            step_iterations=args.step_iterations,
        )
    except ValueError as exc:  # a configuration the campaign refuses (ConfigMismatchError included)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except CampaignError as exc:
        print(f"error: {exc}", file=sys.stderr)
        status = 1
        path = out / "runs.jsonl"
    records = [r for r in load_runs(path) if int(r["seed"]) in set(seeds) and r["strategy"] in strategies]
    print(
        f"{len(records)}/{len(seeds) * len(strategies)} runs recorded in {path} ({time.perf_counter() - start:.1f} s)"
    )
    for row in summarize(outcomes_from_records(records)):
        st = row["stats"]
        mean = f"{st['mean']:.2f}" if st["n"] else "-"
        print(
            f"  {row['strategy']:10s} reached {row['reached']:3d}/{row['runs']:3d}  mean cost {mean:>8s}  "
            f"(infeasible {row['infeasible']}, max-steps {row['max_steps']}"
            + (f", partial {row['partial']}" if row["partial"] else "")
            + ")"
        )
    return status


# ---------------------------------------------------------------------------- verimpc report
def add_report_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``verimpc report``."""
    p.add_argument("family", choices=["multirotor"], help="the case study (the planar multirotor of Sec. 8.2)")
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="campaign directory (default: that of --variant, results/multirotor/ for ours)",
    )
    p.add_argument("--variant", default="ours", metavar="NAME", help=_VARIANT_HELP)
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="VARIANT",
        default=None,
        help="compare the campaigns of these variants (read from --root): one table per variant with the "
        "paired Opt2/Opt4 - Pessimism differences (bootstrap CI), the per-seed agreement with the authors' "
        "costs and a CDF per variant; written to --report-dir",
    )
    p.add_argument(
        "--root",
        default="results/multirotor/",
        metavar="DIR",
        help="with --compare: root of the variants' campaigns (default results/multirotor/)",
    )
    p.add_argument(
        "--report-dir",
        default=None,
        metavar="DIR",
        help="with --compare: output directory (default <root>/compare)",
    )
    p.add_argument("--seed", type=int, default=0, help="with --compare: bootstrap seed (default 0)")
    p.add_argument(
        "--seeds",
        default=None,
        metavar="SEEDS",
        help="with --compare: only these seeds (ranges and comma lists, e.g. 501-515), so that every "
        "variant is compared on the same wind fields",
    )
    p.add_argument(
        "--matlab",
        default="auto",
        metavar="PATH",
        help="CSV of the authors' per-seed costs (default 'auto': the copy of their seeds 501-600 "
        "shipped with verimpc); 'none' skips the comparison",
    )
    p.add_argument("--no-figures", action="store_true", help="write the tables only")


def run_report(args: argparse.Namespace) -> int:
    """Run ``verimpc report``; returns the exit code."""

    from verimpc.experiments import campaign_dir, multirotor_report

    matlab = None if str(args.matlab).lower() == "none" else args.matlab
    if args.compare:
        return _run_compare(args, matlab)
    variant = _variant_or_error(args.variant)
    if variant is None:
        return 2
    out = Path(args.out) if args.out is not None else campaign_dir(variant)
    try:
        res = multirotor_report(out, matlab_csv=matlab, figures=not args.no_figures)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    written = [str(res[k]) for k in ("table1", "cdf", "matlab_comparison", "matlab_scatter", "summary") if res[k]]
    print("wrote " + ", ".join(written))
    if res["note"]:
        print(res["note"])
    for label in ("all runs", "authors' filter"):
        rows = res["rows"][label]
        if not rows:
            continue
        print(f"{label}:")
        for row in rows:
            st, pr = row["stats"], row["paired"]
            mean = f"{st['mean']:.2f}" if st["n"] else "-"
            diff = (
                f"  diff vs Pessimism {pr['mean']:+.2f} (SE {pr['se']:.2f}, n {pr['n']})" if pr and pr["n"] > 1 else ""
            )
            print(f"  {row['strategy']:10s} n {st['n']:3d}  mean {mean:>8s}{diff}")
    return 0


def _run_compare(args: argparse.Namespace, matlab) -> int:
    """``verimpc report multirotor --compare VARIANT...``."""
    from verimpc.experiments import compare_report, parse_variant

    try:
        variants = [parse_variant(v) for v in args.compare]
    except ValueError as exc:
        print(f"error: --compare: {exc}", file=sys.stderr)
        return 2
    try:
        from verimpc.experiments import parse_seeds

        seeds = parse_seeds(args.seeds) if args.seeds is not None else None
        res = compare_report(
            variants,
            root=args.root,
            out=args.report_dir,
            matlab_csv=matlab,
            figures=not args.no_figures,
            seed=args.seed,
            seeds=seeds,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    written = [res["markdown"], res["csv"], res["summary"], *res["figures"].values()]
    print("wrote " + ", ".join(str(p) for p in written))
    for name, tables in res["results"].items():
        block = tables["all runs"]
        means = ", ".join(
            f"{s} {row['stats']['mean']:.2f}" if row["stats"]["n"] else f"{s} -"
            for s, row in block["strategies"].items()
        )
        diffs = ", ".join(
            f"{d} - Pes {p['mean']:+.2f} [{p['ci'][0]:+.2f}, {p['ci'][1]:+.2f}]"
            for d, p in block["paired"].items()
            if p and p["n"] > 1
        )
        print(f"  {name}: {means}; {diffs}")
    acc = res["acceptance"]
    if acc:
        print(f"  authors variant acceptance: {'PASSED' if acc['passed'] else 'not reached'}")
    return 0
