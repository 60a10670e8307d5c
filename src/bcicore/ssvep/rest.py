"""Rest-state (idle) detection: is the user looking at the menu or watching the robot?

The seed system starts itself when EEG power at the stimulation frequencies rises above a
threshold. Here the threshold is not hand-set: :class:`RestThreshold` learns it from
labelled rest and target windows as the cut on a one-dimensional activation score that
maximises balanced accuracy (Youden's J). Each SSVEP detector computes its own activation
(power at the targets, or canonical correlation) and keeps a :class:`RestThreshold`;
:class:`RestStateDetector` is a stand-alone streaming detector built on the same idea.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator

from .. import plugins
from .._validation import as_array, check_nonnegative
from ..errors import NotFittedError, ValidationError
from ..protocols import Decision

__all__ = ["RestThreshold", "RestStateDetector", "fit_rest", "ATTENDING"]

#: The one class of :class:`RestStateDetector` (None = rest).
ATTENDING = "attending"


class RestThreshold(BaseEstimator):
    """Threshold on an activation score below which the user is at rest.

    Parameters
    ----------
    margin : float
        Half-width, in units of the pooled within-class standard deviation, of the band
        around the threshold in which a decision is not ``confident``.

    Attributes
    ----------
    threshold_ : float
        Activation at or above which the user attends the stimuli.
    spread_ : float
        Pooled within-class standard deviation of the activation.
    balanced_accuracy_ : float
        Training balanced accuracy at ``threshold_``.
    """

    def __init__(self, margin: float = 0.25):
        self.margin = margin

    def fit(self, activation, is_rest) -> RestThreshold:
        """Choose the threshold from activations of rest and attending windows."""
        a = np.asarray(activation, dtype=np.float64).ravel()
        r = np.asarray(is_rest, dtype=bool).ravel()
        if a.shape != r.shape:
            raise ValidationError("is_rest", f"{a.shape[0]} labels like activation", r.shape)
        if not np.all(np.isfinite(a)):
            raise ValidationError("activation", "finite values", "NaN or inf")
        if r.all() or not r.any():
            raise ValidationError("is_rest", "both rest and attending windows", "one class")
        values = np.unique(a)
        candidates = np.concatenate([[values[0] - 1.0], (values[1:] + values[:-1]) / 2])
        above = a[None, :] >= candidates[:, None]
        sensitivity = above[:, ~r].mean(axis=1)  # attending windows detected
        specificity = (~above[:, r]).mean(axis=1)  # rest windows kept at rest
        j = sensitivity + specificity
        best = np.flatnonzero(j == j.max())
        self.threshold_ = float(np.median(candidates[best]))
        self.balanced_accuracy_ = float(j.max() / 2)
        pooled = np.sqrt((np.var(a[r]) + np.var(a[~r])) / 2)
        self.spread_ = float(pooled if pooled > 0 else 1.0)
        return self

    def _check(self):
        if not hasattr(self, "threshold_"):
            raise NotFittedError("RestThreshold: call fit with rest and target windows first")

    def is_rest(self, activation) -> np.ndarray:
        """True where the activation is below the threshold."""
        self._check()
        return np.asarray(activation) < self.threshold_

    def confident(self, activation) -> np.ndarray:
        """True where the activation is outside the uncertainty band around the threshold."""
        self._check()
        return np.abs(np.asarray(activation) - self.threshold_) >= self.margin * self.spread_

    def to_dict(self) -> dict:
        self._check()
        return {"margin": self.margin, "threshold": self.threshold_, "spread": self.spread_,
                "balanced_accuracy": self.balanced_accuracy_}

    @classmethod
    def from_dict(cls, d: dict) -> RestThreshold:
        obj = cls(margin=float(d["margin"]))
        obj.threshold_ = float(d["threshold"])
        obj.spread_ = float(d["spread"])
        obj.balanced_accuracy_ = float(d["balanced_accuracy"])
        return obj


def fit_rest(activation: list[np.ndarray], y: np.ndarray, margin: float):
    """A :class:`RestThreshold` from per-epoch activations, or None without rest trials."""
    is_rest = y == 0.0
    if not is_rest.any():
        return None
    if is_rest.all():
        raise ValidationError("y", "target trials besides rest (0.0)", "only rest")
    values = np.concatenate(activation)
    labels = np.concatenate([np.full(len(a), r) for a, r in zip(activation, is_rest)])
    return RestThreshold(margin=margin).fit(values, labels)



class RestStateDetector(BaseEstimator):
    """Streaming self-initiation: is the user attending the flickering menu at all?

    Wraps a training-free SSVEP detector (by default ``"ssvep-tdcca"``; ``"ssvep-welch"``
    gives the seed's power threshold) and keeps only its rest decision: its activation
    (target power, or the best canonical-correlation score) is compared with the threshold
    that ``fit`` learns from rest (``y == 0``) and target epochs.

    Its one class is ``"attending"``: decisions carry ``label="attending"`` while the user
    attends the stimuli and ``label=None`` at rest; ``scores`` holds the activation minus
    the threshold (one score for the one class).

    Parameters
    ----------
    sfreq : float
        Sampling frequency in Hz.
    freqs : sequence of float
        Stimulation frequencies in Hz.
    detector : str
        Plugin name (kind ``"detector"``) of the wrapped training-free detector.
    detector_params : dict, optional
        Further parameters of the wrapped detector.
    margin : float
        Band around the threshold, in pooled standard deviations, with ``confident=False``.
    """

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0), detector="ssvep-tdcca",
                 detector_params=None, margin=0.25):
        self.sfreq = sfreq
        self.freqs = freqs
        self.detector = detector
        self.detector_params = detector_params
        self.margin = margin

    def fit(self, X, y) -> RestStateDetector:
        """Calibrate the rest threshold on epochs ``X`` with labels ``y`` (0.0 = rest)."""
        check_nonnegative(self.margin, "margin")
        if not isinstance(self.detector, str):
            raise ValidationError("detector", "the plugin name of a detector", self.detector)
        if self.detector_params is not None and not isinstance(self.detector_params, dict):
            raise ValidationError("detector_params", "a dict of parameters or None",
                                  self.detector_params)
        y = as_array(y, "y", np.float64).ravel()
        if not (y == 0.0).any() or (y == 0.0).all():
            raise ValidationError("y", "both rest (0.0) and target trials", np.unique(y).tolist())
        factory = plugins.get_factory("detector", self.detector)
        if not hasattr(factory, "rest_activation") or getattr(factory, "requires_fit", True):
            raise ValidationError("detector", "a training-free SSVEP detector with a rest "
                                  "threshold (ssvep-welch, ssvep-tdcca)", self.detector)
        params = dict(self.detector_params or {})
        params.update(sfreq=self.sfreq, freqs=self.freqs, rest_margin=self.margin)
        inner = factory(**params)
        if "adapt" in inner.get_params() and "adapt" not in (self.detector_params or {}):
            # the threshold acts on the raw activation; re-centred scores would move it
            inner.set_params(adapt=False)
        self.detector_ = inner.fit(X, y)
        self.rest_ = inner.rest_
        self.classes_ = (ATTENDING,)
        return self

    def _check(self):
        if not hasattr(self, "detector_"):
            raise NotFittedError("RestStateDetector: call fit(X, y) with rest trials first")

    @property
    def sfreq_(self) -> float:
        return float(self.sfreq)

    @property
    def quality(self):
        """The signal-quality settings (:mod:`bcicore.stream.quality`) of the wrapped
        detector: its ``quality`` after ``fit``, the one ``detector_params`` gives
        before."""
        if hasattr(self, "detector_"):
            return getattr(self.detector_, "quality", None)
        return dict(self.detector_params or {}).get("quality")

    @property
    def hop(self) -> float:
        """Seconds between decisions: the wrapped detector's (after ``fit``)."""
        self._check()
        return float(self.detector_.hop)

    def update(self, chunk, events=None) -> list[Decision]:
        """Feed a chunk ``(n_channels, n_samples)``; returns one decision per hop.

        ``events`` are accepted for the common streaming signature and not used.
        """
        self._check()
        out = []
        for d in self.detector_.update(chunk):
            if np.isnan(d.scores).any():
                out.append(Decision(None, np.array([np.nan]), d.time, False))
                continue
            a = self.detector_.rest_activation(d.scores)
            out.append(Decision(None if d.label is None else ATTENDING,
                                np.array([a - self.rest_.threshold_]), d.time, d.confident))
        return out

    def reset(self) -> None:
        """Forget the stream; keep the threshold."""
        if hasattr(self, "detector_"):
            self.detector_.reset()

    def predict(self, X) -> np.ndarray:
        """Offline: 1.0 where the last window of an epoch is attended, 0.0 at rest."""
        self._check()
        return (self.detector_.predict(X) != 0.0).astype(np.float64)
