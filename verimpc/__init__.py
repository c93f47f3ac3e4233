"""verimpc: safe, cost-aware predictive control under unknown state-dependent disturbances.

An implementation of "An Optimistic Approach to Cost-Aware Predictive Control"
(interval reachability by mixed monotonicity, GP disturbance bounds, reachable-set MPC).
"""

import logging
from importlib.metadata import PackageNotFoundError, version

from .boxes import Box, se_leq
from .reach import Tube, embedding_tube, embedding_tube_function
from .system import MixedMonotoneSystem, embedding_rhs

try:  # the version lives in pyproject.toml only
    __version__ = version("verimpc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree that was never installed
    __version__ = "0+unknown"

logging.getLogger("verimpc").addHandler(logging.NullHandler())

__all__ = [
    "Box",
    "se_leq",
    "MixedMonotoneSystem",
    "embedding_rhs",
    "Tube",
    "embedding_tube",
    "embedding_tube_function",
    "__version__",
]
