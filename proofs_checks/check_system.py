"""The checks of a user's own system or problem: :func:`check_system`.

``check_system(obj)`` runs every check of :data:`SYSTEM_CHECKS` that applies to ``obj``:

* for a :class:`~verimpc.system.MixedMonotoneSystem` (hand-written or from
  :func:`verimpc.auto.mixed_monotone`): the decomposition conditions (1)-(4) of Sec. 5.1
  (:func:`~proofs_checks.monotonicity.check_decomposition`), the monotonicity (8) of the
  embedding system (:func:`~proofs_checks.monotonicity.check_embedding_monotone`) and the
  soundness (9) of its tubes (:func:`~proofs_checks.soundness.check_tube_soundness`);
* for a :class:`~verimpc.problem.SafeExplorationProblem`, the same on its system, plus
  Assumption 1 for its ``pi_safe`` (:func:`verimpc.algorithms.verify_safety_controller`
  from the safe set, over ``D`` periods) and a short Algorithm 1 run audited against
  Theorem 1 (:func:`~proofs_checks.theorem1.check_theorem1`).

A check that does not apply (Assumption 1 of a bare system) is a result with status
``"not-applicable"``, never a pass.  The sampling ranges, ``h``, ``K`` and sample counts
come from a :class:`~proofs_checks.domain.SamplingDomain` (or a TOML file); without one
the defaults are used and every result says so in ``details["domain"]``.  A failing
property carries the smallest failing input found in ``details["counterexample"]``
(:mod:`proofs_checks.counterexample`; :func:`~proofs_checks.counterexample.replay`
re-evaluates it).

:func:`load_object` imports ``MODULE:FACTORY`` for ``verimpc check --system``.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from verimpc._threads import limit_threads
from verimpc.boxes import Box
from verimpc.problem import SafeExplorationProblem
from verimpc.system import MixedMonotoneSystem

from .domain import SamplingDomain, default_domain, problem_domain, resolve_domain
from .result import CheckResult

__all__ = [
    "SYSTEM_CHECKS",
    "SystemCheck",
    "check_system",
    "system_check_names",
    "not_applicable_reason",
    "load_object",
    "SystemSpecError",
]


@dataclass(frozen=True)
class SystemCheck:
    """One check of :func:`check_system`: its name, equation, claim and what it needs
    (``"system"``: any mixed monotone system; ``"problem"``: a SafeExplorationProblem)."""

    name: str
    equation: str
    claim: str
    needs: str


SYSTEM_CHECKS: tuple[SystemCheck, ...] = (
    SystemCheck(
        "decomposition", "Sec. 5.1 (1)-(4)", "delta is a decomposition function of f (conditions (1)-(4))", "system"
    ),
    SystemCheck("embedding_order", "(8)", "the embedding system (7) is monotone in the southeast order", "system"),
    SystemCheck("tube_soundness", "(9)", "embedding tubes contain every true trajectory", "system"),
    SystemCheck(
        "assumption1",
        "Assumption 1",
        "pi_safe keeps every trajectory from the safe set out of the unsafe set (D periods, interval tube)",
        "problem",
    ),
    SystemCheck(
        "theorem1",
        "Theorem 1",
        "a short Algorithm 1 run is persistently safe (every step audited against Theorem 1)",
        "problem",
    ),
)


def system_check_names() -> list[str]:
    """Names of :data:`SYSTEM_CHECKS`, in run order."""
    return [c.name for c in SYSTEM_CHECKS]


def _spec(name: str) -> SystemCheck:
    for c in SYSTEM_CHECKS:
        if c.name == name:
            return c
    raise ValueError(f"unknown system check {name!r}; known: {', '.join(system_check_names())}")


def not_applicable_reason(name: str, obj: Any) -> str | None:
    """Why check ``name`` does not apply to ``obj`` (None when it applies)."""
    spec = _spec(name)
    if spec.needs == "problem" and not isinstance(obj, SafeExplorationProblem):
        return (
            f"{name} needs a SafeExplorationProblem (its pi_safe, safe, goal and unsafe sets), "
            f"but a {type(obj).__name__} was given"
        )
    return None


def _validate(obj: Any) -> tuple[MixedMonotoneSystem, bool]:
    if isinstance(obj, SafeExplorationProblem):
        return obj.system, True
    if isinstance(obj, MixedMonotoneSystem):
        return obj, False
    raise TypeError(
        "check_system needs a MixedMonotoneSystem (hand-written or from verimpc.auto.mixed_monotone) "
        f"or a SafeExplorationProblem, got {type(obj).__name__}"
    )


def check_system(
    system_or_problem: Any,
    *,
    domain: SamplingDomain | str | Path | dict | None = None,
    quick: bool = True,
    only: Iterable[str] | None = None,
    seed: int = 0,
    progress: bool = False,
    on_result: Callable[[CheckResult], None] | None = None,
) -> list[CheckResult]:
    """Run the checks of :data:`SYSTEM_CHECKS` on a user's system or problem.

    Parameters
    ----------
    system_or_problem : MixedMonotoneSystem or SafeExplorationProblem
    domain : SamplingDomain, path of a TOML file or dict, optional
        Sampling ranges, ``h``, ``K`` and sample counts (:mod:`proofs_checks.domain`).
        Default: :func:`~proofs_checks.domain.default_domain` of the system (``[-3, 3]``
        boxes for an unknown system), or :func:`~proofs_checks.domain.problem_domain` of a
        problem; parts a given domain leaves out come from that default.
    quick : bool, default True
        The quick sample sizes (seconds) instead of the full ones.
    only : iterable of str, optional
        Run these checks only (names of :data:`SYSTEM_CHECKS`, in that order).
    seed : int
    progress : bool
        Show progress bars of the long checks.
    on_result : callable, optional
        Called with each result as soon as it is ready.

    Returns
    -------
    list of CheckResult
        One per check (statuses ``passed``, ``failed``, ``not applicable`` or ``error``);
        ``details["domain"]`` is the domain used (with ``source`` and ``defaults_used``),
        ``details["counterexample"]`` the shrunk failing input of a failed property.

    Raises
    ------
    TypeError
        ``system_or_problem`` is neither a system nor a problem.
    ValueError
        An unknown check name, or an invalid domain (wrong lengths, NaN, lower > upper, ...).
    """
    system, is_problem = _validate(system_or_problem)
    base = problem_domain(system_or_problem) if is_problem else default_domain(system)
    dom = resolve_domain(system, domain, base=base)
    wanted = system_check_names() if only is None else [str(x) for x in only]
    for name in wanted:
        _spec(name)  # ValueError for unknown names
    results = []
    for spec in SYSTEM_CHECKS:
        if spec.name not in wanted:
            continue
        res = _run_one(spec, system_or_problem, system, dom, quick, seed, progress)
        res.details.setdefault("domain", dom.to_dict())
        results.append(res)
        if on_result is not None:
            on_result(res)
    return results


def _run_one(
    spec: SystemCheck,
    obj: Any,
    system: MixedMonotoneSystem,
    dom: SamplingDomain,
    quick: bool,
    seed: int,
    progress: bool,
) -> CheckResult:
    claim = f"{spec.claim} ({system.name})"
    reason = not_applicable_reason(spec.name, obj)
    if reason is not None:
        return CheckResult.not_applicable(spec.name, claim, spec.equation, reason, seed=seed)
    start = time.perf_counter()
    try:
        with limit_threads(1, user_api="blas"):  # many tiny GP solves: one BLAS thread
            res = _RUNNERS[spec.name](obj, system, dom, quick, seed, progress)
    except Exception as exc:  # noqa: BLE001 - a crash of the user's model is reported, counts as a failure
        return CheckResult(
            name=spec.name,
            claim=claim,
            equation=spec.equation,
            success=False,
            seed=seed,
            status="error",
            wall_time=time.perf_counter() - start,
            details={"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()},
        )
    res.name = spec.name
    res.claim = claim
    res.equation = spec.equation
    res.wall_time = time.perf_counter() - start
    return res


# ----------------------------------------------------------------------------- the checks
def _decomposition(obj, system, dom, quick, seed, progress) -> CheckResult:
    from .monotonicity import check_decomposition

    return check_decomposition(system=system, quick=quick, seed=seed, domain=dom)


def _embedding(obj, system, dom, quick, seed, progress) -> CheckResult:
    from .monotonicity import check_embedding_monotone

    return check_embedding_monotone(system=system, quick=quick, seed=seed, domain=dom)


def _soundness(obj, system, dom, quick, seed, progress) -> CheckResult:
    from .soundness import check_tube_soundness

    return check_tube_soundness(system=system, quick=quick, seed=seed, domain=dom, progress=progress)


#: Bisections of a failing start cell of Assumption 1 (each halves its widest coordinate).
ASSUMPTION1_BISECTIONS = 12


def _assumption1(problem, system, dom, quick, seed, progress) -> CheckResult:
    from verimpc.algorithms import safety_tail, verify_safety_controller

    w_bounds = _initial_sound_bounds(problem)
    partition = problem.safety_partition
    rep = verify_safety_controller(problem, horizon=problem.D, w_bounds=w_bounds, partition=partition)
    counterexample = None
    if not rep.success and rep.failures:
        counterexample = _shrink_start_box(problem, rep.failures[0][0], w_bounds, safety_tail)
    return CheckResult(
        name="assumption1",
        claim="",
        equation="Assumption 1",
        success=rep.success,
        statistic=float(rep.min_separation),
        statistic_name="min separation of the closed-loop pi_safe tube from X_unsafe (>= 0: avoids)",
        n=rep.boxes_checked,
        seed=seed,
        details={
            "message": rep.message,
            "horizon_periods": rep.horizon,
            "start_boxes": rep.boxes_checked,
            "start_boxes_failed": rep.boxes_failed,
            "partition": list(partition) if partition is not None else None,
            "method": (
                "certificate over D periods: the RK4 embedding tube of x' = f(x, pi_safe(x), w) from every start box "
                "of the safe set, with the sound GP bounds of the initial data, avoids every unsafe box "
                "(verimpc.algorithms.verify_safety_controller; RK4 is not a validated integrator, and the horizon "
                "is D periods, not forever)"
            ),
            "failures": [{"start_box": [b.lower, b.upper], "reason": why} for b, why in rep.failures[:5]],
            "counterexample": counterexample,
        },
    )


def _initial_sound_bounds(problem: Any) -> Any:
    """The sound GP bounds of the problem's initial data over its ``gp_domain`` (the bounds
    :func:`verimpc.algorithms.verify_safety_controller` uses by default)."""
    from verimpc.gp import sound_bounds

    return sound_bounds(problem.disturbance_model(), domain=problem.gp_domain, beta=problem.beta)


def _shrink_start_box(problem: Any, box: Box, w_bounds: Any, safety_tail: Callable[..., Any]) -> dict[str, Any]:
    """Bisect a failing start box of Assumption 1: keep a half whose closed-loop tube still
    reaches the unsafe set, halving the widest coordinate each time; then simulate
    ``pi_safe`` from the centre of the smallest failing box with the true disturbance."""
    from verimpc.algorithms import simulate_step

    current = box
    res = safety_tail(problem, current, problem.D, w_bounds)
    halvings = 0
    for _ in range(ASSUMPTION1_BISECTIONS):
        j = int(np.argmax(current.width))
        if current.width[j] <= 0:
            break
        mid = 0.5 * (current.lower[j] + current.upper[j])
        lo_half = Box(current.lower, np.where(np.arange(current.n) == j, mid, current.upper))
        hi_half = Box(np.where(np.arange(current.n) == j, mid, current.lower), current.upper)
        for half in (lo_half, hi_half):
            r = safety_tail(problem, half, problem.D, w_bounds)
            if not r.success:
                current, res, halvings = half, r, halvings + 1
                break
        else:
            break
    # the true closed loop from the centre (the unknown g of the problem)
    x = current.center
    enters = None
    states = [x]
    try:
        for _k in range(problem.D):
            x, _t, traj = simulate_step(problem.system, problem.true_disturbance, x, problem.pi_safe, problem.h)
            states.extend(traj[1:])
        enters = any(problem.in_unsafe(s) is not None for s in states)
    except RuntimeError:  # the true plant could not be integrated: leave it unknown
        enters = None
    return {
        "property": "assumption1",
        "start_box": [current.lower, current.upper],
        "bisections": halvings,
        "horizon_periods": problem.D,
        "tube_status": res.status,
        "tube_message": res.message,
        "min_separation": res.min_separation,
        "true_trajectory_from_centre_enters_unsafe": enters,
        "note": (
            "the closed-loop tube from this box reaches the unsafe set; the tube over-approximates, so this is "
            "a box the certificate cannot clear (a true violation only if the true trajectory enters it)"
        ),
    }


def _theorem1(problem, system, dom, quick, seed, progress) -> CheckResult:
    from verimpc.algorithms import Algorithm1Controller, verify_safety_controller

    from .theorem1 import check_theorem1

    steps = dom.sample_count("algorithm1_steps", 10, 100, quick)
    rep = verify_safety_controller(problem, horizon=problem.D, partition=problem.safety_partition)
    assume_safe = not rep.success
    try:
        res = check_theorem1(
            problem,
            max_steps=steps,
            seed=seed,
            name="theorem1",
            controller=Algorithm1Controller(problem),
            assume_safe=assume_safe,
            progress=progress,
        )
    except ValueError as exc:  # Algorithm 1 refuses to start (the initial pi_safe plan is not certified)
        return CheckResult(
            name="theorem1",
            claim="",
            equation="Theorem 1",
            success=False,
            seed=seed,
            details={"message": f"Algorithm 1 cannot start: {exc}", "max_steps": steps},
        )
    res.details["max_steps"] = steps
    res.details["assumption1"] = (
        "verified (run without assume_safe)"
        if not assume_safe
        else f"NOT verified ({rep.message}): run with assume_safe=True; every step is audited, but the guarantee "
        "of Theorem 1 does not cover this problem"
    )
    return res


_RUNNERS: dict[str, Callable[..., CheckResult]] = {
    "decomposition": _decomposition,
    "embedding_order": _embedding,
    "tube_soundness": _soundness,
    "assumption1": _assumption1,
    "theorem1": _theorem1,
}


# ----------------------------------------------------------------------------- MODULE:FACTORY
class SystemSpecError(ValueError):
    """``MODULE:FACTORY`` cannot be imported, called, or returns the wrong type."""


def _import(module: str) -> Any:
    path = Path(module)
    if module.endswith(".py") or path.suffix == ".py" or "/" in module or "\\" in module:
        if not path.is_file():
            raise SystemSpecError(f"no such file: {module}")
        name = f"_verimpc_user_{path.stem}"
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise SystemSpecError(f"cannot import {module} as a Python module")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        try:
            spec.loader.exec_module(mod)
        except Exception as exc:  # noqa: BLE001 - the user's module: one line, no traceback
            sys.modules.pop(name, None)
            raise SystemSpecError(f"importing {module} failed: {type(exc).__name__}: {exc}") from exc
        return mod
    added = False
    if "" not in sys.path and str(Path.cwd()) not in sys.path:  # like `python -m`: the working directory
        sys.path.insert(0, str(Path.cwd()))
        added = True
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise SystemSpecError(f"cannot import module {module!r}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - the user's module: one line, no traceback
        raise SystemSpecError(f"importing {module!r} failed: {type(exc).__name__}: {exc}") from exc
    finally:
        if added:
            sys.path.remove(str(Path.cwd()))


def load_object(spec: str) -> MixedMonotoneSystem | SafeExplorationProblem:
    """Import ``MODULE:FACTORY`` and return what the factory returns.

    ``MODULE`` is a dotted module name (importable, or relative to the working directory) or
    the path of a ``.py`` file; ``FACTORY`` a function without required arguments returning a
    :class:`~verimpc.system.MixedMonotoneSystem` or a
    :class:`~verimpc.problem.SafeExplorationProblem` (a module-level instance is accepted too).

    Raises
    ------
    SystemSpecError (a ValueError)
        With a one-line message: a malformed spec, a module that cannot be imported, a missing
        or non-callable attribute, a factory that raises or returns another type.
    """
    if not isinstance(spec, str) or spec.count(":") < 1:
        raise SystemSpecError(
            f"--system must be MODULE:FACTORY (e.g. examples/your_own_system.py:unicycle or mypkg.models:make), "
            f"got {spec!r}"
        )
    module, _, attr = spec.rpartition(":")
    if not module or not attr.isidentifier():
        raise SystemSpecError(f"--system must be MODULE:FACTORY with a Python name after ':', got {spec!r}")
    mod = _import(module)
    if not hasattr(mod, attr):
        public = sorted(
            n
            for n, v in vars(mod).items()
            if not n.startswith("_") and callable(v) and getattr(v, "__module__", None) == mod.__name__
        )
        hint = f" (it defines: {', '.join(public[:12])})" if public else ""
        raise SystemSpecError(f"{module} has no attribute {attr!r}{hint}")
    target = getattr(mod, attr)
    expected = "a MixedMonotoneSystem (hand-written or from verimpc.auto.mixed_monotone) or a SafeExplorationProblem"
    if isinstance(target, (MixedMonotoneSystem, SafeExplorationProblem)):
        return target
    if not callable(target):
        raise SystemSpecError(f"{spec} is a {type(target).__name__}, neither callable nor {expected}")
    try:
        obj = target()
    except Exception as exc:  # noqa: BLE001 - the user's factory: one line, no traceback
        raise SystemSpecError(f"{spec}() raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(obj, (MixedMonotoneSystem, SafeExplorationProblem)):
        raise SystemSpecError(f"{spec}() returned a {type(obj).__name__}; expected {expected}")
    return obj
