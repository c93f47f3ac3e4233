"""Case-study models (Sec. 8 of the paper and its ref. [10])."""

from .boat import MEAN_FLOW, boat
from .fields import AnchorField, boat_river, multirotor_wind
from .multirotor import GRAVITY, planar_multirotor

__all__ = ["boat", "planar_multirotor", "boat_river", "multirotor_wind", "AnchorField", "MEAN_FLOW", "GRAVITY"]
