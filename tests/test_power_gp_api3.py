"""Third batch of ``gp`` survivors of ``make mutate``: dimensions inferred from the
lengthscale or the corners when there are no data, the default grid's cap, the prior's
cap for multipliers below 1, the jitter of a factor with sf != 1 and input shapes."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from verimpc.gp import DisturbanceModel, GaussianProcess, interval_bounds, smoothness_constants
from verimpc.gp.intervals import auto_points
from verimpc.gp.posterior import se_kernel


def test_auto_points_cap_with_one_and_two_active_sides():
    # one active side: 2001 nodes capped at 1000
    (n,) = auto_points(np.array([1.0]), np.array([0.1]), 1000)
    assert 900 <= n <= 1000
    # two active sides of 201 nodes each (40401) capped at 10000: both scaled alike
    n1, n2 = auto_points(np.array([1.0, 1.0]), np.array([1.0, 1.0]), 10_000)
    assert n1 == n2 and 8000 <= n1 * n2 <= 10_000
    # a cap so small that every active side falls to the minimum of 2 nodes
    assert auto_points(np.array([1.0, 1.0]), np.array([1.0, 1.0]), 4) == (2, 2)
    # a zero-width side stays at 2 nodes and does not count as active
    n0, n3 = auto_points(np.array([0.0, 1.0]), np.array([1.0, 0.1]), 1000)
    assert n0 == 2 and 450 <= n3 <= 500


def test_prior_bounds_infer_the_dimension_and_cap_small_multipliers():
    """No data: mu = 0, sigma = sqrt(sf): bounds -/+ beta sqrt(sf) for beta < 1 too; the
    dimension comes from a vector lengthscale, or from the corners (numpy and CasADi)."""
    sf = 4.0
    vec = GaussianProcess([1.0, 2.0], sf, 1e-4)
    assert interval_bounds(vec, [0.0, 0.0], [1.0, 1.0], 0.5) == pytest.approx((-1.0, 1.0), abs=1e-9)
    assert interval_bounds(vec, [0.0, 0.0], [1.0, 1.0], (0.25, 0.75)) == pytest.approx((-0.5, 1.5), abs=1e-9)
    scalar = GaussianProcess(1.0, sf, 1e-4)
    assert interval_bounds(scalar, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 0.5) == pytest.approx((-1.0, 1.0), abs=1e-9)
    lo, hi = ca.SX.sym("lo", 2), ca.SX.sym("hi", 2)
    f = ca.Function("f", [lo, hi], list(interval_bounds(scalar, lo, hi, 0.5)))
    assert [float(v) for v in f([0.0, 0.0], [1.0, 2.0])] == pytest.approx([-1.0, 1.0], abs=1e-9)


def test_smoothness_constants_default_dimension():
    """d defaults to the data's input dimension (a scalar lengthscale on 2-D data), else to
    the lengthscale's size."""
    gp2 = GaussianProcess(0.8, 1.5, 1e-3).fit([[0.0, 0.0], [1.0, 0.5]], [0.3, -0.2])
    a, b = smoothness_constants(gp2), smoothness_constants(gp2, d=2)
    np.testing.assert_array_equal(a.lengthscale, b.lengthscale)
    assert a.lengthscale.shape == (2,) and a.lip_mu == b.lip_mu
    unfitted = smoothness_constants(GaussianProcess([1.0, 2.0, 3.0], 1.0, 1e-3))
    np.testing.assert_array_equal(unfitted.lengthscale, [1.0, 2.0, 3.0])


def test_disturbance_model_accepts_an_unfitted_scalar_lengthscale_gp_of_any_dimension():
    m = DisturbanceModel([GaussianProcess(1.0, 1.0, 1e-3)], [(0, 2)])
    assert m.inputs == [(0, 2)] and m.min_state_dim == 3


def test_gp_inputs_and_jitter():
    gp = GaussianProcess([1.0, 2.0], 1.0, 1e-3)
    assert gp.jitter == 0.0
    gp.fit([0.5, 1.0], [0.2])  # one 2-D point given as a flat vector
    assert gp.X.shape == (1, 2)
    # duplicate, (nearly) noise-free points with sf = 4: the factor carries jitter = rel (sf + sn)
    g4 = GaussianProcess(1.0, 4.0, 1e-30).fit([[0.0], [0.0], [1.0]], [1.0, 1.0, 0.3])
    assert g4.jitter > 0
    K = se_kernel(g4.X, g4.X, np.array([1.0]), 4.0) + (g4.noise_variance + g4.jitter) * np.eye(3)
    np.testing.assert_allclose(g4.cholesky @ g4.cholesky.T, K, rtol=0, atol=1e-14)


def test_paper_bounds_refuse_a_domain_with_one_corner_of_the_wrong_size():
    gp = GaussianProcess(0.7, 1.0, 1e-3).fit([[0.0]], [1.0])
    for dom in (([0.0, 0.0], [1.0]), ([0.0], [1.0, 1.0])):
        with pytest.raises(ValueError, match="domain must be a finite box of dimension 1"):
            interval_bounds(gp, [0.1], [0.2], 1.0, method="paper", domain=dom, t=2.0, tau=4.0)
