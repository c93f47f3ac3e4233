"""verimpc: safe, cost-aware predictive control under unknown state-dependent disturbances.

An implementation of "An Optimistic Approach to Cost-Aware Predictive Control"
(interval reachability by mixed monotonicity, GP disturbance bounds, reachable-set MPC).

The names a user needs are attributes of this package (listed in ``__all__``); the
subpackages (``verimpc.models``, ``verimpc.gp``, ``verimpc.mpc``, ``verimpc.algorithms``,
...) are imported on first attribute access, so ``import verimpc`` stays cheap (numpy
only) and ``verimpc.models.boat_problem()`` works after ``import verimpc`` alone.

Result objects follow one convention (:mod:`verimpc.results`): keyword-only dataclasses
with ``success``, ``status`` (a ``StrEnum``), ``message`` and ``wall_time``.
"""

from __future__ import annotations

import importlib
import logging
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

from .boxes import Box, se_leq
from .results import Result, ResultStatus

if TYPE_CHECKING:  # the lazy names, for type checkers and IDEs
    from . import algorithms as algorithms
    from . import auto as auto
    from . import backend as backend
    from . import experiments as experiments
    from . import gp as gp
    from . import models as models
    from . import mpc as mpc
    from . import plotting as plotting
    from . import scalar as scalar
    from . import testing as testing
    from . import validated as validated
    from .algorithms import (
        STRATEGIES,
        Algorithm1Result,
        InvarianceCertificate,
        StrategyRun,
        certify_invariance,
        run_algorithm1,
        run_strategy,
    )
    from .auto import mixed_monotone
    from .gp import DisturbanceModel, GaussianProcess, sound_bounds
    from .mpc import MPCOptions, MPCResult, PlanCertificate, ReachMPC, verify_plan
    from .problem import CostAwareProblem, SafeExplorationProblem
    from .reach import Tube, embedding_tube, embedding_tube_function
    from .system import MixedMonotoneSystem, embedding_rhs

try:  # the version lives in pyproject.toml only
    __version__ = version("verimpc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree that was never installed
    __version__ = "0+unknown"

logging.getLogger("verimpc").addHandler(logging.NullHandler())

#: public name -> module that defines it (imported on first access, PEP 562)
_LAZY: dict[str, str] = {
    "MixedMonotoneSystem": ".system",
    "embedding_rhs": ".system",
    "mixed_monotone": ".auto",
    "Tube": ".reach",
    "embedding_tube": ".reach",
    "embedding_tube_function": ".reach",
    "GaussianProcess": ".gp",
    "DisturbanceModel": ".gp",
    "sound_bounds": ".gp",
    "ReachMPC": ".mpc",
    "MPCOptions": ".mpc",
    "MPCResult": ".mpc",
    "verify_plan": ".mpc",
    "PlanCertificate": ".mpc",
    "SafeExplorationProblem": ".problem",
    "CostAwareProblem": ".problem",
    "run_algorithm1": ".algorithms",
    "Algorithm1Result": ".algorithms",
    "run_strategy": ".algorithms",
    "StrategyRun": ".algorithms",
    "STRATEGIES": ".algorithms",
    "certify_invariance": ".algorithms",
    "InvarianceCertificate": ".algorithms",
}

#: subpackages and modules reachable as attributes without an explicit import
_SUBMODULES = frozenset(
    {
        "algorithms",
        "auto",
        "backend",
        "boxes",
        "decomposition",
        "experiments",
        "gp",
        "models",
        "mpc",
        "plotting",
        "problem",
        "reach",
        "results",
        "scalar",
        "system",
        "testing",
        "validated",
        "wbounds",
    }
)

__all__ = [
    # boxes and systems
    "Box",
    "se_leq",
    "MixedMonotoneSystem",
    "mixed_monotone",
    "embedding_rhs",
    # tubes
    "Tube",
    "embedding_tube",
    "embedding_tube_function",
    # GP disturbance bounds
    "GaussianProcess",
    "DisturbanceModel",
    "sound_bounds",
    # MPC and certificates
    "ReachMPC",
    "MPCOptions",
    "MPCResult",
    "verify_plan",
    "PlanCertificate",
    # problems and algorithms
    "SafeExplorationProblem",
    "CostAwareProblem",
    "run_algorithm1",
    "Algorithm1Result",
    "run_strategy",
    "StrategyRun",
    "STRATEGIES",
    "certify_invariance",
    "InvarianceCertificate",
    # the result convention
    "ResultStatus",
    "Result",
    "__version__",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module, or a subpackage, on first access (PEP 562)."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value  # later accesses skip this function
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'verimpc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | _SUBMODULES)
