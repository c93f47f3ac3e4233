"""Eq. (1): for ``x <= x'`` and ``y <= y'``, ``(x, x') <=_SE (y, y')`` iff ``[y, y'] ⊆ [x, x']``."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from verimpc.boxes import Box, se_leq

from .result import CheckResult, clopper_pearson

__all__ = ["check_order", "sample_box_pairs"]

CLAIM = "for ordered corners, (x, x') <=_SE (y, y') iff the box [y, y'] is contained in [x, x'] (eq. 1)"


def sample_box_pairs(
    rng: np.random.Generator, count: int, max_dim: int = 4
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Pairs ``(x, x', y, y')`` of ordered corners: nested boxes (some with shared faces),
    nested boxes with one face pushed out by a small amount, and unrelated boxes; random
    lower corners and widths (some widths exactly 0), dimensions 1..``max_dim``."""
    pairs = []
    for _ in range(count):
        n = int(rng.integers(1, max_dim + 1))
        lo = rng.uniform(-5, 5, n)
        width = rng.uniform(0, 3, n) * (rng.random(n) > 0.1)
        hi = lo + width
        kind = rng.random()
        if kind < 0.7:
            f1 = rng.random(n) * (rng.random(n) > 0.2)
            f2 = rng.random(n) * (1 - f1) * (rng.random(n) > 0.2)
            ilo, ihi = lo + f1 * width, hi - f2 * width
            ihi = np.maximum(ihi, ilo)
            if kind >= 0.4:  # push one face out
                j = int(rng.integers(n))
                eps = float(10 ** rng.uniform(-6, -0.3))
                if rng.random() < 0.5:
                    ilo[j] = lo[j] - eps
                else:
                    ihi[j] = hi[j] + eps
        else:
            ilo = rng.uniform(-5, 5, n)
            ihi = ilo + rng.uniform(0, 3, n)
        if rng.random() < 0.15:  # the other way round
            lo, hi, ilo, ihi = ilo, ihi, lo, hi
        pairs.append((lo, hi, ilo, ihi))
    return pairs


def _box_contains(outer_lo, outer_hi, inner_lo, inner_hi) -> bool:
    return Box(outer_lo, outer_hi).contains_box(Box(inner_lo, inner_hi))


def _vertices_inside(outer_lo, outer_hi, inner_lo, inner_hi) -> bool:
    """Reference: every corner of the inner box lies in the outer box (brute force)."""
    n = inner_lo.size
    idx = (np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1
    corners = np.where(idx == 1, inner_hi, inner_lo)
    return bool(np.all((corners >= outer_lo) & (corners <= outer_hi)))


def check_order(
    *,
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    se_leq: Callable[[Any, Any], Any] = se_leq,
    contains: Callable[..., bool] = _box_contains,
) -> CheckResult:
    """Check eq. (1) on sampled pairs of boxes.

    Parameters
    ----------
    quick : bool
        2 000 pairs instead of 20 000.
    seed : int
    n : int, optional
        Number of pairs.
    se_leq : callable ``(a, b) -> bool``
        The southeast order on embedding vectors ``(x, x')`` of length ``2n`` (under test).
    contains : callable ``(x, x', y, y') -> bool``
        Box inclusion ``[y, y'] ⊆ [x, x']`` (under test; default :meth:`Box.contains_box`).

    Returns
    -------
    CheckResult
        Both functions are compared with a brute-force corner test; pass iff no pair disagrees.
    """
    start = time.perf_counter()
    count = int(n) if n is not None else (2_000 if quick else 20_000)
    rng = np.random.default_rng(seed)
    pairs = sample_box_pairs(rng, count)
    bad_order = bad_box = bad_pairs = nested = 0
    examples: list[dict[str, Any]] = []
    for lo, hi, ilo, ihi in pairs:
        ref = _vertices_inside(lo, hi, ilo, ihi)
        nested += ref
        got = bool(se_leq(np.concatenate([lo, hi]), np.concatenate([ilo, ihi])))
        inc = bool(contains(lo, hi, ilo, ihi))
        if got != ref:
            bad_order += 1
        if inc != ref:
            bad_box += 1
        if got != ref or inc != ref:
            bad_pairs += 1
        if (got != ref or inc != ref) and len(examples) < 3:
            examples.append({"outer": [lo, hi], "inner": [ilo, ihi], "se_leq": got, "contains": inc, "reference": ref})
    ci = clopper_pearson(bad_pairs, count)
    return CheckResult(
        name="order",
        claim=CLAIM,
        equation="(1)",
        success=(bad_pairs == 0),
        statistic=bad_pairs / count,
        statistic_name="fraction of pairs where se_leq or box inclusion disagrees with the corner test",
        ci=ci,
        n=count,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "pairs_nested": nested,
            "pairs_not_nested": count - nested,
            "se_leq_disagreements": bad_order,
            "inclusion_disagreements": bad_box,
            "examples": examples,
        },
    )
