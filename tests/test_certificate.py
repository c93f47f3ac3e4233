"""Plan certificates (:func:`verimpc.mpc.verify_plan`) on validated tubes.

* A constructed plan whose RK4 tube clears a rock by more than the margin at every
  integration point *and* on the hulls of consecutive boxes, while the true trajectory
  bulges into the rock between two points: the RK4 certificate (``method="rk4"``)
  accepts it, the validated one rejects it, and ``solve_ivp`` confirms that the boat
  hits the rock.
* The plans of Algorithm 1 on the boat are accepted by the validated certificate (the
  run of tests/test_algorithm1.py, re-checked here against the RK4 certificate).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from verimpc import Box, embedding_tube
from verimpc.models import BOAT_UNSAFE, boat, boat_problem
from verimpc.mpc import verify_plan
from verimpc.mpc.certificate import enclosure_separation, tube_separation

V, U2 = 50.0, 1.0  # constant speed (u1 = v) and rudder: psi' = 0.15 v u2 = 7.5 rad/s
DT = 0.2 / (6 * 4)  # the certificate's step (6 substeps, refine 4)


def _bulge_case():
    """Start heading such that the path's y peaks in the middle of step 10, where the
    sagitta beyond the two step ends is v psi' (dt/2)^2 / 2 = 3.3e-3; a rock whose lower
    face lies 1.5e-3 below the peak."""
    rate = 0.15 * V * U2
    psi_peak = -math.asin(6.0 / V)  # y' = -v sin(psi) - 6 changes sign
    t_peak = 10.5 * DT
    x0 = np.array([V, psi_peak - rate * t_peak, 0.0, 0.0])
    inputs = np.tile([V, U2], (5, 1))
    sol = solve_ivp(
        lambda t, s: np.asarray(boat().f(s, inputs[0], np.zeros(2)), dtype=float),
        (0.0, 1.0),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=True,
    )
    peak = sol.sol(t_peak)
    rock = Box(
        [-np.inf, -np.inf, peak[2] - 0.1, peak[3] - 1.5e-3],
        [np.inf, np.inf, peak[2] + 0.1, peak[3] + 1.0],
        allow_inf=True,
    )
    return x0, inputs, rock, sol, t_peak


def test_certificate_rejects_a_plan_that_bulges_into_a_rock_between_points():
    x0, inputs, rock, sol, t_peak = _bulge_case()
    box0, W = Box(x0, x0), Box([0.0, 0.0], [0.0, 0.0])
    args = dict(h=0.2, substeps=6, w_bounds=W, unsafe_sets=[rock], input_box=boat_problem().input_box)
    rk4 = verify_plan(boat(), box0, inputs, method="rk4", **args)
    assert rk4.success, rk4.message  # RK4 points and hulls clear the rock by > 1e-3
    assert 1e-3 < rk4.min_separation < 3e-3
    validated = verify_plan(boat(), box0, inputs, **args)
    assert not validated.success and validated.status == "unsafe"
    assert "t = 0.08" in validated.message  # the step of the peak
    # the truth: the boat enters the rock between the two integration points
    truth = sol.sol(t_peak)
    assert rock.contains(truth)
    ends = [sol.sol(10 * DT), sol.sol(11 * DT)]
    assert all(not rock.contains(e) for e in ends)


def test_enclosure_separation_matches_brute_force():
    rng = np.random.default_rng(3)
    tube = embedding_tube(
        boat(),
        Box([1.0, 0.2, 1.0, 2.0], [1.3, 0.3, 1.2, 2.2]),
        np.tile([5.0, 0.5], (3, 1)),
        0.2,
        Box([-0.5, -0.5], [0.5, 0.5]),
        substeps=4,
        method="validated",
    )
    for unsafe in BOAT_UNSAFE + (Box([0.0, -1.0, 1.5, 1.0], [2.0, 1.0, 1.8, 1.5]),):
        sep = enclosure_separation(tube.enclosures, unsafe)
        for i in rng.choice(len(tube.enclosures), 5, replace=False):
            e = tube.enclosures.box(i)
            gaps = [unsafe.lower[c] - e.upper[c] for c in range(4) if np.isfinite(unsafe.lower[c])]
            gaps += [e.lower[c] - unsafe.upper[c] for c in range(4) if np.isfinite(unsafe.upper[c])]
            assert sep[i] == pytest.approx(max(gaps))
        np.testing.assert_array_equal(tube_separation(tube, unsafe)[0], sep)


@pytest.mark.slow
def test_algorithm1_plans_on_the_boat_are_accepted():
    """Algorithm 1 on the boat (well-explored bank, as in tests/test_algorithm1.py) finds
    plans that the validated certificate accepts, and reaches the goal with them."""
    import dataclasses

    from verimpc.algorithms import run_algorithm1

    problem = boat_problem()
    gx, gy = problem.true_fields
    (Xx, yx), (Xy, yy) = problem.initial_observations
    xs, ys = np.arange(-1.0, 3.01, 0.5), np.arange(6.0, 15.01, 0.5)
    obs = [
        (np.vstack([Xx, xs[:, None]]), np.concatenate([yx, np.asarray(gx(xs), dtype=float)])),
        (np.vstack([Xy, ys[:, None]]), np.concatenate([yy, np.asarray(gy(ys), dtype=float)])),
    ]
    problem = dataclasses.replace(problem, initial_observations=obs)
    res = run_algorithm1(problem, max_steps=12, assume_safe=True)
    assert res.reached_goal, res.summary()
    certs = [c for r in res.records for c in (r.goal_certificate, r.explore_certificate) if c is not None]
    accepted = [c for c in certs if c.success]
    assert accepted and all(c.details.get("method") == "validated" for c in accepted)
    assert any(r.mode == "goal" and r.goal_certificate is not None and r.goal_certificate.success for r in res.records)
