"""Shared pytest configuration: hypothesis profiles (``HYPOTHESIS_PROFILE=ci``: derandomized)
and the closed-loop setups several test modules use, built once per test run.

The session fixtures are controllers whose NLPs are built once (the slowest setups of the
suite) and one Algorithm 1 run of the boat.  Sharing them is order-independent:
``Algorithm1Controller.start`` / ``CostAwareController.start`` rebind the run's data and
forget every warm start, and the tests that corrupt a shared run work on a deep copy.
"""

import dataclasses
import os

import matplotlib
import numpy as np
import pytest
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")
# the MPC NLPs are interpreted in tests (compiling a new model costs tens of seconds; only
# speed differs) unless VERIMPC_JIT is set explicitly
os.environ.setdefault("VERIMPC_JIT", "0")

# Health checks suppressed for every test: `too_slow` measures data generation time, which
# depends on the load of the (shared) machine, and `data_too_large` is an occasional overrun
# of the expression trees of `verimpc.testing.tame_fields` (hypothesis counts it as invalid,
# it does not filter a test's inputs).  No test filters with `assume`.
settings.register_profile(
    "dev", deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
settings.register_profile(
    "ci",
    deadline=None,
    max_examples=40,
    derandomize=True,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# `.ci/run` selects the derandomized profile explicitly (HYPOTHESIS_PROFILE=ci); CI=1 alone does too
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev"))


def _known_river(problem, x_obs=None, y_obs=None):
    """The boat ``problem`` with extra exact initial observations of the river (a
    well-explored bank: ``g_x`` at x = -1..3, ``g_y`` at y = 6..15, every 0.5 m)."""
    x_obs = np.arange(-1.0, 3.01, 0.5) if x_obs is None else x_obs
    y_obs = np.arange(6.0, 15.01, 0.5) if y_obs is None else y_obs
    gx, gy = problem.true_fields
    (Xx, yx), (Xy, yy) = problem.initial_observations
    obs = [
        (np.vstack([Xx, x_obs[:, None]]), np.concatenate([yx, np.asarray(gx(x_obs), dtype=float)])),
        (np.vstack([Xy, y_obs[:, None]]), np.concatenate([yy, np.asarray(gy(y_obs), dtype=float)])),
    ]
    return dataclasses.replace(problem, initial_observations=obs)


@pytest.fixture(scope="session")
def boat_controller():
    """Algorithm 1's controller of the boat of Sec. 8.1 (NLPs built once per test run)."""
    from verimpc.algorithms import Algorithm1Controller
    from verimpc.models import boat_problem

    return Algorithm1Controller(boat_problem())


@pytest.fixture(scope="session")
def boat_known_run(boat_controller):
    """Algorithm 1 on the boat with a well-explored bank (:func:`_known_river`), 12 steps at
    most: it explores and then reaches the goal.  Tests that corrupt it deep-copy it first."""
    from verimpc.algorithms import run_algorithm1
    from verimpc.models import boat_problem

    return run_algorithm1(_known_river(boat_problem()), max_steps=12, controller=boat_controller, assume_safe=True)


@pytest.fixture(scope="session")
def multirotor_controller():
    """``(problem, controller)``: the Monte Carlo multirotor of seed 501 and its cost-aware
    controller (Algorithms 2 and 3; default options), built once per test run."""
    from verimpc.algorithms.strategies import CostAwareController
    from verimpc.models.multirotor_scenario import multirotor_problem

    problem = multirotor_problem(501)
    return problem, CostAwareController(problem)
