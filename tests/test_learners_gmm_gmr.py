"""GaussianMixture and GMR: numba vs numpy, scikit-learn parity, PSD covariances, errors."""

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.mixture import GaussianMixture as SkGMM

from bcicore.errors import NotFittedError, ValidationError
from bcicore.learners import GMR, GaussianMixture
from bcicore.learners.gmm import _estep, _mstep, estep_numpy, mstep_numpy
from bcicore.learners.gmr import gmr_predict_numpy


def _blobs(n=600, seed=0):
    rng = np.random.default_rng(seed)
    centres = np.array([[0, 0, 0], [4, 1, -2], [-3, 3, 1.0]])
    X = np.vstack([c + rng.normal(size=(n // 3, 3)) @ rng.normal(size=(3, 3)) * 0.5
                   for c in centres])
    return X, rng


def _curve(n=400, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)
    return np.column_stack([t, np.sin(2 * np.pi * t), np.cos(3 * t)]) \
        + rng.normal(0, 0.02, (n, 3)) * [0, 1, 1]


def test_e_and_m_steps_match_numpy():
    X, rng = _blobs()
    gmm = GaussianMixture(3, random_state=0).fit(X)
    lr = np.empty((X.shape[0], 3))
    ll = _estep(X, np.log(gmm.weights_), gmm.means_, gmm._chols, lr)  # responsibilities
    lr_ref, ll_ref = estep_numpy(X, gmm.weights_, gmm.means_, gmm.covariances_)
    np.testing.assert_allclose(lr, lr_ref, atol=1e-10)
    assert abs(ll - ll_ref) < 1e-10
    w, m, c = np.empty(3), np.empty((3, 3)), np.empty((3, 3, 3))
    for reg in (1e-6, np.array([1e-3, 1e-6, 0.0])):  # one ridge, or one per feature
        _mstep(X, lr, np.broadcast_to(reg, (3,)).copy(), w, m, c)
        for a, b in zip((w, m, c), mstep_numpy(X, lr, reg), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-10)


@pytest.mark.parametrize("init", ["kmeans", "kmeans++", "time-bins"])
def test_same_optimum_as_sklearn_from_same_init(init):
    X, _ = _blobs()
    ours = GaussianMixture(3, init=init, tol=1e-6, random_state=0)
    w0, m0, c0 = ours.initial_parameters(X)
    ours.fit(X)
    sk = SkGMM(3, tol=1e-6, reg_covar=1e-6, weights_init=w0, means_init=m0,
               precisions_init=np.linalg.inv(c0), max_iter=100).fit(X)
    assert ours.converged_
    assert ours.score(X) >= sk.score(X) - 1e-6
    np.testing.assert_allclose(ours.means_, sk.means_, atol=1e-3)


def test_bic_prefers_true_number_of_components():
    X, _ = _blobs()
    bics = [GaussianMixture(k, random_state=0).fit(X).bic(X) for k in (1, 3, 6)]
    assert bics[1] < bics[0] and bics[1] < bics[2]
    sk = SkGMM(3, random_state=0, tol=1e-6).fit(X)
    ours = GaussianMixture(3, random_state=0, tol=1e-6).fit(X)
    assert abs(ours.bic(X) - sk.bic(X)) / abs(sk.bic(X)) < 1e-3


def test_singular_covariance_is_regularised_with_warning():
    X = np.repeat(np.array([[0.0, 0.0], [5.0, 5.0]]), 20, axis=0)
    with pytest.warns(RuntimeWarning, match="singular"):
        gmm = GaussianMixture(2, reg_covar=0.0, random_state=0).fit(X)
    assert np.isfinite(gmm.covariances_).all() and np.isfinite(gmm.score(X))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pred = GMR(2, reg_covar=0.0, random_state=0).fit(X).predict([[0.0], [2.5]],
                                                                     return_cov=True)
    assert all(np.isfinite(p).all() for p in pred)


def test_gmm_bad_input():
    X, _ = _blobs(30)
    with pytest.raises(ValidationError, match="n_components"):
        GaussianMixture(31).fit(X)
    with pytest.raises(ValidationError, match="X"):
        GaussianMixture(1).fit(X[:1])
    with pytest.raises(ValidationError, match="finite"):
        GaussianMixture(2).fit(np.vstack([X, [np.nan, 0, 0]]))
    with pytest.raises(ValidationError, match="init"):
        GaussianMixture(2, init="random").fit(X)
    with pytest.raises(NotFittedError):
        GaussianMixture(2).score(X)


def test_gmr_matches_numpy_and_gmr_package():
    from gmr import GMM as PkgGMM

    Z = _curve()
    model = GMR(6, random_state=0).fit(Z)
    Q = np.linspace(-0.1, 1.1, 37)[:, None]
    mean, cov = model.predict(Q, return_cov=True)
    g = model.gmm_
    mr, cr = gmr_predict_numpy(Q, g.weights_, g.means_, g.covariances_, [0], [1, 2])
    np.testing.assert_allclose(mean, mr, atol=1e-10)
    np.testing.assert_allclose(cov, cr, atol=1e-10)
    pkg = PkgGMM(6, priors=g.weights_, means=g.means_, covariances=g.covariances_)
    np.testing.assert_allclose(mean, pkg.predict(np.array([0]), Q), atol=1e-8)
    for i in (0, 18, 36):
        mvn = pkg.condition(np.array([0]), Q[i]).to_mvn()
        np.testing.assert_allclose(cov[i], mvn.covariance, atol=1e-8)


def test_gmr_any_split_and_joint_xy():
    Z = _curve()
    a = GMR(5, input_dims=(1, 2), random_state=0).fit(Z)
    m, c = a.predict(Z[:10, 1:], return_cov=True)
    assert m.shape == (10, 1) and c.shape == (10, 1, 1)
    b = GMR(5, input_dims=(0,), random_state=0).fit(Z[:, :1], Z[:, 1:])
    assert b.output_dims_ == (1, 2)
    assert np.sqrt(np.mean((b.predict(Z[:, :1])[:, 0] - Z[:, 1]) ** 2)) < 0.1
    back = GMR.from_dict(json.loads(b.to_json()))
    np.testing.assert_allclose(back.predict(Z[:5, :1], return_cov=True)[1],
                               b.predict(Z[:5, :1], return_cov=True)[1], atol=1e-12)
    with pytest.raises(ValidationError, match="input_dims"):
        GMR(3, input_dims=(0, 1, 2)).fit(Z)
    with pytest.raises(NotFittedError):
        GMR(3).predict(Z[:, :1])


_MODEL = GMR(6, random_state=0).fit(_curve())


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e3, 1e3, allow_nan=False))
def test_gmr_covariance_symmetric_psd(t):
    _, cov = _MODEL.predict(np.array([[t]]), return_cov=True)
    assert np.isfinite(cov).all()
    np.testing.assert_array_equal(cov[0], cov[0].T)
    assert np.linalg.eigvalsh(cov[0]).min() >= -1e-12


def test_n_init_keeps_best_run():
    X, _ = _blobs(seed=3)
    one = GaussianMixture(6, random_state=1).fit(X)
    runs = [GaussianMixture(6, random_state=1).initial_parameters(X, s) for s in (0, 1)]
    assert not np.allclose(runs[0][1], runs[1][1])  # different seeds, different starts
    many = GaussianMixture(6, random_state=1, n_init=6).fit(X)
    assert many.lower_bound_ >= one.lower_bound_
    with pytest.raises(ValidationError, match="n_init"):
        GaussianMixture(2, n_init=0).fit(X)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.integers(1, 3), st.integers(1, 3), st.integers(0, 2**31 - 1))
def test_gmr_psd_for_random_mixtures(K, di, do, seed):
    rng = np.random.default_rng(seed)
    D = di + do
    A = rng.normal(size=(K, D, D))
    covs = A @ np.transpose(A, (0, 2, 1)) + 1e-3 * np.eye(D)
    gmm = GaussianMixture.from_parameters(rng.dirichlet(np.ones(K)), rng.normal(size=(K, D)),
                                          covs)
    inp = tuple(sorted(rng.choice(D, di, replace=False).tolist()))
    model = GMR.from_gmm(gmm, inp)
    Q = rng.normal(size=(20, di)) * rng.choice([1.0, 10.0, 1e3])
    mean, cov = model.predict(Q, return_cov=True)
    assert np.isfinite(mean).all() and np.isfinite(cov).all()
    np.testing.assert_array_equal(cov, np.transpose(cov, (0, 2, 1)))
    scale = max(1.0, float(np.abs(cov).max()))
    assert np.linalg.eigvalsh(cov).min() >= -1e-10 * scale


def test_time_slices_equal_width_and_fallback():
    from bcicore.learners.gmm import time_slices

    t = np.tile(np.linspace(0, 1, 100), 3)  # three demos on one time axis
    labels = time_slices(t, 4)
    assert np.array_equal(np.bincount(labels), [75, 75, 75, 75])
    # the same instant of every demo is in the same slice
    assert all(len(set(labels[t == v])) == 1 for v in np.unique(t))
    uneven = np.concatenate([np.linspace(0, 0.1, 50), [1.0]])  # last slices nearly empty
    lab2 = time_slices(uneven, 5)
    assert np.bincount(lab2, minlength=5).min() >= 10  # equal-count fallback
    assert np.all(np.diff(lab2) >= 0)  # still ordered in time


@pytest.mark.parametrize("param,value,expected", [
    ("init", "random", "one of"),
    ("init", None, "one of"),
    ("n_init", 0, "integer >= 1"),
    ("n_init", 2.5, "integer >= 1"),
    ("n_init", True, "integer >= 1"),
    ("max_iter", 0, "integer >= 1"),
    ("tol", 0.0, "finite number > 0"),
    ("tol", np.nan, "finite number > 0"),
    ("reg_covar", -1e-6, ">= 0"),
    ("reg_covar", np.inf, ">= 0"),
])
def test_gmm_bad_parameters_name_argument_expected_and_actual(param, value, expected):
    X, _ = _blobs(60)
    with pytest.raises(ValidationError, match=param) as err:
        GaussianMixture(2, **{param: value}).fit(X)
    assert expected in str(err.value) and repr(value) in str(err.value)


@pytest.mark.parametrize("param,value", [("init", "k-means"), ("n_init", 0),
                                         ("n_init", "5")])
def test_start_options_are_validated_through_gmr_and_demonstrations(param, value):
    from bcicore.learners import DemonstrationModel

    Z = _curve(120)
    with pytest.raises(ValidationError, match=param):
        GMR(3, **{param: value}).fit(Z)
    demos = [Z[:, 1:] + 0.01 * k for k in range(3)]
    with pytest.raises(ValidationError, match=param):
        DemonstrationModel(3, **{param: value}).fit(demos)


def test_time_bins_start_is_deterministic_and_ignores_n_init():
    Z = _curve()
    a = GaussianMixture(5, init="time-bins", random_state=0).fit(Z)
    b = GaussianMixture(5, init="time-bins", random_state=7, n_init=4).fit(Z)
    np.testing.assert_array_equal(a.means_, b.means_)
    w, m, _ = GaussianMixture(5, init="time-bins").initial_parameters(Z)
    assert np.all(np.diff(m[:, 0]) > 0)  # one component per time slice, in time order
    np.testing.assert_allclose(w, 0.2, atol=0.01)


def test_reg_covar_per_feature():
    X, _ = _blobs(60)
    d = X.shape[1]
    reg = np.linspace(1e-3, 1e-1, d)
    gmm = GaussianMixture(2, reg_covar=reg, random_state=0).fit(X)
    back = GaussianMixture.from_dict(json.loads(json.dumps(gmm.to_dict())))
    np.testing.assert_allclose(back.covariances_, gmm.covariances_)
    assert back.reg_covar == list(reg)
    # the same ridge for every feature is the scalar one
    same = GaussianMixture(2, reg_covar=np.full(d, 1e-3), random_state=0).fit(X)
    np.testing.assert_allclose(same.covariances_,
                               GaussianMixture(2, reg_covar=1e-3, random_state=0).fit(X)
                               .covariances_, atol=1e-12)
    for bad in (np.ones(d + 1), [[1e-3] * d], [-1.0] + [0.0] * (d - 1), ["a"] * d):
        with pytest.raises(ValidationError, match="reg_covar") as err:
            GaussianMixture(2, reg_covar=bad).fit(X)
        assert "one per feature" in str(err.value)
