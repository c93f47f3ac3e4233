"""Sampled reachable tubes of embedding systems (eqs. 7, 9, 11, 23, 26).

:func:`embedding_tube` integrates the embedding system (7) — or (11) when the
disturbance bounds depend on the current box — under zero-order-hold inputs and
returns the boxes at ``substeps`` integration points inside every control period of
length ``h`` (the paper's "intermediate reachable sets").  :func:`embedding_tube_function`
builds the RK4 computation as a ``casadi.Function`` for use inside NLPs.

Two integrators, and what they guarantee
----------------------------------------
``method="validated"`` (:mod:`verimpc.validated`) encloses the exact solution of the
embedding system by interval Taylor models in time with an a-priori (Picard) enclosure
of every step, rounded outward: its boxes contain every true trajectory that starts in
``box0`` and whose disturbance stays inside the bounds, at the recorded times, and
``Tube.enclosures`` contain it at *every* time of each integration step — in IEEE
arithmetic, not only up to a discretisation error.  Certificates use it.

``method="rk4"`` (the default, used for planning) is the classical fourth-order
Runge-Kutta method with the fixed step ``dt = h / (substeps * steps_per_substep)``; the
disturbance bounds are re-evaluated at every RK stage from the stage's box.  By the
mixed-monotonicity theorem (eqs. 8-9) the *exact* solution of the embedding ODE encloses
every true trajectory; RK4 approximates it with a global error of order ``dt**4`` and is
**not** a validated integrator, so containment of true trajectories holds up to that
discretisation error.  The error depends on the dynamics and the inputs, not only on
``dt``: at ``dt = 1/30`` s the soundness tests (tests/test_reach.py) measured true
trajectories outside the RK4 tube by up to 7e-7 for the boat and 4e-6 for the multirotor
(|u1| <= 30, |u2| <= 10; about 1e-4 at its case-study step ``dt = 0.1``), always within
``1e-6 + 2 |T(dt) - T(dt/2)|`` — the Richardson estimate of the tube's own RK4 error.  The
RK4 tube is also sampled in time: a property checked at the integration points is not
proven between them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .backend import CASADI, NUMPY, SCALAR, backend_of
from .boxes import Box
from .results import ResultStatus
from .system import MixedMonotoneSystem, embedding_rhs
from .wbounds import ConstantBounds, ParamBounds, WBounds

__all__ = [
    "Tube",
    "TubeStatus",
    "StepEnclosures",
    "embedding_tube",
    "embedding_tube_function",
    "rk4_embedding_step",
    "check_inputs",
    "METHODS",
]

#: Integrators of :func:`embedding_tube`.
METHODS = ("rk4", "validated")


@dataclass
class StepEnclosures:
    """Boxes that each contain every true state over a time interval (validated tubes).

    Attributes
    ----------
    lower, upper : ndarray, shape (N, n)
        Box ``i`` contains every true state for every ``t`` in ``[t0[i], t1[i]]``.
    t0, t1 : ndarray, shape (N,)
        Consecutive intervals (``t1[i] == t0[i + 1]``) covering the tube's time span.  For a
        validated tube: one per interval between two rows of the tube (an integration step
        unless ``steps_per_substep > 1`` or a step was halved: then the hull of its steps),
        or ``enclosure_splits`` equal parts of it.  Iterating yields the boxes.
    """

    lower: np.ndarray
    upper: np.ndarray
    t0: np.ndarray
    t1: np.ndarray

    def __post_init__(self) -> None:
        self.lower = np.asarray(self.lower, dtype=float)
        self.upper = np.asarray(self.upper, dtype=float)
        self.t0 = np.asarray(self.t0, dtype=float)
        self.t1 = np.asarray(self.t1, dtype=float)
        if self.lower.shape != self.upper.shape or self.lower.ndim != 2:
            raise ValueError("lower and upper must be (N, n) arrays of one shape")
        if self.t0.shape != (self.lower.shape[0],) or self.t1.shape != self.t0.shape:
            raise ValueError("t0 and t1 must have one entry per enclosure")

    def __len__(self) -> int:
        return int(self.lower.shape[0])

    def box(self, i: int) -> Box:
        """Enclosure ``i`` as a :class:`Box`."""
        return Box(self.lower[i], self.upper[i], allow_inf=True)

    def covering(self, t: Any) -> np.ndarray:
        """Index of an enclosure whose interval contains each time in ``t`` (the first
        of the two at a boundary); ``-1`` outside the covered span.  The times are
        binary64 numbers: ``t`` within ``1e-12 (1 + |t|)`` of an end of the span counts
        as that end."""
        t = np.asarray(t, dtype=float)
        if len(self) == 0:
            return np.full(t.shape, -1)
        slack = 1e-12 * (1.0 + np.abs(t))
        tc = np.where(np.abs(t - self.t0[0]) <= slack, self.t0[0], t)
        tc = np.where(np.abs(tc - self.t1[-1]) <= slack, self.t1[-1], tc)
        i = np.minimum(np.searchsorted(self.t1, tc, side="left"), len(self) - 1)
        ok = (tc >= self.t0[i]) & (tc <= self.t1[i])
        return np.where(ok, i, -1)

    def contains(self, t: Any, states: Any, tol: float = 0.0) -> np.ndarray:
        """Boolean per sample: ``states[k]`` (shape (M, n)) lies in an enclosure covering
        ``t[k]`` (± tol); False outside the covered span."""
        t = np.asarray(t, dtype=float)
        s = np.atleast_2d(np.asarray(states, dtype=float))
        i = self.covering(t)
        j = np.maximum(i, 0)
        inside = np.all((s >= self.lower[j] - tol) & (s <= self.upper[j] + tol), axis=1)
        # at a boundary the next interval covers t as well
        k = np.minimum(j + 1, len(self) - 1)
        at_edge = (t == self.t1[j]) & (k != j)
        inside_next = np.all((s >= self.lower[k] - tol) & (s <= self.upper[k] + tol), axis=1)
        return (i >= 0) & (inside | (at_edge & inside_next))

    def merged(self, edges: Any) -> StepEnclosures:
        """The hull of the enclosures inside each interval ``[edges[i], edges[i+1]]`` (an
        enclosure belongs to the interval that contains its midpoint; the intervals must be
        tiled by the enclosures, in time order)."""
        edges = np.asarray(edges, dtype=float)
        mid = 0.5 * (self.t0 + self.t1)
        group = np.searchsorted(edges, mid, side="right") - 1
        keep = (group >= 0) & (group < len(edges) - 1)
        group, lower, upper = group[keep], self.lower[keep], self.upper[keep]
        starts = np.flatnonzero(np.r_[True, np.diff(group) != 0]) if len(group) else np.zeros(0, dtype=int)
        if len(starts) != len(edges) - 1 or np.any(group[starts] != np.arange(len(edges) - 1)):
            raise ValueError("every interval of edges must contain at least one enclosure")
        lo = np.minimum.reduceat(lower, starts, axis=0)
        hi = np.maximum.reduceat(upper, starts, axis=0)
        return StepEnclosures(lo, hi, edges[:-1], edges[1:])

    def __iter__(self) -> Iterator[Box]:
        """The enclosures as boxes, in time order."""
        return (self.box(i) for i in range(len(self)))


class TubeStatus(ResultStatus):
    """Outcome of an embedding tube (:attr:`Tube.status`)."""

    #: every entry finite and ordered (and, validated, every step enclosed)
    OK = "ok"
    #: a NaN or inf entry: the embedding diverged (reduce ``h`` or the initial box)
    NON_FINITE = "non-finite"
    #: ``lower > upper`` somewhere beyond round-off
    UNORDERED = "unordered"
    #: validated only: no a-priori enclosure of a step even after halving it
    NO_ENCLOSURE = "no-enclosure"
    #: validated only: the disturbance bounds returned non-finite or unordered values
    BAD_BOUNDS = "bad-bounds"


@dataclass(kw_only=True)
class Tube:
    """A sampled reachable tube: boxes ``[lower[i], upper[i]]`` at ``times[i]``.

    Attributes
    ----------
    lower, upper : ndarray, shape (K*substeps + 1, n)
        Time-major corners; row 0 is the initial box.
    times : ndarray, shape (K*substeps + 1,)
    h : float
        Control period.
    substeps : int
        Integration points per control period (rows per move).
    inputs : ndarray, shape (K, m)
        The zero-order-hold inputs that produced the tube.
    success : bool
        True when every entry is finite and ``lower <= upper`` (up to 1e-9) — and, for a
        validated tube, every step was enclosed.
    status : TubeStatus
        ``"ok"``, ``"non-finite"`` or ``"unordered"``; a validated tube can also report
        ``"no-enclosure"`` (no a-priori enclosure of a step even after halving it, e.g.
        a field that blows up) or ``"bad-bounds"``.
    message : str
        What went wrong and what to try (empty on success).
    wall_time : float
        Wall time in seconds.
    extra : dict
        Diagnostics (``method``; for validated tubes the number of step evaluations,
        halvings and the deterministic coordinates).
    enclosures : StepEnclosures or None
        Validated tubes only: boxes containing every true state over each integration
        step (the rows cover the sample times only).  None for RK4 tubes.
    """

    lower: np.ndarray
    upper: np.ndarray
    times: np.ndarray
    h: float
    substeps: int
    inputs: np.ndarray
    success: bool = True
    status: TubeStatus = TubeStatus.OK
    message: str = ""
    wall_time: float = 0.0
    extra: dict = field(default_factory=dict)
    enclosures: StepEnclosures | None = None

    def __post_init__(self) -> None:
        self.lower = np.asarray(self.lower, dtype=float)
        self.upper = np.asarray(self.upper, dtype=float)
        self.times = np.asarray(self.times, dtype=float)
        self.status = TubeStatus(self.status)
        if self.lower.shape != self.upper.shape or self.lower.ndim != 2:
            raise ValueError(
                f"lower and upper must be (N+1, n) arrays of one shape, got {self.lower.shape}, {self.upper.shape}"
            )
        if self.times.shape != (self.lower.shape[0],):
            raise ValueError("times must have one entry per tube row")
        if not self.success:  # the producer reported a failure (and its status)
            return
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            self.success, self.status = False, TubeStatus.NON_FINITE
            self.message = (
                self.message or "the tube contains NaN or inf: the embedding diverged; reduce h or the initial box"
            )
        elif np.any(self.lower > self.upper + 1e-9):
            self.success, self.status = False, TubeStatus.UNORDERED
            i, j = np.argwhere(self.lower > self.upper + 1e-9)[0]
            self.message = self.message or f"lower > upper at row {i}, component {j}; check the decomposition function"

    @classmethod
    def from_rows(cls, rows_lo: Any, rows_hi: Any, *, h: float, substeps: int, inputs: Any, **fields: Any) -> Tube:
        """The tube of the integration rows ``rows_lo``, ``rows_hi`` (one per point
        ``i * h / substeps``, row 0 the initial box) of the zero-order-hold ``inputs``;
        ``fields`` are the remaining attributes (``success``, ``status``, ``wall_time``, ...)."""
        lower, upper = np.array(rows_lo, dtype=float), np.array(rows_hi, dtype=float)
        times = np.arange(len(lower)) * (float(h) / int(substeps))
        return cls(lower=lower, upper=upper, times=times, h=float(h), substeps=int(substeps), inputs=inputs, **fields)

    @property
    def n(self) -> int:
        return int(self.lower.shape[1])

    def __len__(self) -> int:
        return int(self.lower.shape[0])

    def box(self, i: int) -> Box:
        """The box at row ``i``."""
        return Box(np.minimum(self.lower[i], self.upper[i]), np.maximum(self.lower[i], self.upper[i]), allow_inf=True)

    def boxes(self) -> list[Box]:
        """All boxes, one per row (time-major)."""
        return [self.box(i) for i in range(len(self))]

    def at_control_steps(self) -> Tube:
        """The sub-tube at the control instants ``0, h, 2h, ...`` (rows 0, s, 2s, ...)."""
        idx = np.arange(0, len(self), self.substeps)
        enc = None
        if self.enclosures is not None and len(self.enclosures) and self.success:
            enc = self.enclosures.merged(self.times[idx])
        return Tube(
            lower=self.lower[idx],
            upper=self.upper[idx],
            times=self.times[idx],
            h=self.h,
            substeps=1,
            inputs=self.inputs,
            success=self.success,
            status=self.status,
            message=self.message,
            wall_time=self.wall_time,
            extra=dict(self.extra),
            enclosures=enc,
        )

    @property
    def final_box(self) -> Box:
        return self.box(len(self) - 1)

    def contains_states(self, states: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Boolean per row: ``states[i]`` (shape (N+1, n)) inside box ``i`` (± tol)."""
        s = np.asarray(states, dtype=float)
        return np.all((s >= self.lower - tol) & (s <= self.upper + tol), axis=1)


# --------------------------------------------------------------------- helpers
def _make_bounds(
    w_bounds: Box | WBounds | ParamBounds, p: int, B, params: Any = None
) -> Callable[[Any, Any], tuple[Any, Any]]:
    """Normalise ``w_bounds`` into ``fn(lower, upper) -> (w_lo, w_hi)`` on backend ``B``."""
    if isinstance(w_bounds, Box):
        if w_bounds.n != p:
            raise ValueError(f"w_bounds has dimension {w_bounds.n}, the system has p = {p}")
        return ConstantBounds(B.vector(w_bounds.lower), B.vector(w_bounds.upper))
    if isinstance(w_bounds, ParamBounds):
        if params is None:
            raise TypeError("ParamBounds read the parameter vector of embedding_tube_function; use a WBounds here")
        return lambda lower, upper: w_bounds(lower, upper, params)
    if callable(w_bounds):
        return w_bounds
    raise TypeError(
        "w_bounds must be a Box or a callable WBounds (lower, upper) -> (w_lo, w_hi) (tube functions: or ParamBounds)"
    )


def rk4_embedding_step(
    system: MixedMonotoneSystem, lo: Any, hi: Any, u: Any, dt: float, bounds: Callable[[Any, Any], tuple[Any, Any]]
) -> tuple[Any, Any]:
    """One classical RK4 step of the embedding system (11), for every backend.

    ``bounds(lower, upper)`` returns the disturbance box valid over the stage box
    ``[min(lo, hi), max(lo, hi)]`` (eq. 11: the bounds follow the state)."""
    B = backend_of(lo, hi, u)
    if isinstance(bounds, ConstantBounds):  # bounds independent of the box (eq. 7)
        w_lo, w_hi = bounds.w_lo, bounds.w_hi

        def rhs(a, b):
            return embedding_rhs(system, a, b, u, w_lo, w_hi)
    else:

        def rhs(a, b):
            w_lo, w_hi = bounds(B.emin(a, b), B.emax(a, b))
            return embedding_rhs(system, a, b, u, w_lo, w_hi)

    k1l, k1h = rhs(lo, hi)
    k2l, k2h = rhs(B.axpy(0.5 * dt, k1l, lo), B.axpy(0.5 * dt, k1h, hi))
    k3l, k3h = rhs(B.axpy(0.5 * dt, k2l, lo), B.axpy(0.5 * dt, k2h, hi))
    k4l, k4h = rhs(B.axpy(dt, k3l, lo), B.axpy(dt, k3h, hi))
    return B.rk4_sum(lo, dt, k1l, k2l, k3l, k4l), B.rk4_sum(hi, dt, k1h, k2h, k3h, k4h)


def _scalar_bounds(w_bounds: Box | WBounds, p: int) -> Callable[[list, list], tuple[list, list]]:
    """``w_bounds`` for the float-list fast path: user callables receive numpy arrays."""
    if isinstance(w_bounds, Box):
        return _make_bounds(w_bounds, p, SCALAR)
    if isinstance(w_bounds, ConstantBounds):
        return ConstantBounds(*(np.asarray(v, dtype=float).reshape(p).tolist() for v in (w_bounds.w_lo, w_bounds.w_hi)))
    fn = _make_bounds(w_bounds, p, NUMPY)

    def wrapped(lower: list, upper: list) -> tuple[list, list]:
        w_lo, w_hi = fn(np.array(lower), np.array(upper))
        return (np.asarray(w_lo, dtype=float).reshape(p).tolist(), np.asarray(w_hi, dtype=float).reshape(p).tolist())

    return wrapped


def check_inputs(inputs: Any, m: int, name: str = "inputs") -> np.ndarray:
    """Validate a zero-order-hold input sequence, returning shape (K, m)."""
    try:
        arr = np.asarray(inputs, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array of shape (K, {m}), got {type(inputs).__name__}") from exc
    if arr.ndim == 1 and m == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != m:
        raise ValueError(f"{name} must have shape (K, {m}), got {arr.shape}")
    if arr.shape[0] < 1:
        raise ValueError(f"{name} must contain at least one move")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _check_steps(h: float, substeps: int, steps_per_substep: int) -> None:
    if not np.isfinite(h) or h <= 0:
        raise ValueError(f"h must be a positive number, got {h!r}")
    for label, value in (("substeps", substeps), ("steps_per_substep", steps_per_substep)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{label} must be a positive integer, got {value!r}")


def _check_validated(system: MixedMonotoneSystem, w_bounds: Any, max_halvings: Any, enclosure_splits: Any) -> None:
    """The arguments of a validated tube (``embedding_tube(method="validated")`` and
    :func:`verimpc.validated.validated_tubes`), beyond :func:`_check_steps`."""
    for label, value, low, kind in (
        ("max_halvings", max_halvings, 0, "a non-negative"),
        ("enclosure_splits", enclosure_splits, 1, "a positive"),
    ):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
            raise ValueError(f"{label} must be {kind} integer, got {value!r}")
    if isinstance(w_bounds, Box) and w_bounds.n != system.p:
        raise ValueError(f"w_bounds has dimension {w_bounds.n}, the system has p = {system.p}")
    if not (isinstance(w_bounds, Box) or callable(w_bounds)):
        raise TypeError("w_bounds must be a Box or a callable (lower, upper) -> (w_lo, w_hi)")


# ---------------------------------------------------------------------- numpy
def embedding_tube(
    system: MixedMonotoneSystem,
    box0: Box,
    inputs: Any,
    h: float,
    w_bounds: Box | WBounds,
    *,
    substeps: int = 5,
    steps_per_substep: int = 1,
    method: str = "rk4",
    max_halvings: int = 8,
    enclosure_splits: int = 1,
) -> Tube:
    """Reachable tube of the embedding system under zero-order-hold inputs.

    Implements the sampled embedding dynamics (23) — with ``w_bounds`` a constant
    box this is eq. (7) with ``(w, wh)`` constant; with a callable it is eq. (11).
    See the module docstring for the two integrators.

    Parameters
    ----------
    system : MixedMonotoneSystem
    box0 : Box
        Initial box ``[x0_lower, x0_upper]`` in ``R^n``.
    inputs : array_like, shape (K, m)
        One input per control period (zero-order hold).
    h : float
        Control period.
    w_bounds : Box in ``R^p`` or :class:`~verimpc.wbounds.WBounds`
        Disturbance bounds, constant or ``(lower, upper) -> (w_lo, w_hi)`` valid over the
        box ``[lower, upper]``.
    substeps : int, default 5
        Integration points recorded inside each control period.
    steps_per_substep : int, default 1
        Integration steps between two recorded points (a finer step for verification).
    method : {"rk4", "validated"}, default "rk4"
        ``"validated"``: rigorous enclosures (:mod:`verimpc.validated`); the callable
        ``w_bounds`` is then evaluated on the state enclosure of each whole step.
    max_halvings : int, default 8
        ``"validated"`` only: how often a step without an a-priori enclosure is halved
        before the tube reports ``success=False`` (status ``"no-enclosure"``).
    enclosure_splits : int, default 1
        ``"validated"`` only: ``Tube.enclosures`` holds this many boxes per interval
        between two rows, each covering an equal part of it (read off the steps' Taylor
        models at no extra integration cost: a finer resolution in time for avoidance
        checks).  By default one box per interval (``enclosures[i]`` covers
        ``[times[i], times[i + 1]]``).

    Returns
    -------
    Tube
        ``lower``/``upper`` of shape (K*substeps + 1, n), ``times`` (K*substeps + 1,);
        validated tubes also carry ``enclosures``.
    """
    start = time.perf_counter()
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not isinstance(system, MixedMonotoneSystem):
        raise TypeError("system must be a MixedMonotoneSystem")
    if not isinstance(box0, Box):
        raise TypeError(f"box0 must be a Box, got {type(box0).__name__}")
    if box0.n != system.n:
        raise ValueError(f"box0 has dimension {box0.n}, the system has n = {system.n}")
    u_seq = check_inputs(inputs, system.m)
    _check_steps(h, substeps, steps_per_substep)
    if method == "validated":
        _check_validated(system, w_bounds, max_halvings, enclosure_splits)
        from .validated import validated_tube  # validated imports Tube from here

        return validated_tube(
            system,
            box0,
            u_seq,
            float(h),
            w_bounds,
            substeps=int(substeps),
            steps_per_substep=int(steps_per_substep),
            max_halvings=int(max_halvings),
            enclosure_splits=int(enclosure_splits),
        )
    bounds = _scalar_bounds(w_bounds, system.p)
    K = u_seq.shape[0]
    dt = h / (substeps * steps_per_substep)
    lo = box0.lower.tolist()
    hi = box0.upper.tolist()
    rows_lo = [lo]
    rows_hi = [hi]
    for k in range(K):
        u = u_seq[k].tolist()
        for _ in range(substeps):
            for _ in range(steps_per_substep):
                try:
                    lo, hi = rk4_embedding_step(system, lo, hi, u, dt, bounds)
                except (OverflowError, ValueError) as exc:  # math range/domain error
                    if isinstance(exc, ValueError) and "math domain" not in str(exc):
                        raise
                    lo = hi = [float("nan")] * system.n  # diverged: the Tube reports it
            rows_lo.append(lo)
            rows_hi.append(hi)
    return Tube.from_rows(
        rows_lo,
        rows_hi,
        h=h,
        substeps=substeps,
        inputs=u_seq,
        wall_time=time.perf_counter() - start,
        extra={"method": "rk4"},
    )


# ---------------------------------------------------------------------- casadi
def embedding_tube_function(
    system: MixedMonotoneSystem,
    K: int,
    h: float,
    w_bounds: Box | WBounds | ParamBounds | None = None,
    *,
    substeps: int = 5,
    steps_per_substep: int = 1,
    n_params: int = 0,
    name: str = "embedding_tube",
    symbolic: str = "SX",
) -> ca.Function:
    """The tube of :func:`embedding_tube` as a ``casadi.Function`` (same RK4, same step).

    Parameters
    ----------
    system, K, h, substeps, steps_per_substep : as in :func:`embedding_tube`
        (``K`` is the number of moves).
    w_bounds : Box, WBounds, ParamBounds or None
        * a :class:`Box`: constant bounds baked into the function;
        * ``None``: the constant bounds are the parameter vector ``(w_lo, w_hi)``
          (``n_params`` is then ``2p``);
        * a :class:`~verimpc.wbounds.WBounds` ``(lower, upper) -> (w_lo, w_hi)`` of CasADi
          expressions, or a :class:`~verimpc.wbounds.ParamBounds`
          ``(lower, upper, params) -> (w_lo, w_hi)`` when the bounds depend on the
          parameter vector (e.g. GP data, a confidence multiplier beta).
    n_params : int
        Length of the parameter vector.
    symbolic : {"SX", "MX"}

    Returns
    -------
    casadi.Function
        ``(x0_lower[n], x0_upper[n], inputs[K, m], params[n_params]) ->
        (lower[K*substeps+1, n], upper[K*substeps+1, n])``.
    """
    _check_steps(h, substeps, steps_per_substep)
    if not isinstance(K, (int, np.integer)) or K < 1:
        raise ValueError(f"K must be a positive integer, got {K!r}")
    sym: Any = {"SX": ca.SX, "MX": ca.MX}.get(symbolic)
    if sym is None:
        raise ValueError(f"symbolic must be 'SX' or 'MX', got {symbolic!r}")
    n, m, p = system.n, system.m, system.p
    if w_bounds is None:
        n_params = max(n_params, 2 * p)
    params = sym.sym("params", n_params)
    if w_bounds is None:
        w_lo_p, w_hi_p = params[:p], params[p : 2 * p]
        bounds = lambda lower, upper: (w_lo_p, w_hi_p)  # noqa: E731
    else:
        bounds = _make_bounds(w_bounds, p, CASADI, params)
    x0_lo = sym.sym("x0_lower", n)
    x0_hi = sym.sym("x0_upper", n)
    U = sym.sym("inputs", K, m)
    dt = h / (substeps * steps_per_substep)
    lo, hi = x0_lo, x0_hi
    rows_lo, rows_hi = [lo.T], [hi.T]
    for k in range(K):
        u = U[k, :].T
        for _ in range(substeps):
            for _ in range(steps_per_substep):
                lo, hi = rk4_embedding_step(system, lo, hi, u, dt, bounds)
            rows_lo.append(lo.T)
            rows_hi.append(hi.T)
    return ca.Function(
        name,
        [x0_lo, x0_hi, U, params],
        [ca.vertcat(*rows_lo), ca.vertcat(*rows_hi)],
        ["x0_lower", "x0_upper", "inputs", "params"],
        ["lower", "upper"],
        {"cse": True},  # common subexpression elimination: shared negations, stage terms
    )
