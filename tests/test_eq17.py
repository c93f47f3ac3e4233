"""``beta="eq17"``: the paper's ``sqrt(beta_t)`` of eq. (17) with the constants of (16) for
SE kernels (:func:`verimpc.gp.se_kernel_constants`, :class:`verimpc.gp.Eq17Beta`,
:func:`verimpc.problem.with_eq17_beta`).

Independent references: eq. (17) written out by hand, the closed forms of the SE kernel's
derivative variances, and Monte Carlo sample paths of the GP prior (the mean of the
supremum of the derivative must lie below the bound ``m`` of the derivation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from verimpc.gp import Eq17Beta, beta_t, se_kernel_constants
from verimpc.models import boat_problem
from verimpc.problem import certificate_beta, with_eq17_beta


def test_eq17_beta_is_eq17_written_out():
    log_a, b, r, eta, n, p = 2.0, 1.5, 10.0, 0.1, 3, 2
    rule = Eq17Beta(eta, n, p, log_a, b, r)
    for t in (1, 3, 10, 100):
        by_hand = 2 * math.log(p * t**2 * math.pi**2 / (3 * eta)) + 2 * n * math.log(
            t**2 * n * b * r * math.sqrt(math.log(2 * p * n / eta) + log_a)
        )
        assert rule.beta_t(t) == pytest.approx(by_hand, rel=1e-12)
        assert rule.beta_t(t) == pytest.approx(beta_t(t, eta, n, p, math.exp(log_a), b, r), rel=1e-12)
        assert rule.sqrt_beta(t) == pytest.approx(math.sqrt(by_hand), rel=1e-12)
    assert rule.beta_t(2) < rule.beta_t(3)  # grows with the data


def test_se_constants_closed_forms_and_a_monte_carlo_bound_on_the_supremum():
    """``b = 2 sf / l``; ``log a = m^2 / (2 s^2)`` with ``m`` above the Monte Carlo mean of
    ``sup |g'|`` over [0, r] (400 sample paths of the prior, derivative by differences)."""
    ell, sv, r = 2.0, 3.0, 26.0
    log_a, b = se_kernel_constants(ell, sv, r)
    s = math.sqrt(sv) / ell
    assert b == pytest.approx(2 * s)
    m = s * math.sqrt(2 * log_a)
    # closed form of the d = 1 bound
    assert m == pytest.approx(math.sqrt(2 / math.pi) * (s + r * math.sqrt(3) * math.sqrt(sv) / ell**2))
    x = np.linspace(0.0, r, 521)
    K = sv * np.exp(-((x[:, None] - x[None, :]) ** 2) / (2 * ell**2))
    L = np.linalg.cholesky(K + 1e-9 * sv * np.eye(x.size))
    g = L @ np.random.default_rng(3).standard_normal((x.size, 400))
    sup = np.max(np.abs(np.diff(g, axis=0) / np.diff(x)[:, None]), axis=0)
    assert sup.mean() + 3 * sup.std() / math.sqrt(sup.size) < m
    # and the tail of (16) at L = 2 m (where the bound is below 1): never exceeded here
    L16 = 2 * m
    assert math.exp(log_a - L16**2 / b**2) < 1 and np.mean(sup > L16) == 0.0
    log_a2, _ = se_kernel_constants(ell, sv, r, d=2)  # Dudley in two dimensions: larger
    assert log_a2 > log_a
    for bad in (dict(lengthscale=0.0), dict(r=-1.0), dict(d=0)):
        kw = dict(lengthscale=ell, signal_variance=sv, r=r, d=1) | bad
        with pytest.raises(ValueError):
            se_kernel_constants(**kw)


def test_boat_with_eq17_states_its_constants_and_the_probability():
    from proofs_checks.theorem1 import probability_statement

    fixed = boat_problem()
    p17 = boat_problem(beta="eq17", eta=0.05)
    rule = p17.beta_rule
    assert (rule.n, rule.p, rule.eta, rule.r) == (4, 2, 0.05, 26.0)  # gp domains: x in [-6, 16], y in [-8, 18]
    assert rule.b == pytest.approx(2 * math.sqrt(3.0) / 2.0)
    assert certificate_beta(p17) == pytest.approx(rule.sqrt_beta(3))  # 3 initial observations
    assert p17.beta == pytest.approx(rule.sqrt_beta(103)) and p17.beta > certificate_beta(p17) > 3.0
    assert certificate_beta(fixed) == 3.0
    assert probability_statement(p17) == "1 - eta = 0.95 (beta_t of eq. 17)"
    assert probability_statement(fixed) == "none stated (fixed beta = 3)"
    with pytest.raises(ValueError):
        with_eq17_beta(fixed, eta=1.5)
    with pytest.raises(TypeError):
        with_eq17_beta("boat", eta=0.05)
