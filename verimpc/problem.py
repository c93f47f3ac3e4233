"""Problem 1 of the paper as data: a safe-exploration scenario for Algorithm 1.

A :class:`SafeExplorationProblem` collects everything Algorithm 1 needs: the mixed
monotone system, the true (unknown to the controller) disturbance, the GP learner
settings and its initial observations, the initial state and box, the safe, goal and
unsafe sets, the input box, the timing (h, D moves of ``substeps`` integration points)
and the safety controller ``pi_safe`` of Assumption 1.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .boxes import Box, as_vector
from .gp import GaussianProcess
from .system import MixedMonotoneSystem

__all__ = ["SafeExplorationProblem", "CostAwareProblem", "checked_coordinates"]


def checked_coordinates(box: Box, reference: Box | None = None) -> np.ndarray:
    """Coordinates along which an unsafe box actually restricts the state.

    A coordinate whose interval is unbounded (or, given ``reference``, covers the
    reference box's extent there) can never separate a tube box from it; dropping it
    keeps the avoidance constraints small (the authors check only positions)."""
    lo, hi = box.lower, box.upper
    keep = np.isfinite(lo) | np.isfinite(hi)
    if reference is not None:
        keep &= ~((lo <= reference.lower) & (hi >= reference.upper))
    return np.flatnonzero(keep)


class _GPScenario:
    """What both problem kinds share: the MPC's box around the measured state and the
    GP learner with its initial (exact) observations."""

    def _validate_common(self, integers: Sequence[str]) -> None:
        """Checks of the fields both problem kinds have (the ``ValueError`` names the field)."""
        if not isinstance(self.system, MixedMonotoneSystem):
            raise TypeError("system must be a MixedMonotoneSystem")
        n, m, p = self.system.n, self.system.m, self.system.p
        self.x0 = as_vector(self.x0, "x0", size=n)
        self.box_radius = np.broadcast_to(as_vector(self.box_radius, "box_radius"), (n,)).copy()
        if np.any(self.box_radius < 0):
            raise ValueError("box_radius must be non-negative")
        for label, size in (("goal_set", n), ("input_box", m)):
            box = getattr(self, label)
            if not isinstance(box, Box):
                raise TypeError(f"{label} must be a Box, got {type(box).__name__}")
            if box.n != size:
                raise ValueError(f"{label} must have dimension {size}, got {box.n}")
        if not np.all(np.isfinite(self.input_box.width)):
            raise ValueError("input_box must be bounded")
        if not (np.isfinite(self.h) and self.h > 0):
            raise ValueError(f"h must be positive, got {self.h!r}")
        for label in integers:
            value = getattr(self, label)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        if (
            len(self.disturbance_inputs) != p
            or len(self.gp_hyperparameters) != p
            or len(self.initial_observations) != p
        ):
            raise ValueError(f"disturbance_inputs, gp_hyperparameters and initial_observations need p = {p} entries")
        self.disturbance_inputs = [tuple(int(i) for i in idx) for idx in self.disturbance_inputs]
        for idx in self.disturbance_inputs:
            if not idx or min(idx) < 0 or max(idx) >= n:
                raise ValueError(f"disturbance input indices {idx} out of range for n = {n}")
        self.unsafe_sets = list(self.unsafe_sets)
        for j, box in enumerate(self.unsafe_sets):
            if not isinstance(box, Box) or box.n != n:
                raise ValueError(f"unsafe_sets[{j}] must be a Box of dimension {n}")
            if box.contains(self.x0):
                raise ValueError(f"the initial state x0 lies in unsafe_sets[{j}]")
        w0 = np.asarray(self.true_disturbance(self.x0), dtype=float)
        if w0.shape != (p,):
            raise ValueError(f"true_disturbance must return shape ({p},), got {w0.shape}")

    def state_box(self, x: Any) -> Box:
        """The box ``x ± box_radius`` used as the MPC's initial box at state ``x``."""
        return Box.from_point(x, self.box_radius)

    def new_gps(self) -> list[GaussianProcess]:
        """Fresh GPs fitted to the initial observations (one per component)."""
        return [
            GaussianProcess(ls, sf, sn2).fit(X, y)
            for (ls, sf, sn2), (X, y) in zip(self.gp_hyperparameters, self.initial_observations, strict=True)
        ]

    def disturbance_model(self):
        """A :class:`verimpc.gp.DisturbanceModel` holding the initial observations."""
        from .gp import DisturbanceModel  # noqa: PLC0415

        return DisturbanceModel(self.new_gps(), self.disturbance_inputs)

    def observe(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """The exact observation ``(x, g(x))`` at the true state (noise free, as in the
        authors' code)."""
        x = np.asarray(x, dtype=float)
        return x, np.asarray(self.true_disturbance(x), dtype=float)


@dataclass
class SafeExplorationProblem(_GPScenario):
    """A scenario for Algorithm 1 (Problem 1 with Assumption 1).

    Attributes
    ----------
    name : str
    system : MixedMonotoneSystem
    true_disturbance : callable ``x (n,) -> w (p,)``
        The unknown ``g(x)`` that drives the true plant and produces the observations.
    disturbance_inputs : sequence of index tuples, length p
        State coordinates each ``g_i`` depends on (the GP input of component i).
    gp_hyperparameters : sequence of (lengthscale, signal_variance, noise_variance)
        Fixed GP hyperparameters per component (the authors fit none).
    initial_observations : sequence of (X (k, d), y (k,))
        Initial exact observations of each ``g_i``.
    x0 : ndarray (n,)
        Initial true state (must lie in ``safe_set``).
    box_radius : ndarray (n,)
        The box ``x ± box_radius`` around the measured state used at every step.
    safe_set, goal_set : Box
    unsafe_sets : list of Box
    input_box : Box
    h : float
        Control period.
    D : int
        Moves per MPC plan.
    substeps : int
        Integration points per move.
    pi_safe : callable ``x (n,) -> u (m,)``
        Safety controller of Assumption 1.
    beta : float
        Confidence multiplier (the paper's ``sqrt(beta_t)``; the authors fix 3).
    gp_domain : Box
        State region over which the GP posterior is tabulated for the MPC.
    goal_center : ndarray (n,)
        ``C_goal`` of the goal cost (48); defaults to the goal box centre (finite part).
    true_fields : sequence of callables, optional
        The ``g_i`` as functions of their GP inputs (numpy and CasADi), when known
        (used by the "Best" baseline and the plots).
    explore_cost : str
        ``"paper"`` (eq. 49 as printed) or ``"authors"`` (eq. 48, what the code used).
    explore_weights : (float, float)
        Weights of the two information terms of eq. (49) (the paper: 1 and 0.5).
    explore_target : Box, optional
        Terminal set of the explore MPC, a subset of ``safe_set`` (default: the safe
        set itself, as in (24)); e.g. the safe set with a speed bound, from which the
        ``pi_safe`` tail of the fallback can be certified.
    """

    name: str
    system: MixedMonotoneSystem
    true_disturbance: Callable[[np.ndarray], np.ndarray]
    disturbance_inputs: Sequence[Sequence[int]]
    gp_hyperparameters: Sequence[tuple]
    initial_observations: Sequence[tuple]
    x0: Any
    box_radius: Any
    safe_set: Box
    goal_set: Box
    unsafe_sets: Sequence[Box]
    input_box: Box
    h: float
    D: int
    substeps: int
    pi_safe: Callable[[np.ndarray], np.ndarray]
    beta: float = 3.0
    gp_domain: Box | None = None
    goal_center: Any = None
    true_fields: Sequence[Callable[[Any], Any]] | None = None
    explore_cost: str = "paper"
    explore_weights: tuple = (1.0, 0.5)
    explore_target: Box | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._validate_common(("D", "substeps"))
        n, m = self.system.n, self.system.m
        if not isinstance(self.safe_set, Box):
            raise TypeError(f"safe_set must be a Box, got {type(self.safe_set).__name__}")
        if self.safe_set.n != n:
            raise ValueError(f"safe_set must have dimension {n}, got {self.safe_set.n}")
        if not self.safe_set.contains(self.x0):
            raise ValueError("the initial state x0 must lie in safe_set (Problem 1)")
        if not (np.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"beta must be a non-negative number, got {self.beta!r}")
        if self.explore_cost not in ("paper", "authors"):
            raise ValueError(f"explore_cost must be 'paper' or 'authors', got {self.explore_cost!r}")
        u0 = np.asarray(self.pi_safe(self.x0), dtype=float)
        if u0.shape != (m,):
            raise ValueError(f"pi_safe must return an input of shape ({m},), got {u0.shape}")
        if self.goal_center is None:
            c = np.where(np.isfinite(self.goal_set.center), self.goal_set.center, 0.0)
            self.goal_center = c
        self.goal_center = as_vector(self.goal_center, "goal_center", size=n)
        if self.gp_domain is None:
            self.gp_domain = self.safe_set.hull(self.goal_set)
        if self.explore_target is None:
            self.explore_target = self.safe_set
        if not isinstance(self.explore_target, Box) or not self.safe_set.contains_box(self.explore_target):
            raise ValueError("explore_target must be a Box inside safe_set")

    # ------------------------------------------------------------------ helpers
    def in_unsafe(self, x: Any) -> int | None:
        """Index of the first unsafe set containing the point ``x`` (None if safe)."""
        for j, box in enumerate(self.unsafe_sets):
            if box.contains(x):
                return j
        return None


@dataclass
class CostAwareProblem(_GPScenario):
    """Problem 2 of the paper as data: reach the goal with minimal incurred cost
    (Algorithms 2 and 3; the planar-multirotor Monte Carlo of Sec. 8.2).

    Attributes
    ----------
    name : str
    system : MixedMonotoneSystem
    true_disturbance : callable ``x (n,) -> w (p,)``
    true_fields : sequence of callables
        ``g_i`` of their GP inputs (numpy and CasADi; the "Best" baseline uses them).
    disturbance_inputs, gp_hyperparameters, initial_observations : as in
        :class:`SafeExplorationProblem`.
    x0 : ndarray (n,)
    box_radius : ndarray (n,)
        The MPC's box ``x ± box_radius`` around the measured state (0 in the authors' MC).
    goal_set : Box
    input_box : Box
    h : float
    D : int
    substeps : int
    move_cost : callable ``u (m,) -> float``
        Cost incurred by applying one move (eq. 53 per move).
    beta_max : float
        ``beta_MAX`` (the authors: 3).
    gp_domain : Box
    unsafe_sets : list of Box
        Usually empty (the authors' MC defines but does not use them).
    max_steps : int
    goal_relaxation : {"authors", "paper"}
        ``"paper"``: the final box must lie in the goal at every solve (27); ``"authors"``:
        only at the first solve, afterwards any control-instant box (their ``hit_goal``).
    """

    name: str
    system: MixedMonotoneSystem
    true_disturbance: Callable[[np.ndarray], np.ndarray]
    true_fields: Sequence[Callable[[Any], Any]]
    disturbance_inputs: Sequence[Sequence[int]]
    gp_hyperparameters: Sequence[tuple]
    initial_observations: Sequence[tuple]
    x0: Any
    box_radius: Any
    goal_set: Box
    input_box: Box
    h: float
    D: int
    substeps: int
    move_cost: Callable[[np.ndarray], float]
    beta_max: float = 3.0
    gp_domain: Box | None = None
    unsafe_sets: Sequence[Box] = ()
    max_steps: int = 100
    goal_relaxation: str = "authors"
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._validate_common(("D", "substeps", "max_steps"))
        if len(self.true_fields) != self.system.p:
            raise ValueError(f"true_fields needs p = {self.system.p} entries")
        if not (np.isfinite(self.beta_max) and self.beta_max >= 0):
            raise ValueError(f"beta_max must be non-negative, got {self.beta_max!r}")
        if self.goal_relaxation not in ("authors", "paper"):
            raise ValueError(f"goal_relaxation must be 'authors' or 'paper', got {self.goal_relaxation!r}")
        if self.gp_domain is None:
            self.gp_domain = self.goal_set
