"""verify_plan's verdicts, margins and statuses pinned on a system with a closed-form tube.

The double integrator ``x1' = u + w``, ``x2' = x1`` (a cooperative linear system, so its
embedding tube is exact and polynomial in time: RK4 reproduces it to rounding) moves a
point box along ``x1(t) = 1 - 2 t``, ``x2(t) = t - t^2`` under ``u = -2``: ``x2`` rises to
0.25 at ``t = 0.5`` and falls back to 0 at ``t = 1``.  Every expected separation and
slack below is computed from these formulas.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from verimpc import Box
from verimpc.mpc import hull_separation, terminal_slack, verify_plan
from verimpc.testing import LinearSystem

LIN = LinearSystem(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[1.0], [0.0]]), np.array([[1.0], [0.0]]))
SYS = LIN.system()
W0 = Box([0.0], [0.0])
START = Box([1.0, 0.0], [1.0, 0.0])
U = np.array([[-2.0]])


def x_of(t):
    t = np.asarray(t, dtype=float)
    return np.stack([1.0 - 2.0 * t, t - t * t], axis=-1)


#: verify_plan integrates with a validated method by default where one exists; the exact
#: numbers below are those of the RK4 tube, checked on hulls of consecutive points
_METHODS = inspect.signature(verify_plan).parameters.get("method")
RK4 = {"method": "rk4"} if _METHODS is not None else {}


def verify(**kw):
    opts = dict(h=1.0, substeps=4, w_bounds=W0, **RK4)
    opts.update(kw)
    return verify_plan(SYS, opts.pop("box0", START), opts.pop("inputs", U), **opts)


@pytest.mark.skipif(_METHODS is None, reason="verify_plan has no validated method")
def test_validated_certificate_catches_the_bulge_without_refinement_and_keeps_the_margin():
    """With validated step enclosures the arc between two integration points is covered, so
    even one point per move sees the unsafe box under the apex; the separation above the apex
    is 0.05 less the enclosure overestimation (outward rounding, Taylor remainders; 4e-3 here)."""
    unsafe = Box([0.4, 0.1], [0.8, 0.2])
    cert = verify(substeps=1, refine=1, unsafe_sets=[unsafe], margin=0.0, method="validated")
    assert cert.status == "unsafe"
    above = verify(unsafe_sets=[Box([-1.0, 0.3], [1.0, 1.0])], margin=0.0, method="validated")
    assert above.success and 0.04 <= above.min_separation <= 0.05 + 1e-12


def test_margin_is_the_exact_gap_and_flips_the_verdict_at_its_value():
    """An unsafe box above the arc: x2 in [0.3, 1] (the arc peaks at 0.25), x1 in [-1, 1].
    The separation is 0.3 - 0.25 = 0.05 along x2 (the peak is a recorded row at t = 0.5)."""
    unsafe = Box([-1.0, 0.3], [1.0, 1.0])
    cert = verify(unsafe_sets=[unsafe], margin=0.0)
    assert cert.success and cert.status == "verified"
    assert cert.min_separation == pytest.approx(0.05, abs=1e-12)
    assert verify(unsafe_sets=[unsafe], margin=0.0499).status == "verified"
    bad = verify(unsafe_sets=[unsafe], margin=0.0501)
    assert not bad.success and bad.status == "unsafe"
    assert bad.min_separation == pytest.approx(0.05, abs=1e-12)


def test_an_overlap_is_unsafe_even_when_the_target_is_reached():
    """The tube ends in the target AND crosses an unsafe box: the verdict must be "unsafe",
    with a negative separation equal to the overlap depth."""
    target = Box([-1.5, -0.5], [-0.5, 0.5])  # final state (-1, 0), slack 0.5
    ok = verify(target_set=target)
    assert ok.success and ok.terminal_slack == pytest.approx(0.5, abs=1e-12)
    unsafe = Box([-0.1, 0.2], [0.1, 0.3])  # around the apex (0, 0.25)
    cert = verify(target_set=target, unsafe_sets=[unsafe])
    assert not cert.success and cert.status == "unsafe"
    # hulls of consecutive rows t = 0.25 -> 0.5 -> 0.75: x1 in [-0.5, 0.5] covers [-0.1, 0.1],
    # x2 in [0.1875, 0.25]: the largest gap along a coordinate is 0.2 - 0.25 = -0.05
    assert cert.min_separation == pytest.approx(-0.05, abs=1e-12)


def test_target_slack_sign_size_and_terminal_margin():
    target = Box([-1.2, -0.1], [0.0, 0.3])  # final (-1, 0): gaps 0.2, 0.1, 1.0, 0.3
    cert = verify(target_set=target)
    assert cert.success and cert.terminal_slack == pytest.approx(0.1, abs=1e-12)
    assert verify(target_set=target, terminal_margin=0.099).success
    missed = verify(target_set=target, terminal_margin=0.101)
    assert missed.status == "target-missed" and missed.terminal_slack == pytest.approx(0.1, abs=1e-12)
    outside = verify(target_set=Box([-0.9, -0.1], [0.0, 0.3]))  # final x1 = -1 sticks out by 0.1
    assert outside.status == "target-missed" and outside.terminal_slack == pytest.approx(-0.1, abs=1e-12)


def test_any_rule_accepts_a_plan_that_passes_through_the_target_at_a_control_instant():
    # two moves of h = 0.5: control instants t = 0.5 (0, 0.25) and t = 1 (-1, 0)
    inputs = np.array([[-2.0], [-2.0]])
    target = Box([-0.1, 0.2], [0.1, 0.3])  # contains (0, 0.25) with slack 0.05, not the end
    final = verify(inputs=inputs, h=0.5, substeps=2, target_set=target)
    assert final.status == "target-missed"
    anyr = verify(inputs=inputs, h=0.5, substeps=2, target_set=target, target_rule="any")
    assert anyr.success and anyr.terminal_slack == pytest.approx(0.05, abs=1e-12)


def test_refinement_catches_an_unsafe_set_between_coarse_points():
    """With one integration point per move the hull of t = 0 and t = 1 is the segment
    x2 = 0 and misses a box under the arc's apex; refine = 8 samples the arc and finds it."""
    unsafe = Box([0.4, 0.1], [0.8, 0.2])  # the arc crosses x2 in [0.1, 0.2] at x1 in [0.45, 0.77]
    coarse = verify(substeps=1, refine=1, unsafe_sets=[unsafe], margin=0.0)
    assert coarse.status == "verified" and coarse.min_separation == pytest.approx(0.1, abs=1e-12)
    fine = verify(substeps=1, refine=8, unsafe_sets=[unsafe], margin=0.0)
    assert fine.status == "unsafe" and fine.min_separation < 0
    # the fine tube has 8 rows per move, on the closed-form arc
    np.testing.assert_allclose(fine.tube.lower, x_of(np.linspace(0, 1, 9)), atol=1e-12)


def test_input_box_is_checked_move_by_move_with_its_boundary_included():
    ib = Box([-2.0], [2.0])
    inputs = np.array([[-2.0], [2.0], [0.5]])  # on the boundary: accepted
    assert verify(inputs=inputs, h=0.5, substeps=1, input_box=ib).success
    inputs = np.array([[0.0], [2.01], [0.5]])  # only the middle move leaves the box
    cert = verify(inputs=inputs, h=0.5, substeps=1, input_box=ib)
    assert cert.status == "invalid-inputs" and "move 1" in cert.message
    for bad in (np.zeros((0, 1)), np.zeros((2, 2)), np.array([[np.nan]])):
        assert verify(inputs=bad).status == "invalid-inputs"


def test_disturbance_box_widens_the_tube_by_the_closed_form():
    """With w in [-0.1, 0.1]: x1 widens by 0.2 t, x2 by 0.1 t^2 (the integral)."""
    cert = verify(w_bounds=Box([-0.1], [0.1]))
    t = cert.tube.times
    np.testing.assert_allclose(cert.tube.upper - cert.tube.lower, np.stack([0.2 * t, 0.1 * t * t], -1), atol=1e-12)


def test_hull_separation_and_terminal_slack_closed_forms():
    lower = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    upper = lower + 0.5
    unsafe = Box([1.0, 3.0], [2.0, 4.0])
    # hull rows: [0,1.5]x[0,2.5] -> gaps (1-1.5, 3-2.5, 0-2, 0-4) max 0.5; [1,3.5]x[0,2.5] -> 0.5
    np.testing.assert_allclose(hull_separation(lower, upper, unsafe), [0.5, 0.5])
    unsafe2 = Box([3.6, -1.0], [4.0, 1.0])  # right of every hull: gaps 3.6 - 1.5, 3.6 - 3.5
    np.testing.assert_allclose(hull_separation(lower, upper, unsafe2), [2.1, 0.1], atol=1e-12)
    single = hull_separation(lower[:1], upper[:1], unsafe2)  # one row: the box itself
    np.testing.assert_allclose(single, [3.1])
    inf_side = Box([-np.inf, 3.0], [np.inf, 4.0], allow_inf=True)  # only x2 can separate
    np.testing.assert_allclose(hull_separation(lower, upper, inf_side), [0.5, 0.5])
    assert terminal_slack(Box([0.2, 0.1], [0.5, 0.6]), Box([0.0, 0.0], [1.0, 1.0])) == pytest.approx(0.1)
    half = Box([0.0, -np.inf], [1.0, np.inf], allow_inf=True)
    assert terminal_slack(Box([0.2, 5.0], [0.7, 9.0]), half) == pytest.approx(0.2)
    assert terminal_slack(Box([0.2], [0.7]), Box([-np.inf], [np.inf], allow_inf=True)) == np.inf
