"""MPC cost functions of the case studies (eqs. 48, 49, 53), as pluggable objects.

A cost is an :class:`MPCCost`: a ``name``, ``build(ctx) -> CostTerms``: the scalar objective as a CasADi
expression of the tube and inputs in ``ctx`` (:class:`CostContext`), plus optional
auxiliary decision variables and constraints (used for exact epigraph forms of
non-smooth costs such as absolute values), and ``initial_aux(inputs)`` giving a
starting value of the auxiliary variables from an input guess.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

__all__ = [
    "MPCCost",
    "CostContext",
    "CostTerms",
    "GoalDistanceCost",
    "ExplorationCost",
    "AuthorsExplorationCost",
    "InputForceCost",
]


@dataclass
class CostContext:
    """What a cost may use (all CasADi SX).

    Attributes
    ----------
    lower, upper : SX, shape (D*substeps + 1, n)
        The tube rows (time-major).
    inputs : SX, shape (D, m)
    substeps, D : int
    params : SX
        The disturbance provider's parameters (its current data).
    provider : object
        The disturbance provider (``mean_std(i, s, params)`` for information terms).
    beta_lo, beta_hi : SX
    """

    lower: Any
    upper: Any
    inputs: Any
    substeps: int
    D: int
    params: Any
    provider: Any
    beta_lo: Any
    beta_hi: Any

    def control_rows(self) -> list[int]:
        """Row indices of the boxes at the control instants ``0, h, ..., D h``."""
        return [d * self.substeps for d in range(self.D + 1)]

    def centers(self) -> list[Any]:
        """Box centres at the control instants (each an (n, 1) SX column)."""
        return [0.5 * (self.lower[r, :] + self.upper[r, :]).T for r in self.control_rows()]


@dataclass
class CostTerms:
    """The objective and optional auxiliary variables/constraints of a cost."""

    value: Any
    aux: Any = None
    aux_lb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    aux_ub: np.ndarray = field(default_factory=lambda: np.zeros(0))
    g: Any = None
    lbg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ubg: np.ndarray = field(default_factory=lambda: np.zeros(0))


@runtime_checkable
class MPCCost(Protocol):
    """What :class:`verimpc.mpc.ReachMPC` needs of a cost.

    Attributes
    ----------
    name : str
        Reported in :attr:`verimpc.mpc.MPCResult.cost_name`.
    """

    name: str

    def build(self, ctx: CostContext) -> CostTerms:
        """The objective (and optional auxiliary variables / constraints) on ``ctx``."""
        ...

    def initial_aux(self, inputs: np.ndarray) -> np.ndarray:
        """A starting value of the auxiliary variables for the input guess ``inputs`` (D, m)."""
        ...


def _smooth_abs(x: Any, eps: float) -> Any:
    return ca.sqrt(x * x + eps * eps)


class GoalDistanceCost:
    """Eq. (48): ``J = sum_{d=0}^{D} ||C_d - C_goal||_2`` over the box centres at the
    control instants (all state components, as in the authors' ``dist.m``).

    The norm is smoothed as ``sqrt(||.||^2 + eps^2)`` (it changes the value by at most
    ``(D+1) * eps``) so Ipopt's derivatives exist at the goal centre."""

    name = "goal"

    def __init__(self, goal_center: Any, eps: float = 1e-4, weights: Any = None) -> None:
        self.goal_center = np.asarray(goal_center, dtype=float).reshape(-1)
        self.eps = float(eps)
        self.weights = None if weights is None else np.asarray(weights, dtype=float).reshape(-1)

    def build(self, ctx: CostContext) -> CostTerms:
        total = 0.0
        c = ca.DM(self.goal_center)
        for center in ctx.centers():
            diff = center - c
            if self.weights is not None:
                diff = diff * ca.DM(self.weights)
            total = total + ca.sqrt(ca.dot(diff, diff) + self.eps**2)
        return CostTerms(total)

    def initial_aux(self, inputs: np.ndarray) -> np.ndarray:
        return np.zeros(0)


class ExplorationCost:
    """Eq. (49) as printed in the paper::

        J = - sum_i w_i sum_{d=0}^{D} ( sigma_i(c_d) - |c_d - c_goal| * exp(-sigma_i(c_d)) )

    where ``c_d`` is coordinate ``coord_i`` of the box centre at control instant d,
    ``sigma_i`` the current posterior std of disturbance component ``i`` and
    ``c_goal`` the same coordinate of the goal centre.  For the boat the terms are
    ``(component 0 = g_x, coordinate x, weight 1)`` and ``(component 1 = g_y,
    coordinate y, weight 0.5)``.  Only disturbance components with a one-dimensional
    GP input equal to that coordinate are supported (as in eq. 49).

    Parameters
    ----------
    terms : sequence of (component, coordinate, weight)
    goal_center : array_like (n,)
    eps : float
        Smoothing of ``|.|``.
    """

    name = "explore"

    def __init__(self, terms: Sequence[tuple[int, int, float]], goal_center: Any, eps: float = 1e-4) -> None:
        self.terms = [(int(i), int(c), float(w)) for i, c, w in terms]
        self.goal_center = np.asarray(goal_center, dtype=float).reshape(-1)
        self.eps = float(eps)

    def build(self, ctx: CostContext) -> CostTerms:
        total = 0.0
        for center in ctx.centers():
            for comp, coord, weight in self.terms:
                s = center[coord]
                _mu, sigma = ctx.provider.mean_std(comp, s, ctx.params)
                dist = _smooth_abs(s - self.goal_center[coord], self.eps)
                total = total - weight * (sigma - dist * ca.exp(-sigma))
        return CostTerms(total)

    def initial_aux(self, inputs: np.ndarray) -> np.ndarray:
        return np.zeros(0)


class AuthorsExplorationCost(GoalDistanceCost):
    """The authors' exploration cost: their code minimises eq. (48) (``dist.m``) in the
    explore problem too (docs/reference/case_studies.md §1: the paper's (49) is not used)."""

    name = "explore-authors"


class InputForceCost:
    """Eq. (53) via eq. (52): ``J = sum_d |F_1,d| + |F_2,d|`` with
    ``[1 1; L/2 -L/2] F = u``, i.e. ``|F1| + |F2| = max(|u1|, (2/L)|u2|)`` per move
    (``max(|u1|, 4|u2|)`` for the authors' ``L = 1/2``).

    Encoded exactly (no smoothing) in epigraph form: one auxiliary variable ``s_d`` per
    move with ``s_d >= ±u1_d`` and ``s_d >= ±(2/L) u2_d``, minimising ``sum_d s_d``.
    """

    name = "input-force"

    def __init__(self, L: float = 0.5) -> None:
        if not L > 0:
            raise ValueError(f"L must be positive, got {L!r}")
        self.L = float(L)

    def per_move(self, inputs: np.ndarray) -> np.ndarray:
        """``|F1| + |F2|`` of every move, shape (D,) (numeric)."""
        u = np.asarray(inputs, dtype=float).reshape(-1, 2)
        return np.maximum(np.abs(u[:, 0]), (2.0 / self.L) * np.abs(u[:, 1]))

    def build(self, ctx: CostContext) -> CostTerms:
        D = ctx.D
        s = ca.SX.sym("force_epigraph", D)
        k = 2.0 / self.L
        g = []
        for d in range(D):
            u1, u2 = ctx.inputs[d, 0], ctx.inputs[d, 1]
            g += [s[d] - u1, s[d] + u1, s[d] - k * u2, s[d] + k * u2]
        n_g = len(g)
        return CostTerms(
            ca.sum1(s),
            aux=s,
            aux_lb=np.zeros(D),
            aux_ub=np.full(D, np.inf),
            g=ca.vertcat(*g),
            lbg=np.zeros(n_g),
            ubg=np.full(n_g, np.inf),
        )

    def initial_aux(self, inputs: np.ndarray) -> np.ndarray:
        return self.per_move(inputs)
