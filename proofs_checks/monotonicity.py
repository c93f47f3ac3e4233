"""Sec. 5.1: the conditions (1)-(4) on a decomposition function, and eq. (8) (the embedding
system is monotone with respect to the southeast order)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from verimpc.boxes import Box
from verimpc.reach import embedding_tube

from ._systems import resolve_system
from .counterexample import CONDITION_1, disturbance_box, shrink_decomposition, shrink_embedding
from .domain import SamplingDomain, resolve_domain
from .result import CheckResult, clopper_pearson

__all__ = ["check_decomposition", "check_embedding_monotone"]


def _uniform(rng: np.random.Generator, bounds: tuple[np.ndarray, np.ndarray], k: int) -> np.ndarray:
    lo, hi = bounds
    return lo + rng.random((k, lo.size)) * (hi - lo)


def _steps(rng: np.random.Generator, bounds: tuple[np.ndarray, np.ndarray], k: int) -> np.ndarray:
    """Non-negative perturbations: a log-uniform fraction (1e-4..1) of the domain width per
    component, about 30 % of the components left at 0."""
    lo, hi = bounds
    frac = 10.0 ** rng.uniform(-4, 0, (k, lo.size))
    return frac * (hi - lo) * (rng.random((k, lo.size)) > 0.3)


def check_decomposition(
    *,
    system: Any = "boat",
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    domain: SamplingDomain | dict | None = None,
    shrink: bool = True,
) -> CheckResult:
    """Check that ``system.delta`` is a decomposition function of ``system.f`` (Sec. 5.1):

    (1) ``delta(x, u, w, x, w) = f(x, u, w)``; (2) ``delta_i`` is non-decreasing in ``x_j``,
    ``j != i``; (3) non-increasing in every ``xh_j``; (4) non-decreasing in ``w``,
    non-increasing in ``wh``.  The derivative conditions are checked as monotonicity on
    sampled pairs (points ``x, xh`` drawn independently — ordered or not — and non-negative
    perturbations of several components at once), which is equivalent for the Lipschitz,
    piecewise-smooth decomposition functions used here.  Pass iff no pair violates.

    Parameters
    ----------
    system : "boat", "multirotor" or MixedMonotoneSystem
        The system under test (its ``delta`` and ``f``).
    quick : bool
        20 000 base points instead of 200 000.
    seed : int
    n : int, optional
        Number of base points (each gives one pair per condition and state index); default
        the domain's ``samples["decomposition"]``, else 20 000 (quick) or 200 000.
    domain : SamplingDomain, TOML path or dict, optional
        The sampling ranges ``x``, ``u``, ``w`` (:func:`proofs_checks.domain.resolve_domain`;
        default per case study, else ``[-3, 3]`` boxes).
    shrink : bool
        On failure, shrink the first violating pair into ``details["counterexample"]``
        (:func:`proofs_checks.counterexample.shrink_decomposition`; replay it with
        :func:`proofs_checks.counterexample.replay`).
    """
    start = time.perf_counter()
    sysm = resolve_system(system)
    dom = resolve_domain(sysm, domain)
    k = int(n) if n is not None else dom.sample_count("decomposition", 20_000, 200_000, quick)
    rng = np.random.default_rng(seed)
    nx = sysm.n
    x = _uniform(rng, dom.x, k)
    xh = _uniform(rng, dom.x, k)
    u = _uniform(rng, dom.u, k)
    w = _uniform(rng, dom.w, k)
    wh = _uniform(rng, dom.w, k)
    d = lambda *a: np.asarray(sysm.delta(*a), dtype=float)  # noqa: E731
    base = d(x, u, w, xh, wh)

    def tol(a, b):
        return 1e-9 * (1.0 + np.abs(a) + np.abs(b))

    counts: dict[str, list[int]] = {}
    worst: dict[str, float] = {}
    first: dict[str, tuple] = {}  # label -> (sample index, component, perturbed variable, step)

    def record(
        label: str, bad: np.ndarray, amount: np.ndarray, comp: Any, var: str = "", step: np.ndarray | None = None
    ) -> None:
        c = counts.setdefault(label, [0, 0])
        c[0] += int(np.count_nonzero(bad))
        c[1] += int(bad.size)
        worst[label] = max(worst.get(label, 0.0), float(np.max(np.where(bad, amount, 0.0), initial=0.0)))
        if label not in first and np.any(bad):
            s = int(np.flatnonzero(bad)[0])
            i = int(comp) if np.ndim(comp) == 0 else int(comp[s])
            first[label] = (s, i, var, None if step is None else step[s])

    # (1) delta(x, u, w, x, w) = f(x, u, w)
    fx = np.asarray(sysm.f(x, u, w), dtype=float)
    dx = d(x, u, w, x, w)
    err = np.abs(dx - fx)
    over = err - tol(dx, fx)
    record(CONDITION_1, np.any(over > 0, axis=1), np.max(err, axis=1), np.argmax(over, axis=1))
    # (2) off-diagonal x_j, j != i: delta_i non-decreasing
    step = _steps(rng, dom.x, k)
    for i in range(nx):
        sx = step.copy()
        sx[:, i] = 0.0
        new = d(x + sx, u, w, xh, wh)
        drop = base[:, i] - new[:, i]
        record("(2) d delta_i / d x_j >= 0 (j != i)", drop > tol(base[:, i], new[:, i]), drop, i, "x", sx)
    # (3) every xh_j: delta non-increasing
    sxh = _steps(rng, dom.x, k)
    new = d(x, u, w, xh + sxh, wh)
    rise = new - base
    over = rise - tol(base, new)
    record("(3) d delta_i / d xh_j <= 0", np.any(over > 0, axis=1), np.max(rise, axis=1), np.argmax(over, 1), "xh", sxh)
    # (4) w: non-decreasing; wh: non-increasing
    sw = _steps(rng, dom.w, k)
    new = d(x, u, w + sw, xh, wh)
    drop = base - new
    over = drop - tol(base, new)
    record("(4) d delta_i / d w_k >= 0", np.any(over > 0, axis=1), np.max(drop, axis=1), np.argmax(over, 1), "w", sw)
    swh = _steps(rng, dom.w, k)
    new = d(x, u, w, xh, wh + swh)
    rise = new - base
    over = rise - tol(base, new)
    record("(4) d delta_i / d wh_k <= 0", np.any(over > 0, axis=1), np.max(rise, axis=1), np.argmax(over, 1), "wh", swh)

    bad = sum(c[0] for c in counts.values())
    total = sum(c[1] for c in counts.values())
    counterexample = None
    if bad and shrink:
        label = next(lab for lab in counts if lab in first)  # the first condition in (1)-(4) order
        s, i, _var, stp = first[label]
        point = {"x": x[s], "u": u[s], "w": w[s]}
        if label != CONDITION_1:
            point.update(xh=xh[s], wh=wh[s])
        counterexample = shrink_decomposition(sysm, label, point, i, dom, step=stp)
    return CheckResult(
        name="decomposition",
        claim=f"delta of the {sysm.name} satisfies conditions (1)-(4) of Sec. 5.1",
        equation="Sec. 5.1 (1)-(4)",
        success=(bad == 0),
        statistic=bad / total,
        statistic_name="fraction of sampled pairs violating a condition",
        ci=clopper_pearson(bad, total),
        n=total,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "system": sysm.name,
            "base_points": k,
            "conditions": {
                lab: {"violations": c[0], "pairs": c[1], "worst_violation": worst[lab]} for lab, c in counts.items()
            },
            "domain": dom.to_dict(),
            "counterexample": counterexample,
        },
    )


def check_embedding_monotone(
    *,
    system: Any = "boat",
    quick: bool = False,
    seed: int = 0,
    n: int | None = None,
    tube_fn: Callable[..., Any] = embedding_tube,
    domain: SamplingDomain | dict | None = None,
    tol: float = 1e-7,
    shrink: bool = True,
) -> CheckResult:
    """Check eq. (8): ``a <=_SE a'`` and ``c <=_SE c'`` imply ``Phi(t; a, u, c) <=_SE Phi(t; a', u, c')``.

    Samples an initial box ``[[a]]`` and a box ``[[a']]`` inside it, a disturbance box ``W``
    and ``W'`` inside it, and inputs; computes the two tubes with ``tube_fn`` (the sampled
    embedding system, RK4) and demands ``[[Phi(a')]] ⊆ [[Phi(a)]]`` at every recorded time
    (up to ``tol`` relative).  Pass iff no row of any pair violates.

    Parameters
    ----------
    system : "boat", "multirotor" or MixedMonotoneSystem
    quick : bool
        100 pairs of tubes instead of 1 000.
    seed : int
    n : int, optional
        Number of tube pairs (default the domain's ``samples["embedding_pairs"]``, else the above).
    tube_fn : callable ``(system, box0, inputs, h, w_bounds) -> Tube``
        The tube implementation under test (default :func:`verimpc.reach.embedding_tube`).
    domain : SamplingDomain, TOML path or dict, optional
        Its ``tube_x``, ``tube_u``, ``tube_w``, ``h``, ``K`` are used
        (:func:`proofs_checks.domain.resolve_domain`).
    tol : float
        Relative tolerance (the RK4 map is monotone only up to rounding).
    shrink : bool
        On failure, shrink the first violating pair into ``details["counterexample"]``
        (:func:`proofs_checks.counterexample.shrink_embedding`).
    """
    start = time.perf_counter()
    sysm = resolve_system(system)
    dom = resolve_domain(sysm, domain)
    k = int(n) if n is not None else dom.sample_count("embedding_pairs", 100, 1_000, quick)
    rng = np.random.default_rng(seed)
    xlo, xhi = dom.tube_x
    wlo, whi = dom.tube_w
    K, h = dom.K, dom.h
    failing = None
    bad_rows = rows = skipped = 0
    worst = 0.0
    example = None
    for _ in range(k):
        centre = xlo + rng.random(sysm.n) * (xhi - xlo)
        half = rng.random(sysm.n) * 0.05 * (xhi - xlo) * (rng.random(sysm.n) > 0.2)
        outer = Box(centre - half, centre + half)
        f1 = rng.random(sysm.n)
        f2 = rng.random(sysm.n) * (1 - f1)
        inner = Box(
            outer.lower + f1 * outer.width, np.maximum(outer.upper - f2 * outer.width, outer.lower + f1 * outer.width)
        )
        wc = wlo + rng.random(sysm.p) * (whi - wlo)
        wr = rng.random(sysm.p) * 0.5 * (whi - wlo) / 2
        W = disturbance_box(wc - wr, wc + wr)
        g1 = rng.random(sysm.p)
        g2 = rng.random(sysm.p) * (1 - g1)
        Wi = disturbance_box(W.lower + g1 * W.width, np.maximum(W.upper - g2 * W.width, W.lower + g1 * W.width))
        ulo, uhi = dom.tube_u
        inputs = ulo + rng.random((K, sysm.m)) * (uhi - ulo)
        T = tube_fn(sysm, outer, inputs, h, W)
        Ti = tube_fn(sysm, inner, inputs, h, Wi)
        lo, hi = np.asarray(T.lower), np.asarray(T.upper)
        ilo, ihi = np.asarray(Ti.lower), np.asarray(Ti.upper)
        if not (
            np.all(np.isfinite(lo))
            and np.all(np.isfinite(hi))
            and np.all(np.isfinite(ilo))
            and np.all(np.isfinite(ihi))
        ):
            skipped += 1
            continue
        scale = 1.0 + np.maximum(np.abs(lo), np.abs(hi))
        viol = np.maximum(lo - ilo, ihi - hi) / scale  # > 0: the inner tube pokes out
        row_bad = np.any(viol > tol, axis=1)
        rows += row_bad.size
        bad_rows += int(np.count_nonzero(row_bad))
        if np.any(row_bad) and example is None:
            r = int(np.flatnonzero(row_bad)[0])
            example = {"row": r, "outer_tube": [lo[r], hi[r]], "inner_tube": [ilo[r], ihi[r]]}
            failing = (outer, inner, W, Wi, inputs)
        worst = max(worst, float(np.max(viol)))
    total = max(rows, 1)
    counterexample = None
    if failing is not None and shrink:
        counterexample = shrink_embedding(sysm, tube_fn, *failing, h, tol, dom)
    return CheckResult(
        name="embedding_order",
        claim=f"the embedding system (7) of the {sysm.name} is monotone in the SE order (eq. 8)",
        equation="(8)",
        success=(bad_rows == 0 and rows > 0),
        statistic=bad_rows / total,
        statistic_name="fraction of tube rows where the nested tube leaves the outer one",
        ci=clopper_pearson(bad_rows, total),
        n=rows,
        seed=seed,
        wall_time=time.perf_counter() - start,
        details={
            "system": sysm.name,
            "tube_pairs": k,
            "skipped_non_finite": skipped,
            "K": K,
            "h": h,
            "worst_relative_violation": worst,
            "tolerance": tol,
            "example": example,
            "domain": dom.to_dict(),
            "counterexample": counterexample,
        },
    )
