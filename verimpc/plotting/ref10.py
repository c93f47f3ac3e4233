"""Plots of the two case studies of the paper's ref. [10] (icy-road vehicle, multirotor in a
wind field): the 2-D ice field and what the GP learned of it, the learned field along the
executed path with its confidence band, the wind field, and the run's time history.

Every function takes ``ax=`` (a new figure's axes when None), returns the axes and never
calls ``show()``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._axes import axes_or_new

__all__ = [
    "plot_scalar_field",
    "plot_gp_field",
    "plot_field_along_path",
    "plot_wind_quiver",
    "plot_mode_history",
    "plot_executed_path",
]


def plot_scalar_field(
    field: Callable[[np.ndarray], np.ndarray],
    xs: np.ndarray,
    ys: np.ndarray,
    *,
    ax: Any = None,
    levels: Any = 12,
    cmap: str = "Blues",
    colorbar: bool = False,
    label: str | None = None,
    **style: Any,
) -> Any:
    """Filled contours of a scalar field of the plane, ``field(points (k, 2)) -> (k,)``, on
    the grid ``xs × ys`` (e.g. the true ice coefficient gamma(X, Y))."""
    ax = axes_or_new(ax)
    X, Y = np.meshgrid(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))
    Z = np.asarray(field(np.column_stack([X.ravel(), Y.ravel()])), dtype=float).reshape(X.shape)
    cs = ax.contourf(X, Y, Z, levels=levels, cmap=cmap, **style)
    if colorbar:
        ax.figure.colorbar(cs, ax=ax, label=label)
    return ax


def plot_gp_field(
    gp: Any,
    xs: np.ndarray,
    ys: np.ndarray,
    *,
    what: str = "mean",
    beta: float = 3.0,
    ax: Any = None,
    levels: Any = 12,
    cmap: str | None = None,
    colorbar: bool = True,
    observations: bool = True,
) -> Any:
    """A 2-D GP posterior on the grid ``xs × ys``: its mean (``what="mean"``) or the width
    ``2 beta std`` of its confidence band (``what="band"``), with the observation points.

    Parameters
    ----------
    gp : GaussianProcess
        With two-dimensional inputs.
    xs, ys : ndarray
    what : {"mean", "band"}
    beta : float
    """
    if what not in ("mean", "band"):
        raise ValueError(f"what must be 'mean' or 'band', got {what!r}")
    ax = axes_or_new(ax)
    X, Y = np.meshgrid(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))
    mu, sd = gp.predict(np.column_stack([X.ravel(), Y.ravel()]))
    Z = (mu if what == "mean" else 2.0 * beta * sd).reshape(X.shape)
    cs = ax.contourf(X, Y, Z, levels=levels, cmap=cmap or ("Blues" if what == "mean" else "Oranges"))
    if colorbar:
        ax.figure.colorbar(cs, ax=ax, label="GP mean" if what == "mean" else f"band width 2·{beta:g}·std")
    if observations and gp.X is not None:
        ax.plot(gp.X[:, 0], gp.X[:, 1], ".", color="k", markersize=3, label="observations")
    return ax


def plot_field_along_path(
    gp: Any,
    path: np.ndarray,
    *,
    truth: Callable | None = None,
    beta: float = 3.0,
    clip: Sequence[float] | None = None,
    ax: Any = None,
    xlabel: str = "X",
) -> Any:
    """A 2-D GP along a path (points (k, 2)), against the path's first coordinate: the mean,
    the ``mean ± beta std`` band (optionally intersected with a known range ``clip``) and the
    truth."""
    ax = axes_or_new(ax)
    pts = np.asarray(path, dtype=float)
    mu, sd = gp.predict(pts)
    lo, hi = mu - beta * sd, mu + beta * sd
    if clip is not None:
        lo, hi = np.clip(lo, clip[0], clip[1]), np.clip(hi, clip[0], clip[1])
    s = pts[:, 0]
    order = np.argsort(s, kind="stable")
    ax.fill_between(s[order], lo[order], hi[order], color="tab:blue", alpha=0.2, label=f"mean ± {beta:g} std")
    ax.plot(s[order], mu[order], color="tab:blue", label="GP mean")
    if truth is not None:
        ax.plot(s[order], np.asarray(truth(pts), dtype=float)[order], "k--", linewidth=1.0, label="truth")
    ax.set_xlabel(xlabel)
    return ax


def plot_wind_quiver(
    g1: Callable, g2: Callable, ys: np.ndarray, zs: np.ndarray, *, ax: Any = None, **style: Any
) -> Any:
    """Quiver of a wind ``(g_1(z), g_2(z))`` that depends on the altitude only, on ``ys × zs``."""
    ax = axes_or_new(ax)
    Y, Z = np.meshgrid(np.asarray(ys, dtype=float), np.asarray(zs, dtype=float))
    U = np.asarray(g1(Z.ravel()), dtype=float).reshape(Z.shape)
    V = np.asarray(g2(Z.ravel()), dtype=float).reshape(Z.shape)
    ax.quiver(Y, Z, U, V, **{"color": "0.6", "width": 0.003, **style})
    return ax


def plot_mode_history(result: Any, coord: int, *, ax: Any = None, label: str | None = None) -> Any:
    """One state coordinate of the true trajectory against time, with the control steps
    coloured by Algorithm 1's mode (explore / fallback / goal)."""
    ax = axes_or_new(ax)
    colors = {"explore": "tab:orange", "goal": "tab:green", "fallback": "tab:purple"}
    ax.plot(result.trajectory_times, result.trajectory[:, coord], color="k", linewidth=1.0)
    seen = set()
    for rec in result.records:
        ax.plot(
            [rec.time],
            [rec.state[coord]],
            "o",
            color=colors[rec.mode],
            markersize=3,
            label=rec.mode if rec.mode not in seen else None,
        )
        seen.add(rec.mode)
    names = getattr(result.problem.system, "state_names", ()) if result.problem is not None else ()
    ax.set_xlabel("t [s]")
    ax.set_ylabel(label or (names[coord] if names else f"x[{coord}]"))
    return ax


def plot_executed_path(result: Any, coords: Sequence[int], *, ax: Any = None, **style: Any) -> Any:
    """The whole executed true path (all steps) projected on ``coords``, with its end point."""
    ax = axes_or_new(ax)
    path = np.asarray(result.trajectory, dtype=float)
    ax.plot(path[:, coords[0]], path[:, coords[1]], **{"color": "k", "linewidth": 1.2, **style})
    ax.plot([path[-1, coords[0]]], [path[-1, coords[1]]], "*", color="tab:green", markersize=9)
    return ax
