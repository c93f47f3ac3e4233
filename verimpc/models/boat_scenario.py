"""The boat-on-a-river scenario of Sec. 8.1 as a :class:`SafeExplorationProblem`.

Every number comes from the authors' code (docs/reference/case_studies.md §1): state order
(v, psi, x, y); safe set v ∈ [-5000, 5000], psi ∈ [-6π, 6π], x ∈ [-2, 1],
y ∈ [-5, 15]; goal v ∈ [-5000, 5000], psi ∈ [-π, π], x ∈ [9, 12], y ∈ [-5, 15]
(the paper's printed goal set is garbled); three rocks and the two river banks as
finite bands; u1 ∈ [-500, 500], u2 ∈ [-π/2, π/2]; h = 0.2 s, D = 5 moves with 6
integration points each; x0 = (0, 0, -1, 14) (the authors re-inflate the measured state by
± (0.1, 0.1, 0, 0) at every step — optional here, see ``box_radius``); 3 exact initial observations per GP
(g_x at x = -1, 0, 1 and g_y at y = 13, 14, 15); beta = 3; C_goal = (0, 0, 10.5, 5).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..problem import SafeExplorationProblem, with_eq17_beta
from .boat import MEAN_FLOW, boat
from .fields import BOAT_GP, boat_river

__all__ = ["boat_problem", "boat_pi_safe", "BOAT_UNSAFE", "BOAT_SAFE", "BOAT_GOAL", "BOAT_EXPLORE_TARGET"]

_BIG = 5000.0
_INF = math.inf


def _xy_box(x0: float, x1: float, y0: float, y1: float) -> Box:
    """An unsafe box restricting only the position (v and psi span everything)."""
    return Box([-_INF, -_INF, x0, y0], [_INF, _INF, x1, y1], allow_inf=True)


#: Safe set X_safe (state order v, psi, x, y).
BOAT_SAFE = Box([-_BIG, -6 * math.pi, -2.0, -5.0], [_BIG, 6 * math.pi, 1.0, 15.0])
#: Goal set (the code's; the paper's printed one is garbled).
BOAT_GOAL = Box([-_BIG, -math.pi, 9.0, -5.0], [_BIG, math.pi, 12.0, 15.0])
#: Rocks 1-3, then the left and right banks (finite bands, as in the code).
BOAT_UNSAFE = (
    _xy_box(4, 5, -4, -2),
    _xy_box(7, 8, 2, 4),
    _xy_box(2, 3, 10, 12),
    _xy_box(-5, -2, -5, 15),
    _xy_box(12, 15, -5, 15),
)
#: Terminal set of the explore MPC: the safe set with |v| <= 1 m/s.  The authors' safe set
#: allows |v| <= 5000, from which the braking pi_safe cannot keep the boat off the banks
#: (Assumption 1 fails); ending slow makes the pi_safe tail of the fallback certifiable.
BOAT_EXPLORE_TARGET = Box([-1.0, -6 * math.pi, -2.0, -5.0], [1.0, 6 * math.pi, 1.0, 15.0])
#: Initial state of the station-keeping variant: the station's equilibrium (v, psi, x, y)
#: with the initial flow estimate exact, rounded (``BoatStationKeeping.equilibrium()``).
STATION_X0 = (5.8, -1.98, -0.6, 14.5)
#: Input box: thrust u1 ∈ [-500, 500], rudder u2 ∈ [-π/2, π/2].
BOAT_INPUTS = Box([-500.0, -math.pi / 2], [500.0, math.pi / 2])


def boat_pi_safe(x: Any, *, gain: float = 50.0, u_max: float = 500.0) -> Any:
    """The authors' safety controller ``(u1, u2) = (-50 v, 0)``: brake, rudder neutral.

    Saturated to the input box (``|u1| <= 500``) so that ``pi_safe(x) ∈ U`` as
    Assumption 1 requires (the authors' version is unsaturated; the two agree for
    ``|v| <= 10``).  Written with :mod:`verimpc.backend` operations, so it also builds
    the closed-loop system symbolically (:func:`verimpc.algorithms.closed_loop_system`).

    Returns an array of shape (2,) for a numpy state (a CasADi column for a symbol)."""
    B = backend_of(x)
    v = B.split(x if B.name != "scalar" else list(x), 4)[0]
    u1 = B.minimum(B.maximum(-gain * v, -u_max), u_max)
    if B.name == "casadi":
        return B.stack([u1, 0.0 * v])
    return np.array([float(u1), 0.0])


def boat_problem(
    river: tuple[Callable[[Any], Any], Callable[[Any], Any]] | None = None,
    *,
    explore_cost: str = "paper",
    beta: float | str = 3.0,
    eta: float = 0.05,
    mean_flow: float = MEAN_FLOW,
    x0: Any = (0.0, 0.0, -1.0, 14.0),
    D: int = 5,
    substeps: int = 6,
    box_radius: Any = (0.0, 0.0, 0.0, 0.0),
    safety: str = "authors",
    safety_certificate: Any = None,
) -> SafeExplorationProblem:
    """The boat scenario of Sec. 8.1.

    Parameters
    ----------
    river : (g_x, g_y), optional
        Flow disturbance callables ``g_x(x)`` and ``g_y(y)`` (numpy; CasADi too if you
        want the "Best" baseline or plots of the field).  Default: the authors' river
        (GP means through their anchors, :func:`verimpc.models.boat_river`).
    explore_cost : {"paper", "authors"}
        Eq. (49) as printed (weights 1 and 0.5) or the authors' eq. (48) for both.
    beta : float or "eq17"
        Confidence multiplier (the authors: 3), or ``"eq17"``: the paper's ``sqrt(beta_t)``
        of eq. (17) with probability ``1 - eta`` (:func:`verimpc.problem.with_eq17_beta`).
    eta : float
        With ``beta="eq17"``.
    mean_flow : float
        ``f_y``.
    x0 : array_like (4,)
        Initial state (must lie in the safe set).
    D, substeps : int
        Moves per plan and integration points per move (5 and 6 in the paper).
    box_radius : array_like (4,)
        The MPC's initial box is ``x ± box_radius`` around the measured state.  Default 0:
        the paper's (24) starts from ``x[0] = xh[0]`` (the state is measured exactly).  The
        authors' code re-inflated v and psi by ±0.1 at every step (``(0.1, 0.1, 0, 0)``);
        that makes the goal unreachable in our certified setting for much longer.
    safety : {"authors", "station-keeping"}
        ``"authors"``: their braking ``pi_safe`` (:func:`boat_pi_safe`) and the paper's
        safe set, which fail Assumption 1 (the braked boat drifts downstream into the
        bank), so Algorithm 1 needs ``assume_safe=True``.  ``"station-keeping"``: the
        station-keeping controller :class:`~verimpc.models.BoatStationKeeping` (its flow
        estimate the posterior mean of the initial observations), the safe set
        :data:`~verimpc.models.BOAT_STATION_SAFE` certified for it (a subset of the
        paper's), and the initial state ``(5.8, -1.98, -0.6, 14.5)`` (the station's
        equilibrium, rounded) unless ``x0`` is given.
    safety_certificate : InvarianceCertificate, optional
        Its invariance certificate (e.g. ``proofs_checks.assumption1.boat_certificate()``;
        see :attr:`SafeExplorationProblem.safety_certificate`).

    Returns
    -------
    SafeExplorationProblem
    """
    gx, gy = boat_river() if river is None else river

    def true_disturbance(x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return np.array([float(np.asarray(gx(x[2]))), float(np.asarray(gy(x[3])))])

    obs_x = np.array([-1.0, 0.0, 1.0])
    obs_y = np.array([13.0, 14.0, 15.0])
    initial = [
        (obs_x[:, None], np.array([float(np.asarray(gx(v))) for v in obs_x])),
        (obs_y[:, None], np.array([float(np.asarray(gy(v))) for v in obs_y])),
    ]
    if safety not in ("authors", "station-keeping"):
        raise ValueError(f"safety must be 'authors' or 'station-keeping', got {safety!r}")
    if isinstance(beta, str) and beta != "eq17":
        raise ValueError(f"beta must be a number or 'eq17', got {beta!r}")
    problem = SafeExplorationProblem(
        name="boat on a river",
        system=boat(mean_flow=mean_flow),
        true_disturbance=true_disturbance,
        disturbance_inputs=[(2,), (3,)],
        gp_hyperparameters=[BOAT_GP, BOAT_GP],
        initial_observations=initial,
        x0=np.asarray(x0, dtype=float),
        box_radius=box_radius,
        safe_set=BOAT_SAFE,
        goal_set=BOAT_GOAL,
        unsafe_sets=list(BOAT_UNSAFE),
        input_box=BOAT_INPUTS,
        h=0.2,
        D=D,
        substeps=substeps,
        pi_safe=boat_pi_safe,
        safety_certificate=None if safety == "station-keeping" else safety_certificate,
        beta=3.0 if isinstance(beta, str) else float(beta),
        gp_domain=(Box([-6.0], [16.0]), Box([-8.0], [18.0])),  # g_x on x, g_y on y
        goal_center=[0.0, 0.0, 10.5, 5.0],
        true_fields=[gx, gy],
        explore_cost=explore_cost,
        explore_weights=(1.0, 0.5),
        exploration_terms=[(0, 2, 1.0), (1, 3, 0.5)],
        initial_guesses=[np.zeros((D, 2)), np.tile([20.0, 0.0], (D, 1))],
    )
    if beta == "eq17":
        problem = with_eq17_beta(problem, eta)
    if safety == "authors":
        return problem
    from .boat_station import BOAT_STATION_SAFE, BoatStationKeeping

    start = STATION_X0 if tuple(float(v) for v in np.asarray(x0, dtype=float)) == (0.0, 0.0, -1.0, 14.0) else x0
    return dataclasses.replace(
        problem,
        name=problem.name.replace("boat on a river", "boat on a river (station keeping)"),
        pi_safe=BoatStationKeeping.from_problem(problem),
        safe_set=BOAT_STATION_SAFE,
        explore_target=None,
        x0=np.asarray(start, dtype=float),
        safety_certificate=safety_certificate,
    )
