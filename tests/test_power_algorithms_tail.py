"""The closed loop under pi_safe and the true-plant step, pinned by closed forms (gaps
found by ``make mutate``'s survivors of the ``algorithms`` group)."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from verimpc import Box, MixedMonotoneSystem
from verimpc.algorithms import closed_loop_system, safety_tail, simulate_step, verify_safety_controller

LIN2 = MixedMonotoneSystem(
    2,
    1,
    1,
    lambda x, u, w: [x[1], u[0] + w[0]],
    lambda x, u, w, xh, wh: [x[1], u[0] + w[0]],
    name="double integrator",
)


def test_closed_loop_system_is_f_under_pi_safe_and_is_cached():
    """x' = (x1, -2 x0 - 3 x1 + w): the closed-loop field at random points, no input."""
    prob = SimpleNamespace(system=LIN2, pi_safe=lambda x: [-2.0 * x[0] - 3.0 * x[1]])
    cl = closed_loop_system(prob)
    assert (cl.n, cl.m, cl.p) == (2, 0, 1)
    assert closed_loop_system(prob) is cl  # the same (system, pi_safe) pair: cached
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, w = rng.normal(size=2), rng.normal(size=1)
        got = np.asarray(cl.f(x, np.zeros(0), w), dtype=float).reshape(-1)
        np.testing.assert_allclose(got, [x[1], -2.0 * x[0] - 3.0 * x[1] + w[0]], atol=1e-12)
    other = SimpleNamespace(system=LIN2, pi_safe=lambda x: [0.0 * x[0]])
    assert closed_loop_system(other) is not cl
    got = np.asarray(closed_loop_system(other).f(np.array([1.0, 2.0]), np.zeros(0), np.array([0.5])), dtype=float)
    np.testing.assert_allclose(got.reshape(-1), [2.0, 0.5], atol=1e-12)


W = 0.1
DECAY = MixedMonotoneSystem(1, 1, 1, lambda x, u, w: u + w, lambda x, u, w, xh, wh: u + w, name="integrator")
DECAY2 = MixedMonotoneSystem(
    2, 2, 1, lambda x, u, w: [u[0] + w[0], u[1]], lambda x, u, w, xh, wh: [u[0] + w[0], u[1]], name="integrator2"
)


def _toy(unsafe, safe=(-0.5, 4.0), substeps=4):
    """x' = pi_safe(x) + w = -x + w: the tube of [a, b] is [a e^-t - W (1 - e^-t), b e^-t + W (1 - e^-t)]."""
    return SimpleNamespace(
        system=DECAY,
        pi_safe=lambda x: -x,
        unsafe_sets=[Box([lo], [hi]) for lo, hi in unsafe],
        safe_set=Box([safe[0]], [safe[1]]),
        h=0.5,
        substeps=substeps,
    )


def test_safety_tail_takes_the_worst_unsafe_set_and_names_the_first_failing_one():
    """Box [1, 2] under x' = -x + w: the upper end starts at 2, so the gap to an unsafe set
    above is its lower end minus 2 (the tube decays from there)."""
    w = Box([-W], [W])
    for order in ([(5.0, 6.0), (3.5, 10.0)], [(3.5, 10.0), (5.0, 6.0)]):
        res = safety_tail(_toy(order), Box([1.0], [2.0]), 4, w)
        assert res.success and res.status == "safe"
        assert 1.5 - 5e-3 <= res.min_separation <= 1.5 + 1e-9  # the nearer set, in either order
    res = safety_tail(_toy([(5.0, 6.0), (1.8, 10.0), (1.9, 3.0)]), Box([1.0], [2.0]), 4, w)
    assert not res.success and res.status == "unsafe" and "unsafe set 1" in res.message
    assert -0.2 - 5e-3 <= res.min_separation <= -0.2 + 1e-9  # the worst so far (sets 0 and 1)
    assert math.isfinite(res.wall_time) and res.wall_time >= 0.0
    # the default integration grid: 4 times the problem's substeps per period
    assert len(res.tube.times) == 4 * 4 * 4 + 1
    assert len(safety_tail(_toy([(5.0, 6.0)], substeps=2), Box([1.0], [2.0]), 3, w).tube.times) == 3 * 8 + 1
    assert len(safety_tail(_toy([(5.0, 6.0)]), Box([1.0], [2.0]), 3, w, substeps=5).tube.times) == 3 * 5 + 1


def test_safety_tail_margin_is_a_required_separation():
    w = Box([-W], [W])
    prob = _toy([(3.5, 10.0)])
    assert safety_tail(prob, Box([1.0], [2.0]), 2, w, margin=1.49).success
    res = safety_tail(prob, Box([1.0], [2.0]), 2, w, margin=1.51)
    assert not res.success and res.status == "unsafe"


def test_partition_of_a_2d_region_checks_every_cell():
    """partition [2, 3] of [0, 1] x [0, 3]: six cells, each a tube start box; the closed loop
    x' = (-x0 + w, -x1) keeps every cell off an unsafe set placed above x1 = 2 only for the
    cells that start below it."""
    prob = SimpleNamespace(
        system=DECAY2,
        pi_safe=lambda x: [-x[0], -x[1]],
        unsafe_sets=[Box([-10.0, 2.5], [10.0, 10.0])],
        safe_set=Box([-1.0, -1.0], [2.0, 4.0]),
        h=0.5,
        substeps=2,
    )
    rep = verify_safety_controller(
        prob, 2, w_bounds=Box([-W], [W]), region=Box([0.0, 0.0], [1.0, 3.0]), partition=[2, 3], keep_tubes=True
    )
    assert rep.boxes_checked == 6 and len(rep.tubes) == 6
    starts = sorted((tuple(t.box(0).lower), tuple(t.box(0).upper)) for t in rep.tubes)
    expected = sorted(((a, b), (a + 0.5, b + 1.0)) for a in (0.0, 0.5) for b in (0.0, 1.0, 2.0))
    np.testing.assert_allclose(np.array(starts), np.array(expected), atol=1e-12)
    # the two cells [., .] x [2, 3] start inside the unsafe set's x1 range: they fail
    assert not rep.success and rep.boxes_failed == 2
    assert {tuple(c.lower) for c, _ in rep.failures} == {(0.0, 2.0), (0.5, 2.0)}
    assert rep.message.startswith("2 of 6 start boxes fail: the pi_safe tail reaches unsafe set 0")
    ok = verify_safety_controller(
        prob, 2, w_bounds=Box([-W], [W]), region=Box([0.0, 0.0], [1.0, 2.0]), partition=[2, 2]
    )
    assert ok.success and ok.status == "verified" and ok.tubes == []
    assert ok.message == "pi_safe keeps all 4 start boxes safe for 2 periods"
    assert ok.horizon == 2 and ok.returns_to_safe is None and ok.min_separation > 0


def test_partition_entries_must_be_integers_and_the_plant_step_has_21_samples():
    prob = _toy([(5.0, 6.0)])
    for bad in ([2.5], [True], [np.float64(3.0)]):
        with pytest.raises(ValueError, match="partition"):
            verify_safety_controller(prob, 2, w_bounds=Box([-W], [W]), region=Box([0.0], [1.0]), partition=bad)
    x_next, times, states = simulate_step(DECAY, lambda x: np.zeros(1), [1.0], [0.0], 0.5)
    assert times.shape == (21,) and states.shape == (21, 1)
    np.testing.assert_allclose(times, np.linspace(0.0, 0.5, 21))
    assert x_next[0] == pytest.approx(1.0, abs=1e-12)  # x' = u + w = 0


def test_safety_tail_defaults_method_and_a_failed_tube():
    w = Box([-W], [W])
    prob = _toy([(2.5, 10.0)])
    t0 = time.perf_counter()
    res = safety_tail(prob, Box([1.0], [2.0]), 1, w)  # one period; gap 0.5 >= the default margin 0
    assert res.success and 0.5 - 5e-3 <= res.min_separation <= 0.5 + 1e-9
    assert 0.0 <= res.wall_time <= time.perf_counter() - t0
    t0 = time.perf_counter()
    bad = safety_tail(prob, Box([1.0], [2.6]), 1, w)
    assert not bad.success and 0.0 <= bad.wall_time <= time.perf_counter() - t0
    assert res.tube.enclosures is not None  # validated by default
    rk4 = safety_tail(prob, Box([1.0], [2.0]), 1, w, method="rk4")
    assert rk4.success and rk4.tube.enclosures is None
    # a closed loop that explodes (x' = 400 x): no validated enclosure, reported as a failure
    boom = SimpleNamespace(
        system=DECAY, pi_safe=lambda x: 400.0 * x, unsafe_sets=[Box([1e300], [1e301])], safe_set=None, h=0.5, substeps=1
    )
    t0 = time.perf_counter()
    res = safety_tail(boom, Box([1.0], [2.0]), 4, w)
    assert not res.success and res.status == "tube-failed" and res.min_separation == -math.inf
    assert 0.0 <= res.wall_time <= time.perf_counter() - t0


def test_verify_safety_controller_over_one_period_and_its_compute_time():
    prob = _toy([(3.5, 10.0)])
    t0 = time.perf_counter()
    rep = verify_safety_controller(prob, 1, w_bounds=Box([-W], [W]), region=Box([0.0], [1.0]))
    assert rep.success and rep.horizon == 1 and rep.boxes_checked == 1
    assert 0.0 <= rep.wall_time <= time.perf_counter() - t0
