"""P300 classifiers on raw epochs: the seed's pipeline and stronger plugins.

All take raw epochs ``(n_epochs, n_channels, n_times)`` (0-600 ms after each flash) and
labels ``y`` (1 = target flash), and expose ``decision_function`` (larger = more
target-like), ``predict_proba`` and ``predict``.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from .._validation import (
    check_channels,
    check_epochs,
    check_fitted,
    check_labels,
    check_params,
    is_real,
    n_features_in,
)
from ..errors import DataFormatError, ValidationError
from .lda import BlockToeplitzLDA, ShrinkageLDA
from .linear import LinearBinaryClassifier
from .preprocessing import (
    ArtifactEditor,
    ChannelMeanRemoval,
    EpochTransformer,
    FourierBandpass,
    RobustClip,
    SpatialWhitening,
    Vectorizer,
    WindowMeans,
)
from .sgd import SGDLogisticRegressionCV
from .storage import StoredModel, learned_attributes, restore_attributes, to_jsonable
from .xdawn import TangentSpace, Xdawn, XdawnCovariances

__all__ = [
    "P300Classifier",
    "SpatioTemporalLDAClassifier",
    "XdawnLDAClassifier",
    "XdawnTangentSpaceClassifier",
    "ToeplitzLDAClassifier",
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


def _step_key(step) -> tuple:
    """What makes two unfitted steps fit alike on the same data: class and parameters."""
    try:
        params = repr(sorted(step.get_params(deep=False).items()))
    except Exception:  # noqa: BLE001 - an exotic step is simply never shared
        params = f"unshared-{id(step)}"
    return type(step).__module__, type(step).__qualname__, params


def _fit_apply(step, Z, y):
    """Fit ``step`` and return its output on ``Z`` (checked epochs in, as at transform)."""
    if isinstance(step, EpochTransformer):
        return step.fit_apply(Z, y)
    return step.fit(Z, y).transform(Z)


def _apply(step, Z):
    """A fitted step's output on input it has already been checked for."""
    return step.apply_checked(Z) if isinstance(step, EpochTransformer) else step.transform(Z)


def _decision(final, Z):
    """``final.decision_function(Z)`` for features the pipeline produced itself.

    Binary linear models score :math:`Z w + b` directly (for ``LogisticRegression``
    scikit-learn's own formula), without re-validating ``Z``: for one epoch the checks
    cost more than the product.
    """
    if isinstance(final, LinearBinaryClassifier):
        return Z @ final.coef_[0] + final.intercept_[0]
    if isinstance(final, LogisticRegression) and final.coef_.shape[0] == 1:
        return (Z @ final.coef_.T + final.intercept_).ravel()
    return final.decision_function(Z)


class EpochClassifier(StoredModel, ClassifierMixin, BaseEstimator):
    """Runs a list of steps; steps after the artifact editor see only the kept trials."""

    def _steps(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def fit(self, X, y):
        """Fit every step in order on raw epochs ``X`` and labels ``y``; returns self."""
        check_params(self)
        Xc = check_epochs(X)
        self.classes_, y01 = check_labels(y, Xc.shape[0])
        self.fit_steps(Xc, y01)
        self.n_features_in_ = n_features_in(X)
        return self

    def fit_steps(self, X, y01, cache=None, evaluate=None):
        """Fit the steps on checked epochs ``X`` with 0/1 labels ``y01``.

        ``cache`` (a dict, one per training set and ``evaluate``) lets classifiers fitted
        on the same data share work: a prefix of steps equal in class and parameters to
        one another classifier fitted through the same cache is reused, fitted step and
        outputs, instead of being fitted again (the front end and band-pass of the
        ensemble's members). With ``evaluate`` (a sequence of checked epoch arrays) the
        scores of the training epochs and of every array in ``evaluate`` are returned,
        as ``decision_function`` would give them.
        """
        cache = {} if cache is None else cache
        want = evaluate is not None
        steps = [(name, clone(step)) for name, step in self._steps()]
        # node: (fitted step, fit input of the next step, its labels, all training
        # epochs through the steps so far (differs once trials are dropped), evaluate)
        node = (None, X, y01, X, list(evaluate) if want else [])
        key = ()
        fitted = []
        for name, step in steps[:-1]:
            key += (_step_key(step),)
            if key not in cache:
                cache[key] = self._next_node(step, *node[1:], want)
            node = cache[key]
            fitted.append((name, node[0]))
        _, Z, yy, Z_all, evals = node
        final = steps[-1][1].fit(Z, yy.astype(int))
        fitted.append((steps[-1][0], final))
        self.steps_ = fitted
        for _, step in fitted:
            if isinstance(step, ArtifactEditor):  # the seed's rejection counts, at hand
                self.n_rejected_trials_ = step.n_rejected_trials_
                self.n_rejected_channels_ = step.n_rejected_channels_
        self.n_features_in_ = X.shape[1]
        self.n_channels_, self.n_times_ = X.shape[1], X.shape[2]
        if want:
            return _decision(final, Z_all), [_decision(final, E) for E in evals]
        return None

    @staticmethod
    def _next_node(step, Z, yy, Z_all, evals, want):
        out = _fit_apply(step, Z, yy)
        out_all = out if Z_all is Z else (_apply(step, Z_all) if want else None)
        evals = [_apply(step, E) for E in evals]
        if isinstance(step, ArtifactEditor) and not step.trial_mask_.all():
            out, yy = out[step.trial_mask_], yy[step.trial_mask_]
            if np.unique(yy).size < 2:
                raise ValidationError("X", "artifact-free trials of both classes",
                                      "all trials of one class rejected")
        return step, out, yy, out_all, evals

    def _features(self, X):
        check_fitted(self, "steps_")
        Z = check_epochs(X)
        check_channels(self, Z, X)
        for _, step in self.steps_[:-1]:
            Z = _apply(step, Z)
        return Z

    def shared_decision(self, X, cache: dict):
        """``decision_function`` of checked epochs; outputs of fitted steps shared with
        other classifiers (the same objects, see :meth:`fit_steps`) come from ``cache``."""
        key: tuple = ()
        Z = X
        for _, step in self.steps_[:-1]:
            key += (id(step),)
            if key not in cache:
                cache[key] = _apply(step, Z)
            Z = cache[key]
        return _decision(self.steps_[-1][1], Z)

    def decision_function(self, X):
        """Target score per epoch (larger = more likely the attended row/column)."""
        Z = self._features(X)  # first: it raises NotFittedError before fit
        return _decision(self.steps_[-1][1], Z)

    def predict_proba(self, X):
        """Probabilities ``(n_epochs, 2)``, columns ordered as ``classes_``."""
        Z = self._features(X)
        return self.steps_[-1][1].predict_proba(Z)

    def predict(self, X):
        """Predicted label per epoch (in the label values given to ``fit``)."""
        z = self.decision_function(X)
        return self.classes_[(z > 0).astype(int)]

    # -- storage as plain arrays + JSON (no pickle) -----------------------------------
    _FORMAT = "bcicore.p300.classifier/1"
    _FITTED = "steps_"

    def to_state(self, prefix: str, arrays: dict) -> dict:
        """JSON description of the fitted model; its arrays go to ``arrays``."""
        meta: dict = {"class": type(self).__name__,
                      "params": to_jsonable(self.get_params(deep=False), "params"),
                      "attrs": learned_attributes(self, prefix, arrays), "steps": []}
        for i, (name, step) in enumerate(self.steps_):
            meta["steps"].append({"name": name,
                                  "attrs": learned_attributes(step, f"{prefix}{i}.", arrays)})
        return meta

    @classmethod
    def from_state(cls, meta: dict, arrays: dict, where):
        """Rebuild from :meth:`to_state` output (``meta["class"]`` must be ``cls``)."""
        if meta.get("class") != cls.__name__:
            raise DataFormatError(f"{where}: field class: expected {cls.__name__!r}, "
                                  f"got {meta.get('class')!r}")
        est = cls(**{k: tuple(v) if isinstance(v, list) else v
                     for k, v in meta["params"].items()})
        steps = [(name, clone(step)) for name, step in est._steps()]
        stored_names = [s["name"] for s in meta["steps"]]
        if stored_names != [name for name, _ in steps]:
            raise DataFormatError(f"{where}: field steps: expected "
                                  f"{[n for n, _ in steps]}, got {stored_names}")
        for (_, step), stored in zip(steps, meta["steps"], strict=True):
            restore_attributes(step, stored["attrs"], arrays, where)
        restore_attributes(est, meta["attrs"], arrays, where)
        est.steps_ = steps
        return est

    @property
    def named_steps(self):
        check_fitted(self, "steps_")
        return dict(self.steps_)


class P300Classifier(EpochClassifier):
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


class XdawnTangentSpaceClassifier(EpochClassifier):
    """xDAWN covariances + tangent space + logistic regression (``classifier:xdawn-ts``).

    Mean removal -> [spatial whitening -> :class:`RobustClip` (``clip`` robust SDs), when
    ``clip`` is set] -> Fourier band-pass (within the epoch, so it needs no future samples
    beyond the epoch) -> :class:`XdawnCovariances` (OAS) -> :class:`TangentSpace` ->
    ``LogisticRegression(C)``. Barachant & Congedo 2014.
    """

    def __init__(self, sfreq: float = 250.0, n_filters: int = 4, l_freq: float = 0.5,
                 h_freq: float = 12.0, weight: str = "hard", C: float = 1.0,
                 clip: float | None = None):
        self.sfreq = sfreq
        self.n_filters = n_filters
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.weight = weight
        self.C = C
        self.clip = clip

    def _steps(self):
        return [
            ("mean", ChannelMeanRemoval()),
            *_robust_front(self.clip),
            ("bandpass", FourierBandpass(self.l_freq, self.h_freq, self.sfreq, self.weight)),
            ("xdawncov", XdawnCovariances(self.n_filters)),
            ("tangent", TangentSpace()),
            ("clf", LogisticRegression(C=self.C, max_iter=1000)),
        ]


def _robust_front(clip):
    """Whitening + robust clipping steps (none when ``clip`` is None)."""
    if clip is None:
        return []
    return [("whiten", SpatialWhitening()), ("clip", RobustClip(clip))]


class SpatioTemporalLDAClassifier(EpochClassifier):
    """Shrinkage LDA on robust spatio-temporal features (``classifier:st-lda``).

    Mean removal -> spatial whitening -> :class:`RobustClip` (``clip`` robust SDs of each
    whitened channel; ``None`` skips whitening and clipping) -> Fourier band-pass
    ``l_freq``-``h_freq`` and decimation by ``decim`` -> optional :class:`WindowMeans`
    of ``window`` seconds -> flatten -> LDA with Ledoit-Wolf shrinkage, i.e.
    :math:`w = \\hat\\Sigma^{-1}(\\mu_1 - \\mu_0)`,
    :math:`\\hat\\Sigma = (1-\\gamma) S + \\gamma \\nu I` (Blankertz et al.,
    NeuroImage 56, 2011).

    Parameters
    ----------
    sfreq : float
        Sampling rate of the epochs in Hz.
    l_freq, h_freq : float
        Pass band in Hz.
    decim : int
        Keep every ``decim``-th band-passed sample.
    window : float or None
        Average consecutive windows of this many seconds (of the decimated signal).
    clip : float or None
        Robust clipping level after whitening.
    """

    def __init__(self, sfreq: float = 250.0, l_freq: float = 0.5, h_freq: float = 12.0,
                 decim: int = 5, window: float | None = None, clip: float | None = 2.0):
        self.sfreq = sfreq
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.decim = decim
        self.window = window
        self.clip = clip

    def _steps(self):
        steps = [
            ("mean", ChannelMeanRemoval()),
            *_robust_front(self.clip),
            ("bandpass", FourierBandpass(self.l_freq, self.h_freq, self.sfreq,
                                         decim=self.decim)),
        ]
        if self.window is not None:
            sf = self.sfreq / self.decim if is_real(self.sfreq) and is_real(self.decim) \
                and self.decim else self.sfreq
            steps.append(("windows", WindowMeans(self.window, sf)))
        return steps + [
            ("vector", Vectorizer()),
            ("clf", ShrinkageLDA()),
        ]


class XdawnLDAClassifier(EpochClassifier):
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
            ("clf", ShrinkageLDA()),
        ]


class ToeplitzLDAClassifier(EpochClassifier):
    """LDA with a block-Toeplitz covariance on robust epochs (``classifier:st-tlda``).

    Mean removal -> spatial whitening -> :class:`RobustClip` (``clip``; None skips both)
    -> Fourier band-pass ``l_freq``-``h_freq`` and decimation by ``decim`` ->
    :class:`~bcicore.p300.lda.BlockToeplitzLDA`. The Toeplitz covariance (noise
    stationary within the epoch) needs far fewer numbers than a full one, so the epochs
    keep a finer time grid than ``st-lda``'s 50 Hz: default 0.5-20 Hz at
    ``sfreq / decim`` = 125 Hz (Sosulski & Tangermann, J. Neural Eng. 19, 066001, 2022).

    Parameters
    ----------
    sfreq : float
        Sampling rate of the epochs in Hz.
    l_freq, h_freq : float
        Pass band in Hz.
    decim : int
        Keep every ``decim``-th band-passed sample.
    clip : float or None
        Robust clipping level after whitening.
    """

    def __init__(self, sfreq: float = 250.0, l_freq: float = 0.5, h_freq: float = 20.0,
                 decim: int = 2, clip: float | None = 2.0):
        self.sfreq = sfreq
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.decim = decim
        self.clip = clip

    def _steps(self):
        return [
            ("mean", ChannelMeanRemoval()),
            *_robust_front(self.clip),
            ("bandpass", FourierBandpass(self.l_freq, self.h_freq, self.sfreq,
                                         decim=self.decim)),
            ("clf", BlockToeplitzLDA()),
        ]
