"""GaussianProcess: exactness against scikit-learn, partial_fit, optimisation, bad input."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from bcicore import plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.learners import GaussianProcess
from bcicore.learners.gp import _single_query


def _sk(l_, s, noise):
    kernel = ConstantKernel(s**2, "fixed") * RBF(l_, "fixed")
    return GaussianProcessRegressor(kernel, alpha=noise**2, optimizer=None)


def _data(n=300, side=6.0, seed=0, d_out=2):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, side, (n, 2))
    Y = np.column_stack([np.sin(X[:, 0]), np.cos(X[:, 1])])[:, :d_out]
    return X, Y + rng.normal(0, 0.1, Y.shape), rng


@pytest.mark.parametrize("l_,s,noise", [(1.0, 1.0, 0.1), (0.4, 2.0, 0.3)])
def test_matches_sklearn_batch_and_single(l_, s, noise):
    X, Y, rng = _data()
    gp = GaussianProcess(length_scale=l_, signal_std=s, noise_std=noise).fit(X, Y)
    sk = _sk(l_, s, noise).fit(X, Y)
    Q = rng.uniform(-3, 9, (100, 2))
    m, sd = gp.predict(Q, return_std=True)
    ms, ss = sk.predict(Q, return_std=True)
    assert m.shape == (100, 2) and sd.shape == (100,)
    np.testing.assert_allclose(m, ms, atol=1e-8)
    np.testing.assert_allclose(sd, ss[:, 0], atol=1e-8)
    for q in Q[:40]:  # the compiled single-query path with the default kernel_tol
        m1, s1 = gp.predict(q, return_std=True)
        ms1, ss1 = sk.predict(q[None], return_std=True)
        np.testing.assert_allclose(m1, ms1, atol=1e-8)
        np.testing.assert_allclose(s1, ss1[:, 0], atol=1e-8)


def test_partial_fit_matches_refit_and_sklearn():
    X, Y, rng = _data(n=260)
    gp = GaussianProcess(length_scale=0.7).fit(X[:200], Y[:200])
    gp.partial_fit(X[200:230], Y[200:230]).partial_fit(X[230:], Y[230:])
    sk = _sk(0.7, 1.0, 0.1).fit(X, Y)
    Q = rng.uniform(-1, 7, (50, 2))
    m, sd = gp.predict(Q, return_std=True)
    ms, ss = sk.predict(Q, return_std=True)
    np.testing.assert_allclose(m, ms, atol=1e-8)
    np.testing.assert_allclose(sd, ss[:, 0], atol=1e-8)
    m1, s1 = gp.predict(Q[3], return_std=True)
    np.testing.assert_allclose(s1, ss[3:4, 0], atol=1e-8)
    np.testing.assert_allclose(m1[0], ms[3], atol=1e-8)


def test_partial_fit_folds_large_appends():
    X, Y, rng = _data(n=120)
    gp = GaussianProcess().fit(X[:20], Y[:20])
    for a in range(20, 120, 10):
        gp.partial_fit(X[a:a + 10], Y[a:a + 10])
    assert gp._n0 > 20  # folded at least once
    sk = _sk(1.0, 1.0, 0.1).fit(X, Y)
    Q = rng.uniform(0, 6, (20, 2))
    np.testing.assert_allclose(gp.predict(Q, return_std=True)[1],
                               sk.predict(Q, return_std=True)[1][:, 0], atol=1e-8)


def _single_numpy(gp, x):
    """Plain-numpy reference of the single-query kernel (all terms, no tolerance)."""
    K = gp._kernel(x[None], gp.X_train_)
    mean = K @ gp.alpha_ + gp.y_mean_
    var = gp.signal_std_**2 - float((K @ np.linalg.solve(
        gp._kernel(gp.X_train_, gp.X_train_) + gp.noise_std_**2 * np.eye(len(gp.X_train_)),
        K.T))[0, 0])
    return mean[0], np.sqrt(max(var, 0.0))


def test_single_query_kernel_matches_numpy_reference():
    X, Y, rng = _data(n=150)
    gp = GaussianProcess(kernel_tol=0.0).fit(X[:100], Y[:100]).partial_fit(X[100:], Y[100:])
    for q in rng.uniform(-1, 7, (10, 2)):
        out = np.empty(3)
        assert _single_query(q, gp._X0, gp._Xa, gp._P0, gp._W, gp._C, gp.alpha_,
                             gp.y_mean_, gp._hyper, out)
        m, s = _single_numpy(gp, q)
        np.testing.assert_allclose(out[:2], m, atol=1e-10)
        assert abs(out[2] - s) < 1e-10


def test_1d_targets_and_training_mean():
    X, Y, rng = _data(d_out=1)
    y = Y[:, 0] + 5.0
    gp = GaussianProcess(normalize_mean=True).fit(X, y)
    m = gp.predict(X[:5])
    assert m.shape == (5,)
    far = gp.predict(np.array([100.0, 100.0]))
    assert abs(far[0] - y.mean()) < 1e-9  # reverts to the training mean far away


def test_optimize_increases_marginal_likelihood():
    X, Y, _ = _data(n=120, d_out=1)
    fixed = GaussianProcess(length_scale=5.0, signal_std=0.3).fit(X, Y)
    opt = GaussianProcess(length_scale=5.0, signal_std=0.3, optimize=True).fit(X, Y)
    assert opt.log_marginal_likelihood_ > fixed.log_marginal_likelihood_ + 1.0
    assert opt.noise_std_ == 0.1
    sk = GaussianProcessRegressor(ConstantKernel(0.09) * RBF(5.0), alpha=0.01,
                                  n_restarts_optimizer=0).fit(X, Y[:, 0])
    # same maximum as scikit-learn's optimiser (up to optimiser tolerance)
    assert opt.log_marginal_likelihood_ >= sk.log_marginal_likelihood_value_ - 1e-3
    free = GaussianProcess(optimize=True, optimize_noise=True).fit(X, Y)
    assert free.noise_std_ != 0.1


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=2, max_size=2),
       st.floats(0.3, 3.0), st.floats(0.2, 3.0))
def test_std_nonnegative_and_prior_far_away(q, l_, s):
    X, Y, _ = _data(n=40)
    gp = GaussianProcess(length_scale=l_, signal_std=s).fit(X, Y)
    _, sd = gp.predict(np.array(q), return_std=True)
    assert sd[0] >= 0
    _, sd_far = gp.predict(np.array([1e4, -1e4]), return_std=True)
    assert abs(sd_far[0] - s) < 1e-12


def test_serialisation_roundtrip_is_json():
    X, Y, rng = _data(n=80)
    gp = GaussianProcess(length_scale=0.8).fit(X[:60], Y[:60]).partial_fit(X[60:], Y[60:])
    back = GaussianProcess.from_dict(json.loads(gp.to_json()))
    Q = rng.uniform(0, 6, (10, 2))
    for a, b in zip(gp.predict(Q, return_std=True), back.predict(Q, return_std=True),
                    strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    with pytest.raises(ValidationError, match="format"):
        GaussianProcess.from_dict({"format": "pickle"})


def test_plugin():
    gp = plugins.create("regressor", "gp", length_scale=2.0)
    assert isinstance(gp, GaussianProcess) and gp.length_scale == 2.0


@pytest.mark.parametrize("X,y,arg", [
    (np.zeros((0, 2)), np.zeros(0), "X"),
    (np.zeros((1, 2)), np.zeros(1), "X"),
    (np.zeros((5, 2)), np.zeros(4), "Y"),
    (np.array([[0.0, np.nan], [1, 2]]), np.zeros(2), "X"),
    (np.ones((3, 2)), np.array([0, np.inf, 1]), "Y"),
])
def test_bad_training_data(X, y, arg):
    with pytest.raises(ValidationError, match=arg):
        GaussianProcess().fit(X, y)


@pytest.mark.parametrize("param", ["length_scale", "signal_std", "noise_std"])
@pytest.mark.parametrize("value", [0.0, -1.0, np.nan])
def test_bad_hyper_parameters(param, value):
    with pytest.raises(ValidationError, match=param):
        GaussianProcess(**{param: value}).fit(np.eye(3), np.ones(3))


def test_predict_errors():
    with pytest.raises(NotFittedError):
        GaussianProcess().predict(np.zeros(2))
    gp = GaussianProcess().fit(np.eye(3)[:, :2], np.ones(3))
    with pytest.raises(ValidationError, match="finite"):
        gp.predict(np.array([np.nan, 0.0]), return_std=True)
    with pytest.raises(ValidationError, match="columns"):
        gp.predict(np.zeros((4, 3)))
    with pytest.raises(ValidationError, match="X"):
        gp.partial_fit(np.zeros((2, 3)), np.ones(2))


def test_sparse_rows_product_matches_numpy():
    from bcicore.learners.gp import _sparse_rows_product

    rng = np.random.default_rng(5)
    A = rng.normal(size=(40, 40))
    P = A @ A.T
    K = np.where(rng.uniform(size=(40, 7)) < 0.3, rng.uniform(size=(40, 7)), 0.0)
    WT = np.empty((7, 40))
    _sparse_rows_product(P, K, WT)
    np.testing.assert_allclose(WT, (P @ K).T, atol=1e-10)


def test_fast_path_equals_batch_path():
    X, Y, rng = _data(n=120, d_out=1)
    gp = GaussianProcess(length_scale=0.6).fit(X, Y[:, 0])
    for q in rng.uniform(0, 6, (10, 2)):
        m1, s1 = gp.predict(q, return_std=True)          # compiled single query
        m2, s2 = gp.predict([q.tolist()], return_std=True)  # list -> batched path
        assert m1.shape == m2.shape == (1,) and s1.shape == s2.shape == (1,)
        np.testing.assert_allclose(m1, m2, atol=1e-10)
        np.testing.assert_allclose(s1, s2, atol=1e-10)


def test_numerically_singular_kernel_is_a_clear_error():
    X = np.zeros((5, 2))  # five identical inputs, noise far below float precision
    with pytest.raises(ValidationError, match="noise_std"):
        GaussianProcess(noise_std=1e-12).fit(X, np.arange(5.0))
