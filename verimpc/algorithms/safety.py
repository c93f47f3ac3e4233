"""Assumption 1 as a checkable property: closed-loop tubes of the safety controller.

Assumption 1 asks that ``pi_safe`` keeps every trajectory that starts in ``X_safe`` out
of ``X_unsafe`` forever.  Interval reachability cannot prove "forever", but it can prove
it over a horizon: :func:`closed_loop_system` builds the mixed monotone system
``x' = f(x, pi_safe(x), w)`` (its decomposition is produced automatically from the
CasADi graph by :mod:`verimpc.auto`), and

* :func:`safety_tail` computes its embedding tube from a box (e.g. the final box of an
  explore plan) with given disturbance bounds and checks that the tube avoids the
  unsafe set — Algorithm 1 uses it to certify that the ``pi_safe`` tail appended by
  the fallback (line 12) is safe for the horizon it will be used.  By default the tube
  is validated (:mod:`verimpc.validated`) and avoidance is checked on its step
  enclosures, so it holds at every time, not only at the integration points;
* :func:`verify_safety_controller` checks the property from the whole safe set (or each
  box of a partition of it).

``pi_safe`` must be written with :mod:`verimpc.backend` operations (so it also accepts
CasADi symbols), e.g. ``B.minimum``/``B.maximum`` for saturation.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..gp import sound_bounds
from ..mpc.certificate import default_certificate_method, tube_separation
from ..reach import Tube, embedding_tube
from ..results import ResultStatus
from ..system import MixedMonotoneSystem

__all__ = [
    "closed_loop_system",
    "safety_tail",
    "SafetyTailResult",
    "SafetyTailStatus",
    "verify_safety_controller",
    "SafetyControllerReport",
    "SafetyControllerStatus",
]


class _Identity:
    """Hashable by object identity, holding the object (so its id cannot be reused while
    a cache entry exists)."""

    __slots__ = ("obj",)

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __hash__(self) -> int:
        return id(self.obj)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Identity) and other.obj is self.obj


def closed_loop_system(problem: Any) -> MixedMonotoneSystem:
    """``x' = f(x, pi_safe(x), w)`` as a mixed monotone system with no input (m = 0),
    its decomposition built automatically (:func:`verimpc.auto.mixed_monotone`).
    Cached per (system, pi_safe) pair (the last 32 pairs)."""
    return _closed_loop(_Identity(problem.system), _Identity(problem.pi_safe))


@functools.lru_cache(maxsize=32)
def _closed_loop(system_key: _Identity, pi_key: _Identity) -> MixedMonotoneSystem:
    from ..auto import mixed_monotone

    system = system_key.obj
    pi = pi_key.obj

    def f_cl(x, u, w):
        B = backend_of(x, w)
        ux = pi(x)
        if B.name == "casadi" and not hasattr(ux, "shape"):
            ux = B.stack(list(ux))
        return system.f(x, ux, w)

    return mixed_monotone(
        f_cl,
        system.n,
        0,
        system.p,
        name=f"{system.name} under pi_safe",
        state_names=system.state_names,
        disturbance_names=system.disturbance_names,
    )


class SafetyTailStatus(ResultStatus):
    """Outcome of :func:`safety_tail` (:attr:`SafetyTailResult.status`)."""

    #: the ``pi_safe`` tube avoids every unsafe set by the margin
    SAFE = "safe"
    #: the tube comes closer to an unsafe set than the margin
    UNSAFE = "unsafe"
    #: the closed-loop tube could not be computed (see its message)
    TUBE_FAILED = "tube-failed"


@dataclass(kw_only=True)
class SafetyTailResult:
    """A closed-loop ``pi_safe`` tube and whether it avoids the unsafe set.

    Attributes
    ----------
    success : bool
    status : SafetyTailStatus
    message : str
    tube : Tube or None
    min_separation : float
        Smallest separation from an unsafe set (``-inf`` when the tube failed).
    wall_time : float
    """

    success: bool
    status: SafetyTailStatus
    message: str
    tube: Tube | None
    min_separation: float
    wall_time: float


def safety_tail(
    problem: Any,
    box: Box,
    steps: int,
    w_bounds: Any,
    *,
    margin: float = 0.0,
    substeps: int | None = None,
    method: str | None = None,
) -> SafetyTailResult:
    """The embedding tube of ``x' = f(x, pi_safe(x), w)`` from ``box`` over ``steps``
    control periods, with ``w_bounds`` (a Box or a callable of the box), checked against
    ``problem.unsafe_sets`` on its step enclosures (validated) or on the hulls of
    consecutive integration boxes (``method="rk4"``).

    Parameters
    ----------
    problem : SafeExplorationProblem
    box : Box
    steps : int
        Horizon in control periods ``h``.
    w_bounds : Box or callable ``(lower, upper) -> (w_lo, w_hi)``
    margin : float
        Required separation.
    substeps : int, optional
        Integration points per period (default: 4 times the problem's).
    method : {"validated", "rk4"}, optional
        Default: :func:`verimpc.mpc.certificate.default_certificate_method` (validated).
    """
    start = time.perf_counter()
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be a positive integer (control periods), got {steps!r}")
    if not isinstance(box, Box):
        raise TypeError(f"box must be a Box, got {type(box).__name__}")
    method = default_certificate_method() if method is None else method
    cl = closed_loop_system(problem)
    sub = int(substeps) if substeps is not None else 4 * int(problem.substeps)
    tube = embedding_tube(cl, box, np.zeros((int(steps), 0)), problem.h, w_bounds, substeps=sub, method=method)
    if not tube.success:
        return SafetyTailResult(
            success=False,
            status=SafetyTailStatus.TUBE_FAILED,
            message=tube.message,
            tube=tube,
            min_separation=-np.inf,
            wall_time=time.perf_counter() - start,
        )
    worst = np.inf
    for j, unsafe in enumerate(problem.unsafe_sets):
        sep = float(tube_separation(tube, unsafe)[0].min())
        worst = min(worst, sep)
        if sep < margin:
            return SafetyTailResult(
                success=False,
                status=SafetyTailStatus.UNSAFE,
                message=f"the pi_safe tail reaches unsafe set {j} (separation {sep:.4g})",
                tube=tube,
                min_separation=worst,
                wall_time=time.perf_counter() - start,
            )
    return SafetyTailResult(
        success=True,
        status=SafetyTailStatus.SAFE,
        message=f"the pi_safe tail avoids the unsafe set for {steps} periods",
        tube=tube,
        min_separation=worst,
        wall_time=time.perf_counter() - start,
    )


class SafetyControllerStatus(ResultStatus):
    """Outcome of :func:`verify_safety_controller`."""

    #: every start box stays safe (and returns, when asked) over the horizon
    VERIFIED = "verified"
    #: at least one start box fails (see ``failures``)
    FAILED = "failed"


@dataclass(kw_only=True)
class SafetyControllerReport:
    """Outcome of :func:`verify_safety_controller` (Assumption 1 over a horizon).

    Attributes
    ----------
    success : bool
    status : SafetyControllerStatus
    message : str
    horizon : int
    boxes_checked, boxes_failed : int
    min_separation : float
    returns_to_safe : bool or None
        None unless ``require_return``.
    wall_time : float
    failures : list of (Box, str)
        The failing start boxes with the reason.
    tubes : list of Tube
        With ``keep_tubes`` only.
    """

    success: bool
    status: SafetyControllerStatus
    message: str
    horizon: int
    boxes_checked: int
    boxes_failed: int
    min_separation: float
    returns_to_safe: bool | None
    wall_time: float
    failures: list = field(default_factory=list)
    tubes: list = field(default_factory=list)


def _partition(box: Box, splits: Sequence[int]) -> list[Box]:
    axes = []
    for i, k in enumerate(splits):
        edges = np.linspace(box.lower[i], box.upper[i], int(k) + 1)
        axes.append(list(zip(edges[:-1], edges[1:], strict=True)))
    boxes = []
    for combo in np.ndindex(*[len(a) for a in axes]):
        lo = [axes[i][j][0] for i, j in enumerate(combo)]
        hi = [axes[i][j][1] for i, j in enumerate(combo)]
        boxes.append(Box(lo, hi))
    return boxes


def verify_safety_controller(
    problem: Any,
    horizon: int,
    *,
    w_bounds: Any = None,
    region: Box | None = None,
    partition: Sequence[int] | None = None,
    require_return: bool = False,
    margin: float = 0.0,
    keep_tubes: bool = False,
    method: str | None = None,
) -> SafetyControllerReport:
    """Check Assumption 1 for ``horizon`` control periods: the closed-loop tube of
    ``pi_safe`` from the safe set (or from every box of a partition of it) avoids the
    unsafe set; with ``require_return`` its final box must also lie in the safe set.

    Parameters
    ----------
    problem : SafeExplorationProblem
    horizon : int
        Control periods.
    w_bounds : Box or callable, optional
        Disturbance bounds (default: the sound GP bounds of the initial data over the
        problem's ``gp_domain``).
    region : Box, optional
        Start region (default ``problem.safe_set``); must be bounded.
    partition : sequence of int, optional
        Number of cells per state coordinate (default 1 each).
    require_return : bool
        Also demand that the final box lies in the safe set.
    margin : float
    keep_tubes : bool
    method : {"validated", "rk4"}, optional
        Integrator of the closed-loop tubes (:func:`safety_tail`; default validated).

    Returns
    -------
    SafetyControllerReport
    """
    start = time.perf_counter()
    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
    region = problem.safe_set if region is None else region
    if not (np.all(np.isfinite(region.lower)) and np.all(np.isfinite(region.upper))):
        raise ValueError("the start region must be bounded")
    if w_bounds is None:
        model = problem.disturbance_model()
        w_bounds = sound_bounds(model, domain=problem.gp_domain, beta=problem.beta)
    splits = [1] * region.n if partition is None else list(np.atleast_1d(np.asarray(partition, dtype=object)).ravel())
    if len(splits) != region.n:
        raise ValueError(f"partition needs {region.n} entries, got {len(splits)}")
    if not all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k >= 1 for k in splits):
        raise ValueError(f"partition must hold positive integers (cells per coordinate), got {partition!r}")
    cells = _partition(region, splits)
    failures, tubes = [], []
    worst = np.inf
    returns = True if require_return else None
    for cell in cells:
        res = safety_tail(problem, cell, horizon, w_bounds, margin=margin, method=method)
        worst = min(worst, res.min_separation)
        ok = res.success
        if ok and require_return and res.tube is not None:
            final = res.tube.final_box
            back = problem.safe_set.contains_box(final)
            returns = returns and back
            ok = back
            if not back:
                failures.append((cell, "does not return to the safe set"))
        elif not ok:
            failures.append((cell, res.message))
        if keep_tubes:
            tubes.append(res.tube)
    success = not failures
    message = (
        f"pi_safe keeps all {len(cells)} start boxes safe for {horizon} periods"
        if success
        else f"{len(failures)} of {len(cells)} start boxes fail: {failures[0][1]}"
    )
    return SafetyControllerReport(
        success=success,
        status=SafetyControllerStatus.VERIFIED if success else SafetyControllerStatus.FAILED,
        message=message,
        horizon=int(horizon),
        boxes_checked=len(cells),
        boxes_failed=len(failures),
        min_separation=float(worst),
        returns_to_safe=returns,
        wall_time=time.perf_counter() - start,
        failures=failures,
        tubes=tubes,
    )
