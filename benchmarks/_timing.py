"""Timing helper shared by the benchmark scripts (imported from their directory)."""

from __future__ import annotations

import timeit
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Minimum wall time per call of ``number`` calls over ``repeat`` runs (seconds)."""
    return min(timeit.repeat(fn, repeat=repeat, number=number)) / number
