"""Table 1 explained: the multirotor campaigns of several variants side by side.

:func:`compare_report` reads the campaign of every requested
:class:`~verimpc.experiments.Variant` (``campaign_dir(variant, root)`` or a given
directory) and writes into ``out``

* ``compare.md``: an overview (one row per variant, the authors' MATLAB costs and the
  paper's Table 1 beside them) and one table per variant;
* ``compare.csv``: one row per (variant, strategy) with every number of the tables;
* ``cdf_<variant>.png``: the empirical CDFs of the incurred cost per variant (Fig. 4),
  with the authors' CDFs of the same strategies dashed;
* ``summary.json``.

Per variant and strategy: runs, reached / infeasible / partial (ended by a group mate's
break, ``failure=authors``) / max-steps counts; mean, median and sample std (N - 1) over
the runs that reached the goal; ``mean (all)``, the plain mean of every recorded cost
(partial costs and 0.00 included: the authors' own computation); the paired differences
``Opt2 - Pessimism`` and ``Opt4 - Pessimism`` over the seeds where both reached the goal,
with the standard error and a paired percentile-bootstrap 95 % interval (resampling seeds,
10 000 resamples, seeded); and the per-seed agreement with the authors' costs
(``verimpc/data/matlab_costs_seeds501-600.csv``): Spearman's rank correlation
(:func:`scipy.stats.spearmanr`) and the median absolute difference over the seeds where
both sides reached the goal.  Everything is given without and with the authors' filter
(a seed is dropped when any of Opt4, Pessimism, Best costs < 0.001 or Best is not the
smallest of the three); for the agreement the filter keeps the seeds that pass it on
both sides.  The authors' side of every number is computed over the same seeds.

Acceptance of the ``authors`` variant (the authors' code re-created): mean Pessimism and
Opt2 within 15 % of the authors' 141.9 and 124.4, and per-seed Spearman >= 0.5 for both.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as _st

from .campaign import DEFAULT_OUT, campaign_dir, load_runs
from .report import (
    PAPER_TABLE1,
    Outcome,
    Table,
    _f,
    _figure,
    _json_safe,
    _seed_ranges,
    authors_filter,
    cost_statistics,
    find_matlab_csv,
    load_matlab_costs,
    outcomes_from_records,
)
from .variants import parse_variant

__all__ = [
    "compare_report",
    "paired_bootstrap",
    "matlab_agreement",
    "variant_tables",
    "TARGETS",
    "COMPARE_STRATEGIES",
    "BOOTSTRAP_RESAMPLES",
]

log = logging.getLogger("verimpc.experiments")

#: The strategies of the comparison (Table 1's Pessimism, Opt2 and Opt4, and Best).
COMPARE_STRATEGIES = ("Pessimism", "Opt2", "Opt4", "Best")
#: Target means of the ``authors`` variant (the authors' costs: Pessimism over the
#: seeds 501-600 that reached the goal, Opt2 as in Table 1), tolerance and Spearman floor.
TARGETS = {"Pessimism": 141.9, "Opt2": 124.4, "tolerance": 0.15, "spearman": 0.5}
BOOTSTRAP_RESAMPLES = 10_000
_DIFFS = ("Opt2", "Opt4")
_LABELS = ("all runs", "authors' filter")


def paired_bootstrap(a: Any, b: Any, *, level: float = 0.95, seed: int = 0) -> dict:
    """Paired difference ``a - b`` (1-D, same seeds): ``n``, ``mean``, ``se`` (sd/sqrt(n))
    and the percentile-bootstrap interval ``ci`` of the mean (resampling the pairs,
    :data:`BOOTSTRAP_RESAMPLES` resamples, ``numpy.random.default_rng(seed)``)."""
    d = np.asarray(a, dtype=float).reshape(-1) - np.asarray(b, dtype=float).reshape(-1)
    n = int(d.size)
    out: dict[str, Any] = {"n": n, "mean": math.nan, "se": math.nan, "ci": [math.nan, math.nan], "level": level}
    if n == 0:
        return out
    out["mean"] = float(np.mean(d))
    if n < 2:
        return out
    out["se"] = float(np.std(d, ddof=1) / math.sqrt(n))
    if np.all(d == d[0]):
        out["ci"] = [float(d[0]), float(d[0])]
        return out
    res = _st.bootstrap(
        (d,),
        np.mean,
        confidence_level=level,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    out["ci"] = [float(res.confidence_interval.low), float(res.confidence_interval.high)]
    return out


def matlab_agreement(ours: Table, matlab: Table, name: str, seeds: Sequence[int] | None = None) -> dict:
    """Per-seed agreement of strategy ``name`` with the authors' costs over ``seeds``
    (default: all common seeds) where both reached the goal: ``n``, Spearman's ``rho``
    (NaN below 3 pairs or without spread), ``median_abs_diff``, ``median_diff`` (ours -
    theirs)."""
    a, b = ours.get(name, {}), matlab.get(name, {})
    keep = None if seeds is None else set(seeds)
    both = [s for s in sorted(set(a) & set(b)) if (keep is None or s in keep) and a[s].reached and b[s].reached]
    x = np.array([a[s].cost for s in both], dtype=float)
    y = np.array([b[s].cost for s in both], dtype=float)
    rho = math.nan
    if len(both) >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
        rho = float(_st.spearmanr(x, y).statistic)
    return {
        "n": len(both),
        "rho": rho,
        "median_abs_diff": float(np.median(np.abs(x - y))) if both else math.nan,
        "median_diff": float(np.median(x - y)) if both else math.nan,
    }


def _strategy_row(runs: Mapping[int, Outcome], seeds: set[int] | None) -> dict:
    sel = {s: o for s, o in runs.items() if seeds is None or s in seeds}
    ok = [o.cost for o in sel.values() if o.reached]
    return {
        "runs": len(sel),
        "reached": len(ok),
        "infeasible": sum(o.failure == "infeasible" for o in sel.values()),
        "partial": sum(o.failure == "partial" for o in sel.values()),
        "max_steps": sum(o.failure == "max-steps" for o in sel.values()),
        "stats": cost_statistics(ok),
        "mean_all": float(np.mean([o.cost for o in sel.values()])) if sel else math.nan,
    }


def _paired(table: Table, name: str, seeds: set[int] | None, seed: int) -> dict | None:
    ref, runs = table.get("Pessimism", {}), table.get(name, {})
    if not ref or not runs:
        return None
    pairs = [
        s for s in sorted(runs) if s in ref and runs[s].reached and ref[s].reached and (seeds is None or s in seeds)
    ]
    return paired_bootstrap([runs[s].cost for s in pairs], [ref[s].cost for s in pairs], seed=seed)


def variant_tables(table: Table, matlab: Table | None, *, seed: int = 0) -> dict:
    """Every number of one variant's tables (see the module docstring).

    Parameters
    ----------
    table : ``{strategy: {seed: Outcome}}``
        The variant's campaign.
    matlab : ``{strategy: {seed: Outcome}}`` or None
        The authors' costs (the same statistics are computed on their side over this
        variant's seeds).
    seed : int
        Seed of the bootstrap.
    """
    seeds = sorted(set().union(*[set(v) for v in table.values()])) if table else []
    kept, _dropped = authors_filter(table)
    out: dict[str, Any] = {"seeds": seeds, "kept": kept}
    m_kept: list[int] = []
    if matlab:
        m_all = authors_filter(matlab)[0]
        m_kept = [s for s in m_all if s in set(seeds)]
        out["matlab_kept"] = m_kept
    for label in _LABELS:
        sel = None if label == "all runs" else set(kept)
        m_sel = set(seeds) if label == "all runs" else set(m_kept)
        block: dict[str, Any] = {"strategies": {}, "paired": {}, "matlab_paired": {}}
        for name in table:
            row = _strategy_row(table[name], sel)
            if matlab and name in matlab:
                row["matlab"] = _strategy_row(matlab[name], m_sel)
                agree_seeds = None if label == "all runs" else sorted(set(kept) & set(m_kept))
                row["agreement"] = matlab_agreement(
                    {name: {s: o for s, o in table[name].items() if s in set(seeds)}},
                    matlab,
                    name,
                    agree_seeds,
                )
            block["strategies"][name] = row
        for name in _DIFFS:
            if name in table:
                block["paired"][name] = _paired(table, name, sel, seed)
            if matlab and name in matlab:
                block["matlab_paired"][name] = _paired(matlab, name, m_sel, seed)
        out[label] = block
    return out


def _ci(p: dict | None) -> str:
    if not p or not p["n"]:
        return "-"
    return f"{_f(p['mean'])} ({_f(p['se'])}) [{_f(p['ci'][0])}, {_f(p['ci'][1])}], n {p['n']}"


def _acceptance(res: dict) -> dict:
    """The acceptance test of the authors' re-creation on one variant's tables."""
    block = res["all runs"]["strategies"]
    verdict: dict[str, Any] = {}
    ok = True
    for name in ("Pessimism", "Opt2"):
        row = block.get(name)
        if row is None:
            verdict[name] = "missing"
            ok = False
            continue
        mean = row["stats"]["mean"]
        target = TARGETS[name]
        rel = (mean - target) / target if math.isfinite(mean) else math.nan
        rho = row.get("agreement", {}).get("rho", math.nan)
        within = math.isfinite(rel) and abs(rel) <= TARGETS["tolerance"]
        corr = math.isfinite(rho) and rho >= TARGETS["spearman"]
        verdict[name] = {"mean": mean, "target": target, "relative": rel, "within": within, "rho": rho, "rho_ok": corr}
        ok = ok and within and corr
    verdict["passed"] = ok
    return verdict


def _variant_md(name: str, directory: Path, res: dict, config: dict, codes: list[str]) -> list[str]:
    v = parse_variant(config.get("settings", {}).get("variant", {}).get("switches", {}) or name)
    sound = "sound (every applied plan certified with sound GP bounds)" if v.sound else "**not sound**"
    lines = [
        f"## Variant `{name}`",
        "",
        f"Campaign `{directory}`: {len(res['seeds'])} seeds ({_seed_ranges(res['seeds'])}); switches "
        + ", ".join(f"{k} = {val}" for k, val in v.to_dict()["switches"].items())
        + f"; {sound}; code version(s) {', '.join(f'`{c}`' for c in codes)}"
        + (" (**mixed**)" if len(codes) > 1 else "")
        + ".",
        "",
    ]
    for label in _LABELS:
        block = res[label]
        if label == "all runs":
            lines += ["### All runs (no filter)", ""]
        else:
            lines += [
                f"### With the authors' filter (ours: {len(res['kept'])} seeds kept; authors: "
                f"{len(res.get('matlab_kept', []))})",
                "",
            ]
        lines += [
            "| strategy | runs | reached | infeasible | partial | max-steps | mean | median | std | mean (all) "
            "| authors: mean | median | std | mean (all) | Spearman rho (n) | median abs diff |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for sname, row in block["strategies"].items():
            st = row["stats"]
            m = row.get("matlab")
            ag = row.get("agreement")
            m_cells = (
                f"{_f(m['stats']['mean'])} | {_f(m['stats']['median'])} | {_f(m['stats']['std'])} | {_f(m['mean_all'])}"
                if m
                else "- | - | - | -"
            )
            a_cells = f"{_f(ag['rho'], 3)} ({ag['n']}) | {_f(ag['median_abs_diff'])}" if ag else "- | -"
            lines.append(
                f"| {sname} | {row['runs']} | {row['reached']} | {row['infeasible']} | {row['partial']} | "
                f"{row['max_steps']} | {_f(st['mean'])} | {_f(st['median'])} | {_f(st['std'])} | "
                f"{_f(row['mean_all'])} | {m_cells} | {a_cells} |"
            )
        lines += [
            "",
            "| paired difference | ours: mean (SE) [bootstrap 95 % CI], pairs | authors: mean (SE) [95 % CI], pairs |",
            "|---|---|---|",
        ]
        for dname in _DIFFS:
            if dname in block["paired"] or dname in block["matlab_paired"]:
                lines.append(
                    f"| {dname} - Pessimism | {_ci(block['paired'].get(dname))} | "
                    f"{_ci(block['matlab_paired'].get(dname))} |"
                )
        lines.append("")
    lines += [f"Figure: `cdf_{_slug(name)}.png`.", ""]
    return lines


def _slug(name: str) -> str:
    return name.replace("=authors", "").replace("+", "_")


def _cdf(table: Table, matlab: Table | None, path: Path, title: str) -> None:
    from ..plotting.montecarlo import plot_cost_cdf, strategy_style

    fig, axes = _figure(6.6, 4.6, 1, 1)
    ax = axes[0][0]
    seeds = set().union(*[set(v) for v in table.values()]) if table else set()
    costs = {s: [o.cost for o in runs.values() if o.reached] for s, runs in table.items()}
    plot_cost_cdf(costs, ax=ax, title=title)
    if matlab:
        for name in table:
            if name not in matlab:
                continue
            x = np.sort([o.cost for s, o in matlab[name].items() if o.reached and s in seeds])
            if x.size:
                style = strategy_style(name)
                ax.step(
                    np.concatenate([[x[0]], x]),
                    np.concatenate([[0.0], np.arange(1, x.size + 1) / x.size]),
                    where="post",
                    color=style["color"],
                    linewidth=1.0,
                    linestyle=":",
                    alpha=0.9,
                    label=f"{name}, authors (n={x.size})",
                )
        ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def _overview_md(results: dict, matlab_res: dict | None) -> list[str]:
    lines = [
        "| variant | sound | Pessimism | Opt2 | Opt4 | Best | Opt2 - Pes [95 % CI] | Opt4 - Pes [95 % CI] | "
        "rho Pes | rho Opt2 | rho Best | reached Pes/Opt2/Opt4/Best |",
        "|---|---|---:|---:|---:|---:|---|---|---:|---:|---:|---|",
    ]

    def row(label: str, res: dict, sound: str, agreement: bool) -> str:
        block = res["all runs"]
        st = block["strategies"]

        def mean(n: str) -> str:
            return _f(st[n]["stats"]["mean"]) if n in st else "-"

        def rho(n: str) -> str:
            return _f(st[n].get("agreement", {}).get("rho"), 2) if agreement and n in st else "-"

        def diff(n: str) -> str:
            p = block["paired"].get(n)
            return f"{_f(p['mean'])} [{_f(p['ci'][0])}, {_f(p['ci'][1])}]" if p and p["n"] else "-"

        reached = "/".join(str(st[n]["reached"]) if n in st else "-" for n in COMPARE_STRATEGIES)
        return (
            f"| {label} | {sound} | {mean('Pessimism')} | {mean('Opt2')} | {mean('Opt4')} | {mean('Best')} | "
            f"{diff('Opt2')} | {diff('Opt4')} | {rho('Pessimism')} | {rho('Opt2')} | {rho('Best')} | {reached} |"
        )

    for name, entry in results.items():
        v = entry["variant"]
        lines.append(row(f"`{name}`", entry["tables"], "yes" if v.sound else "no", True))
    if matlab_res is not None:
        lines.append(row("authors' MATLAB costs (same seeds)", matlab_res, "no", False))
    lines.append(
        f"| paper, Table 1 (113 filtered runs) | no | {PAPER_TABLE1['Pessimism'][1]:.2f} | "
        f"{PAPER_TABLE1['Opt2'][1]:.2f} | {PAPER_TABLE1['Opt4'][1]:.2f} | - | -16.5 (SE 7.4) | - | - | - | - | - |"
    )
    return lines


def compare_report(
    variants: Sequence[Any],
    root: Any = DEFAULT_OUT,
    out: Any = None,
    *,
    matlab_csv: Any = "auto",
    dirs: dict[str, Any] | None = None,
    strategies: Sequence[str] | None = COMPARE_STRATEGIES,
    figures: bool = True,
    seed: int = 0,
    seeds: Sequence[int] | None = None,
) -> dict[str, Any]:
    """Write the variant comparison (see the module docstring) and return its numbers.

    Parameters
    ----------
    variants : sequence of Variant or str
        Variant names (:func:`~verimpc.experiments.variants.parse_variant`), in table order.
    root : path
        Root of the campaigns: variant ``v`` is read from :func:`campaign_dir` ``(v, root)``.
    out : path, optional
        Output directory (default ``root/compare``).
    matlab_csv : path, "auto" or None
        The authors' per-seed costs (:func:`~verimpc.experiments.find_matlab_csv`).
    dirs : dict, optional
        ``{variant name: directory}`` overriding :func:`campaign_dir`.
    strategies : sequence of str, optional
        Restrict the tables to these strategies (default :data:`COMPARE_STRATEGIES`;
        None: every strategy of the campaigns).
    figures : bool
        Write the CDF PNGs.
    seed : int
        Bootstrap seed.
    seeds : sequence of int, optional
        Use only the records of these seeds (e.g. the seeds every variant ran, so that the
        variants are compared on the same wind fields).

    Returns
    -------
    dict
        ``{"markdown", "csv", "summary", "figures", "results", "acceptance"}``.

    Raises
    ------
    ValueError
        An unknown variant, a variant without records, or a directory holding another
        variant's campaign.
    """
    if not variants:
        raise ValueError("compare_report needs at least one variant")
    parsed = [parse_variant(v) for v in variants]
    names = list(dict.fromkeys(v.name for v in parsed))
    csv_path = find_matlab_csv(matlab_csv)
    matlab_full = load_matlab_costs(csv_path) if csv_path is not None else None
    out_dir = Path(root) / "compare" if out is None else Path(out)
    keep_seeds = None if seeds is None else {int(x) for x in seeds}
    results: dict[str, Any] = {}
    all_seeds: set[int] = set()
    for v in parsed:
        if v.name in results:
            continue
        directory = Path((dirs or {}).get(v.name, campaign_dir(v, root)))
        records = load_runs(directory)
        if keep_seeds is not None:
            records = [r for r in records if int(r["seed"]) in keep_seeds]
        if not records:
            raise ValueError(
                f"variant {v.name!r}: no campaign records in {directory} (run `verimpc montecarlo multirotor "
                f"--variant {v.name}` first)"
            )
        config_path = directory / "config.json"
        config = json.loads(config_path.read_text()) if config_path.exists() else {}
        recorded = {str(r.get("variant", "ours")) for r in records}
        if recorded != {v.name}:
            raise ValueError(f"{directory} holds records of variant(s) {sorted(recorded)}, not {v.name!r}")
        table = outcomes_from_records(records)
        if strategies is not None:
            table = {s: runs for s, runs in table.items() if s in set(strategies)}
        all_seeds |= set().union(*[set(r) for r in table.values()]) if table else set()
        matlab = {s: r for s, r in matlab_full.items() if s in table} if matlab_full else None
        tables = variant_tables(table, matlab, seed=seed)
        results[v.name] = {
            "variant": v,
            "directory": directory,
            "tables": tables,
            "table": table,
            "matlab": matlab,
            "config": config,
            "codes": sorted({str(r.get("code")) for r in records}),
        }
    matlab_res = None
    if matlab_full:
        names_m = [s for s in (strategies or list(matlab_full)) if s in matlab_full]
        m_table = {s: {k: o for k, o in matlab_full[s].items() if k in all_seeds} for s in names_m}
        matlab_res = variant_tables(m_table, None, seed=seed)

    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Table 1 explained: the multirotor Monte Carlo under each variant",
        "",
        "Each variant switches ingredients of verimpc's closed loop to the authors' MATLAB planner "
        "(`verimpc.experiments.variants`). Means, medians and std are over the runs that reached the goal; "
        "`mean (all)` is the plain mean of every recorded cost (partial costs and 0.00 included, the authors' "
        "computation). Paired differences are over the seeds where both strategies reached the goal, with the "
        "standard error and a paired percentile-bootstrap 95 % interval (10 000 resamples of the seeds, "
        f"seed {seed}). rho = Spearman's rank correlation of the per-seed costs with the authors' over the seeds "
        "where both reached the goal. The authors' costs are summarised over the same seeds.",
        "",
        "## Overview (all runs, no filter)",
        "",
    ]
    lines += _overview_md(results, matlab_res)
    acceptance = {}
    if "authors" in results and matlab_full:
        acceptance = _acceptance(results["authors"]["tables"])
        lines += ["", "Acceptance of the `authors` variant (mean within 15 % of the authors' and Spearman >= 0.5):"]
        for n in ("Pessimism", "Opt2"):
            a = acceptance[n]
            if isinstance(a, dict):
                lines.append(
                    f"- {n}: mean {_f(a['mean'])} vs {a['target']} ({_f(100 * a['relative'], 1)} %, "
                    f"{'within' if a['within'] else 'outside'} 15 %), rho {_f(a['rho'], 3)} "
                    f"({'>=' if a['rho_ok'] else '<'} 0.5)"
                )
            else:
                lines.append(f"- {n}: {a}")
        lines.append(f"- verdict: {'PASSED' if acceptance['passed'] else 'not reached'}")
    lines.append("")
    figures_out: dict[str, Path] = {}
    for name, entry in results.items():
        lines += _variant_md(name, entry["directory"], entry["tables"], entry["config"], entry["codes"])
        if figures:
            path = out_dir / f"cdf_{_slug(name)}.png"
            _cdf(entry["table"], entry["matlab"], path, f"variant {name}")
            figures_out[name] = path
    md_path = out_dir / "compare.md"
    md_path.write_text("\n".join(lines))

    csv_rows = []
    for name, entry in results.items():
        for label in _LABELS:
            block = entry["tables"][label]
            for sname, row in block["strategies"].items():
                ag = row.get("agreement", {})
                m = row.get("matlab", {})
                pr = block["paired"].get(sname) or {}
                csv_rows.append(
                    {
                        "variant": name,
                        "selection": label,
                        "strategy": sname,
                        "runs": row["runs"],
                        "reached": row["reached"],
                        "infeasible": row["infeasible"],
                        "partial": row["partial"],
                        "max_steps": row["max_steps"],
                        "mean": row["stats"]["mean"],
                        "median": row["stats"]["median"],
                        "std": row["stats"]["std"],
                        "mean_all": row["mean_all"],
                        "diff_vs_pessimism": pr.get("mean", math.nan),
                        "diff_se": pr.get("se", math.nan),
                        "diff_ci_lo": (pr.get("ci") or [math.nan])[0],
                        "diff_ci_hi": (pr.get("ci") or [math.nan, math.nan])[1],
                        "diff_pairs": pr.get("n", 0),
                        "authors_mean": (m.get("stats") or {}).get("mean", math.nan),
                        "authors_median": (m.get("stats") or {}).get("median", math.nan),
                        "spearman": ag.get("rho", math.nan),
                        "spearman_n": ag.get("n", 0),
                        "median_abs_diff": ag.get("median_abs_diff", math.nan),
                    }
                )
    csv_path_out = out_dir / "compare.csv"
    with open(csv_path_out, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(csv_rows[0]) if csv_rows else ["variant"])
        writer.writeheader()
        for r in csv_rows:
            writer.writerow({k: (f"{v:.4f}" if isinstance(v, float) and math.isfinite(v) else v) for k, v in r.items()})
    summary = {
        "variants": {
            name: {
                "switches": e["variant"].to_dict(),
                "directory": str(e["directory"]),
                "codes": e["codes"],
                "tables": e["tables"],
            }
            for name, e in results.items()
        },
        "matlab": {"csv": str(csv_path) if csv_path else None, "tables": matlab_res},
        "acceptance": acceptance,
        "targets": TARGETS,
        "bootstrap": {"resamples": BOOTSTRAP_RESAMPLES, "seed": seed, "method": "percentile"},
    }
    summary_path = out_dir / "summary.json"
    summary_path.write_text(json.dumps(_json_safe(summary), indent=1, sort_keys=True) + "\n")
    return {
        "markdown": md_path,
        "csv": csv_path_out,
        "summary": summary_path,
        "figures": figures_out,
        "results": {n: e["tables"] for n, e in results.items()},
        "matlab": matlab_res,
        "acceptance": acceptance,
        "names": names,
    }
