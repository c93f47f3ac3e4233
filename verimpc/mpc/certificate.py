"""Independent plan certificates: a plan is feasible only if its tube re-checks.

:func:`verify_plan` re-integrates the tube of a candidate input sequence with a finer
step (``refine`` times more integration points than the MPC used) and the caller's —
normally *sound* — disturbance bounds, and checks every constraint of the MPC (24)/(27)
with a margin:

* the inputs lie in the input box;
* the tube was computed (finite, ordered; for the validated tube every step enclosed);
* every true state stays at least ``margin`` away from every unsafe box, along some
  checked coordinate, at *every* time: by default (``method="validated"``) this is
  checked on the validated step enclosures (:mod:`verimpc.validated`), which contain the
  true state over each whole integration step — a proof, given the disturbance bounds;
  with ``method="rk4"`` on the hull of every two consecutive RK4 boxes, which covers the
  tube between the integration points only up to the RK4 and curvature error (kept for
  comparison);
* the final box lies in the target set shrunk by ``terminal_margin``.

Nothing from the NLP (its tube, its multipliers, Ipopt's status) is trusted.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..boxes import Box, checked_coordinates
from ..reach import METHODS, StepEnclosures, Tube, embedding_tube
from ..results import ResultStatus
from ..system import MixedMonotoneSystem

__all__ = [
    "PlanCertificate",
    "CertificateStatus",
    "verify_plan",
    "certificate_method",
    "default_certificate_method",
    "hull_separation",
    "enclosure_separation",
    "tube_separation",
    "terminal_slack",
]


_METHOD: ContextVar[str] = ContextVar("verimpc_certificate_method", default="validated")


def default_certificate_method() -> str:
    """The integrator certificates use when none is given (``"validated"`` unless changed
    by :func:`certificate_method`)."""
    return _METHOD.get()


@contextmanager
def certificate_method(method: str) -> Iterator[None]:
    """Within this context, :func:`verify_plan` and :func:`verimpc.algorithms.safety_tail`
    called without ``method`` use ``method`` — e.g. to run Algorithm 1 with the former RK4
    certificate for comparison (``benchmarks/bench_certificates.py``)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    token = _METHOD.set(method)
    try:
        yield
    finally:
        _METHOD.reset(token)


class CertificateStatus(ResultStatus):
    """Outcome of a plan certificate (:attr:`PlanCertificate.status`)."""

    #: every constraint holds on the refined tube
    VERIFIED = "verified"
    #: the inputs have the wrong shape, are not finite or leave the input box
    INVALID_INPUTS = "invalid-inputs"
    #: the refined tube could not be computed (see its message)
    TUBE_FAILED = "tube-failed"
    #: a step enclosure (or hull) comes closer to an unsafe set than the margin
    UNSAFE = "unsafe"
    #: the final box is not inside the target set
    TARGET_MISSED = "target-missed"
    #: Algorithm 1 only: the plan is certified but the ``pi_safe`` tail after it is not
    UNSAFE_TAIL = "unsafe-tail"


@dataclass(kw_only=True)
class PlanCertificate:
    """Outcome of :func:`verify_plan`.

    Attributes
    ----------
    success : bool
        True iff every check passed.
    status : CertificateStatus
        ``"verified"``, ``"invalid-inputs"``, ``"tube-failed"``, ``"unsafe"`` or
        ``"target-missed"``; Algorithm 1 marks a certified plan whose ``pi_safe`` tail
        fails ``"unsafe-tail"``.
    message : str
        What failed and where (time, set index, margin).
    tube : Tube or None
        The fine re-integrated tube.
    min_separation : float
        Smallest separation from an unsafe box of a step enclosure (validated) or of a
        hull of consecutive boxes (RK4); ``inf`` without unsafe sets.
    terminal_slack : float
        Smallest distance of the final box to the target boundary (negative when it
        sticks out; ``inf`` without a target).
    wall_time : float
        Seconds spent on the certificate.
    details : dict
        ``method`` (the integrator used).
    """

    success: bool
    status: CertificateStatus
    message: str
    tube: Tube | None = None
    min_separation: float = float("inf")
    terminal_slack: float = float("inf")
    wall_time: float = 0.0
    details: dict = field(default_factory=dict)


def hull_separation(lower: np.ndarray, upper: np.ndarray, unsafe: Box, coords: np.ndarray | None = None) -> np.ndarray:
    """Separation of ``hull(box_i, box_{i+1})`` from ``unsafe`` for every consecutive
    pair of rows, shape (N,): the largest gap along the checked coordinates
    (negative = overlap)."""
    try:
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError("lower and upper must be numeric arrays of shape (N, n)") from exc
    if lower.ndim != 2 or lower.shape != upper.shape or lower.shape[1] != unsafe.n or len(lower) == 0:
        raise ValueError(f"lower and upper must both have shape (N, {unsafe.n}), got {lower.shape} and {upper.shape}")
    if np.isnan(lower).any() or np.isnan(upper).any():
        raise ValueError("lower and upper must not contain NaN")
    coords = checked_coordinates(unsafe) if coords is None else coords
    lo = np.minimum(lower[:-1], lower[1:])[:, coords]
    hi = np.maximum(upper[:-1], upper[1:])[:, coords]
    if len(lower) == 1:
        lo, hi = lower[:, coords], upper[:, coords]
    gaps = np.concatenate([unsafe.lower[coords] - hi, lo - unsafe.upper[coords]], axis=1)
    gaps = np.where(np.isfinite(gaps), gaps, -np.inf)
    return gaps.max(axis=1)


def enclosure_separation(enclosures: StepEnclosures, unsafe: Box, coords: np.ndarray | None = None) -> np.ndarray:
    """Separation of every step enclosure from ``unsafe``, shape (N,): the largest gap
    along the checked coordinates (negative = overlap)."""
    coords = checked_coordinates(unsafe) if coords is None else coords
    lo, hi = enclosures.lower[:, coords], enclosures.upper[:, coords]
    gaps = np.concatenate([unsafe.lower[coords] - hi, lo - unsafe.upper[coords]], axis=1)
    gaps = np.where(np.isfinite(gaps), gaps, -np.inf)
    return gaps.max(axis=1)


def tube_separation(tube: Tube, unsafe: Box) -> tuple[np.ndarray, np.ndarray]:
    """``(separation, start time)`` per checked piece of ``tube``: its step enclosures when
    it has them (validated), else the hulls of consecutive boxes (RK4)."""
    if tube.enclosures is not None:
        return enclosure_separation(tube.enclosures, unsafe), tube.enclosures.t0
    return hull_separation(tube.lower, tube.upper, unsafe), tube.times[: max(len(tube) - 1, 1)]


def terminal_slack(final: Box, target: Box) -> float:
    """``min`` over finite target faces of the distance from the final box to the
    boundary (positive inside)."""
    if not isinstance(final, Box) or not isinstance(target, Box):
        bad = "final" if not isinstance(final, Box) else "target"
        raise TypeError(f"{bad} must be a Box, got {type(final if bad == 'final' else target).__name__}")
    if final.n != target.n:
        raise ValueError(f"final and target must have the same dimension, got {final.n} and {target.n}")
    lo_gap = final.lower - target.lower
    hi_gap = target.upper - final.upper
    gaps = np.concatenate([lo_gap[np.isfinite(target.lower)], hi_gap[np.isfinite(target.upper)]])
    return float(gaps.min()) if gaps.size else float("inf")


def verify_plan(
    system: MixedMonotoneSystem,
    box0: Box,
    inputs: Any,
    *,
    h: float,
    substeps: int,
    w_bounds: Any,
    target_set: Box | None = None,
    unsafe_sets: Sequence[Box] = (),
    input_box: Box | None = None,
    refine: int = 4,
    margin: float = 1e-3,
    terminal_margin: float = 0.0,
    target_rule: str = "final",
    method: str | None = None,
) -> PlanCertificate:
    """Re-check a plan with a finer, independent integration (see module docstring).

    Parameters
    ----------
    system : MixedMonotoneSystem
    box0 : Box
        Initial box.
    inputs : array_like, shape (D, m)
    h, substeps : float, int
        Control period and the MPC's integration points per move.
    w_bounds : Box or callable ``(lower, upper) -> (w_lo, w_hi)``
        Disturbance bounds for the re-integration (use the *sound* GP bounds).
    target_set : Box, optional
        ``X_obj`` of (24); the final box must lie inside it.
    unsafe_sets : sequence of Box
    input_box : Box, optional
    refine : int, default 4
        The tube is recomputed with ``substeps * refine`` points per move.
    margin : float, default 1e-3
        Required separation from the unsafe boxes.
    terminal_margin : float, default 0
        Required inset of the final box in the target.
    target_rule : {"final", "any"}
        ``"final"``: the box at the end of the plan must lie in the target (eqs. 24, 27);
        ``"any"``: the box at some control instant ``h, 2h, ...`` must (the authors'
        relaxed goal constraint after the first multirotor step).
    method : {"validated", "rk4"}, optional
        ``"validated"`` (the default, see :func:`certificate_method`): the tube and its step
        enclosures are rigorous (a proof, given the bounds); ``"rk4"``: the classical RK4
        tube and hulls (the former certificate).

    Returns
    -------
    PlanCertificate
    """
    start = time.perf_counter()
    if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")

    def done(success: bool, status: CertificateStatus, message: str, **kw: Any) -> PlanCertificate:
        return PlanCertificate(
            success=success, status=status, message=message, wall_time=time.perf_counter() - start, **kw
        )

    u = np.asarray(inputs, dtype=float)
    if u.ndim != 2 or u.shape[1] != system.m or u.shape[0] < 1:
        return done(False, CertificateStatus.INVALID_INPUTS, f"inputs must have shape (D, {system.m}), got {u.shape}")
    if not np.all(np.isfinite(u)):
        return done(False, CertificateStatus.INVALID_INPUTS, "inputs contain NaN or inf")
    if input_box is not None and not np.all(input_box.contains(u, tol=1e-9)):
        bad = int(np.flatnonzero(~input_box.contains(u, tol=1e-9))[0])
        return done(False, CertificateStatus.INVALID_INPUTS, f"move {bad} = {u[bad].tolist()} is outside the input box")
    if target_rule not in ("final", "any"):
        raise ValueError(f"target_rule must be 'final' or 'any', got {target_rule!r}")
    if not isinstance(refine, (int, np.integer)) or refine < 1:
        raise ValueError(f"refine must be a positive integer, got {refine!r}")
    method = default_certificate_method() if method is None else method
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    tube = embedding_tube(system, box0, u, h, w_bounds, substeps=substeps * int(refine), method=method)
    if not tube.success:
        return done(False, CertificateStatus.TUBE_FAILED, tube.message, tube=tube)
    min_sep = float("inf")
    for j, unsafe in enumerate(unsafe_sets):
        sep, t0 = tube_separation(tube, unsafe)
        worst = float(sep.min())
        min_sep = min(min_sep, worst)
        if worst < margin:
            i = int(np.argmin(sep))
            return done(
                False,
                CertificateStatus.UNSAFE,
                f"tube segment {i} (t = {t0[i]:.4f} s) is within {worst:.4g} of unsafe set {j} (margin {margin})",
                tube=tube,
                min_separation=min_sep,
            )
    slack = float("inf")
    if target_set is not None:
        if target_rule == "final":
            slack = terminal_slack(tube.final_box, target_set)
        else:
            per_move = substeps * int(refine)
            slack = max(terminal_slack(tube.box(r), target_set) for r in range(per_move, len(tube), per_move))
        if slack < terminal_margin:
            return done(
                False,
                CertificateStatus.TARGET_MISSED,
                f"final box leaves the target set by {-slack:.4g} (required inset {terminal_margin})",
                tube=tube,
                min_separation=min_sep,
                terminal_slack=slack,
            )
    return done(
        True,
        CertificateStatus.VERIFIED,
        "every constraint holds on the refined tube"
        + (" (validated enclosures)" if method == "validated" else " (RK4 tube, hulls between points)"),
        tube=tube,
        min_separation=min_sep,
        terminal_slack=slack,
        details={"method": method},
    )
