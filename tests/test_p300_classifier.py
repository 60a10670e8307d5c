"""P300 classifiers: scikit-learn contract, plugins, synthetic separability, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.model_selection import cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.utils.estimator_checks import parametrize_with_checks

from bcicore import plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.p300 import (
    ArtifactEditor,
    CalibratedP300,
    ChannelMeanRemoval,
    EpochsFromFlat,
    FourierBandpass,
    P300Classifier,
    P300EnsembleClassifier,
    RobustClip,
    SGDLogisticRegression,
    SGDLogisticRegressionCV,
    SpatialWhitening,
    SpatioTemporalLDAClassifier,
    TangentSpace,
    ToeplitzLDAClassifier,
    Vectorizer,
    WindowMeans,
    Xdawn,
    XdawnCovariances,
    XdawnLDAClassifier,
    XdawnTangentSpaceClassifier,
    make_seed_pipeline,
)
from bcicore.p300.lda import BlockToeplitzLDA
from bcicore.p300.sgd import roc_auc
from bcicore.p300.xdawn import oas_covariances, riemann_mean
from bcicore.simulate.p300 import p300_session

# The epoch estimators take 3-D epochs and reject 2-D input, so scikit-learn's generic
# checks (which feed 2-D arrays of arbitrary width) run on EpochsFromFlat(estimator,
# n_channels=1): the documented adapter that reads each row as one single-channel epoch.
# At 250 Hz a 0.5-12 Hz band holds no frequency bin of such 3-10-sample epochs, so the
# band-pass estimators are checked with a sampling rate and band (10 Hz, 0-4.9 Hz) under
# which the generic data keeps content. Multi-channel behaviour is covered by the
# contract tests below.
_SMALL = dict(sfreq=10.0, l_freq=0.0, h_freq=4.9)
_SMALL_MEMBERS = [
    ("st", SpatioTemporalLDAClassifier(decim=1, **_SMALL)),
    ("ts", XdawnTangentSpaceClassifier(n_filters=2, clip=2.0, **_SMALL)),
]
EPOCH_ESTIMATORS = [
    ChannelMeanRemoval(), ArtifactEditor(), SpatialWhitening(), FourierBandpass(**_SMALL),
    Vectorizer(), Xdawn(2), XdawnCovariances(2), RobustClip(), WindowMeans(0.1, 10.0),
    P300Classifier(cv=3, decim=1, **_SMALL), XdawnLDAClassifier(decim=1, **_SMALL),
    XdawnTangentSpaceClassifier(**_SMALL), SpatioTemporalLDAClassifier(decim=1, **_SMALL),
    P300EnsembleClassifier(10.0, estimators=_SMALL_MEMBERS, cv=2),
    ToeplitzLDAClassifier(decim=1, **_SMALL), BlockToeplitzLDA(),
    CalibratedP300(SpatioTemporalLDAClassifier(decim=1, **_SMALL), cv=3),
]
ESTIMATORS = [SGDLogisticRegression(), SGDLogisticRegressionCV(cv=3)] + [
    EpochsFromFlat(est, n_channels=1) for est in EPOCH_ESTIMATORS]
# TangentSpace is left out of the generic checks: its input is SPD matrices (n, p, p),
# which no generic 2-D check produces; it is tested below on real covariance matrices.


@parametrize_with_checks(ESTIMATORS)
def test_sklearn_contract(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check(estimator)


@pytest.mark.parametrize("est", EPOCH_ESTIMATORS + [TangentSpace()],
                         ids=lambda e: type(e).__name__)
def test_epoch_estimators_reject_2d_input(est):
    X2 = np.random.default_rng(0).standard_normal((40, 30))
    y = np.tile([0, 1], 20)
    with pytest.raises(ValidationError, match="3-D .* got .*2-D array of shape"):
        est.fit(X2, y)
    assert est.__sklearn_tags__().input_tags.three_d_array


def test_adapter_reshapes_rows_channel_after_channel():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((30, 3, 7))
    y = np.tile([0, 1, 1], 10)
    direct = SpatioTemporalLDAClassifier(**_SMALL, decim=1).fit(X, y)
    flat = EpochsFromFlat(SpatioTemporalLDAClassifier(**_SMALL, decim=1), 3)
    flat.fit(X.reshape(30, -1), y)
    np.testing.assert_allclose(flat.decision_function(X.reshape(30, -1)),
                               direct.decision_function(X))
    assert flat.n_features_in_ == 21 and flat.estimator_.n_channels_ == 3
    with pytest.raises(ValidationError, match="multiple of n_channels=4"):
        EpochsFromFlat(SpatioTemporalLDAClassifier(), 4).fit(X.reshape(30, -1), y)
    with pytest.raises(ValidationError, match="X has 20 features"):
        flat.predict(X.reshape(30, -1)[:, :20])


def test_shape_mismatch_message_names_the_axis_that_differs():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((40, 8, 30))
    y = np.tile([0, 1], 20)
    clf = SpatioTemporalLDAClassifier(**_SMALL, decim=1).fit(X, y)
    with pytest.raises(ValidationError) as info:
        clf.decision_function(X[:, :, :25])  # same channels, fewer samples
    msg = str(info.value)
    assert "25 samples per epoch instead of 30" in msg and "channels instead" not in msg
    with pytest.raises(ValidationError, match="4 channels instead of 8"):
        clf.decision_function(X[:, :4])


@pytest.fixture(scope="module")
def synthetic():
    train = p300_session(n_characters=6, n_repetitions=5, amplitude=0.6, random_state=0)
    test = p300_session(n_characters=4, n_repetitions=5, amplitude=0.6, random_state=1)
    return train.epochs() + test.epochs()


ALL_PLUGINS = ["p300-seed", "xdawn-ts", "xdawn-lda", "st-lda", "p300-ensemble"]


@pytest.fixture(scope="module")
def fitted(synthetic):
    """Each plugin fitted once on the synthetic training session (fits are reused)."""
    X, y, _, _ = synthetic
    cache: dict = {}

    def get(name):
        if name not in cache:
            cache[name] = plugins.create("classifier", name, sfreq=250.0).fit(X, y)
        return cache[name]
    return get


@pytest.mark.parametrize("name", ALL_PLUGINS)
def test_plugins_separate_synthetic_p300(name, synthetic, fitted):
    X, y, Xt, yt = synthetic
    clf = fitted(name)
    assert roc_auc(yt, clf.decision_function(Xt)) > 0.8
    p = clf.predict_proba(Xt)
    assert p.shape == (len(yt), 2) and np.allclose(p.sum(axis=1), 1)
    assert set(np.unique(clf.predict(Xt))) <= {0, 1}


def test_plugins_registered():
    assert set(ALL_PLUGINS) <= set(plugins.available("classifier"))
    assert plugins.get_factory("classifier", "p300-seed") is P300Classifier
    assert plugins.get_factory("classifier", "p300-ensemble") is P300EnsembleClassifier


def test_seed_pipeline_in_sklearn_tools(synthetic):
    X, y, _, _ = synthetic
    pipe = make_seed_pipeline(250.0)
    scores = cross_val_score(pipe, X, y, cv=3, scoring="roc_auc")
    assert scores.mean() > 0.8
    # also composable by hand
    pipe2 = make_pipeline(ChannelMeanRemoval(), FourierBandpass(sfreq=250.0, decim=5),
                          Vectorizer(), SGDLogisticRegression())
    assert pipe2.fit(X, y).decision_function(X).shape == (len(y),)


def test_artifact_trials_excluded_from_fit(synthetic):
    X, y, _, _ = synthetic
    X = X.copy()
    X[[3, 10]] *= 100.0
    clf = P300Classifier(250.0, cv=3).fit(X, y)
    ed = clf.named_steps["artifacts"]
    assert not ed.trial_mask_[3] and not ed.trial_mask_[10]
    assert ed.n_rejected_trials_ >= 2
    assert clf.n_rejected_trials_ == ed.n_rejected_trials_
    assert clf.n_rejected_channels_ == ed.n_rejected_channels_


def test_bad_input(synthetic):
    X, y, _, _ = synthetic
    clf = P300Classifier(250.0, cv=3)
    with pytest.raises(ValidationError, match="one per epoch"):
        clf.fit(X, y[:-1])
    with pytest.raises(ValidationError, match="one class"):
        clf.fit(X, np.ones_like(y))
    Xn = X.copy()
    Xn[5, 0, 0] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        clf.fit(Xn, y)
    with pytest.raises(ValidationError, match="h_freq.*Nyquist"):
        P300Classifier(sfreq=20.0, decim=1).fit(X, y)
    with pytest.raises(NotFittedError):
        P300Classifier().decision_function(X)
    fitted = XdawnLDAClassifier(250.0).fit(X, y)
    with pytest.raises(ValidationError, match="channels"):
        fitted.decision_function(X[:, :4])
    with pytest.raises(ValidationError, match="3-D"):
        fitted.decision_function(X[0, 0])
    with pytest.raises(ValidationError, match="2-D array of shape"):
        fitted.decision_function(X[:, 0])  # one channel, but not said so


def test_oas_matches_sklearn():
    from sklearn.covariance import oas

    Z = np.random.default_rng(0).standard_normal((3, 5, 40))
    ours = oas_covariances(Z)
    for i in range(3):
        ref, _ = oas(Z[i].T)
        np.testing.assert_allclose(ours[i], ref, rtol=1e-9, atol=1e-12)


def test_tangent_space_at_mean_is_zero_and_mean_is_fixed_point():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((30, 4, 50))
    C = np.einsum("nct,ndt->ncd", A, A) / 50
    ts = TangentSpace().fit(C)
    M = riemann_mean(C)
    np.testing.assert_allclose(ts.reference_, M)
    # at the Karcher mean the tangent vectors average to zero
    np.testing.assert_allclose(ts.transform(C).mean(axis=0), 0, atol=1e-7)
    np.testing.assert_allclose(ts.transform(M[None]), 0, atol=1e-10)
    with pytest.raises(ValidationError, match="positive definite"):
        ts.transform(-C[:2])


@pytest.mark.parametrize("name", ALL_PLUGINS)
def test_save_load_roundtrip_without_pickle(name, synthetic, fitted, tmp_path):
    X, y, Xt, _ = synthetic
    clf = fitted(name)
    json_path, npz_path = clf.save(tmp_path / "model")
    assert json_path.suffix == ".json" and npz_path.suffix == ".npz"
    np.load(npz_path, allow_pickle=False)  # plain arrays only
    back = type(clf).load(tmp_path / "model")
    np.testing.assert_array_equal(back.decision_function(Xt), clf.decision_function(Xt))
    np.testing.assert_array_equal(back.predict_proba(Xt), clf.predict_proba(Xt))
    assert back.get_params() == clf.get_params()


def test_load_rejects_foreign_files(synthetic, tmp_path):
    from bcicore.errors import DataFormatError, DataNotFoundError

    X, y, _, _ = synthetic
    P300Classifier(250.0, cv=3).fit(X, y).save(tmp_path / "m")
    with pytest.raises(DataFormatError, match="class"):
        XdawnLDAClassifier.load(tmp_path / "m")
    (tmp_path / "m.json").write_text('{"format": "other"}')
    with pytest.raises(DataFormatError, match="format"):
        P300Classifier.load(tmp_path / "m")
    with pytest.raises(DataNotFoundError):
        P300Classifier.load(tmp_path / "absent")


def test_ensemble_weights_from_inner_cv(synthetic, fitted):
    X, y, Xt, yt = synthetic
    ens = fitted("p300-ensemble")
    assert ens.member_names_ == ["st-lda", "win-lda", "xdawn-ts"]
    w = ens.weights_
    assert np.all(w >= 0) and np.isclose(w.sum(), 1.0)
    np.testing.assert_allclose(w * 6, np.round(w * 6), atol=1e-9)  # on the 1/6 grid
    # the grid holds every member alone, so its best point is at least as good as each
    best = ens.inner_auc_["best_on_grid"]
    assert best >= max(ens.inner_auc_[n] for n in ens.member_names_)
    assert ens.inner_auc_["ensemble"] <= best
    assert ens.oof_decision_.shape == (len(y),)
    assert roc_auc(y, ens.oof_decision_) > 0.8  # out-of-fold, not training, scores
    # the score is the weighted sum of the standardised member scores
    z = sum(wm * (m.decision_function(Xt) - mu) / sd for wm, m, mu, sd in
            zip(w, ens.members_, ens.offsets_, ens.scales_, strict=True) if wm > 0)
    np.testing.assert_allclose(ens.decision_function(Xt), z)
    assert all((m is None) == (wm == 0) for m, wm in zip(ens.members_, w, strict=True))


def test_one_se_rule_prefers_uniform_but_drops_a_useless_member():
    from bcicore.p300.ensemble import one_se_choice, simplex_grid

    rng = np.random.default_rng(3)
    y = np.tile(np.r_[np.ones(20), np.zeros(140)], 5)
    folds = np.repeat(np.arange(5), 160)
    good = [2.0 * y + rng.standard_normal(y.size) for _ in range(2)]
    noise = rng.standard_normal(y.size)
    grid = simplex_grid(3, 1 / 6)

    def choose(*members):
        S = np.column_stack(members)
        A = np.array([[roc_auc(y[folds == k], S[folds == k] @ w) for k in range(5)]
                      for w in grid])
        return grid[one_se_choice(A, grid)]

    np.testing.assert_allclose(choose(good[0], good[1], good[0] + good[1]), 1 / 3)
    w = choose(good[0], good[1], noise)
    assert w[2] == 0.0 and np.isclose(w.sum(), 1.0)


def test_ensemble_bad_input_and_foreign_member(synthetic, tmp_path):
    from bcicore.errors import DataFormatError

    X, y, _, _ = synthetic
    with pytest.raises(ValidationError, match="estimators"):
        P300EnsembleClassifier(estimators=[]).fit(X, y)
    for step in (0.3, 0.0, "a"):
        with pytest.raises(ValidationError, match="weight_step"):
            P300EnsembleClassifier(weight_step=step).fit(X, y)
    with pytest.raises(ValidationError, match="at least cv=5 epochs of each class"):
        P300EnsembleClassifier().fit(X[:40], np.r_[np.zeros(37), np.ones(3)])
    small = [("a", SpatioTemporalLDAClassifier(250.0)), ("b", XdawnLDAClassifier(250.0))]
    ens = P300EnsembleClassifier(estimators=small, cv=3).fit(X, y)
    ens.save(tmp_path / "e")
    back = P300EnsembleClassifier.load(tmp_path / "e")
    assert [n for n, _ in back.estimators] == ["a", "b"]
    text = (tmp_path / "e.json").read_text().replace('"XdawnLDAClassifier"', '"os.system"')
    (tmp_path / "e.json").write_text(text)
    with pytest.raises(DataFormatError, match="os.system"):
        P300EnsembleClassifier.load(tmp_path / "e")
