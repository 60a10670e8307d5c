"""P300 classifiers on raw epochs: the seed's pipeline and stronger plugins.

All take raw epochs ``(n_epochs, n_channels, n_times)`` (0-600 ms after each flash) and
labels ``y`` (1 = target flash), and expose ``decision_function`` (larger = more
target-like), ``predict_proba`` and ``predict``.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from ..errors import ValidationError
from ._validation import check_channels, check_epochs, check_fitted, check_labels, n_features_in
from .preprocessing import (
    ArtifactEditor,
    ChannelMeanRemoval,
    FourierBandpass,
    SpatialWhitening,
    Vectorizer,
)
from .sgd import SGDLogisticRegressionCV
from .xdawn import TangentSpace, Xdawn, XdawnCovariances

__all__ = [
    "P300Classifier",
    "XdawnLDAClassifier",
    "XdawnTangentSpaceClassifier",
    "make_seed_pipeline",
]


def make_seed_pipeline(sfreq: float = 250.0, l_freq: float = 0.5, h_freq: float = 12.0,
                       weight: str = "hard", decim: int = 5, n_sd: float = 3.0,
                       final=None) -> Pipeline:
    """The seed's pipeline as a plain scikit-learn ``Pipeline``.

    Mean removal -> artifact channel editing -> whitening -> Fourier band-pass (and
    decimation) -> flatten -> standardise -> ``final`` (default
    :class:`SGDLogisticRegressionCV`). Inside a ``Pipeline`` trials cannot be dropped, so
    the artifact *trials* are only flagged (``ArtifactEditor.trial_mask_``);
    :class:`P300Classifier` also excludes them.
    """
    return Pipeline([
        ("mean", ChannelMeanRemoval()),
        ("artifacts", ArtifactEditor(n_sd=n_sd)),
        ("whiten", SpatialWhitening()),
        ("bandpass", FourierBandpass(l_freq, h_freq, sfreq, weight=weight, decim=decim)),
        ("vector", Vectorizer()),
        ("scale", StandardScaler()),
        ("clf", SGDLogisticRegressionCV() if final is None else final),
    ])


class _EpochClassifier(ClassifierMixin, BaseEstimator):
    """Runs a list of steps; steps after the artifact editor see only the kept trials."""

    def _steps(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def fit(self, X, y):
        """Fit every step in order on raw epochs ``X`` and labels ``y``; returns self."""
        Xc = check_epochs(X)
        self.classes_, y01 = check_labels(y, Xc.shape[0])
        steps = [(name, clone(step)) for name, step in self._steps()]
        Z, yy = Xc, y01
        for _name, step in steps[:-1]:
            Z = step.fit(Z, yy).transform(Z)
            if isinstance(step, ArtifactEditor) and not step.trial_mask_.all():
                Z, yy = Z[step.trial_mask_], yy[step.trial_mask_]
                if np.unique(yy).size < 2:
                    raise ValidationError("X", "artifact-free trials of both classes",
                                          "all trials of one class rejected")
        steps[-1][1].fit(Z, yy.astype(int))
        self.steps_ = steps
        for _, step in steps:
            if isinstance(step, ArtifactEditor):  # the seed's rejection counts, at hand
                self.n_rejected_trials_ = step.n_rejected_trials_
                self.n_rejected_channels_ = step.n_rejected_channels_
        self.n_features_in_ = n_features_in(X)
        self.n_channels_, self.n_times_ = Xc.shape[1], Xc.shape[2]
        return self

    def _features(self, X):
        check_fitted(self, "steps_")
        Z = check_epochs(X)
        check_channels(self, Z, X)
        for _, step in self.steps_[:-1]:
            Z = step.transform(Z)
        return Z

    def decision_function(self, X):
        """Target score per epoch (larger = more likely the attended row/column)."""
        Z = self._features(X)
        return self.steps_[-1][1].decision_function(Z)

    def predict_proba(self, X):
        """Probabilities ``(n_epochs, 2)``, columns ordered as ``classes_``."""
        Z = self._features(X)
        return self.steps_[-1][1].predict_proba(Z)

    def predict(self, X):
        """Predicted label per epoch (in the label values given to ``fit``)."""
        z = self.decision_function(X)
        return self.classes_[(z > 0).astype(int)]

    @property
    def named_steps(self):
        check_fitted(self, "steps_")
        return dict(self.steps_)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.classifier_tags.multi_class = False  # target vs non-target
        return tags


class P300Classifier(_EpochClassifier):
    """The seed's P300 pipeline in one estimator (plugin ``classifier:p300-seed``).

    Per epoch: subtract each channel's mean; at fit, drop trials and channels more than
    ``n_sd`` SD above the median amplitude; spatial whitening; Fourier band-pass
    ``l_freq``-``h_freq`` (then keep every ``decim``-th sample); standardise; L2 logistic
    regression by averaged SGD with penalty and step size chosen by ``cv``-fold CV AUC.

    Parameters
    ----------
    sfreq : float
        Sampling rate of the epochs in Hz.
    l_freq, h_freq, weight, decim
        See :class:`~bcicore.p300.preprocessing.FourierBandpass`.
    n_sd : float
        Artifact threshold (seed: 3 SD).
    alphas, eta0_factors, cv, n_epochs, random_state
        See :class:`~bcicore.p300.sgd.SGDLogisticRegressionCV`.

    Attributes
    ----------
    steps_ : list of (name, estimator)
        The fitted steps (also as ``named_steps``).
    n_rejected_trials_, n_rejected_channels_ : int
        Artifact trials left out of the fit, channels dropped (also at predict time).
    """

    def __init__(self, sfreq: float = 250.0, l_freq: float = 0.5, h_freq: float = 12.0,
                 weight: str = "hard", decim: int = 5, n_sd: float = 3.0,
                 alphas=(1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1), eta0_factors=(1.0, 0.25),
                 cv: int = 10, n_epochs: int = 5, random_state=0):
        self.sfreq = sfreq
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.weight = weight
        self.decim = decim
        self.n_sd = n_sd
        self.alphas = alphas
        self.eta0_factors = eta0_factors
        self.cv = cv
        self.n_epochs = n_epochs
        self.random_state = random_state

    def _steps(self):
        final = SGDLogisticRegressionCV(self.alphas, self.eta0_factors, self.cv,
                                        self.n_epochs, random_state=self.random_state)
        return make_seed_pipeline(self.sfreq, self.l_freq, self.h_freq, self.weight,
                                  self.decim, self.n_sd, final).steps


class XdawnTangentSpaceClassifier(_EpochClassifier):
    """xDAWN covariances + tangent space + logistic regression (``classifier:xdawn-ts``).

    Mean removal -> Fourier band-pass (within the epoch, so it needs no future samples
    beyond the epoch) -> :class:`XdawnCovariances` (OAS) -> :class:`TangentSpace` ->
    ``LogisticRegression(C)``. Barachant & Congedo 2014.
    """

    def __init__(self, sfreq: float = 250.0, n_filters: int = 4, l_freq: float = 0.5,
                 h_freq: float = 12.0, weight: str = "hard", C: float = 1.0):
        self.sfreq = sfreq
        self.n_filters = n_filters
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.weight = weight
        self.C = C

    def _steps(self):
        return [
            ("mean", ChannelMeanRemoval()),
            ("bandpass", FourierBandpass(self.l_freq, self.h_freq, self.sfreq, self.weight)),
            ("xdawncov", XdawnCovariances(self.n_filters)),
            ("tangent", TangentSpace()),
            ("clf", LogisticRegression(C=self.C, max_iter=1000)),
        ]


class XdawnLDAClassifier(_EpochClassifier):
    """xDAWN spatial filters + shrinkage LDA on decimated epochs (``classifier:xdawn-lda``).

    Mean removal -> Fourier band-pass and decimation -> :class:`Xdawn` -> flatten ->
    LDA with Ledoit-Wolf shrinkage (Rivet et al. 2009; Blankertz et al., NeuroImage 56,
    2011).
    """

    def __init__(self, sfreq: float = 250.0, n_filters: int = 4, l_freq: float = 0.5,
                 h_freq: float = 12.0, decim: int = 5):
        self.sfreq = sfreq
        self.n_filters = n_filters
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.decim = decim

    def _steps(self):
        return [
            ("mean", ChannelMeanRemoval()),
            ("bandpass", FourierBandpass(self.l_freq, self.h_freq, self.sfreq,
                                         decim=self.decim)),
            ("xdawn", Xdawn(self.n_filters)),
            ("vector", Vectorizer()),
            ("clf", LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")),
        ]
