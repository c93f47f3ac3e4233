"""Case-study models (Sec. 8 of the paper and its ref. [10])."""

from .boat import MEAN_FLOW, boat
from .boat_scenario import BOAT_EXPLORE_TARGET, BOAT_GOAL, BOAT_SAFE, BOAT_UNSAFE, boat_pi_safe, boat_problem
from .fields import AnchorField, boat_river, multirotor_wind
from .multirotor import GRAVITY, planar_multirotor
from .multirotor_scenario import MULTIROTOR_GOAL, MULTIROTOR_INPUTS, MULTIROTOR_X0, multirotor_problem

__all__ = [
    "boat",
    "planar_multirotor",
    "boat_problem",
    "boat_pi_safe",
    "multirotor_problem",
    "BOAT_SAFE",
    "BOAT_GOAL",
    "BOAT_UNSAFE",
    "BOAT_EXPLORE_TARGET",
    "MULTIROTOR_GOAL",
    "MULTIROTOR_INPUTS",
    "MULTIROTOR_X0",
    "boat_river",
    "multirotor_wind",
    "AnchorField",
    "MEAN_FLOW",
    "GRAVITY",
]

# ref. [10] case studies (icy-road vehicle, multirotor in a wind field)
# safety controllers certified by verimpc.algorithms.certify_invariance (Assumption 1 for all time)
from .boat_station import BOAT_STATION_CORE, BOAT_STATION_SAFE, BoatErrorCoordinates, BoatStationKeeping
from .icy_hold import ICY_HOLD_SAFE, IcyLineCoordinates, IcyLineHold, icy_line_core
from .icy_vehicle import (
    GAMMA_RANGE,
    ICY_AUTHORS_SAFE,
    ICY_GOAL,
    ICY_INPUTS,
    ICY_SAFE,
    ICY_UNSAFE,
    IcyExplorationCost,
    IcyField,
    icy_authors_pi_safe,
    icy_pi_safe,
    icy_road,
    icy_vehicle,
    icy_vehicle_problem,
)
from .wind_hover import HoverErrorCoordinates, HoverHold
from .wind_multirotor import (
    WIND_AUTHORS_SAFE,
    WIND_GOAL,
    WIND_INPUTS,
    WIND_SAFE,
    WIND_UNSAFE,
    HoverController,
    wind_authors_pi_safe,
    wind_field,
    wind_multirotor_problem,
)

__all__ += [
    "icy_vehicle",
    "icy_vehicle_problem",
    "icy_road",
    "IcyField",
    "IcyExplorationCost",
    "icy_pi_safe",
    "icy_authors_pi_safe",
    "ICY_SAFE",
    "ICY_GOAL",
    "ICY_UNSAFE",
    "ICY_INPUTS",
    "wind_multirotor_problem",
    "wind_field",
    "HoverController",
    "wind_authors_pi_safe",
    "WIND_SAFE",
    "WIND_GOAL",
    "WIND_UNSAFE",
    "WIND_INPUTS",
]


__all__ += [
    "BoatStationKeeping",
    "BoatErrorCoordinates",
    "BOAT_STATION_CORE",
    "BOAT_STATION_SAFE",
    "HoverHold",
    "HoverErrorCoordinates",
    "IcyLineHold",
    "IcyLineCoordinates",
    "icy_line_core",
    "ICY_HOLD_SAFE",
    "GAMMA_RANGE",
    "ICY_AUTHORS_SAFE",
    "WIND_AUTHORS_SAFE",
]
