"""Reachable-set MPC on CasADi + Ipopt (eqs. 24 and 27) and independent plan certificates."""

from .certificate import CertificateStatus, PlanCertificate, hull_separation, terminal_slack, verify_plan
from .costs import (
    AuthorsExplorationCost,
    CostContext,
    CostTerms,
    ExplorationCost,
    GoalDistanceCost,
    InputForceCost,
    MPCCost,
)
from .options import MPCOptions
from .providers import (
    AnchorFieldDisturbance,
    ConstantDisturbance,
    ExactDisturbance,
    ExplicitProvider,
    ImplicitProvider,
    MeanDisturbance,
)
from .reach_mpc import CONVERGED_STATUSES, MPCResult, MPCStatus, ReachMPC
from .surrogate import GPSurrogate

__all__ = [
    "ReachMPC",
    "MPCOptions",
    "MPCResult",
    "MPCStatus",
    "GPSurrogate",
    "CONVERGED_STATUSES",
    "verify_plan",
    "PlanCertificate",
    "CertificateStatus",
    "hull_separation",
    "terminal_slack",
    "AnchorFieldDisturbance",
    "ConstantDisturbance",
    "MeanDisturbance",
    "ExactDisturbance",
    "GoalDistanceCost",
    "ExplorationCost",
    "AuthorsExplorationCost",
    "InputForceCost",
    "CostContext",
    "CostTerms",
    "MPCCost",
    "ExplicitProvider",
    "ImplicitProvider",
]
