"""Plots of the multirotor Monte Carlo (Sec. 8.2): cost CDFs (Fig. 4), per-seed scatter
against the authors' costs, and the y-z paths with the wind profile (Fig. 2).

Every function takes ``ax=`` (a new figure's axes when None), returns the axes and never
calls ``show()``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ._axes import axes_or_new

__all__ = ["strategy_style", "plot_cost_cdf", "plot_cost_scatter", "plot_multirotor_paths", "plot_wind_profile"]


def strategy_style(name: str) -> dict:
    """Line style of a strategy as in Fig. 4: Pessimism red, Opt2 green, the other
    Optimistic variants grey, Best black (dashed)."""
    if name == "Pessimism":
        return {"color": "tab:red", "linewidth": 2.0, "zorder": 4}
    if name == "Opt2":
        return {"color": "tab:green", "linewidth": 2.0, "zorder": 5}
    if name == "Best":
        return {"color": "black", "linewidth": 1.6, "linestyle": "--", "zorder": 3}
    return {"color": "0.55", "linewidth": 1.0, "alpha": 0.9, "zorder": 2}


def plot_cost_cdf(
    costs: Mapping[str, Sequence[float]],
    *,
    ax: Any = None,
    title: str | None = None,
    styles: Mapping[str, dict] | None = None,
    xlabel: str = "incurred cost",
) -> Any:
    """Empirical CDFs of the incurred cost, one step curve per strategy (Fig. 4).

    Parameters
    ----------
    costs : mapping ``strategy -> costs (k,)``
        Costs of the runs to include (e.g. those that reached the goal).
    ax : matplotlib Axes, optional
    title : str, optional
    styles : mapping ``strategy -> line kwargs``, optional
        Overrides of :func:`strategy_style`.
    """
    ax = axes_or_new(ax)
    for name, values in costs.items():
        x = np.sort(np.asarray(values, dtype=float).reshape(-1))
        if x.size == 0:
            continue
        y = np.arange(1, x.size + 1) / x.size
        style = {**strategy_style(name), **((styles or {}).get(name, {}))}
        ax.step(
            np.concatenate([[x[0]], x]), np.concatenate([[0.0], y]), where="post", label=f"{name} (n={x.size})", **style
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of runs with cost <= x")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower right")
    else:
        ax.text(0.5, 0.5, "no run reached the goal", ha="center", va="center", transform=ax.transAxes, fontsize=8)
    return ax


def plot_cost_scatter(
    x: Sequence[float],
    y: Sequence[float],
    *,
    failed: Sequence[bool] | None = None,
    ax: Any = None,
    title: str | None = None,
    xlabel: str = "ours",
    ylabel: str = "MATLAB",
) -> Any:
    """Per-seed scatter of two cost vectors (k,) with the line y = x; ``failed`` (k,) marks
    runs drawn as open markers."""
    ax = axes_or_new(ax)
    xs = np.asarray(x, dtype=float).reshape(-1)
    ys = np.asarray(y, dtype=float).reshape(-1)
    if xs.shape != ys.shape:
        raise ValueError(f"x and y must have the same length, got {xs.size} and {ys.size}")
    bad = np.zeros(xs.size, dtype=np.bool_) if failed is None else np.asarray(failed, dtype=np.bool_).reshape(-1)
    if bad.shape != xs.shape:
        raise ValueError("failed must have the length of x")
    ax.scatter(xs[~bad], ys[~bad], s=12, color="tab:blue", alpha=0.75, label="both reached")
    if bad.any():
        ax.scatter(xs[bad], ys[bad], s=18, facecolors="none", edgecolors="tab:orange", label="failed on a side")
    if xs.size:
        hi = float(np.nanmax(np.concatenate([xs, ys]))) * 1.05 + 1e-9
        ax.plot([0, hi], [0, hi], color="0.4", linewidth=0.8, linestyle=":")
        ax.set_xlim(0, hi)
        ax.set_ylim(0, hi)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    return ax


def plot_multirotor_paths(
    runs: Mapping[str, Any],
    goal: Any = None,
    *,
    ax: Any = None,
    coords: Sequence[int] = (0, 2),
    plans: bool = True,
    x0: Any = None,
) -> Any:
    """The y-z paths of strategy runs (Fig. 2).

    Parameters
    ----------
    runs : mapping ``strategy -> StrategyRun``
        Fine true trajectories ``run.trajectory`` (T, n); with ``plans`` the boxes of the
        first accepted plan's tube (``run.plans[0]["tube"]``, when kept) are drawn lightly.
    goal : Box, optional
        Goal box (drawn in green).
    coords : (int, int)
        State coordinates on the horizontal and vertical axes ((y, z)).
    """
    from matplotlib.patches import Rectangle

    ax = axes_or_new(ax)
    cx, cy = coords
    if goal is not None:
        ax.add_patch(
            Rectangle(
                (goal.lower[cx], goal.lower[cy]),
                goal.width[cx],
                goal.width[cy],
                fill=True,
                facecolor=(0, 0.6, 0, 0.08),
                edgecolor="tab:green",
                linewidth=1.4,
                label="goal",
            )
        )
    for name, run in runs.items():
        style = strategy_style(name)
        color = style["color"] if name != "Opt2" else "tab:blue"
        traj = np.asarray(run.trajectory, dtype=float)
        ax.plot(
            traj[:, cx],
            traj[:, cy],
            color=color,
            linewidth=1.8,
            linestyle=style.get("linestyle", "-"),
            label=f"{name}: cost {run.cost:.1f}, {run.steps} steps",
        )
        st = np.asarray(run.states, dtype=float)
        ax.plot(st[:, cx], st[:, cy], "o", color=color, markersize=2.5)
        if plans and getattr(run, "plans", None):
            tube = run.plans[0]["tube"]
            if tube is not None:
                for lo, hi in zip(tube.lower, tube.upper, strict=True):
                    ax.add_patch(
                        Rectangle(
                            (lo[cx], lo[cy]),
                            hi[cx] - lo[cx],
                            hi[cy] - lo[cy],
                            fill=False,
                            edgecolor=color,
                            linewidth=0.5,
                            alpha=0.45,
                        )
                    )
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        ax.plot([x0[cx]], [x0[cy]], "k*", markersize=9, label="start")
    ax.set_xlabel("y")
    ax.set_ylabel("z")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_wind_profile(
    fields: Sequence[Callable[[Any], Any]],
    z_range: tuple[float, float] = (-2.0, 12.0),
    *,
    ax: Any = None,
    gps: Sequence[Any] | None = None,
    beta: float = 3.0,
    observations: Any = None,
    names: Sequence[str] = ("g_1(z)", "g_2(z)"),
    n: int = 200,
) -> Any:
    """The wind profile ``g_i(z)`` drawn with z on the vertical axis (beside a y-z plot).

    Parameters
    ----------
    fields : sequence of callables ``z (k,) -> g (k,)``
        The true wind components.
    z_range : (float, float)
    gps : sequence of GaussianProcess, optional
        Learner GPs: their mean ± ``beta`` std is shaded.
    observations : array (k,), optional
        Observed altitudes (drawn as ticks).
    """
    ax = axes_or_new(ax)
    z = np.linspace(z_range[0], z_range[1], n)
    colors = ("tab:purple", "tab:orange", "tab:cyan")
    for i, g in enumerate(fields):
        c = colors[i % len(colors)]
        ax.plot(
            np.asarray(g(z), dtype=float).reshape(-1),
            z,
            color=c,
            linewidth=1.6,
            label=names[i] if i < len(names) else f"g_{i + 1}",
        )
        if gps is not None and i < len(gps):
            mean, std = gps[i].predict(z[:, None])
            mean, std = np.asarray(mean).reshape(-1), np.asarray(std).reshape(-1)
            ax.fill_betweenx(z, mean - beta * std, mean + beta * std, color=c, alpha=0.12)
            ax.plot(mean, z, color=c, linewidth=0.8, linestyle="--")
    if observations is not None:
        for zo in np.asarray(observations, dtype=float).reshape(-1):
            ax.axhline(zo, color="0.6", linewidth=0.5, linestyle=":")
    ax.axvline(0.0, color="0.3", linewidth=0.6)
    ax.set_xlabel("wind force")
    ax.set_ylabel("z")
    ax.set_ylim(*z_range)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return ax
