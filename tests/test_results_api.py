"""The result convention (keyword-only dataclasses with success/status/message/wall_time and
a lowercase-hyphen StrEnum status) and the curated, lazily loaded public API."""

import dataclasses
import inspect
import subprocess
import sys
import typing

import pytest

import verimpc
from proofs_checks.result import CheckResult, CheckStatus
from verimpc.algorithms import (
    Algorithm1Result,
    InvarianceCertificate,
    SafetyControllerReport,
    SafetyTailResult,
    StrategyRun,
    run_strategy,
)
from verimpc.mpc import MPCResult, PlanCertificate
from verimpc.reach import Tube, TubeStatus
from verimpc.results import ResultStatus
from verimpc.scalar import ScalarPlan, plan, random_problem

RESULT_TYPES = [
    Tube,
    PlanCertificate,
    MPCResult,
    SafetyTailResult,
    SafetyControllerReport,
    InvarianceCertificate,
    Algorithm1Result,
    StrategyRun,
    ScalarPlan,
    CheckResult,
]


@pytest.mark.parametrize("cls", RESULT_TYPES, ids=lambda c: c.__name__)
def test_every_result_type_follows_the_convention(cls):
    assert dataclasses.is_dataclass(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    assert all(f.kw_only for f in fields.values()), f"{cls.__name__} has positional fields"
    for name in ("success", "status", "message", "wall_time"):
        assert name in fields, f"{cls.__name__} lacks {name}"
    hints = typing.get_type_hints(cls)
    assert hints["success"] is bool and hints["message"] is str and hints["wall_time"] is float
    enums = [t for t in typing.get_args(hints["status"]) or (hints["status"],) if isinstance(t, type)]
    status = next(t for t in enums if issubclass(t, ResultStatus))
    assert len(status) >= 2
    status.check_spelling()  # lowercase words joined by hyphens
    for member in status:
        assert member == member.value and isinstance(member, str)  # string comparisons keep working


def test_no_solver_string_in_status():
    """Where a solver is involved, its own return string has a field of its own."""
    for cls in (MPCResult, ScalarPlan):
        assert "solver_status" in {f.name for f in dataclasses.fields(cls)}


def test_unknown_status_is_a_value_error_naming_the_accepted_ones():
    with pytest.raises(ValueError, match="'ok', 'non-finite'"):
        TubeStatus("Solve_Succeeded")
    with pytest.raises(ValueError, match="not-available"):
        CheckResult(name="x", claim="c", equation="(1)", success=False, status="not available")
    assert CheckResult(name="x", claim="c", equation="(1)", success=True).status is CheckStatus.PASSED


def test_positional_construction_is_refused():
    with pytest.raises(TypeError):
        PlanCertificate(False, "unsafe", "m")  # type: ignore[misc]


@pytest.mark.parametrize("old", ["pessimistic", "optimistic", "pessimism"])
def test_old_scalar_strategy_spelling_is_a_clear_error(old):
    with pytest.raises(ValueError, match=r"\('Pessimism', 'Optimism'\)"):
        plan(random_problem(0).problem, old)


def test_unknown_strategy_name_is_a_value_error():
    with pytest.raises(ValueError, match="'Pessimism', 'Opt5'"):
        run_strategy(None, "pessimistic")  # type: ignore[arg-type]


def test_public_names_resolve_and_are_documented():
    for name in verimpc.__all__:
        assert getattr(verimpc, name) is not None
    assert set(verimpc.__all__) <= set(dir(verimpc))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = verimpc.nope


def test_options_of_public_functions_are_keyword_only():
    for name in ("embedding_tube", "embedding_tube_function", "mixed_monotone", "run_algorithm1", "verify_plan"):
        sig = inspect.signature(getattr(verimpc, name))
        positional_defaults = [
            p.name for p in sig.parameters.values() if p.kind is p.POSITIONAL_OR_KEYWORD and p.default is not p.empty
        ]
        assert positional_defaults in ([], ["w_bounds"]), (name, positional_defaults)


def test_import_is_lazy_and_subpackages_load_on_first_use():
    code = (
        "import sys, verimpc\n"
        "heavy = [m for m in ('casadi', 'scipy', 'cvxpy', 'verimpc.gp', 'verimpc.mpc') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "p = verimpc.models.boat_problem()\n"
        "assert type(p).__name__ == 'SafeExplorationProblem' and 'verimpc.mpc' in sys.modules\n"
        "assert verimpc.ReachMPC is verimpc.mpc.ReachMPC\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
