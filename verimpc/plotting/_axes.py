"""Shared helper of the plotting submodules (not re-exported)."""

from __future__ import annotations

from typing import Any


def axes_or_new(ax: Any) -> Any:
    """``ax``, or the axes of a new figure when ``ax`` is None."""
    if ax is None:
        import matplotlib.pyplot as plt

        _fig, ax = plt.subplots()
    return ax
