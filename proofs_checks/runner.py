"""Run registered checks, format the table, write ``checks.json`` and ``checks.md``."""

from __future__ import annotations

import importlib
import inspect
import json
import logging
import math
import platform
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from verimpc._threads import limit_threads

from . import registry as _registry
from .registry import CheckSpec, get
from .result import STATUSES, CheckResult, jsonable

__all__ = ["load_check", "run_check", "run_checks", "format_table", "format_markdown", "write_results", "exit_code"]

logger = logging.getLogger("verimpc.checks")


def load_check(spec: CheckSpec) -> tuple[Callable[..., CheckResult] | None, str]:
    """Import the function of ``spec``; ``(None, reason)`` if it (or what it needs) is not
    importable yet.  Other import-time exceptions propagate (they are bugs)."""
    module_name, _, func_name = spec.target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:  # ModuleNotFoundError included
        return None, f"{type(exc).__name__}: {exc}"
    fn = getattr(module, func_name, None)
    if fn is None or not callable(fn):
        return None, f"{module_name} has no function {func_name!r}"
    return fn, ""


def _accepted(fn: Callable[..., Any], candidates: dict[str, Any]) -> dict[str, Any]:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return candidates
    if any(p.kind == p.VAR_KEYWORD for p in params.values()):
        return candidates
    return {k: v for k, v in candidates.items() if k in params}


def run_check(
    spec: CheckSpec | str,
    *,
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    progress: bool = False,
    **overrides: Any,
) -> CheckResult:
    """Run one check; never raises (a crash is a ``status="error"`` result).

    ``n`` and ``progress`` are passed only to functions that accept them; ``overrides``
    (e.g. an implementation under test) are passed as keyword arguments."""
    spec = get(spec) if isinstance(spec, str) else spec
    start = time.perf_counter()
    try:
        fn, reason = load_check(spec)
    except Exception as exc:  # noqa: BLE001 - a broken module is an error, not "not-available"
        return CheckResult(
            name=spec.name,
            claim=spec.claim,
            equation=spec.equation,
            success=False,
            seed=seed,
            status="error",
            gating=spec.gating,
            wall_time=time.perf_counter() - start,
            details={"error": f"import failed: {type(exc).__name__}: {exc}", "traceback": traceback.format_exc()},
        )
    if fn is None:
        res = CheckResult.not_available(spec.name, spec.claim, spec.equation, reason, seed=seed)
        res.gating = spec.gating
        return res
    kwargs = dict(spec.kwargs)
    kwargs.update(_accepted(fn, {"quick": quick, "seed": seed, "progress": progress}))
    if n is not None:
        kwargs.update(_accepted(fn, {"n": n}))
    kwargs.update(overrides)
    logger.info("running check %s (%s)", spec.name, spec.target)
    try:
        with limit_threads(1, user_api="blas"):  # many tiny GP solves: one BLAS thread
            res = fn(**kwargs)
    except Exception as exc:  # noqa: BLE001 - reported, counts as a failure
        logger.exception("check %s crashed", spec.name)
        return CheckResult(
            name=spec.name,
            claim=spec.claim,
            equation=spec.equation,
            success=False,
            seed=seed,
            status="error",
            gating=spec.gating,
            wall_time=time.perf_counter() - start,
            details={"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()},
        )
    if not isinstance(res, CheckResult):
        return CheckResult(
            name=spec.name,
            claim=spec.claim,
            equation=spec.equation,
            success=False,
            seed=seed,
            status="error",
            gating=spec.gating,
            wall_time=time.perf_counter() - start,
            details={"error": f"{spec.target} returned {type(res).__name__}, not a CheckResult"},
        )
    res.name = spec.name
    res.gating = spec.gating
    res.wall_time = time.perf_counter() - start
    return res


def run_checks(
    names: Iterable[str] | None = None,
    *,
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    progress: bool = False,
    on_result: Callable[[CheckResult], None] | None = None,
) -> list[CheckResult]:
    """Run the registered checks (all, or ``names`` in registry order)."""
    table = _registry.REGISTRY  # looked up at call time (tests may swap the table)
    if names is None:
        specs = list(table)
    else:
        wanted = list(names)
        for w in wanted:
            get(w)  # KeyError for unknown names
        specs = [s for s in table if s.name in wanted]
    results = []
    for spec in specs:
        res = run_check(spec, quick=quick, seed=seed, n=n, progress=progress)
        results.append(res)
        if on_result is not None:
            on_result(res)
    return results


def exit_code(results: Sequence[CheckResult]) -> int:
    """0 if no gating check failed and none crashed, else 1."""
    return 1 if any(r.counts_as_failure for r in results) else 0


# --------------------------------------------------------------------------- formatting
def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.3e}"
        return f"{x:.4f}"
    return str(x)


def status_label(r: CheckResult) -> str:
    """``PASS``, ``FAIL``, ``FAIL (non-gating)``, ``NOT AVAILABLE``, ``NOT APPLICABLE`` or ``ERROR``."""
    if r.status == "passed":
        return "PASS"
    if r.status == "failed":
        return "FAIL" if r.gating else "FAIL (non-gating)"
    if r.status == "not-available":
        return "NOT AVAILABLE"
    if r.status == "not-applicable":
        return "NOT APPLICABLE"
    return "ERROR"


def _rows(results: Sequence[CheckResult]) -> list[list[str]]:
    rows = []
    for r in results:
        ci = "-" if r.ci is None else f"[{_fmt(float(r.ci[0]))}, {_fmt(float(r.ci[1]))}]"
        stat = _fmt(float(r.statistic)) if r.status in ("passed", "failed") else "-"
        rows.append(
            [r.name, r.claim, r.equation, status_label(r), stat, ci, str(r.n) if r.n else "-", f"{r.wall_time:.1f}s"]
        )
    return rows


_HEAD = ["check", "claim", "equation", "passed", "statistic", "CI", "n", "time"]


def format_table(results: Sequence[CheckResult], claim_width: int = 48) -> str:
    """A plain-text table (the claim truncated to ``claim_width`` characters) and a legend."""
    rows = _rows(results)
    for row in rows:
        if len(row[1]) > claim_width:
            row[1] = row[1][: claim_width - 3] + "..."
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(_HEAD)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()  # noqa: E731
    out = [line(_HEAD), line(["-" * w for w in widths])] + [line(r) for r in rows]
    out.append("")
    out.append(_summary(results))
    return "\n".join(out)


def _summary(results: Sequence[CheckResult]) -> str:
    by = {s: sum(r.status == s for r in results) for s in STATUSES}
    ng = sum(r.status == "failed" and not r.gating for r in results)
    parts = [f"{by['passed']} passed", f"{by['failed'] - ng} failed"]
    if ng:
        parts.append(f"{ng} failed (non-gating: reported, does not change the exit code)")
    parts.append(f"{by['not-available']} not available (implementation not built yet: neither passed nor failed)")
    if by["not-applicable"]:
        parts.append(f"{by['not-applicable']} not applicable (the check does not apply: neither passed nor failed)")
    if by["error"]:
        parts.append(f"{by['error']} crashed")
    verdict = "FAILED" if exit_code(results) else "OK"
    return f"{verdict}: " + ", ".join(parts)


def format_markdown(results: Sequence[CheckResult], meta: dict[str, Any] | None = None) -> str:
    """``checks.md``: the table with full claims, then the details of every check."""
    lines = ["# verimpc check", ""]
    if meta:
        lines += [", ".join(f"{k}: `{v}`" for k, v in meta.items()), ""]
    lines += ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
    for row in _rows(results):
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |")
    lines += ["", _summary(results), ""]
    for r in results:
        lines += [
            f"## {r.name} — {status_label(r)}",
            "",
            f"*Claim:* {r.claim}  ",
            f"*Equation:* {r.equation}"
            + ("" if r.gating else "  \n*Non-gating:* reported, does not change the exit code"),
            "",
        ]
        if r.statistic_name:
            lines.append(
                f"*Statistic:* {r.statistic_name} = {_fmt(float(r.statistic))}"
                + (
                    ""
                    if r.ci is None
                    else f", {int(round(100 * r.ci_level))}% CI [{_fmt(float(r.ci[0]))}, {_fmt(float(r.ci[1]))}]"
                )
                + f"; n = {r.n}; seed = {r.seed}."
            )
            lines.append("")
        if r.details:
            details = {k: v for k, v in r.details.items() if k != "traceback"}
            lines += ["```json", json.dumps(jsonable(details), indent=2), "```", ""]
    return "\n".join(lines)


def write_results(
    results: Sequence[CheckResult], out_dir: str | Path, meta: dict[str, Any] | None = None
) -> tuple[Path, Path]:
    """Write ``out_dir/checks.json`` and ``out_dir/checks.md``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = dict(meta or {})
    meta.setdefault("python", platform.python_version())
    payload = {"meta": jsonable(meta), "exit_code": exit_code(results), "checks": [r.to_dict() for r in results]}
    jpath, mpath = out / "checks.json", out / "checks.md"
    jpath.write_text(json.dumps(payload, indent=2) + "\n")
    mpath.write_text(format_markdown(results, meta) + "\n")
    return jpath, mpath
