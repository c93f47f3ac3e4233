"""Table 1, Fig. 4 and the comparison with the authors' MATLAB costs (Sec. 8.2).

:func:`multirotor_report` reads a campaign (``runs.jsonl`` of
:func:`~verimpc.experiments.multirotor_campaign`) and writes

* ``table1.md``: per strategy (the seven Optimistic variants, Pessimism and Best) the
  mean, sample standard deviation (N - 1), median and count of the incurred cost, the
  reached/failed counts and the paired difference to Pessimism with its standard error
  and t statistic, without and with the authors' filter;
* ``cdf.png``: the empirical CDFs of the incurred cost (Fig. 4), without and with the filter;
* ``matlab_comparison.md`` and ``matlab_scatter.png``: the same statistics computed on the
  authors' per-seed costs (``matlab_costs_seeds501-600.csv``) beside ours, and a per-seed
  scatter, when that file is available;
* ``summary.json``: every number of the tables.

Treatment of failed runs
------------------------
A run *fails* when it did not reach the goal: ``"infeasible"`` (no acceptable plan and no
stored move left) or ``"max-steps"``.  The cost statistics are over the runs that reached
the goal (a failed run's cost is a partial cost, not the cost of reaching the goal), the
paired differences over the seeds where *both* strategies reached it, and the tables give
the counts.  The column "mean (all)" is the mean over every run including the partial
costs of failed runs (how the authors' script treated them).

In the MATLAB file a cost of 0.00 marks a strategy that was infeasible at its first step;
its ``break`` also ended the other two strategies of the same script in that run, whose
costs are then partial (docs/reference/case_studies.md §6 item 9).  So a MATLAB entry counts as failed
when it or another strategy of its script is 0.00 in that row (scripts: (Pes, Opt4, Best),
(Opt3, Opt2, Opt5), (Opt05, Opt1, Opt01)); non-reached runs at the 100-step limit cannot
be recognised there.

The authors' filter (docs/reference/case_studies.md §3)
----------------------------------------
A seed is dropped when any of (Opt4, Pessimism, Best) cost < 0.001 or Best is not the
smallest of the three (ties keep the seed); it is applied to the raw costs (partial costs
included), and a seed lacking one of the three runs is dropped as incomplete.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as _st

from ..algorithms.strategies import STRATEGIES
from .campaign import DEFAULT_OUT, load_runs

__all__ = [
    "multirotor_report",
    "Outcome",
    "outcomes_from_records",
    "load_matlab_costs",
    "authors_filter",
    "summarize",
    "cost_statistics",
    "paired_statistics",
    "find_matlab_csv",
    "PAPER_TABLE1",
    "MATLAB_CSV_NAME",
    "MATLAB_CSV",
    "FILTER_STRATEGIES",
]

log = logging.getLogger("verimpc.experiments")

MATLAB_CSV_NAME = "matlab_costs_seeds501-600.csv"
#: The authors' per-seed costs of their Monte Carlo (seeds 501-600, columns ``seed, Pes, Opt5, ..., Best``),
#: shipped with verimpc as package data (``verimpc/data/``).
MATLAB_CSV = Path(__file__).resolve().parents[1] / "data" / MATLAB_CSV_NAME
#: Table 1 of the paper: strategy -> (1 - eta_o label, mean, std) over 113 filtered runs.
PAPER_TABLE1 = {
    "Pessimism": (">= 0.99", 140.97, 77.88),
    "Opt5": (">= 0.5", 144.72, 85.69),
    "Opt4": (">= 0.4", 136.20, 70.70),
    "Opt3": (">= 0.3", 136.34, 70.89),
    "Opt2": (">= 0.2", 124.44, 57.60),
    "Opt1": (">= 0.1", 136.50, 81.89),
    "Opt05": (">= 0.05", 139.72, 85.01),
    "Opt01": (">= 0.01", 140.21, 84.11),
}
#: The strategies the authors' filter looks at (their script 1).
FILTER_STRATEGIES = ("Opt4", "Pessimism", "Best")
_MATLAB_COLUMNS = {
    "Pes": "Pessimism",
    "Opt5": "Opt5",
    "Opt4": "Opt4",
    "Opt3": "Opt3",
    "Opt2": "Opt2",
    "Opt1": "Opt1",
    "Opt05": "Opt05",
    "Opt01": "Opt01",
    "Best": "Best",
}
_MATLAB_SCRIPTS = (("Pessimism", "Opt4", "Best"), ("Opt3", "Opt2", "Opt5"), ("Opt05", "Opt1", "Opt01"))
_ZERO = 1e-3


@dataclass(frozen=True)
class Outcome:
    """The outcome of one (seed, strategy) run.

    Attributes
    ----------
    cost : float
        Incurred cost (partial when the run failed).
    reached : bool
        The run reached the goal (MATLAB: the entry is not recognisably failed).
    failure : str or None
        ``"infeasible"``, ``"max-steps"``, ``"partial"`` (MATLAB) or None.
    """

    cost: float
    reached: bool
    failure: str | None = None


Table = Mapping[str, Mapping[int, Outcome]]


def _order(names: Sequence[str]) -> list[str]:
    known = [s for s in STRATEGIES if s in names]
    return known + sorted(s for s in names if s not in STRATEGIES)


def outcomes_from_records(records: Sequence[dict]) -> dict[str, dict[int, Outcome]]:
    """``{strategy: {seed: Outcome}}`` from campaign records."""
    table: dict[str, dict[int, Outcome]] = {}
    for r in records:
        table.setdefault(str(r["strategy"]), {})[int(r["seed"])] = Outcome(
            float(r["cost"]), bool(r["reached"]), r.get("failure")
        )
    return {s: dict(sorted(table[s].items())) for s in _order(list(table))}


def find_matlab_csv(path: Any = "auto") -> Path | None:
    """The MATLAB cost file: for ``"auto"`` the copy shipped with verimpc (:data:`MATLAB_CSV`),
    else ``path`` itself; None when ``path`` is None or the file does not exist."""
    if path is None:
        return None
    p = MATLAB_CSV if path == "auto" else Path(path)
    return p if p.is_file() else None


def load_matlab_costs(path: Any) -> dict[str, dict[int, Outcome]]:
    """The authors' per-seed costs as ``{strategy: {seed: Outcome}}`` (failed entries
    marked as described in the module docstring)."""
    path = Path(path)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "seed" not in rows[0]:
        raise ValueError(f"{path}: expected a CSV with a 'seed' column and the columns {list(_MATLAB_COLUMNS)}")
    missing = [c for c in _MATLAB_COLUMNS if c not in rows[0]]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}")
    table: dict[str, dict[int, Outcome]] = {s: {} for s in _MATLAB_COLUMNS.values()}
    for row in rows:
        seed = int(row["seed"])
        costs = {_MATLAB_COLUMNS[c]: float(row[c]) for c in _MATLAB_COLUMNS}
        for script in _MATLAB_SCRIPTS:
            broken = any(costs[s] < _ZERO for s in script)
            for s in script:
                if costs[s] < _ZERO:
                    table[s][seed] = Outcome(costs[s], False, "infeasible")
                elif broken:
                    table[s][seed] = Outcome(costs[s], False, "partial")
                else:
                    table[s][seed] = Outcome(costs[s], True, None)
    return {s: dict(sorted(v.items())) for s, v in table.items()}


def authors_filter(table: Table) -> tuple[list[int], dict[int, str]]:
    """Seeds kept by the authors' filter and ``{dropped seed: reason}``."""
    seeds = sorted(set().union(*[set(v) for v in table.values()])) if table else []
    kept, dropped = [], {}
    for seed in seeds:
        outs = {s: table.get(s, {}).get(seed) for s in FILTER_STRATEGIES}
        costs = {s: o.cost for s, o in outs.items() if o is not None}
        if len(costs) < len(FILTER_STRATEGIES):
            dropped[seed] = "incomplete (needs Opt4, Pessimism and Best)"
            continue
        zero = [s for s, c in costs.items() if c < _ZERO]
        if zero:
            dropped[seed] = f"cost < 0.001: {', '.join(zero)}"
        elif costs["Best"] > min(costs["Opt4"], costs["Pessimism"]):
            dropped[seed] = "Best is not the smallest of (Opt4, Pessimism, Best)"
        else:
            kept.append(seed)
    return kept, dropped


def cost_statistics(values: Any) -> dict:
    """``n``, ``mean``, ``std`` (N - 1), ``median``, ``min``, ``max`` of 1-D ``values``."""
    x = np.asarray(values, dtype=float).reshape(-1)
    n = int(x.size)
    return {
        "n": n,
        "mean": float(np.mean(x)) if n else math.nan,
        "std": float(np.std(x, ddof=1)) if n > 1 else math.nan,
        "median": float(np.median(x)) if n else math.nan,
        "min": float(np.min(x)) if n else math.nan,
        "max": float(np.max(x)) if n else math.nan,
    }


def paired_statistics(a: Any, b: Any) -> dict:
    """Paired difference ``a - b``: ``n``, ``mean``, standard error ``se``, ``t``, two-sided
    ``p`` (Student t, n - 1 degrees of freedom)."""
    d = np.asarray(a, dtype=float).reshape(-1) - np.asarray(b, dtype=float).reshape(-1)
    n = int(d.size)
    mean = float(np.mean(d)) if n else math.nan
    se = float(np.std(d, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    if n > 1 and se > 0:
        t = mean / se
        p = float(2 * _st.t.sf(abs(t), n - 1))
    elif n > 1:  # identical costs: no spread
        t, p = (0.0, 1.0) if mean == 0 else (math.copysign(math.inf, mean), 0.0)
    else:
        t = p = math.nan
    return {"n": n, "mean": mean, "se": se, "t": float(t), "p": p}


def summarize(table: Table, seeds: Sequence[int] | None = None, reference: str = "Pessimism") -> list[dict]:
    """One row of statistics per strategy (see the module docstring) over ``seeds``
    (default: every seed of the table)."""
    rows = []
    ref = table.get(reference, {})
    for name, runs in table.items():
        sel = {s: o for s, o in runs.items() if seeds is None or s in set(seeds)}
        ok = [o.cost for o in sel.values() if o.reached]
        row = {
            "strategy": name,
            "runs": len(sel),
            "reached": len(ok),
            "infeasible": sum(o.failure == "infeasible" for o in sel.values()),
            "max_steps": sum(o.failure == "max-steps" for o in sel.values()),
            "partial": sum(o.failure == "partial" for o in sel.values()),
            "failed": len(sel) - len(ok),
            "stats": cost_statistics(ok),
            "mean_all": float(np.mean([o.cost for o in sel.values()])) if sel else math.nan,
        }
        if name != reference and ref:
            pairs = [s for s, o in sel.items() if o.reached and s in ref and ref[s].reached]
            row["paired"] = paired_statistics([sel[s].cost for s in pairs], [ref[s].cost for s in pairs])
        else:
            row["paired"] = None
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------- formatting
def _f(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}f}"


def _prob_label(name: str) -> str:
    s = STRATEGIES.get(name)
    if s is None:
        return "-"
    if s.kind == "true":
        return "true wind"
    if s.min_probability is None:
        return f"{float(np.round(2 * _st.norm.cdf(s.beta_max) - 1, 4)):g} (beta = {s.beta_max:g})"
    return f">= {s.min_probability:g}"


def _table_md(rows: Sequence[dict]) -> list[str]:
    lines = [
        "| strategy | 1 - eta_o | runs | reached | infeasible | max-steps | mean | std | median | mean (all) "
        "| diff vs Pessimism | SE | t | pairs |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        st, pr = r["stats"], r["paired"]
        lines.append(
            f"| {r['strategy']} | {_prob_label(r['strategy'])} | {r['runs']} | {r['reached']} | "
            f"{r['infeasible']} | {r['max_steps']} | {_f(st['mean'])} | {_f(st['std'])} | "
            f"{_f(st['median'])} | {_f(r['mean_all'])} | "
            + (f"{_f(pr['mean'])} | {_f(pr['se'])} | {_f(pr['t'])} | {pr['n']} |" if pr else "- | - | - | - |")
        )
    return lines


def _seed_ranges(seeds: Iterable[int]) -> str:
    seeds = sorted(set(int(s) for s in seeds))
    if not seeds:
        return "none"
    parts, start, prev = [], seeds[0], seeds[0]
    for s in seeds[1:] + [None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        parts.append(f"{start}-{prev}" if prev > start else f"{start}")
        if s is not None:
            start = prev = s
    return ",".join(parts)


_TREATMENT = (
    "Failed runs (not in the goal: `infeasible` = no acceptable plan and no stored move left, `max-steps` = "
    "step limit) are counted but excluded from mean/std/median, which are over the runs that reached the "
    "goal; `mean (all)` includes the partial costs of failed runs (the authors' treatment). The paired "
    "difference `strategy - Pessimism` (mean, standard error SE = sd/sqrt(n), t = mean/SE) is over the "
    "seeds where both reached the goal (`pairs`). std is the sample standard deviation (N - 1)."
)
_FILTER = (
    "Authors' filter (their MATLAB code, not mentioned in the paper): a seed is dropped when any of (Opt4, "
    "Pessimism, Best) cost < 0.001 or Best is not the smallest of the three (raw costs, partial costs "
    "included; a seed lacking one of the three runs is dropped as incomplete)."
)


def _figure(width: float, height: float, rows: int, cols: int) -> tuple[Any, Any]:
    """A matplotlib Figure not managed by pyplot (works headless, never shown)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    return fig, fig.subplots(rows, cols, squeeze=False)


def _cdf_figure(table: Table, kept: Sequence[int], path: Path, title: str) -> None:
    from ..plotting.montecarlo import plot_cost_cdf

    panels: list[tuple[str, set[int] | None]] = [("all runs", None)]
    if kept:
        panels.append((f"authors' filter ({len(kept)} seeds)", set(kept)))
    fig, axes = _figure(6.4 * len(panels), 4.6, 1, len(panels))
    for ax, (label, keep) in zip(axes[0], panels, strict=True):
        costs = {
            s: [o.cost for seed, o in runs.items() if o.reached and (keep is None or seed in keep)]
            for s, runs in table.items()
        }
        plot_cost_cdf(costs, ax=ax, title=f"{title}: {label}")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def _scatter_figure(ours: Table, matlab: Table, path: Path) -> None:
    from ..plotting.montecarlo import plot_cost_scatter

    names = [s for s in ours if s in matlab]
    cols = 3
    rows = max(1, math.ceil(len(names) / cols))
    fig, axes = _figure(4.0 * cols, 3.8 * rows, rows, cols)
    for ax, name in zip(list(axes.flat)[: len(names)], names, strict=True):
        seeds = sorted(set(ours[name]) & set(matlab[name]))
        x = [ours[name][s].cost for s in seeds]
        y = [matlab[name][s].cost for s in seeds]
        failed = [not (ours[name][s].reached and matlab[name][s].reached) for s in seeds]
        plot_cost_scatter(x, y, failed=failed, ax=ax, title=name)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _agreement(ours: Table, matlab: Table, seeds: Sequence[int] | None) -> list[dict]:
    out = []
    for name in ours:
        if name not in matlab:
            continue
        common = [s for s in sorted(set(ours[name]) & set(matlab[name])) if seeds is None or s in set(seeds)]
        both = [s for s in common if ours[name][s].reached and matlab[name][s].reached]
        x = np.array([ours[name][s].cost for s in both])
        y = np.array([matlab[name][s].cost for s in both])
        row = {"strategy": name, "common": len(common), "both_reached": len(both)}
        if len(both) >= 3 and np.std(x) > 0 and np.std(y) > 0:
            row["pearson"] = float(_st.pearsonr(x, y)[0])
            row["spearman"] = float(_st.spearmanr(x, y)[0])
        else:
            row["pearson"] = row["spearman"] = math.nan
        row["median_diff"] = float(np.median(x - y)) if len(both) else math.nan
        row["within_10pct"] = float(np.mean(np.abs(x - y) <= 0.1 * np.abs(y))) if len(both) else math.nan
        row["paired"] = paired_statistics(x, y) if len(both) else None
        out.append(row)
    return out


def _comparison_md(
    ours: Table, matlab: Table, ours_rows: dict, matlab_rows: dict, agreement: dict, kept: dict, csv_path: Path
) -> list[str]:
    lines = [
        "# Multirotor Monte Carlo: ours vs the authors' MATLAB costs",
        "",
        f"MATLAB costs: `{csv_path}` (seeds {_seed_ranges(next(iter(matlab.values())).keys())}). "
        f"Ours: seeds {_seed_ranges(set().union(*[set(v) for v in ours.values()]))}.",
        "",
        "Statistics as in table1.md: mean/std/median over runs that reached the goal (MATLAB: over entries "
        "not recognisably failed: a 0.00 entry = infeasible at the first step, and the other two strategies "
        "of that script in that row, whose costs are partial because the script's `break` ended them; "
        "MATLAB runs that hit the 100-step limit cannot be recognised); the paired difference vs Pessimism over "
        "the seeds where both reached. `MATLAB mean (all)` is the plain mean of every entry (zeros and partial "
        "costs included), i.e. the authors' own computation on this block.",
        "",
    ]
    for label in ("all runs", "authors' filter"):
        o_rows, m_rows = ours_rows[label], matlab_rows[label]
        if label == "authors' filter":
            lines += [
                f"## With the authors' filter (ours: {len(kept['ours'])} seeds kept, MATLAB: "
                f"{len(kept['matlab'])} seeds kept, both: {len(set(kept['ours']) & set(kept['matlab']))})",
                "",
            ]
        else:
            lines += ["## Without filter", ""]
        lines += [
            "| strategy | ours n | ours mean | ours std | ours median | ours diff vs Pes (SE, t) | MATLAB n | "
            "MATLAB mean | MATLAB std | MATLAB median | MATLAB diff vs Pes (SE, t) | MATLAB mean (all) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        m_by = {r["strategy"]: r for r in m_rows}
        for r in o_rows:
            m = m_by.get(r["strategy"])
            if m is None:
                continue

            def diff(row):
                p = row["paired"]
                return "-" if not p else f"{_f(p['mean'])} ({_f(p['se'])}, {_f(p['t'])})"

            lines.append(
                f"| {r['strategy']} | {r['stats']['n']} | {_f(r['stats']['mean'])} | {_f(r['stats']['std'])} "
                f"| {_f(r['stats']['median'])} | {diff(r)} | {m['stats']['n']} | {_f(m['stats']['mean'])} | "
                f"{_f(m['stats']['std'])} | {_f(m['stats']['median'])} | {diff(m)} | {_f(m['mean_all'])} |"
            )
        lines.append("")
    lines += [
        "## Per-seed agreement (seeds where both reached; no filter)",
        "",
        "| strategy | common seeds | both reached | Pearson r | Spearman rho | median(ours - MATLAB) | "
        "mean(ours - MATLAB) (SE) | within 10 % |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for a in agreement["all runs"]:
        p = a["paired"]
        lines.append(
            f"| {a['strategy']} | {a['common']} | {a['both_reached']} | {_f(a['pearson'], 3)} | "
            f"{_f(a['spearman'], 3)} | {_f(a['median_diff'])} | "
            + (f"{_f(p['mean'])} ({_f(p['se'])})" if p else "-")
            + f" | {_f(100 * a['within_10pct'], 0)} % |"
        )
    both_kept = set(kept["ours"]) & set(kept["matlab"])
    lines += [
        "",
        f"Filter agreement: ours keeps {len(kept['ours'])}, MATLAB keeps {len(kept['matlab'])}, both keep "
        f"{len(both_kept)} of the common seeds.",
        "",
        "Per-seed scatter: `matlab_scatter.png` (open markers: a run that failed on either side).",
        "",
    ]
    return lines


def multirotor_report(
    out: Any = DEFAULT_OUT, matlab_csv: Any = "auto", *, strategies: Sequence[str] | None = None, figures: bool = True
) -> dict[str, Any]:
    """Write ``table1.md``, ``cdf.png``, ``summary.json`` and (when the MATLAB file is
    found) ``matlab_comparison.md`` and ``matlab_scatter.png`` into ``out``.

    Parameters
    ----------
    out : path
        Campaign directory (holding ``runs.jsonl``).
    matlab_csv : path, "auto" or None
        The authors' per-seed costs (see :func:`find_matlab_csv`); None skips the comparison.
    strategies : sequence of str, optional
        Restrict the tables to these strategies.
    figures : bool
        Write the PNG figures.

    Returns
    -------
    dict
        ``{"table1": Path, "cdf": Path or None, "summary": Path, "matlab_comparison": Path or None,
        "matlab_scatter": Path or None, "note": str, "rows": {...}}``.
    """
    out = Path(out)
    records = load_runs(out)
    if not records:
        raise ValueError(f"{out}: no campaign records (run `verimpc montecarlo multirotor --out {out}` first)")
    table = outcomes_from_records(records)
    if strategies is not None:
        table = {s: v for s, v in table.items() if s in set(strategies)}
    config_path = out / "config.json"
    config = json.loads(config_path.read_text()) if config_path.exists() else {}
    settings = config.get("settings", {})
    seeds = sorted(set().union(*[set(v) for v in table.values()]))
    kept, dropped = authors_filter(table)
    rows = {"all runs": summarize(table), "authors' filter": summarize(table, kept) if kept else []}
    codes = sorted({str(r.get("code")) for r in records})

    lines = [
        "# Table 1: planar multirotor Monte Carlo (Sec. 8.2)",
        "",
        f"Source: `{out / 'runs.jsonl'}`: {len(records)} runs, {len(seeds)} seeds ({_seed_ranges(seeds)}), "
        f"strategies {', '.join(table)}.",
        f"Configuration: max_steps = {settings.get('max_steps', '?')}, goal relaxation = "
        f"{settings.get('problem', {}).get('options', {}).get('goal_relaxation', 'authors')}, MPC options = "
        f"`{json.dumps(settings.get('mpc_options', {}), sort_keys=True)}`, config hash "
        f"`{config.get('config_hash', '?')}`, code version(s) {', '.join(f'`{c}`' for c in codes)}"
        + (" (**mixed: the library changed during the campaign**)" if len(codes) > 1 else "")
        + ".",
        "",
        _TREATMENT,
        "",
        "## All runs (no filter)",
        "",
    ]
    lines += _table_md(rows["all runs"])
    lines += ["", f"## With the authors' filter: {len(kept)} of {len(seeds)} seeds kept", "", _FILTER, ""]
    if kept:
        lines += _table_md(rows["authors' filter"])
    else:
        lines.append(
            "No seed passes the filter"
            + (
                " (the campaign lacks Opt4, Pessimism or Best)."
                if any(s not in table for s in FILTER_STRATEGIES)
                else "."
            )
        )
    if dropped:
        reasons: dict[str, list[int]] = {}
        for s, why in dropped.items():
            reasons.setdefault(why, []).append(s)
        lines += [
            "",
            "Dropped seeds: " + "; ".join(f"{why}: {_seed_ranges(v)} ({len(v)})" for why, v in reasons.items()) + ".",
        ]
    lines += [
        "",
        "## The paper's Table 1 (113 filtered runs, seeds 201-222 and 501-600)",
        "",
        "| strategy | 1 - eta | mean | std |",
        "|---|---|---:|---:|",
    ]
    lines += [f"| {s} | {p} | {m:.2f} | {sd:.2f} |" for s, (p, m, sd) in PAPER_TABLE1.items()]
    lines += [
        "",
        "Figure: `cdf.png` (empirical CDFs of the incurred cost over the runs that reached the goal; Fig. 4).",
        "",
    ]
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Any] = {
        "table1": out / "table1.md",
        "cdf": None,
        "matlab_comparison": None,
        "matlab_scatter": None,
        "summary": out / "summary.json",
    }
    paths["table1"].write_text("\n".join(lines))
    if figures:
        paths["cdf"] = out / "cdf.png"
        _cdf_figure(table, kept, paths["cdf"], "multirotor")

    summary: dict[str, Any] = {
        "runs": len(records),
        "seeds": seeds,
        "kept_seeds": kept,
        "dropped_seeds": {str(k): v for k, v in dropped.items()},
        "ours": rows,
        "code_versions": codes,
        "settings": settings,
    }
    csv_path = find_matlab_csv(matlab_csv)
    note = ""
    full_matlab = load_matlab_costs(csv_path) if csv_path is not None else {}
    matlab = {s: v for s, v in full_matlab.items() if s in table}
    if csv_path is None:
        note = "MATLAB comparison skipped: " + (
            "disabled" if matlab_csv is None else f"{MATLAB_CSV_NAME} not found (looked for {matlab_csv})"
        )
        log.warning(note)
    elif not matlab:
        note = f"MATLAB comparison skipped: {csv_path} has none of the strategies {', '.join(table)}"
        log.warning(note)
    else:
        m_kept, _m_dropped = authors_filter(full_matlab)
        # the MATLAB side over the seeds this campaign covers, so both sides see the same seeds
        m_seeds = [s for s in sorted(next(iter(matlab.values())).keys()) if s in set(seeds)]
        matlab_rows = {
            "all runs": summarize(matlab, m_seeds),
            "authors' filter": summarize(matlab, [s for s in m_kept if s in set(seeds)]),
        }
        agreement = {"all runs": _agreement(table, matlab, None)}
        kept_sets = {"ours": kept, "matlab": [s for s in m_kept if s in set(seeds)]}
        paths["matlab_comparison"] = out / "matlab_comparison.md"
        paths["matlab_comparison"].write_text(
            "\n".join(_comparison_md(table, matlab, rows, matlab_rows, agreement, kept_sets, csv_path))
        )
        if figures:
            paths["matlab_scatter"] = out / "matlab_scatter.png"
            _scatter_figure(table, matlab, paths["matlab_scatter"])
        summary["matlab"] = {
            "csv": str(csv_path),
            "rows": matlab_rows,
            "agreement": agreement,
            "kept_seeds": kept_sets["matlab"],
        }
    summary["note"] = note
    paths["summary"].write_text(json.dumps(_json_safe(summary), indent=1, sort_keys=True) + "\n")
    paths["note"] = note
    paths["rows"] = rows
    return paths


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return _json_safe(value.item())
    return value
