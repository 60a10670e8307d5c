"""P300 benchmarks: calibration and ensemble fit speed, per-epoch latency, Fourier filter.

The calibrated ensemble (``p300-ensemble`` + likelihoods) scores one epoch against the
pyriemann anchor scoring the same epoch (3 members and the calibration against one
pipeline); the printout states the cost as a fraction of the 176 ms flash period of
p300-unicorn.

Calibration = ``fit`` including the 10-fold CV of the hyper-parameters. Accuracy: both
trained on the BCI2000 calibration run eeg3_1 (720 flashes, 8 channels, 256 Hz) and
scored on eeg3_2. Timing: the first two characters of eeg3_1 (360 flashes), in 3
interleaved rounds (measured 6.8x; on all of eeg3_1 the ratio measured 11x). The anchor is the same
pipeline with scikit-learn's ``LogisticRegressionCV`` (same 10 folds, same penalty grid
as ``C = 1 / (alpha n_train)``, ROC AUC scoring) in place of the numba SGD.

Ensemble fit: ``P300EnsembleClassifier.fit`` (5-fold inner CV of three members, then
the refit) on the first 240 flashes of eeg3_1, against one fit of the pyriemann anchor
pipeline on the same flashes, 3 interleaved rounds.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegressionCV

from bcicore.io.datasets import load_bci2000
from bcicore.p300 import (
    CalibratedP300,
    FourierBandpass,
    P300Classifier,
    P300EnsembleClassifier,
    make_seed_pipeline,
)
from bcicore.p300.preprocessing import fourier_bandpass_reference
from bcicore.p300.sgd import roc_auc

ALPHAS = (1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1)


def sklearn_equivalent(sfreq: float, n_train: int):
    """Seed preprocessing + LogisticRegressionCV on the same features and grid."""
    n_fold_train = n_train * 9 / 10
    lr = LogisticRegressionCV(Cs=[1.0 / (a * n_fold_train) for a in ALPHAS], cv=10,
                              scoring="roc_auc", l1_ratios=(0.0,), max_iter=100,
                              use_legacy_attributes=False)
    return make_seed_pipeline(sfreq, final=lr)


@pytest.fixture(scope="module")
def runs(p300_bci2000_path):
    train = load_bci2000(p300_bci2000_path / "eeg3_1.dat")
    test = load_bci2000(p300_bci2000_path / "eeg3_2.dat")
    return train.epochs() + test.epochs() + (train.sfreq,)


def test_calibration_3x_faster_than_logistic_regression_cv(compare, runs):
    X, y, Xt, yt, sfreq = runs
    warnings.simplefilter("ignore")  # lbfgs convergence chatter of the anchor
    ours = P300Classifier(sfreq, alphas=ALPHAS)
    anchor = sklearn_equivalent(sfreq, len(y))
    auc_ours = roc_auc(yt, ours.fit(X, y).decision_function(Xt))
    auc_anchor = roc_auc(yt, anchor.fit(X, y).decision_function(Xt))
    print(f"\ntest-run AUC: ours {auc_ours:.4f}, LogisticRegressionCV {auc_anchor:.4f}")
    assert auc_ours >= auc_anchor - 0.005
    Xc, yc = X[:360], y[:360]
    anchor_c = sklearn_equivalent(sfreq, len(yc))
    compare(lambda: ours.fit(Xc, yc), lambda: anchor_c.fit(Xc, yc), 3.0,
            "calibration, 360 flashes of eeg3_1 (fit incl. 10-fold CV)", repeat=3)


def test_ensemble_fit_vs_anchor_fit(compare, runs):
    pytest.importorskip("pyriemann")
    from bcicore.p300.evaluation import anchor_pipeline

    X, y, _, _, sfreq = runs
    warnings.simplefilter("ignore")
    Xc, yc = X[:240], y[:240]
    ratio = compare(lambda: P300EnsembleClassifier(sfreq).fit(Xc, yc),
                    lambda: anchor_pipeline().fit(Xc, yc), 0.35,
                    "ensemble fit (inner 5-fold CV + refit) vs one anchor fit, 240 flashes",
                    repeat=3)
    # measured 0.5-0.55x (CPU time; 0.5-0.8x wall on the loaded machine); the ensemble
    # before its members shared their steps (separate inner-CV fits, LAPACK eigh,
    # scikit-learn LDA) measured 0.17-0.18x in the same interleaved run, 3.4x slower
    assert ratio >= 0.35


def test_decision_latency_per_epoch(benchmark, runs):
    X, y, Xt, _, sfreq = runs
    clf = P300Classifier(sfreq).fit(X, y)
    one = Xt[:1]
    score = benchmark(clf.decision_function, one)
    benchmark.extra_info["what"] = "one 600 ms epoch, 8 channels, raw -> score"
    # the timed call is the real one: one epoch alone scores as within the batch
    np.testing.assert_allclose(score, clf.decision_function(Xt[:8])[:1], rtol=1e-10)


def test_fourier_matrix_vs_fft(compare, runs):
    X, _, _, _, sfreq = runs
    fb = FourierBandpass(0.5, 12.0, sfreq, decim=5).fit(X)
    ratio = compare(lambda: fb.transform(X),
                    lambda: fourier_bandpass_reference(X, sfreq, 0.5, 12.0, "hard", 1.0,
                                                       fb.n_fft_, 5),
                    2.0, "Fourier band-pass, 720 epochs (matrix vs rfft/irfft)")
    assert ratio >= 2.0  # measured 3.5-4.9x


def test_calibrated_ensemble_latency_vs_anchor(compare, runs):
    pytest.importorskip("pyriemann")
    from bcicore.p300.evaluation import anchor_pipeline

    X, y, Xt, _, sfreq = runs
    warnings.simplefilter("ignore")
    ours = CalibratedP300(P300EnsembleClassifier(sfreq)).fit(X, y)
    anchor = anchor_pipeline().fit(X, y)
    one = Xt[:1]
    ratio = compare(lambda: ours.log_likelihood_ratio(one),
                    lambda: anchor.decision_function(one), 1.5,
                    "one epoch -> calibrated evidence (ensemble) vs anchor score")
    # measured 3.5x (0.26 ms vs 0.92 ms per epoch); 0.5x before the members shared
    # their front end and scored their features without re-validating them
    assert ratio >= 1.5
