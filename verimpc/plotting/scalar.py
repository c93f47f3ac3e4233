"""Figures of the scalar setting of Theorem 2 (Sec. 7.1)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..scalar import ScalarPlan, ScalarProblem
from ._axes import axes_or_new

__all__ = ["plot_scalar_instance", "plot_cost_cdf"]

_COLORS = {"pessimism": "tab:red", "optimism": "tab:blue"}


def plot_scalar_instance(
    problem: ScalarProblem,
    plans: Mapping[str, ScalarPlan] | Sequence[ScalarPlan] = (),
    *,
    ax: Any = None,
    beta: float | None = None,
    g_true: Callable[[Any], Any] | None = None,
    x_range: tuple[float, float] | None = None,
    points: int = 400,
) -> Any:
    """One instance of (31): the GP band ``mu +/- beta sigma`` of ``g``, the observations,
    the goal ``X_G`` (shaded), ``x0`` and, per plan, the planned ``x[1]`` (vertical line),
    the predicted ``x[1] + mu(x[1])`` and the planned interval ``[x[2], x[2]^]`` (bar).

    Parameters
    ----------
    problem : ScalarProblem
    plans : mapping label -> ScalarPlan, or sequence of ScalarPlan (labelled by strategy)
    ax : matplotlib Axes, optional
    beta : float, optional
        Band multiplier (default ``problem.beta_max``).
    g_true : callable, optional
        The true ``g`` (drawn dashed).
    x_range : (float, float), optional
        Plotted states (default: the observations, ``x0``, the goal and the plans, padded).
    points : int
        Evaluation points of the band.

    Returns
    -------
    The axes.
    """
    ax = axes_or_new(ax)
    items = list(plans.items()) if isinstance(plans, Mapping) else [(p.strategy, p) for p in plans]
    beta = problem.beta_max if beta is None else float(beta)
    X = problem.gp.X[:, 0]
    marks = [problem.x0, *problem.goal, *X]
    for _lab, p in items:
        marks += [v for v in (p.x1, p.x2_lo, p.x2_hi) if np.isfinite(v)]
    lo, hi = (min(marks), max(marks)) if x_range is None else x_range
    pad = 0.1 * (hi - lo + 1.0)
    xs = np.linspace(lo - pad, hi + pad, int(points))
    mu, sd = problem.gp.predict(xs)
    ax.fill_between(xs, mu - beta * sd, mu + beta * sd, color="0.85", label=rf"$\mu \pm {beta:g}\,\sigma$")
    ax.plot(xs, mu, color="0.35", lw=1.2, label=r"GP mean $\mu$")
    if g_true is not None:
        ax.plot(xs, np.asarray(g_true(xs), dtype=float), "k--", lw=1.0, label="true $g$")
    ax.plot(X, problem.gp.y, "ko", ms=4, label="observations")
    ax.axvspan(problem.goal_lo, problem.goal_hi, color="tab:green", alpha=0.2, label="goal $X_G$")
    ax.axvline(problem.x0, color="k", lw=0.8)
    ymin, ymax = ax.get_ylim()
    ax.annotate("$x_0$", (problem.x0, ymax), xytext=(2, -12), textcoords="offset points")
    for j, (label, p) in enumerate(items):
        if not p.feasible:
            continue
        color = _COLORS.get(p.strategy.lower(), f"C{j + 2}")
        ax.axvline(p.x1, color=color, lw=1.2, ls=":")
        ax.plot([p.x1], [p.mu1], "s", color=color, ms=5)
        y = ymin + (0.06 + 0.07 * j) * (ymax - ymin)
        text = f"{label}: J$^0$={p.cost:.2f}, reaches at k={p.reaches_at}"
        if p.reaches_at == 2:
            ax.plot([p.x2_lo, p.x2_hi], [y, y], color=color, lw=4, solid_capstyle="butt", label=text)
            ax.plot([p.x1 + p.mu1 + p.u1], [y], "|", color="k", ms=10)
        else:
            ax.plot([p.x1], [y], "o", color=color, label=text)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("state $x$")
    ax.set_ylabel("disturbance $g(x)$")
    ax.legend(fontsize="x-small", loc="upper right", framealpha=0.8)
    return ax


def plot_cost_cdf(costs: Mapping[str, Any], *, ax: Any = None, xlabel: str = "incurred cost $J$") -> Any:
    """Empirical CDFs of incurred costs, one step curve per label (mean in the legend).

    Parameters
    ----------
    costs : mapping label -> array_like of costs (non-finite values are dropped)
    ax : matplotlib Axes, optional

    Returns
    -------
    The axes.
    """
    ax = axes_or_new(ax)
    for j, (label, values) in enumerate(costs.items()):
        v = np.sort(np.asarray(values, dtype=float))
        v = v[np.isfinite(v)]
        if v.size == 0:
            continue
        color = _COLORS.get(str(label).lower(), f"C{j}")
        ax.step(
            v,
            np.arange(1, v.size + 1) / v.size,
            where="post",
            color=color,
            label=f"{label} (mean {v.mean():.3f}, n={v.size})",
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("empirical CDF")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")
    return ax
