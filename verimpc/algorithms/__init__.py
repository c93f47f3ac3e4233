"""Closed-loop algorithms of the paper: Algorithm 1 (safe exploration), Algorithms 2-3
(Pessimism / Optimism), the Assumption-1 safety-controller checks and their
invariance certificates (Assumption 1 for all time)."""

from .algorithm1 import (
    Algorithm1Controller,
    Algorithm1Result,
    Algorithm1Status,
    StepRecord,
    build_mpcs,
    build_nominal_mpc,
    run_algorithm1,
)
from .invariance import (
    CertifiedCell,
    ConfidenceBand,
    Coordinates,
    IdentityCoordinates,
    InvarianceCertificate,
    InvarianceStatus,
    certify_invariance,
    closed_loop_of,
    forever_fallback,
)
from .loop import ClosedLoopTrace, StepController, run_closed_loop
from .plant import simulate_step
from .safety import (
    SafetyControllerReport,
    SafetyControllerStatus,
    SafetyTailResult,
    SafetyTailStatus,
    closed_loop_system,
    safety_tail,
    verify_safety_controller,
)
from .strategies import (
    STRATEGIES,
    CostAwareController,
    Strategy,
    StrategyRun,
    StrategyRunStatus,
    run_optimistic,
    run_pessimistic,
    run_strategy,
    run_true_model,
)

__all__ = [
    "run_algorithm1",
    "Algorithm1Result",
    "Algorithm1Status",
    "StepRecord",
    "Algorithm1Controller",
    "build_mpcs",
    "build_nominal_mpc",
    "simulate_step",
    "run_closed_loop",
    "ClosedLoopTrace",
    "StepController",
    "closed_loop_system",
    "safety_tail",
    "verify_safety_controller",
    "SafetyTailResult",
    "SafetyTailStatus",
    "SafetyControllerReport",
    "SafetyControllerStatus",
    "certify_invariance",
    "InvarianceCertificate",
    "InvarianceStatus",
    "CertifiedCell",
    "Coordinates",
    "IdentityCoordinates",
    "ConfidenceBand",
    "closed_loop_of",
    "forever_fallback",
    "STRATEGIES",
    "Strategy",
    "StrategyRun",
    "StrategyRunStatus",
    "CostAwareController",
    "run_strategy",
    "run_pessimistic",
    "run_optimistic",
    "run_true_model",
]
