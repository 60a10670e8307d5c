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
from bcicore.learners._gp_kernels import single_query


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
        assert single_query(q, gp._X0, gp._Xa, gp._P0, gp._W, gp._C, gp.alpha_,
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
def test_std_is_the_posterior_std_and_the_prior_far_away(q, l_, s):
    X, Y, _ = _data(n=40)
    gp = GaussianProcess(length_scale=l_, signal_std=s).fit(X, Y)
    _, sd = gp.predict(np.array(q), return_std=True)
    # the posterior standard deviation of the same model in scikit-learn (fixed kernel)
    sk = GaussianProcessRegressor(ConstantKernel(s**2, "fixed") * RBF(l_, "fixed"),
                                  alpha=gp.noise_std_**2, optimizer=None).fit(X, Y[:, 0])
    _, sd_sk = sk.predict(np.array([q]), return_std=True)
    assert abs(sd[0] - sd_sk[0]) < 1e-6 * s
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


def _se_numpy(A, B, l_, s):
    """Plain-numpy reference kernel from coordinate differences."""
    d2 = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    return s**2 * np.exp(-d2 / (2 * l_**2))


@pytest.mark.parametrize("n,d", [(1, 2), (63, 2), (130, 3)])
def test_kernel_builders_match_numpy(n, d):
    from bcicore.learners.gp import _se_gram_upper, se_kernel

    rng = np.random.default_rng(n)
    X = rng.uniform(0, 5, (n, d)) + 1e3  # far from the origin: no |a|^2 + |b|^2 - 2ab
    B = rng.uniform(0, 5, (17, d)) + 1e3
    np.testing.assert_allclose(se_kernel(X, B, 0.7, 1.5), _se_numpy(X, B, 0.7, 1.5),
                               rtol=0, atol=1e-10)
    out = np.full((n, n), np.nan)
    _se_gram_upper(X, 1.5**2, 0.5 / 0.7**2, 0.01, out)
    ref = _se_numpy(X, X, 0.7, 1.5) + 0.01 * np.eye(n)
    iu = np.triu_indices(n)
    np.testing.assert_allclose(out[iu], ref[iu], rtol=0, atol=1e-10)
    assert np.isnan(out[np.tril_indices(n, -1)]).all()  # the half LAPACK ignores


@pytest.mark.parametrize("n", [1, 64, 65, 200])
def test_mirror_upper_matches_numpy(n):
    from bcicore.learners.gp import _mirror_upper

    A = np.random.default_rng(n).normal(size=(n, n))
    ref = np.triu(A) + np.triu(A, 1).T
    _mirror_upper(A)
    np.testing.assert_array_equal(A, ref)


def test_precision_is_lazy_and_exact():
    X, Y, rng = _data(n=400)
    gp = GaussianProcess(length_scale=0.6, signal_std=1.3).fit(X, Y)
    sk = _sk(0.6, 1.3, 0.1).fit(X, Y)
    assert gp._P0 is None  # fit is one Cholesky, no inverse
    Q = rng.uniform(-1, 7, (30, 2))
    ms, ss = sk.predict(Q, return_std=True)
    m, sd = gp.predict(Q, return_std=True)  # batch path: triangular solve with L
    assert gp._P0 is None
    np.testing.assert_allclose(m, ms, atol=1e-8)
    np.testing.assert_allclose(sd, ss[:, 0], atol=1e-8)
    m1, s1 = gp.predict(Q[0], return_std=True)  # single query forms the precision
    assert gp._P0 is not None and gp._L0 is None
    np.testing.assert_allclose(s1, ss[:1, 0], atol=1e-8)
    Ky = _se_numpy(gp.X_train_, gp.X_train_, 0.6, 1.3) + 0.01 * np.eye(400)
    np.testing.assert_allclose(gp._P0, np.linalg.inv(Ky), rtol=0, atol=1e-10 * 400)
    np.testing.assert_array_equal(gp._P0, gp._P0.T)
    m2, s2 = gp.predict(Q, return_std=True)  # batch path, now from the precision
    np.testing.assert_allclose(m2, ms, atol=1e-8)
    np.testing.assert_allclose(s2, ss[:, 0], atol=1e-8)
    assert gp.precompute_precision() is gp
    with pytest.raises(NotFittedError):
        GaussianProcess().precompute_precision()


def test_matches_sklearn_at_1500_points_and_log_likelihood():
    rng = np.random.default_rng(2)
    t = rng.uniform(0, 2 * np.pi, 1500)
    X = 10 + np.column_stack([7 * np.cos(t), 7 * np.sin(t)]) + rng.normal(0, 0.2, (1500, 2))
    Y = np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, 0.1, (1500, 2))
    gp = GaussianProcess(length_scale=0.5).fit(X, Y)
    sk = _sk(0.5, 1.0, 0.1).fit(X, Y)
    assert abs(gp.log_marginal_likelihood_ - sk.log_marginal_likelihood_value_) < 1e-6
    Q = X[::15] + 0.05
    ms, ss = sk.predict(Q, return_std=True)
    for path in ("batch", "single"):
        if path == "single":
            gp.precompute_precision()
        m, sd = gp.predict(Q, return_std=True)
        np.testing.assert_allclose(m, ms, atol=1e-8)
        np.testing.assert_allclose(sd, ss[:, 0], atol=1e-8)
    for i in (0, 50, 99):
        m1, s1 = gp.predict(Q[i], return_std=True)
        np.testing.assert_allclose(m1[0], ms[i], atol=1e-8)
        assert abs(s1[0] - ss[i, 0]) < 1e-8


def test_first_queries_from_threads_agree():
    import threading

    X, Y, rng = _data(n=300)
    gp = GaussianProcess(length_scale=0.8).fit(X, Y)
    q = rng.uniform(0, 6, 2)
    start, results = threading.Barrier(4), []

    def query():
        start.wait()
        results.append(gp.predict(q, return_std=True)[1][0])

    threads = [threading.Thread(target=query) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    ref = _sk(0.8, 1.0, 0.1).fit(X, Y).predict(q[None], return_std=True)[1][0, 0]
    assert len(results) == 4 and max(abs(r - ref) for r in results) < 1e-8


@pytest.mark.parametrize("optimize_noise", [False, True])
def test_lml_gradient_matches_finite_differences(optimize_noise):
    from scipy.spatial.distance import pdist, squareform

    X, Y, _ = _data(n=60)
    D2 = squareform(pdist(X, "sqeuclidean"))
    theta = np.log([0.8, 1.2, 0.2] if optimize_noise else [0.8, 1.2])
    f, g = GaussianProcess._lml_and_grad(theta, D2, Y, 0.1)
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = 1e-6
        fd = (GaussianProcess._lml_and_grad(theta + e, D2, Y, 0.1)[0]
              - GaussianProcess._lml_and_grad(theta - e, D2, Y, 0.1)[0]) / 2e-6
        assert abs(fd - g[i]) < 1e-5 * max(1.0, abs(fd)), (i, fd, g[i])
    # the value is scikit-learn's log marginal likelihood at the same hyper-parameters
    k = ConstantKernel(1.2**2, "fixed") * RBF(0.8, "fixed")
    sn = 0.2 if optimize_noise else 0.1
    sk = GaussianProcessRegressor(k, alpha=sn**2, optimizer=None).fit(X, Y)
    assert abs(-f - sk.log_marginal_likelihood_value_) < 1e-8


def test_far_kernel_entries_are_exact_zeros_and_the_fit_still_matches_sklearn():
    """Entries below exp(-345) s^2 are written as zeros (their products would underflow to
    subnormals in the Cholesky, 5x slower); the posterior is unchanged to 1e-10."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    from bcicore.learners.gp import UNDERFLOW_ARG, _se_gram_upper

    l_ = 0.5
    X = np.array([[0.0, 0.0], [l_ * np.sqrt(2 * (UNDERFLOW_ARG + 1)), 0.0],
                  [l_ * np.sqrt(2 * (UNDERFLOW_ARG - 1)), 0.0]])
    out = np.zeros((3, 3))
    _se_gram_upper(X, 1.0, 0.5 / l_**2, 0.0, out)
    assert out[0, 1] == 0.0 and out[0, 2] == pytest.approx(np.exp(-(UNDERFLOW_ARG - 1)))
    rng = np.random.default_rng(3)
    Xr = rng.uniform(0, 20, (400, 2))  # a 20 m floor: most pairs far beyond the cut
    y = np.sin(Xr[:, 0]) + np.cos(Xr[:, 1])
    ours = GaussianProcess(length_scale=l_, noise_std=0.1, normalize_mean=False).fit(Xr, y)
    sk = GaussianProcessRegressor(ConstantKernel(1.0, "fixed") * RBF(l_, "fixed"),
                                  alpha=0.01, optimizer=None).fit(Xr, y)
    Q = rng.uniform(0, 20, (50, 2))
    m1, s1 = ours.predict(Q, return_std=True)
    m2, s2 = sk.predict(Q, return_std=True)
    np.testing.assert_allclose(m1, m2, atol=1e-10)
    np.testing.assert_allclose(s1, s2, atol=1e-10)
