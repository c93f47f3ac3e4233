"""The typed seams between the layers: frozen problems with typed fields, provider and
cost protocols, per-component GP domains, thread-local smoothing, the closed-loop cache."""

import dataclasses
import threading

import casadi as ca
import numpy as np
import pytest

from verimpc.algorithms import closed_loop_system
from verimpc.backend import CASADI, backend_of, smooth_minmax
from verimpc.boxes import Box, checked_coordinates
from verimpc.models import boat_problem, icy_vehicle_problem
from verimpc.models.icy_vehicle import IcyExplorationCost, icy_authors_pi_safe
from verimpc.models.multirotor_scenario import multirotor_problem
from verimpc.mpc import (
    AnchorFieldDisturbance,
    AuthorsExplorationCost,
    ConstantDisturbance,
    ExactDisturbance,
    ExplorationCost,
    GoalDistanceCost,
    GPSurrogate,
    InputForceCost,
    MeanDisturbance,
)
from verimpc.mpc.costs import MPCCost
from verimpc.mpc.providers import ExplicitProvider, ImplicitProvider


# --------------------------------------------------------------------------- problems
def test_problems_are_frozen_and_typed():
    boat = boat_problem()
    with pytest.raises(dataclasses.FrozenInstanceError):
        boat.D = 3
    assert boat.exploration_terms == ((0, 2, 1.0), (1, 3, 0.5))
    assert [g.shape for g in boat.initial_guesses] == [(boat.D, 2), (boat.D, 2)]
    icy = icy_vehicle_problem()
    assert isinstance(icy.explore_cost, IcyExplorationCost) and icy.surrogate_options == {"n_samples": 3}
    multi = multirotor_problem(501)
    assert multi.seed == 501 and isinstance(multi.mpc_cost, InputForceCost)
    # the hover thrust is the scenario's cold start (clipped to the input box), not the controller's
    np.testing.assert_array_equal(multi.initial_guesses[0], np.tile([9.81, 0.0], (multi.D, 1)))
    for problem in (boat, icy, multi):
        assert all(f.kw_only for f in dataclasses.fields(problem))
        assert not hasattr(problem, "metadata")


def test_problem_fields_are_validated():
    boat = boat_problem()
    with pytest.raises(ValueError, match="exploration_terms"):
        dataclasses.replace(boat, exploration_terms=None)
    with pytest.raises(TypeError, match="MPCCost"):
        dataclasses.replace(boat, explore_cost=3.0)
    with pytest.raises(ValueError, match="initial_guesses\\[1\\]"):
        dataclasses.replace(boat, initial_guesses=[np.zeros((boat.D, 2)), np.zeros((boat.D + 1, 2))])
    with pytest.raises(ValueError, match="safety_partition"):
        dataclasses.replace(boat, safety_partition=(1, 2))
    with pytest.raises(TypeError, match="surrogate_options"):
        dataclasses.replace(boat, surrogate_options=[("n_samples", 3)])
    multi = multirotor_problem(501)
    with pytest.raises(TypeError, match="mpc_cost"):
        dataclasses.replace(multi, mpc_cost="force")


def test_gp_domain_is_per_component_and_a_full_state_box_is_projected():
    boat = boat_problem()
    assert [(d.lower.tolist(), d.upper.tolist()) for d in boat.gp_domain] == [([-6.0], [16.0]), ([-8.0], [18.0])]
    full = Box([-1e4, -1e4, -6.0, -8.0], [1e4, 1e4, 16.0, 18.0])
    same = dataclasses.replace(boat, gp_domain=full)
    assert [(d.lower.tolist(), d.upper.tolist()) for d in same.gp_domain] == [([-6.0], [16.0]), ([-8.0], [18.0])]
    default = dataclasses.replace(boat, gp_domain=None)  # hull of the safe and the goal set, projected
    hull = boat.safe_set.hull(boat.goal_set)
    assert default.gp_domain[0].lower[0] == hull.lower[2] and default.gp_domain[1].upper[0] == hull.upper[3]
    with pytest.raises(ValueError, match="component 0 has dimension 2"):
        dataclasses.replace(boat, gp_domain=(Box([0.0, 0.0], [1.0, 1.0]), Box([0.0], [1.0])))
    with pytest.raises(ValueError, match="finite"):
        dataclasses.replace(boat, gp_domain=(Box([-np.inf], [1.0], allow_inf=True), Box([0.0], [1.0])))
    # the planning surrogate takes the same per-component boxes
    sur = GPSurrogate(boat.disturbance_model(), boat.gp_domain)
    ref = GPSurrogate(boat.disturbance_model(), full)
    np.testing.assert_array_equal(sur.values(), ref.values())


def test_checked_coordinates_lives_with_the_boxes():
    unsafe = Box([-np.inf, -np.inf, 2.0, -np.inf], [np.inf, np.inf, 3.0, 4.0], allow_inf=True)
    assert checked_coordinates(unsafe).tolist() == [2, 3]
    assert checked_coordinates(unsafe, Box([0, 0, 0, -10.0], [1, 1, 1, 10.0])).tolist() == [2, 3]
    assert checked_coordinates(unsafe, Box([0, 0, 0, -10.0], [1, 1, 1, 3.0])).tolist() == [2]


# --------------------------------------------------------------------------- protocols
def test_providers_and_costs_satisfy_their_protocols():
    boat = boat_problem()
    model = boat.disturbance_model()
    sur = GPSurrogate(model, boat.gp_domain)
    assert isinstance(sur, ImplicitProvider) and not isinstance(sur, ExplicitProvider)
    explicit = [
        ConstantDisturbance(Box([0.0, 0.0], [1.0, 1.0])),
        ExactDisturbance(boat.true_fields, boat.disturbance_inputs),
        AnchorFieldDisturbance(boat.true_fields, boat.disturbance_inputs),
        MeanDisturbance(sur),
    ]
    for prov in explicit:
        assert isinstance(prov, ExplicitProvider) and not isinstance(prov, ImplicitProvider), prov
    costs = [
        GoalDistanceCost(boat.goal_center),
        ExplorationCost(boat.exploration_terms, boat.goal_center),
        AuthorsExplorationCost(boat.goal_center),
        InputForceCost(0.5),
        IcyExplorationCost((6.0, 0.0)),
    ]
    for cost in costs:
        assert isinstance(cost, MPCCost) and isinstance(cost.name, str) and cost.name
    assert not isinstance("paper", MPCCost)


def test_constant_provider_w_bounds_is_the_box():
    box = Box([-1.0, 0.5], [2.0, 3.0])
    wb = ConstantDisturbance(box).w_bounds()
    lo, hi = wb(np.zeros(4), np.ones(4))
    np.testing.assert_array_equal(lo, box.lower)
    np.testing.assert_array_equal(hi, box.upper)


# --------------------------------------------------------------------------- global state
def test_smoothing_is_local_to_the_thread():
    x = ca.SX.sym("x")
    seen = {}

    def other():
        seen["other"] = backend_of(x)

    with smooth_minmax(0.1):
        inside = backend_of(x)
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert inside is not CASADI and inside.minimum is not CASADI.minimum
    assert seen["other"] is CASADI  # another thread building an NLP is not smoothed
    assert backend_of(x) is CASADI  # restored on exit


def test_closed_loop_cache_is_keyed_by_system_and_controller():
    icy = icy_vehicle_problem()
    a = closed_loop_system(icy)
    assert closed_loop_system(icy) is a
    assert closed_loop_system(dataclasses.replace(icy, x0=icy.x0 + 0.01)) is a  # same system and pi_safe
    other = closed_loop_system(dataclasses.replace(icy, pi_safe=icy_authors_pi_safe))
    assert other is not a and closed_loop_system(dataclasses.replace(icy, pi_safe=icy_authors_pi_safe)) is other
