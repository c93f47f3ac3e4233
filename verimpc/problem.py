"""Problem 1 of the paper as data: a safe-exploration scenario for Algorithm 1.

A :class:`SafeExplorationProblem` collects everything Algorithm 1 needs: the mixed
monotone system, the true (unknown to the controller) disturbance, the GP learner
settings and its initial observations, the initial state and box, the safe, goal and
unsafe sets, the input box, the timing (h, D moves of ``substeps`` integration points)
and the safety controller ``pi_safe`` of Assumption 1.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .boxes import Box, as_vector
from .gp import DisturbanceModel, GaussianProcess, component_domains
from .mpc.costs import MPCCost
from .system import MixedMonotoneSystem

__all__ = ["SafeExplorationProblem", "CostAwareProblem", "certificate_beta", "with_eq17_beta"]


class _GPScenario:
    """What both problem kinds share: the MPC's box around the measured state and the
    GP learner with its initial (exact) observations."""

    if TYPE_CHECKING:  # the fields both problem dataclasses declare (declared there, not here)
        name: str
        system: MixedMonotoneSystem
        x0: Any
        box_radius: Any
        goal_set: Box
        input_box: Box
        h: float
        substeps: int
        D: int
        unsafe_sets: Sequence[Box]
        true_disturbance: Callable[[np.ndarray], np.ndarray]
        disturbance_inputs: Sequence[Sequence[int]]
        gp_hyperparameters: Sequence[tuple]
        initial_observations: Sequence[tuple]
        gp_domain: Box | Sequence[Box] | None
        initial_guesses: Sequence[np.ndarray] | None
        surrogate_options: Mapping[str, Any]

    def _set(self, name: str, value: Any) -> None:
        """Normalise a field of the frozen dataclass during ``__post_init__``."""
        object.__setattr__(self, name, value)

    def _validate_common(self, integers: Sequence[str], default_domain: Box) -> None:
        """Checks of the fields both problem kinds have (the ``ValueError`` names the field)."""
        if not isinstance(self.system, MixedMonotoneSystem):
            raise TypeError("system must be a MixedMonotoneSystem")
        n, m, p = self.system.n, self.system.m, self.system.p
        self._set("x0", as_vector(self.x0, "x0", size=n))
        self._set("box_radius", np.broadcast_to(as_vector(self.box_radius, "box_radius"), (n,)).copy())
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
        self._set("disturbance_inputs", [tuple(int(i) for i in idx) for idx in self.disturbance_inputs])
        for idx in self.disturbance_inputs:
            if not idx or min(idx) < 0 or max(idx) >= n:
                raise ValueError(f"disturbance input indices {idx} out of range for n = {n}")
        self._set("unsafe_sets", list(self.unsafe_sets))
        for j, box in enumerate(self.unsafe_sets):
            if not isinstance(box, Box) or box.n != n:
                raise ValueError(f"unsafe_sets[{j}] must be a Box of dimension {n}")
            if box.contains(self.x0):
                raise ValueError(f"the initial state x0 lies in unsafe_sets[{j}]")
        w0 = np.asarray(self.true_disturbance(self.x0), dtype=float)
        if w0.shape != (p,):
            raise ValueError(f"true_disturbance must return shape ({p},), got {w0.shape}")
        domain = default_domain if self.gp_domain is None else self.gp_domain
        self._set("gp_domain", tuple(component_domains(self.disturbance_inputs, domain)))
        guesses = self.initial_guesses
        if guesses is not None:
            arrs = tuple(np.asarray(g, dtype=float) for g in guesses)
            for j, g in enumerate(arrs):
                if g.shape != (self.D, m) or not np.all(np.isfinite(g)):
                    raise ValueError(
                        f"initial_guesses[{j}] must be a finite ({self.D}, {m}) array, got shape {g.shape}"
                    )
            self._set("initial_guesses", arrs)
        if not isinstance(self.surrogate_options, Mapping):
            raise TypeError(
                f"surrogate_options must be a mapping of GPSurrogate options, got {self.surrogate_options!r}"
            )
        self._set("surrogate_options", dict(self.surrogate_options))

    def state_box(self, x: Any) -> Box:
        """The box ``x ± box_radius`` used as the MPC's initial box at state ``x``."""
        return Box.from_point(x, self.box_radius)

    def new_gps(self) -> list[GaussianProcess]:
        """Fresh GPs fitted to the initial observations (one per component)."""
        return [
            GaussianProcess(ls, sf, sn2).fit(X, y)
            for (ls, sf, sn2), (X, y) in zip(self.gp_hyperparameters, self.initial_observations, strict=True)
        ]

    def disturbance_model(self) -> DisturbanceModel:
        """A :class:`verimpc.gp.DisturbanceModel` holding the initial observations."""
        return DisturbanceModel(self.new_gps(), self.disturbance_inputs)

    def observe(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """The exact observation ``(x, g(x))`` at the true state (noise free, as in the
        authors' code)."""
        x = np.asarray(x, dtype=float)
        return x, np.asarray(self.true_disturbance(x), dtype=float)


@dataclass(frozen=True, kw_only=True)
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
    gp_domain : tuple of Box, one per component
        Where the GP posterior is tabulated (sound bounds) and fitted (the MPC's
        surrogate), in each component's own GP input coordinates.  Given as one Box per
        component or as a Box over the full state (projected); default: the hull of the
        safe and the goal set, projected.
    goal_center : ndarray (n,)
        ``C_goal`` of the goal cost (48); defaults to the goal box centre (finite part).
    true_fields : sequence of callables, optional
        The ``g_i`` as functions of their GP inputs (numpy and CasADi), when known
        (used by the "Best" baseline and the plots).
    explore_cost : {"paper", "authors"} or MPCCost
        ``"paper"`` (eq. 49 as printed, with ``exploration_terms``), ``"authors"`` (eq. 48,
        what the code used) or a cost object of the scenario (:class:`verimpc.mpc.MPCCost`).
    explore_weights : (float, float)
        Weights of the two information terms of eq. (49) (the paper: 1 and 0.5).
    exploration_terms : sequence of (component, state coordinate, weight), optional
        The information terms of eq. (49) (needed by ``explore_cost="paper"``).
    explore_target : Box, optional
        Terminal set of the explore MPC, a subset of ``safe_set`` (default: the safe
        set itself, as in (24)); e.g. the safe set with a speed bound, from which the
        ``pi_safe`` tail of the fallback can be certified.
    initial_guesses : sequence of arrays (D, m), optional
        Cold-start input sequences of the NLPs (default: the centre of the input box).
    surrogate_options : mapping, optional
        Options of the planning NLPs' :class:`verimpc.mpc.GPSurrogate` for this scenario.
    safety_partition : sequence of int, optional
        Cells per state coordinate of the Assumption-1 check from the safe set.
    safety_certificate : InvarianceCertificate, optional
        An invariance certificate of ``pi_safe``
        (:func:`verimpc.algorithms.certify_invariance`).  When it holds forever, is a
        proof, and its region contains ``explore_target`` and the initial box, Algorithm 1
        lets the fallback run indefinitely (:func:`verimpc.algorithms.forever_fallback`).
    beta_rule : Eq17Beta, optional
        The paper's ``sqrt(beta_t)`` of eq. (17) (:class:`verimpc.gp.Eq17Beta`): Algorithm 1
        then certifies every plan with ``beta = beta_rule.sqrt_beta(t)`` at the current
        number ``t`` of observations (recomputed as observations arrive), and its
        certificates hold with probability ``>= 1 - eta``; ``beta`` is then the planning
        NLPs' multiplier (the case studies use ``sqrt(beta_t)`` at ``t0 + 100``, at least
        the certificate's over a 100-step run).  None: the fixed ``beta`` (no stated
        probability).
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
    gp_domain: Box | Sequence[Box] | None = None
    goal_center: Any = None
    true_fields: Sequence[Callable[[Any], Any]] | None = None
    explore_cost: str | MPCCost = "paper"
    explore_weights: tuple = (1.0, 0.5)
    exploration_terms: Sequence[tuple[int, int, float]] | None = None
    explore_target: Box | None = None
    initial_guesses: Sequence[np.ndarray] | None = None
    surrogate_options: Mapping[str, Any] = field(default_factory=dict)
    safety_partition: Sequence[int] | None = None
    safety_certificate: Any = None
    beta_rule: Any = None

    def __post_init__(self) -> None:
        if self.beta_rule is not None and not callable(getattr(self.beta_rule, "sqrt_beta", None)):
            raise TypeError(f"beta_rule must be an Eq17Beta, got {type(self.beta_rule).__name__}")
        if self.safety_certificate is not None and not all(
            hasattr(self.safety_certificate, a) for a in ("holds_forever", "is_proof", "region_boxes")
        ):
            raise TypeError(
                "safety_certificate must be an InvarianceCertificate, got " + type(self.safety_certificate).__name__
            )
        if not isinstance(self.safe_set, Box):
            raise TypeError(f"safe_set must be a Box, got {type(self.safe_set).__name__}")
        if isinstance(self.system, MixedMonotoneSystem) and self.safe_set.n != self.system.n:
            raise ValueError(f"safe_set must have dimension {self.system.n}, got {self.safe_set.n}")
        default_domain = self.safe_set.hull(self.goal_set) if isinstance(self.goal_set, Box) else None
        self._validate_common(("D", "substeps"), default_domain)
        n, m = self.system.n, self.system.m
        if not self.safe_set.contains(self.x0):
            raise ValueError("the initial state x0 must lie in safe_set (Problem 1)")
        if not (np.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"beta must be a non-negative number, got {self.beta!r}")
        if isinstance(self.explore_cost, str):
            if self.explore_cost not in ("paper", "authors"):
                raise ValueError(f"explore_cost must be 'paper', 'authors' or an MPCCost, got {self.explore_cost!r}")
        elif not isinstance(self.explore_cost, MPCCost):
            raise TypeError(
                f"explore_cost must be 'paper', 'authors' or an MPCCost, got {type(self.explore_cost).__name__}"
            )
        if self.exploration_terms is not None:
            self._set("exploration_terms", tuple((int(i), int(c), float(w)) for i, c, w in self.exploration_terms))
        if self.explore_cost == "paper" and self.exploration_terms is None:
            raise ValueError("explore_cost='paper' needs exploration_terms = [(component, coord, weight), ...]")
        if self.safety_partition is not None:
            cells = tuple(int(k) for k in self.safety_partition)
            if len(cells) != n or min(cells) < 1:
                raise ValueError(f"safety_partition needs {n} positive cell counts, got {self.safety_partition!r}")
            self._set("safety_partition", cells)
        u0 = np.asarray(self.pi_safe(self.x0), dtype=float)
        if u0.shape != (m,):
            raise ValueError(f"pi_safe must return an input of shape ({m},), got {u0.shape}")
        goal_center = self.goal_center
        if goal_center is None:
            goal_center = np.where(np.isfinite(self.goal_set.center), self.goal_set.center, 0.0)
        self._set("goal_center", as_vector(goal_center, "goal_center", size=n))
        if self.explore_target is None:
            self._set("explore_target", self.safe_set)
        if not isinstance(self.explore_target, Box) or not self.safe_set.contains_box(self.explore_target):
            raise ValueError("explore_target must be a Box inside safe_set")

    # ------------------------------------------------------------------ helpers
    def in_unsafe(self, x: Any) -> int | None:
        """Index of the first unsafe set containing the point ``x`` (None if safe)."""
        for j, box in enumerate(self.unsafe_sets):
            if box.contains(x):
                return j
        return None


@dataclass(frozen=True, kw_only=True)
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
    gp_domain : tuple of Box, one per component
        As in :class:`SafeExplorationProblem` (default: the goal set, projected).
    unsafe_sets : list of Box
        Usually empty (the authors' MC defines but does not use them).
    max_steps : int
    goal_relaxation : {"authors", "paper"}
        ``"paper"``: the final box must lie in the goal at every solve (27); ``"authors"``:
        only at the first solve, afterwards any control-instant box (their ``hit_goal``).
    mpc_cost : MPCCost, optional
        The planning cost of the NLPs (default: :class:`verimpc.mpc.InputForceCost` with
        ``L = 0.5``); ``move_cost`` is what a run incurs.
    initial_guesses : sequence of arrays (D, m), optional
        Cold-start input sequences of the NLPs (default: the centre of the input box).
    surrogate_options : mapping, optional
        Options of the NLPs' :class:`verimpc.mpc.GPSurrogate` for this scenario.
    seed : int, optional
        The Monte Carlo seed the scenario was drawn with (reported by the runs).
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
    gp_domain: Box | Sequence[Box] | None = None
    unsafe_sets: Sequence[Box] = ()
    max_steps: int = 100
    goal_relaxation: str = "authors"
    mpc_cost: MPCCost | None = None
    initial_guesses: Sequence[np.ndarray] | None = None
    surrogate_options: Mapping[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        self._validate_common(("D", "substeps", "max_steps"), self.goal_set)
        if len(self.true_fields) != self.system.p:
            raise ValueError(f"true_fields needs p = {self.system.p} entries")
        if not (np.isfinite(self.beta_max) and self.beta_max >= 0):
            raise ValueError(f"beta_max must be non-negative, got {self.beta_max!r}")
        if self.goal_relaxation not in ("authors", "paper"):
            raise ValueError(f"goal_relaxation must be 'authors' or 'paper', got {self.goal_relaxation!r}")
        if self.mpc_cost is not None and not isinstance(self.mpc_cost, MPCCost):
            raise TypeError(f"mpc_cost must be an MPCCost, got {type(self.mpc_cost).__name__}")


def certificate_beta(problem: Any, model: Any = None) -> float:
    """The multiplier Algorithm 1 certifies with: ``problem.beta``, or ``sqrt(beta_t)`` of
    eq. (17) at the number of observations of ``model`` (default: the initial data) when
    the problem has a ``beta_rule``."""
    rule = getattr(problem, "beta_rule", None)
    if rule is None:
        return float(problem.beta)
    model = problem.disturbance_model() if model is None else model
    t = min(gp.n_observations for gp in model.gps)
    return float(rule.sqrt_beta(t))


def with_eq17_beta(problem: SafeExplorationProblem, eta: float, plan_steps: int = 100) -> SafeExplorationProblem:
    """``problem`` with the paper's ``sqrt(beta_t)`` of eq. (17) instead of its fixed ``beta``.

    The constants: ``n`` the state dimension, ``p`` the number of components, ``log a, b``
    of (16) for the SE kernels (:func:`verimpc.gp.se_kernel_constants`, the largest over the
    components, each on its GP input dimension), ``r`` the largest edge of the GP domains
    (the inputs' cube; the derivatives along the other state coordinates vanish).  The
    certificates use ``sqrt(beta_t)`` at the current number ``t`` of observations; the
    planning NLPs use ``sqrt(beta_t)`` at ``t0 + plan_steps`` (``t0``: the initial
    observations), at least the certificates' over a run of ``plan_steps`` steps.

    Parameters
    ----------
    problem : SafeExplorationProblem
    eta : float in (0, 1)
    plan_steps : int

    Returns
    -------
    SafeExplorationProblem
    """
    from .gp import Eq17Beta

    if not isinstance(problem, SafeExplorationProblem):
        raise TypeError(f"problem must be a SafeExplorationProblem, got {type(problem).__name__}")
    if isinstance(plan_steps, bool) or not isinstance(plan_steps, (int, np.integer)) or plan_steps < 0:
        raise ValueError(f"plan_steps must be a non-negative integer, got {plan_steps!r}")
    domains: list[Box] = list(problem.gp_domain) if isinstance(problem.gp_domain, (list, tuple)) else []
    if not domains:
        raise ValueError("the problem has no GP domains (gp_domain)")
    r = max(float(np.max(b.upper - b.lower)) for b in domains)
    dims = [len(ix) for ix in problem.disturbance_inputs]
    rule = Eq17Beta.for_se_kernels(eta, problem.system.n, problem.gp_hyperparameters, dims, r)
    t0 = min(len(np.asarray(y).reshape(-1)) for _X, y in problem.initial_observations)
    return dataclasses.replace(
        problem, beta_rule=rule, beta=rule.sqrt_beta(max(t0, 1) + int(plan_steps)), name=f"{problem.name} (eq. 17)"
    )
