"""Closed-loop algorithms of the paper: Algorithm 1 (safe exploration), Algorithms 2-3
(Pessimism / Optimism) and the Assumption-1 safety-controller checks."""

from .algorithm1 import (
    Algorithm1Controller,
    Algorithm1Result,
    StepRecord,
    build_mpcs,
    build_nominal_mpc,
    run_algorithm1,
)
from .plant import simulate_step
from .safety import SafetyControllerReport, SafetyTailResult, closed_loop_system, safety_tail, verify_safety_controller
from .strategies import (
    STRATEGIES,
    CostAwareController,
    Strategy,
    StrategyRun,
    run_optimistic,
    run_pessimistic,
    run_strategy,
    run_true_model,
)

__all__ = [
    "run_algorithm1",
    "Algorithm1Result",
    "StepRecord",
    "Algorithm1Controller",
    "build_mpcs",
    "build_nominal_mpc",
    "simulate_step",
    "closed_loop_system",
    "safety_tail",
    "verify_safety_controller",
    "SafetyTailResult",
    "SafetyControllerReport",
    "STRATEGIES",
    "Strategy",
    "StrategyRun",
    "CostAwareController",
    "run_strategy",
    "run_pessimistic",
    "run_optimistic",
    "run_true_model",
]
