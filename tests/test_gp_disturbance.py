"""DisturbanceModel (data, observe, predict) and its eq. (25) bounds (eqs. 11, 25)."""

import casadi as ca
import numpy as np
import pytest

from verimpc.boxes import Box
from verimpc.gp import (
    DisturbanceModel,
    GaussianProcess,
    IntervalBounds,
    disturbance_bounds,
    interval_bounds,
    sound_bounds,
)
from verimpc.models.fields import BOAT_GP, boat_river


def _boat_model(n_extra=0, seed=0):
    """The boat's learner: g_x(x) -> state 2, g_y(y) -> state 3, initial data of docs/reference/case_studies.md §1."""
    gx, gy = boat_river()
    m = DisturbanceModel([GaussianProcess(*BOAT_GP), GaussianProcess(*BOAT_GP)], [2, 3], ["g_x", "g_y"])
    pts = [(-1.0, 13.0), (0.0, 14.0), (1.0, 15.0)]
    rng = np.random.default_rng(seed)
    pts += [tuple(rng.uniform([-2, -5], [12, 15])) for _ in range(n_extra)]
    for x, y in pts:
        m.observe([0.0, 0.0, x, y], [float(gx(np.array([x]))), float(gy(np.array([y])))])
    return m, gx, gy


BOAT_DOMAIN = Box([-10.0, -20.0, -4.0, -7.0], [10.0, 20.0, 14.0, 17.0])


# --------------------------------------------------------------------------- model
def test_observe_predict_and_copy():
    m, gx, gy = _boat_model()
    assert m.p == 2 and m.inputs == [(2,), (3,)]
    states = np.array([[1.0, 0.2, 0.5, 14.2], [0.0, 0.0, 3.0, 2.0]])
    mean, std = m.predict(states)
    assert mean.shape == (2, 2) and std.shape == (2, 2)
    ref0 = m.gps[0].predict([[0.5], [3.0]])
    np.testing.assert_allclose(mean[:, 0], ref0[0])
    np.testing.assert_allclose(std[:, 0], ref0[1])
    c = m.copy()
    c.observe([0, 0, 5.0, 5.0], [1.0, 2.0])
    assert c.gps[0].n_observations == 4 and m.gps[0].n_observations == 3
    # observations are exact truth at the state coordinates
    assert abs(m.predict([[0, 0, 0.0, 14.0]])[0][0, 0] - float(gx(np.array([0.0])))) < 1e-3


def test_bounds_per_component_and_separate_betas():
    m, _, _ = _boat_model(n_extra=4)
    lo, hi = np.array([0.0, -0.1, 0.2, 12.0]), np.array([1.0, 0.1, 0.9, 13.5])
    w_lo, w_hi = disturbance_bounds(m, lo, hi, [1.0, 2.0], [3.0, 0.5], n_points=7)
    for i, (idx, bl, bh) in enumerate([(2, 1.0, 3.0), (3, 2.0, 0.5)]):
        ref = interval_bounds(m.gps[i], lo[[idx]], hi[[idx]], (bl, bh), n_points=7)
        assert (w_lo[i], w_hi[i]) == pytest.approx(ref, abs=1e-14)
    # casadi version with symbolic corners and betas equals numpy
    L, U, bl, bh = ca.SX.sym("L", 4), ca.SX.sym("U", 4), ca.SX.sym("bl", 2), ca.SX.sym("bh", 2)
    f = ca.Function("f", [L, U, bl, bh], list(disturbance_bounds(m, L, U, bl, bh, n_points=7)))
    got = f(lo, hi, [1.0, 2.0], [3.0, 0.5])
    np.testing.assert_allclose(np.array(got[0]).ravel(), w_lo, atol=1e-10)
    np.testing.assert_allclose(np.array(got[1]).ravel(), w_hi, atol=1e-10)
    # the WBounds (eq. 11) with the default sound method, directly and through the façade
    wb = IntervalBounds(m, beta_lo=3.0)
    a, b = wb(lo, hi)
    ref = disturbance_bounds(m, lo, hi, 3.0, 3.0)
    np.testing.assert_array_equal(a, ref[0])
    np.testing.assert_array_equal(b, ref[1])
    a, b = sound_bounds(m, beta=3.0)(lo, hi)
    np.testing.assert_array_equal(a, ref[0])
    np.testing.assert_array_equal(b, ref[1])


def test_w_bounds_in_embedding_tube():
    from verimpc.models import boat
    from verimpc.reach import embedding_tube

    m, _, _ = _boat_model(n_extra=3)
    sysm = boat()
    box0 = Box([-0.1, -0.1, -1.0, 14.0], [0.1, 0.1, -1.0, 14.0])
    tube = embedding_tube(sysm, box0, np.array([[5.0, 0.1], [5.0, -0.1]]), 0.2, sound_bounds(m, beta=3.0), substeps=3)
    assert tube.success
    assert np.all(tube.upper - tube.lower >= -1e-9)


def test_bad_model_input():
    gp = GaussianProcess(1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="one entry per GP"):
        DisturbanceModel([gp, gp.copy()], [0])
    with pytest.raises(ValueError, match="non-negative state indices"):
        DisturbanceModel([gp], [-1])
    with pytest.raises(ValueError, match="input dimension"):
        DisturbanceModel([GaussianProcess([1.0, 2.0], 1.0, 0.1)], [0])
    with pytest.raises(TypeError, match="GaussianProcess"):
        DisturbanceModel(["gp"], [0])
    m = DisturbanceModel([gp], [(2,)])
    with pytest.raises(ValueError, match="w must have p = 1"):
        m.observe([0, 0, 1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="at least 3 entries"):
        m.observe([0, 1.0], [1.0])
    with pytest.raises(ValueError, match="NaN"):
        m.observe([0, 0, np.nan], [1.0])
    with pytest.raises(ValueError, match="beta_lo must be a scalar or have 1"):
        disturbance_bounds(m, [0, 0, 0.0], [0, 0, 1.0], [1.0, 2.0])
    with pytest.raises(TypeError, match="DisturbanceModel"):
        disturbance_bounds(gp, [0.0], [1.0])
    with pytest.raises(TypeError, match="table options"):
        sound_bounds(m, beta=3.0, spacing=0.1)


def test_paper_method_through_model_projects_domain():
    m, _, _ = _boat_model(n_extra=2)
    lo, hi = np.array([0, 0, 1.0, 2.0]), np.array([0, 0, 1.5, 2.2])
    w_lo, w_hi = disturbance_bounds(m, lo, hi, 2.0, method="paper", domain=BOAT_DOMAIN, t=5, tau=200.0)
    for i, idx in enumerate([2, 3]):
        ref = interval_bounds(
            m.gps[i],
            lo[[idx]],
            hi[[idx]],
            2.0,
            method="paper",
            domain=([BOAT_DOMAIN.lower[idx]], [BOAT_DOMAIN.upper[idx]]),
            t=5,
            tau=200.0,
        )
        assert (w_lo[i], w_hi[i]) == pytest.approx(ref, abs=1e-14)
