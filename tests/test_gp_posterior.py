"""GaussianProcess posterior vs scikit-learn, incremental updates, CasADi, hyperparameter fit."""

import casadi as ca
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from verimpc.gp import GaussianProcess, fit_hyperparameters, smoothness_constants


def _sklearn(ls, sf, noise, X, y):
    kernel = ConstantKernel(sf, "fixed") * RBF(ls, "fixed")
    return GaussianProcessRegressor(kernel=kernel, alpha=noise, optimizer=None).fit(X, y)


@pytest.mark.parametrize("d, ls", [(1, 0.7), (2, 1.3), (2, [0.5, 2.0]), (3, [1.0, 0.6, 2.5])])
def test_predict_matches_sklearn(d, ls):
    rng = np.random.default_rng(10 + d)
    X = rng.uniform(-3, 3, (25, d))
    y = np.sin(X).sum(1) + 0.1 * rng.standard_normal(25)
    sf, noise = 2.3, 0.05
    gp = GaussianProcess(ls, sf, noise).fit(X, y)
    Q = rng.uniform(-4, 4, (200, d))
    m, s = gp.predict(Q)
    m_ref, s_ref = _sklearn(ls, sf, noise, X, y).predict(Q, return_std=True)
    np.testing.assert_allclose(m, m_ref, atol=1e-8, rtol=0)
    np.testing.assert_allclose(s, s_ref, atol=1e-8, rtol=0)
    mv, var = gp.predict_mean_var(Q)
    np.testing.assert_allclose(mv, m, atol=1e-12)
    np.testing.assert_allclose(np.sqrt(var), s, atol=1e-12)


def test_add_observation_equals_refit_and_is_incremental():
    rng = np.random.default_rng(3)
    X = rng.uniform(-5, 5, (40, 2))
    y = np.cos(X[:, 0]) * X[:, 1]
    gp = GaussianProcess([1.0, 1.5], 1.7, 1e-3).fit(X[:5], y[:5])
    for i in range(5, 40):
        gp.add_observation(X[i], y[i])
    ref = GaussianProcess([1.0, 1.5], 1.7, 1e-3).fit(X, y)
    np.testing.assert_allclose(gp.cholesky, ref.cholesky, atol=1e-10)
    Q = rng.uniform(-6, 6, (100, 2))
    for a, b in zip(gp.predict(Q), ref.predict(Q), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)
    # starting from no data
    gp0 = GaussianProcess(0.8, 1.0, 0.01)
    for x, v in zip([0.0, 1.0, 2.5], [1.0, -1.0, 0.3], strict=True):
        gp0.add_observation([x], v)
    ref0 = GaussianProcess(0.8, 1.0, 0.01).fit([0.0, 1.0, 2.5], [1.0, -1.0, 0.3])
    np.testing.assert_allclose(gp0.predict([0.3, 1.7])[0], ref0.predict([0.3, 1.7])[0], atol=1e-12)


def test_casadi_mean_std_equals_predict():
    rng = np.random.default_rng(5)
    for d, ls in [(1, 2.0), (2, [0.7, 1.9])]:
        X = rng.uniform(-3, 3, (15, d))
        y = rng.standard_normal(15)
        gp = GaussianProcess(ls, 3.0, 1e-2).fit(X, y)
        x = ca.SX.sym("x", d)
        f = ca.Function("f", [x], list(gp.casadi_mean_std(x)))
        fm = ca.Function("fm", [x], [gp.mean(x)])
        for q in rng.uniform(-4, 4, (20, d)):
            m_ref, s_ref = gp.predict(q[None, :])
            m, s = f(q)
            assert abs(float(m) - m_ref[0]) < 1e-10
            assert abs(float(s) - s_ref[0]) < 1e-10
            assert abs(float(fm(q)) - m_ref[0]) < 1e-10


def test_prior_without_data():
    gp = GaussianProcess(1.0, 4.0, 0.1)
    m, s = gp.predict(np.array([[0.0], [3.0]]))
    np.testing.assert_array_equal(m, 0.0)
    np.testing.assert_allclose(s, 2.0)
    assert gp.rkhs_norm == 0.0


def test_rkhs_norm_and_constants():
    rng = np.random.default_rng(7)
    X = rng.uniform(-2, 2, (12, 1))
    gp = GaussianProcess(1.0, 2.0, 1e-4).fit(X, np.sin(3 * X[:, 0]))
    a = gp.alpha
    K = 2.0 * np.exp(-0.5 * (X - X.T) ** 2)
    assert np.isclose(gp.rkhs_norm, np.sqrt(a @ K @ a), rtol=1e-10)
    c = smoothness_constants(gp)
    # brute-force second derivative of the mean never exceeds M
    xs = np.linspace(-6, 6, 20001)
    mu = gp.mean(xs)
    h = xs[1] - xs[0]
    d2 = np.abs(np.diff(mu, 2)) / h**2
    assert d2.max() <= c.M[0] * (1 + 1e-6)
    # Lipschitz constant of the mean and of sigma (scaled metric, l = 1)
    assert np.max(np.abs(np.diff(mu)) / h) <= c.lip_mu
    _, s = gp.predict(xs)
    assert np.max(np.abs(np.diff(s)) / h) <= c.lip_sigma
    _, v = gp.predict_mean_var(xs)
    assert np.max(np.abs(np.diff(v, 2)) / h**2) <= c.Mvar[0]
    assert np.max(np.abs(mu)) <= c.sup_mu


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_fit_hyperparameters_recovers_and_matches_sklearn():
    rng = np.random.default_rng(11)
    X = rng.uniform(0, 10, (70, 1))
    true = GaussianProcess(1.5, 2.0, 1e-6)
    Kx = 2.0 * np.exp(-0.5 * ((X - X.T) / 1.5) ** 2) + 1e-8 * np.eye(70)
    f = np.linalg.cholesky(Kx) @ rng.standard_normal(70)
    y = f + 0.1 * rng.standard_normal(70)
    gp = fit_hyperparameters(X, y, n_restarts_optimizer=1, seed=0)
    assert isinstance(gp, GaussianProcess) and gp.n_observations == 70
    assert 0.7 < gp.lengthscale[0] < 3.0
    assert 0.003 < gp.noise_variance < 0.03
    # same seed -> same result
    gp2 = fit_hyperparameters(X, y, n_restarts_optimizer=1, seed=0)
    assert np.allclose(gp2.lengthscale, gp.lengthscale) and gp2.signal_variance == gp.signal_variance
    # the returned posterior is scikit-learn's posterior with the fitted kernel
    ref = _sklearn(gp.lengthscale[0], gp.signal_variance, gp.noise_variance, X, y)
    Q = np.linspace(-1, 11, 50)[:, None]
    m, s = gp.predict(Q)
    m_ref, s_ref = ref.predict(Q, return_std=True)
    np.testing.assert_allclose(m, m_ref, atol=1e-7)
    np.testing.assert_allclose(s, s_ref, atol=1e-7)
    # per-dimension lengthscales in 2-D
    X2 = rng.uniform(0, 5, (60, 2))
    y2 = np.sin(X2[:, 0]) + 0.01 * X2[:, 1] + 0.01 * rng.standard_normal(60)
    gp3 = fit_hyperparameters(X2, y2, n_restarts_optimizer=1, seed=1)
    assert gp3.lengthscale.size == 2 and gp3.lengthscale[1] > gp3.lengthscale[0]
    assert true.n_observations == 0


@pytest.mark.parametrize("args", [(0.0, 1.0, 0.1), (1.0, -1.0, 0.1), (1.0, 1.0, 0.0), ([1.0, np.nan], 1.0, 0.1)])
def test_bad_hyperparameters(args):
    with pytest.raises(ValueError, match="must be positive"):
        GaussianProcess(*args)


def test_bad_data():
    gp = GaussianProcess(1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="rows but y has"):
        gp.fit(np.zeros((3, 1)), np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        gp.fit(np.array([[0.0], [np.nan]]), np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        gp.fit(np.zeros((2, 1)), np.array([0.0, np.nan]))
    gp.fit(np.zeros((2, 1)) + [[0.0], [1.0]], np.zeros(2))
    with pytest.raises(ValueError, match="columns"):
        gp.predict(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        gp.add_observation([0.5], np.inf)
    g2 = GaussianProcess([1.0, 2.0], 1.0, 0.1)
    with pytest.raises(ValueError, match="must have 2 columns"):
        g2.fit(np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="rows but y"):
        fit_hyperparameters(np.zeros((3, 1)), np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        fit_hyperparameters(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="must be positive"):
        fit_hyperparameters(np.array([0.0, 1.0]), np.zeros(2), noise_variance=-1.0)
