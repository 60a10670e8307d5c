"""The P300 fast paths against their plain references (kernels, shared fits, LDA)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.base import clone
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from bcicore.p300 import (
    P300Classifier,
    P300EnsembleClassifier,
    RobustClip,
    SpatioTemporalLDAClassifier,
    TangentSpace,
    XdawnCovariances,
    XdawnTangentSpaceClassifier,
)
from bcicore.p300.ensemble import default_members
from bcicore.p300.lda import ShrinkageLDA
from bcicore.p300.preprocessing import median_rows
from bcicore.p300.symeig import MAX_SIZE, eigh_kernel, eigh_small
from bcicore.p300.xdawn import (
    _karcher,
    _mean_logs,
    _sqrt_isqrt,
    oas_covariances,
    riemann_mean,
    riemann_mean_reference,
)
from bcicore.simulate.p300 import p300_session


def _spd(rng, n, p, spread=1.0):
    A = rng.standard_normal((n, p, 3 * p)) * np.exp(spread * rng.standard_normal((n, p, 1)))
    return A @ np.swapaxes(A, 1, 2) / (3 * p)


def _log_map(W, V):
    return (V * np.log(W)[..., None, :]) @ np.swapaxes(V, -1, -2)


# -- eigendecomposition kernel ----------------------------------------------------------

@pytest.mark.parametrize("p", [2, 3, 7, 16, MAX_SIZE])
def test_eigh_kernel_matches_lapack(p):
    rng = np.random.default_rng(p)
    C = _spd(rng, 40, p)
    W, V = eigh_small(C)
    W_ref, V_ref = np.linalg.eigh(C)
    np.testing.assert_allclose(W, W_ref, rtol=1e-10, atol=1e-12 * np.abs(W_ref).max())
    # eigenvectors are unique up to sign: compare what is unique, U f(L) U^T
    np.testing.assert_allclose(_log_map(W, V), _log_map(W_ref, V_ref), rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.swapaxes(V, 1, 2) @ V, np.broadcast_to(np.eye(p), C.shape),
                               atol=1e-12)
    assert np.all(np.diff(W, axis=1) >= 0)  # ascending, as numpy


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.integers(0, 2**31 - 1), st.sampled_from([1e-9, 1.0, 1e9]))
def test_eigh_kernel_reconstructs_any_symmetric_matrix(p, seed, scale):
    rng = np.random.default_rng(seed)
    S = rng.standard_normal((3, p, p))
    S = scale * (S + np.swapaxes(S, 1, 2))
    S[1] = scale * np.diag(rng.integers(0, 3, p).astype(float))  # repeated eigenvalues
    W, V = eigh_small(S)
    W_ref, _ = np.linalg.eigh(S)
    np.testing.assert_allclose(W, W_ref, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(V @ (W[..., None] * np.swapaxes(V, 1, 2)), S, rtol=0,
                               atol=1e-10 * scale)


def test_eigh_kernel_edge_cases():
    zeros = np.zeros((2, 4, 4))
    W, V = eigh_small(zeros)
    np.testing.assert_array_equal(W, 0.0)
    np.testing.assert_allclose(V @ np.swapaxes(V, 1, 2), np.broadcast_to(np.eye(4), (2, 4, 4)))
    bad = np.broadcast_to(np.eye(3), (2, 3, 3)).copy()
    bad[1, 0, 0] = np.nan
    assert eigh_kernel(bad)[2].tolist() == [True, False]  # left for LAPACK
    W, _ = eigh_small(bad)
    np.testing.assert_array_equal(np.isnan(W), np.isnan(np.linalg.eigh(bad)[0]))
    big = _spd(np.random.default_rng(0), 2, MAX_SIZE + 1)  # LAPACK above MAX_SIZE
    np.testing.assert_array_equal(eigh_small(big)[0], np.linalg.eigh(big)[0])
    W, V = eigh_small(np.array([[2.0, 1.0], [1.0, 2.0]]))  # a single matrix
    np.testing.assert_allclose(W, [1.0, 3.0])


# -- Riemannian mean and tangent space --------------------------------------------------

@pytest.mark.parametrize("spread", [0.2, 0.6, 1.0])
def test_accelerated_karcher_mean_meets_the_reference(spread):
    rng = np.random.default_rng(1)
    C = _spd(rng, 200, 6, spread)
    M = riemann_mean(C)
    M_ref = riemann_mean_reference(C)
    # both stop at ||T|| < 1e-8, so they agree to that order
    np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-8 * np.abs(M_ref).max())
    T = _mean_logs(C, _sqrt_isqrt(M)[1]).mean(axis=0)
    assert np.linalg.norm(T) < 1e-8
    M2, M_isqrt, logs = _karcher(C)
    np.testing.assert_array_equal(M2, M)
    np.testing.assert_allclose(M_isqrt @ M @ M_isqrt, np.eye(6), atol=1e-10)
    np.testing.assert_allclose(logs, _mean_logs(C, M_isqrt), rtol=0, atol=1e-12)


def test_karcher_mean_of_one_matrix_and_of_commuting_matrices():
    rng = np.random.default_rng(2)
    one = _spd(rng, 1, 5)
    np.testing.assert_allclose(riemann_mean(one), one[0], rtol=1e-10)
    Q = np.linalg.qr(rng.standard_normal((4, 4)))[0]
    lam = np.exp(rng.standard_normal((30, 4)))
    C = np.einsum("ij,nj,kj->nik", Q, lam, Q)
    expected = Q @ np.diag(np.exp(np.log(lam).mean(axis=0))) @ Q.T  # exp of mean log
    np.testing.assert_allclose(riemann_mean(C), expected, rtol=1e-8)


def test_tangent_space_fit_transform_equals_fit_then_transform():
    C = _spd(np.random.default_rng(3), 120, 8, 0.8)
    ts = TangentSpace()
    fitted_vectors = ts.fit_apply(C)
    np.testing.assert_allclose(fitted_vectors, TangentSpace().fit(C).transform(C),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fitted_vectors, ts.transform(C))


def test_xdawn_covariances_by_blocks_equal_oas_of_the_super_trial():
    rng = np.random.default_rng(4)
    X = rng.standard_normal((60, 6, 40))
    y = np.tile([0, 0, 1], 20)
    xc = XdawnCovariances(2).fit(X, y)
    F = np.einsum("cf,nct->nft", xc.filters_, X)
    protos = np.broadcast_to(xc.prototypes_, (60,) + xc.prototypes_.shape)
    expected = oas_covariances(np.concatenate([protos, F], axis=1))
    np.testing.assert_allclose(xc.transform(X), expected, rtol=1e-12, atol=1e-14)


# -- shrinkage LDA ----------------------------------------------------------------------

@pytest.mark.parametrize("n, d", [(600, 120), (40, 25), (30, 80)])
def test_shrinkage_lda_matches_scikit_learn(n, d):
    rng = np.random.default_rng(n + d)
    X = rng.standard_normal((n, d)) * rng.uniform(0.1, 10.0, d) + rng.standard_normal(d)
    y = (rng.random(n) < 0.2).astype(int)
    y[:2] = [0, 1]
    X[y == 1, : d // 3] += 0.5
    X[:, -1] = 3.0  # a constant feature
    ref = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto").fit(X, y)
    ours = ShrinkageLDA().fit(X, y)
    s_ref = ref.decision_function(X)
    np.testing.assert_allclose(ours.decision_function(X), s_ref, rtol=1e-10,
                               atol=1e-10 * np.abs(s_ref).max())
    np.testing.assert_allclose(ours.coef_, ref.coef_, rtol=1e-9,
                               atol=1e-10 * np.abs(ref.coef_).max())
    np.testing.assert_allclose(ours.predict_proba(X), ref.predict_proba(X), atol=1e-10)
    assert ours.coef_.shape == (1, d) and ours.intercept_.shape == (1,)


# -- median and clipping ----------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 1000, 1001])
def test_median_rows_equals_numpy(n):
    a = np.random.default_rng(n).standard_normal((4, n))
    a[:, ::3] = 0.25  # ties
    np.testing.assert_array_equal(median_rows(a.copy()), np.median(a, axis=1))


@pytest.mark.parametrize("shape", [(1, 5, 30), (20, 1, 30), (20, 5, 30)])
def test_robust_clip_leaves_its_training_data_alone(shape):
    X = np.random.default_rng(5).standard_normal(shape)
    before = X.copy()
    clip = RobustClip(1.0).fit(X)
    np.testing.assert_array_equal(X, before)
    flat = np.moveaxis(X, 1, 0).reshape(shape[1], -1)
    np.testing.assert_array_equal(clip.center_, np.median(flat, axis=1))


# -- members sharing their common steps -------------------------------------------------

@pytest.fixture(scope="module")
def session():
    s = p300_session(n_characters=5, n_repetitions=4, amplitude=0.6, random_state=7)
    return s.epochs()


def test_shared_fit_equals_separate_fits(session):
    X, y = session
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ens = P300EnsembleClassifier(250.0).fit(X, y)
        for name, proto in default_members(250.0):
            alone = clone(proto).fit(X, y)
            member = ens.members_[ens.member_names_.index(name)]
            np.testing.assert_allclose(member.decision_function(X), alone.decision_function(X),
                                       rtol=1e-9, atol=1e-9)
    st_lda, win_lda, xdawn_ts = ens.members_
    # one fitted front end for all three members, one 0.5-20 Hz band-pass for two
    for k in range(3):
        assert st_lda.steps_[k][1] is win_lda.steps_[k][1] is xdawn_ts.steps_[k][1]
    assert st_lda.steps_[3][1] is not win_lda.steps_[3][1]
    assert win_lda.steps_[3][1] is xdawn_ts.steps_[3][1]


def test_out_of_fold_scores_equal_separate_inner_fits(session):
    from sklearn.model_selection import StratifiedKFold

    X, y = session
    members = [("st", SpatioTemporalLDAClassifier(250.0)),
               ("ts", XdawnTangentSpaceClassifier(250.0, clip=2.0)),
               ("seed", P300Classifier(250.0, cv=3))]  # has an artifact editor
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ens = P300EnsembleClassifier(250.0, estimators=members, cv=3, weight_step=1.0).fit(X, y)
        oof = np.zeros((len(y), 3))
        for train, val in StratifiedKFold(3).split(X, y):
            for m, (_, proto) in enumerate(members):
                est = clone(proto).fit(X[train], y[train])
                s = est.decision_function(X[train])
                oof[val, m] = (est.decision_function(X[val]) - s.mean()) / s.std()
    np.testing.assert_allclose(ens.oof_decision_, oof @ ens.weights_, rtol=1e-9, atol=1e-9)


def test_loaded_ensemble_shares_its_front_end_again(session, tmp_path):
    X, y = session
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ens = P300EnsembleClassifier(250.0).fit(X, y)
    ens.save(tmp_path / "e")
    back = P300EnsembleClassifier.load(tmp_path / "e")
    a, b, c = back.members_
    assert a.steps_[0][1] is b.steps_[0][1] is c.steps_[0][1]
    assert b.steps_[3][1] is c.steps_[3][1] and a.steps_[3][1] is not b.steps_[3][1]
    np.testing.assert_array_equal(back.decision_function(X), ens.decision_function(X))
