"""The planar-multirotor Monte Carlo of Sec. 8.2 as a :class:`CostAwareProblem`.

Every number is from the authors' code (docs/reference/case_studies.md §2): state (y, v_y, z, v_z,
theta, omega); x0 = (-4.5, 0, 3, 0, 0, 0) with a zero-width box; goal y ∈ [-1, 1],
v_y ∈ [-8, 8], z ∈ [0, 10], v_z ∈ [-8, 8], theta, omega ∈ [-π, π]; u1 ∈ [-100, 100]
(negative thrust allowed), u2 ∈ [-6π, 6π]; h = 0.2 s, D = 7 moves with 2 integration
points each; cost per move ``|F1| + |F2| = max(|u1|, 4|u2|)`` (eqs. 52-53 with L = 1/2);
wind g_1(z), g_2(z) rebuilt from the seed; exact initial observations at z = 0, 1, 2, 3;
beta_max = 3; up to 100 steps.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..boxes import Box
from ..mpc.costs import InputForceCost
from ..problem import CostAwareProblem
from .fields import MULTIROTOR_GP, multirotor_wind
from .multirotor import GRAVITY, planar_multirotor

__all__ = ["multirotor_problem", "MULTIROTOR_GOAL", "MULTIROTOR_INPUTS", "MULTIROTOR_X0"]

#: Goal box (centre (0, 0, 5, 0, 0, 0) ± (1, 8, 5, 8, π, π)).
MULTIROTOR_GOAL = Box([-1.0, -8.0, 0.0, -8.0, -math.pi, -math.pi], [1.0, 8.0, 10.0, 8.0, math.pi, math.pi])
#: Input box: thrust u1 ∈ [-100, 100], roll acceleration u2 ∈ [-6π, 6π].
MULTIROTOR_INPUTS = Box([-100.0, -6 * math.pi], [100.0, 6 * math.pi])
#: Initial state (y, v_y, z, v_z, theta, omega).
MULTIROTOR_X0 = np.array([-4.5, 0.0, 3.0, 0.0, 0.0, 0.0])


def multirotor_problem(
    seed: int = 501, *, goal_relaxation: str = "authors", L: float = 0.5, max_steps: int = 100
) -> CostAwareProblem:
    """The Monte Carlo scenario of run ``seed`` (the authors' seeds are 501-600).

    Parameters
    ----------
    seed : int
        Wind seed (MATLAB ``rng(seed)``).
    goal_relaxation : {"authors", "paper"}
        The authors relax the goal constraint after the first step (see
        :class:`CostAwareProblem`).
    L : float
        Propeller distance of eq. (52).
    max_steps : int
    """
    g1, g2 = multirotor_wind(seed)

    def true_disturbance(x: Any) -> np.ndarray:
        z = float(np.asarray(x, dtype=float)[2])
        return np.array([float(g1(z)), float(g2(z))])

    z_obs = np.array([0.0, 1.0, 2.0, 3.0])
    initial = [
        (z_obs[:, None], np.asarray(g1(z_obs), dtype=float)),
        (z_obs[:, None], np.asarray(g2(z_obs), dtype=float)),
    ]
    force = InputForceCost(L)
    return CostAwareProblem(
        name=f"planar multirotor (seed {seed})",
        system=planar_multirotor(),
        true_disturbance=true_disturbance,
        true_fields=[g1, g2],
        disturbance_inputs=[(2,), (2,)],
        gp_hyperparameters=[MULTIROTOR_GP, MULTIROTOR_GP],
        initial_observations=initial,
        x0=MULTIROTOR_X0.copy(),
        box_radius=np.zeros(6),
        goal_set=MULTIROTOR_GOAL,
        input_box=MULTIROTOR_INPUTS,
        h=0.2,
        D=7,
        substeps=2,
        move_cost=lambda u: float(force.per_move(np.asarray(u, dtype=float)[None, :])[0]),
        beta_max=3.0,
        gp_domain=(Box([-12.0], [24.0]), Box([-12.0], [24.0])),  # g_1, g_2 on z
        max_steps=max_steps,
        goal_relaxation=goal_relaxation,
        mpc_cost=force,
        # hover thrust, clipped to the input box: the cold start of the NLPs
        initial_guesses=[np.tile(np.clip([GRAVITY, 0.0], MULTIROTOR_INPUTS.lower, MULTIROTOR_INPUTS.upper), (7, 1))],
        seed=int(seed),
    )
