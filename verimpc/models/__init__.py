"""Case-study models (Sec. 8 of the paper and its ref. [10])."""

from .boat import MEAN_FLOW, boat
from .boat_scenario import BOAT_EXPLORE_TARGET, BOAT_GOAL, BOAT_SAFE, BOAT_UNSAFE, boat_pi_safe, boat_problem
from .fields import AnchorField, boat_river, multirotor_wind
from .multirotor import GRAVITY, planar_multirotor
from .multirotor_scenario import MULTIROTOR_GOAL, MULTIROTOR_INPUTS, MULTIROTOR_X0, multirotor_problem

__all__ = [
    "boat", "planar_multirotor", "boat_problem", "boat_pi_safe", "multirotor_problem",
    "BOAT_SAFE", "BOAT_GOAL", "BOAT_UNSAFE", "BOAT_EXPLORE_TARGET", "MULTIROTOR_GOAL", "MULTIROTOR_INPUTS",
    "MULTIROTOR_X0", "boat_river", "multirotor_wind", "AnchorField", "MEAN_FLOW", "GRAVITY",
]
