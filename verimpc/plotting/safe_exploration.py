"""Plots of Algorithm 1 runs (Fig. 3 style): sets, flow field, planned tubes, executed path.

Every function takes ``ax=`` (a new figure's axes when None), returns the axes and never
calls ``show()``.  ``coords`` selects the two state coordinates drawn (the position).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._axes import axes_or_new

__all__ = [
    "plot_boxes",
    "plot_sets",
    "plot_field",
    "plot_algorithm1_step",
    "plot_learned_disturbance",
    "plot_solve_times",
    "pick_snapshots",
]


def _clip(lo: float, hi: float, view: tuple[float, float]) -> tuple[float, float]:
    return max(lo, view[0] - 1.0), min(hi, view[1] + 1.0)


def plot_boxes(
    lower: np.ndarray,
    upper: np.ndarray,
    coords: Sequence[int] = (0, 1),
    *,
    ax: Any = None,
    view: tuple | None = None,
    **style: Any,
) -> Any:
    """Draw boxes ``[lower[i], upper[i]]`` (arrays (k, n)) projected on ``coords``."""
    from matplotlib.patches import Rectangle

    ax = axes_or_new(ax)
    lo = np.atleast_2d(np.asarray(lower, dtype=float))
    hi = np.atleast_2d(np.asarray(upper, dtype=float))
    cx, cy = coords
    style = {"fill": False, "linewidth": 0.6, **style}
    label = style.pop("label", None)
    for k, (a, b) in enumerate(zip(lo, hi, strict=True)):
        x0, x1, y0, y1 = a[cx], b[cx], a[cy], b[cy]
        if view is not None:
            x0, x1 = _clip(x0, x1, view[0])
            y0, y1 = _clip(y0, y1, view[1])
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, label=label if k == 0 else None, **style))
    return ax


def plot_sets(problem: Any, coords: Sequence[int] = (2, 3), *, ax: Any = None, view: tuple | None = None) -> Any:
    """The unsafe boxes (red, dashed), the safe set (blue) and the goal set (green)."""
    ax = axes_or_new(ax)
    for k, box in enumerate(problem.unsafe_sets):
        plot_boxes(
            box.lower,
            box.upper,
            coords,
            ax=ax,
            view=view,
            edgecolor="tab:red",
            linestyle="--",
            linewidth=1.2,
            facecolor=(1, 0, 0, 0.08),
            fill=True,
            label="unsafe" if k == 0 else None,
        )
    plot_boxes(
        problem.safe_set.lower,
        problem.safe_set.upper,
        coords,
        ax=ax,
        view=view,
        edgecolor="tab:blue",
        linewidth=1.4,
        label="safe",
    )
    plot_boxes(
        problem.goal_set.lower,
        problem.goal_set.upper,
        coords,
        ax=ax,
        view=view,
        edgecolor="tab:green",
        linewidth=1.4,
        label="goal",
    )
    if view is not None:
        ax.set_xlim(*view[0])
        ax.set_ylim(*view[1])
    return ax


def plot_field(
    field: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    xs: np.ndarray,
    ys: np.ndarray,
    *,
    ax: Any = None,
    **style: Any,
) -> Any:
    """Quiver plot of a planar vector field ``field(X, Y) -> (U, V)`` on the grid ``xs × ys``."""
    ax = axes_or_new(ax)
    X, Y = np.meshgrid(xs, ys)
    U, V = field(X, Y)
    ax.quiver(X, Y, U, V, **{"color": "0.6", "width": 0.003, **style})
    return ax


def plot_algorithm1_step(
    result: Any,
    step: int,
    coords: Sequence[int] = (2, 3),
    *,
    ax: Any = None,
    view: tuple | None = None,
    field: Callable | None = None,
    field_grid: tuple | None = None,
    title: str | None = None,
    full_path: bool = False,
) -> Any:
    """One snapshot of an Algorithm 1 run: sets, optional flow field, the stored plan's
    certified tube at ``step`` (boxes at the integration points, control instants darker),
    the executed path up to that step (the whole run with ``full_path``) and the position."""
    ax = axes_or_new(ax)
    problem = result.problem
    if field is not None and field_grid is not None:
        plot_field(field, *field_grid, ax=ax)
    plot_sets(problem, coords, ax=ax, view=view)
    rec = result.records[step]
    colors = {"explore": "tab:orange", "goal": "tab:green", "fallback": "tab:purple"}
    tube = rec.plan_tube
    if tube is not None:
        per_move = max(1, (len(tube) - 1) // problem.D)
        start = min(len(tube) - 1, rec.plan_offset * per_move)
        rows = np.arange(start, len(tube))
        plot_boxes(
            tube.lower[rows],
            tube.upper[rows],
            coords,
            ax=ax,
            view=view,
            edgecolor=colors[rec.mode],
            linewidth=0.3,
            alpha=0.5,
        )
        ctrl = rows[(rows - start) % per_move == 0]
        plot_boxes(
            tube.lower[ctrl],
            tube.upper[ctrl],
            coords,
            ax=ax,
            view=view,
            edgecolor=colors[rec.mode],
            linewidth=1.0,
            label=f"{rec.plan_kind} plan tube",
        )
    t_end = np.inf if full_path else rec.time
    mask = result.trajectory_times <= t_end + 1e-12
    path = result.trajectory[mask]
    ax.plot(path[:, coords[0]], path[:, coords[1]], color="k", linewidth=1.2, label="executed path")
    if full_path:
        ax.plot([path[-1, coords[0]]], [path[-1, coords[1]]], "*", color="k", markersize=8, label="final state")
    ax.plot([rec.state[coords[0]]], [rec.state[coords[1]]], "o", color=colors[rec.mode], markersize=5)
    names = getattr(problem.system, "state_names", ())
    if names:
        ax.set_xlabel(names[coords[0]])
        ax.set_ylabel(names[coords[1]])
    ax.set_title(title or f"step {rec.k} ({rec.mode})")
    ax.set_aspect("equal", adjustable="box")
    return ax


def plot_learned_disturbance(
    model: Any,
    component: int,
    grid: np.ndarray,
    *,
    truth: Callable | None = None,
    beta: float = 3.0,
    ax: Any = None,
    label: str | None = None,
) -> Any:
    """The learned GP of one disturbance component along a 1-D input grid: mean, the
    ``mean ± beta std`` band, the observations and (optionally) the truth."""
    ax = axes_or_new(ax)
    gp = model.gps[component]
    g = np.asarray(grid, dtype=float)
    mu, sd = gp.predict(g[:, None])
    name = label or model.names[component]
    ax.fill_between(g, mu - beta * sd, mu + beta * sd, color="tab:blue", alpha=0.2, label=f"mean ± {beta:g} std")
    ax.plot(g, mu, color="tab:blue", label="GP mean")
    if truth is not None:
        ax.plot(g, np.asarray(truth(g), dtype=float), "k--", linewidth=1.0, label="truth")
    X, y = gp.X, gp.y
    if X.shape[1] == 1:
        ax.plot(X[:, 0], y, ".", color="tab:red", markersize=4, label="observations")
    ax.set_ylabel(name)
    return ax


def plot_solve_times(result: Any, *, ax: Any = None, h: float | None = None) -> Any:
    """Stacked bars of the goal and explore MPC solve times of every step of an
    Algorithm 1 run, with the control period ``h`` as a dotted line when given."""
    ax = axes_or_new(ax)
    idx = np.arange(len(result.records))
    gt = np.array([r.goal_time for r in result.records])
    et = np.array([r.explore_time for r in result.records])
    ax.bar(idx, gt, color="tab:green", label="goal MPC")
    ax.bar(idx, et, bottom=gt, color="tab:orange", label="explore MPC")
    if h is not None:
        ax.axhline(h, color="k", linestyle=":", label=f"h = {h:g} s")
    ax.set_xlabel("step")
    ax.set_ylabel("solve time [s]")
    ax.legend(fontsize=7)
    return ax


def pick_snapshots(result: Any, k: int = 4) -> list[int]:
    """``k`` step indices spread over the run, ending at the step that found the goal
    plan when there is one (the panels of Fig. 3)."""
    modes = [r.mode for r in result.records]
    n = len(modes)
    if n == 0:
        return []
    last = next((i for i, r in enumerate(result.records) if r.mode == "goal" and r.plan_origin == r.k), n - 1)
    picks = np.unique(np.linspace(0, last, k).round().astype(int))
    return [int(i) for i in picks]
