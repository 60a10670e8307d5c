"""Calibrated SSVEP detection: learned spatial filters, CCA features, dynamic windows.

Pipeline of :class:`CalibratedCCASSVEP` (plugin ``"ssvep-cca-lr"``):

1. **spatial filters learned at fit** (:mod:`bcicore.signal.spatial`): one phase-free SNR
   filter per target and an SSVEP subspace of ``n_components`` directions. Every chunk is
   projected onto them *before* any filtering or embedding, so the online cost is one
   ``(n_components, n_channels)`` product per sample plus a cost that does not depend on
   the channel count;
2. a causal filter bank and per-hop block moments of the time-delay embedded components
   (:class:`~bcicore.signal.moments.BlockMoments`) for several windows at once;
3. features of each window: canonical correlations of the filter components and of the
   subspace (on 8 channels the subspace is a change of basis, so these are the
   training-free TD-CCA correlations) with every target, per band; band log-variances
   relative to the broad band (alpha marks rest); the share of each filter component's
   power at every target frequency and harmonic;
4. one standardised multinomial logistic regression per window, over rest and the
   targets, its ``C`` chosen by cross-validation grouped by trial inside the calibration
   data; the temperature that calibrates the out-of-fold posteriors of that
   cross-validation turns its logits into the reported probabilities;
5. a **dynamic window**: the posteriors of the ``short`` windows and those of the long
   ones are pooled separately (geometric means), and the decision is the pool that is
   more confident. While the user keeps looking at one target the long windows are the
   surer; in the seconds after a gaze shift they straddle two states and hesitate while
   the short windows, which already hold only the new one, are sure: the decision comes as
   soon as the short windows' evidence suffices, and settles on the long windows later;
6. by default (``accumulate``, ``handover``) the evidence since the onset of the current
   attention (:mod:`bcicore.ssvep.accumulate`), with a fast onset run that decides until
   the accumulated run has lasted long enough to be the surer: more seconds of looking
   give a surer answer. Under a selection policy that accumulates the posteriors itself,
   build the detector with ``accumulate=False`` (the dynamic window alone).

Calibration streams the training epochs, concatenated in a seeded random order, through
the very front-end used online and keeps, for each window length, the windows that lie
inside one epoch.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.optimize
import scipy.signal
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold

from .._validation import (
    as_list,
    check_band,
    check_bool,
    check_int,
    check_labelled_epochs,
    check_nonnegative,
    check_number,
    check_numbers,
    check_random_state,
)
from ..errors import ValidationError
from ..protocols import Decision
from ..signal.filters import bandpass_sos, bands_to_sos
from ..signal.moments import canonical_correlations
from ..signal.spatial import ssvep_filters, ssvep_scatter, ssvep_subspace
from .accumulate import HandoverAccumulator, OnsetAccumulator
from .adapt import FeatureRecentring
from .tdcca import TDCCASSVEP

__all__ = ["CalibratedCCASSVEP"]

FEATURE_GROUPS = ("filters", "subspace", "fourier")


class CalibratedCCASSVEP(TDCCASSVEP):
    """Learned spatial filters + filter-bank TD-CCA features + per-window logistic
    regressions pooled over a dynamic window; rest is a class of its own.

    ``Decision.scores`` are class posteriors in ``classes_`` order (``scores_kind =
    "probability"``); ``classes_`` is ``[None, *freqs]``: rest (None) first; ``label`` is
    the most probable class (None for rest); ``confident`` when its posterior reaches
    ``min_proba``. ``fit`` takes ``y`` in Hz with 0.0 for rest, as every SSVEP detector.

    Parameters
    ----------
    sfreq, freqs, hop, n_harmonics, lags, channels, bipolar, notch, on_bad, buffer_length,
    ridge, neighbours, quality
        As in :class:`TDCCASSVEP`.
    window : sequence of float
        Window lengths in seconds (multiples of ``hop``), one classifier each. The
        default, with the short windows of 0.5 and 0.75 s, is the design chosen leave one
        subject out on ssvep-exo (docs/ssvep.md).
    short : sequence of float, optional
        The short windows (a subset of ``window``), pooled apart from the long ones.
        None: those of at most 1.25 s. Empty (or every window short): pool every window.
    switch_margin : float
        How much higher (in probability) the short pool's top posterior must be than the
        long pool's for the decision to come from the short windows.
    subspace_lags : sequence of int, optional
        Delays of the subspace components' embedding (None: ``lags``); fewer than for the
        three filter components, since the subspace has more of them and the short windows
        few samples.
    bands : sequence of (float, float), optional
        Filter bank; defaults to ``((5, 45), (6, 50), (14, 50), (22, 50), (8, 12))``: a
        broad band, three FBCCA-style sub-bands and the alpha band.
    n_filters : int
        Spatial filters per target.
    n_components : int
        Directions of the SSVEP subspace (at most the channel count).
    features : sequence of str
        Feature groups among ``"filters"``, ``"subspace"``, ``"fourier"``.
    filter_band : (float, float)
        Causal band-pass of the calibration epochs the filters are learned on (Hz).
    filter_start : float
        Seconds after the cue from which calibration epochs enter the filters (the gaze
        shift takes about half a second).
    shrinkage : float
        Shrinkage of the total covariance toward a scaled identity (filters).
    Cs : sequence of float
        Candidate inverse regularisation strengths of the logistic regressions (chosen by
        grouped cross-validation when there are several).
    calibrate : bool
        Report posteriors with each window's logits divided by the temperature that
        minimises the log-loss of its out-of-fold posteriors (Guo et al., ICML 2017), so
        ``Decision.scores`` are calibrated probabilities (the choice between the short and
        the long pool uses the regressions' own confidences).
    min_proba : float
        A decision is ``confident`` when its posterior reaches this.
    adapt : bool
        Standardise features by running statistics of the stream, starting from the
        calibration statistics (:class:`~bcicore.ssvep.adapt.FeatureRecentring`).
    adapt_prior, adapt_memory : float
        Seconds of decisions the calibration statistics weigh; forgetting time constant
        in seconds (None: none).
    accumulate : bool
        Decide from the evidence accumulated since the onset of the current attention
        (:class:`~bcicore.ssvep.accumulate.OnsetAccumulator`): the mean, over the hops since
        a CUSUM test last detected a change of class, of the dynamic window's log
        posteriors; ``Decision.scores`` are then the normalised geometric mean of those
        posteriors. Depends, by design, on the stream since ``reset()``. On by default
        (the 4-class decision); turn it off (``accumulate=False``) under a selection
        policy that accumulates the posteriors itself (``evidence``), which would
        otherwise count the same evidence twice.
    change_threshold : float
        CUSUM threshold in nats of the change detection (with ``accumulate``).
    rest_factor : float
        With ``accumulate``: a change from a target to rest needs ``rest_factor`` times
        the threshold, in the accumulated and in the fast run (rest is the absence of an
        SSVEP, so a response that weakens on a long look favours it;
        :mod:`bcicore.ssvep.accumulate`).
    handover : float, optional
        With ``accumulate``: seconds the accumulated run must last before it decides;
        until then a fast run decides
        (:class:`~bcicore.ssvep.accumulate.HandoverAccumulator`): a CUSUM of
        ``fast_threshold`` nats over the posteriors of the ``fast_short`` windows finds the
        onset sooner, and its decision averages over its hops the posteriors of the windows
        no longer than its run plus 0.5 s. None: the accumulated run always decides.
        Ignored without ``accumulate``.
    fast_threshold : float
        CUSUM threshold in nats of the fast run (with ``handover``).
    fast_short : sequence of float, optional
        The windows of the fast run's onset test (a subset of ``window``). None: the
        ``short`` windows of at most 1 s (the shortest window if none is).
    random_state : int
        Seed of the order in which calibration epochs are concatenated.
    """

    requires_fit = True
    scores_kind = "probability"
    _default_bands = ((5.0, 45.0), (6.0, 50.0), (14.0, 50.0), (22.0, 50.0), (8.0, 12.0))

    @property
    def accumulates_evidence(self) -> bool:
        """Whether ``Decision.scores`` already hold the evidence of earlier hops (a
        selection policy that sums them, such as ``evidence``, must not be put on top)."""
        return bool(self.accumulate)

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0),
                 window=(0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0), hop=0.25, short=None,
                 switch_margin=0.025, n_harmonics=2, lags=(0, 1, 2, 3), subspace_lags=(0, 1),
                 bands=None, n_filters=1, n_components=8, features=FEATURE_GROUPS,
                 filter_band=(5.0, 45.0), filter_start=0.5, shrinkage=0.05, channels=None,
                 bipolar=None, notch=None, on_bad="raise", buffer_length=None, ridge=1e-6,
                 neighbours=(), Cs=(0.01,), calibrate=True, min_proba=0.6,
                 adapt=False, adapt_prior=10.0, adapt_memory=None, accumulate=True,
                 change_threshold=1.0, rest_factor=2.0, handover=1.5, fast_threshold=0.5,
                 fast_short=None, random_state=0, quality=None):
        self.sfreq = sfreq
        self.freqs = freqs
        self.window = window
        self.hop = hop
        self.short = short
        self.switch_margin = switch_margin
        self.subspace_lags = subspace_lags
        self.n_harmonics = n_harmonics
        self.lags = lags
        self.bands = bands
        self.n_filters = n_filters
        self.n_components = n_components
        self.features = features
        self.filter_band = filter_band
        self.filter_start = filter_start
        self.shrinkage = shrinkage
        self.channels = channels
        self.bipolar = bipolar
        self.notch = notch
        self.on_bad = on_bad
        self.buffer_length = buffer_length
        self.ridge = ridge
        self.neighbours = neighbours
        self.Cs = Cs
        self.calibrate = calibrate
        self.min_proba = min_proba
        self.adapt = adapt
        self.adapt_prior = adapt_prior
        self.adapt_memory = adapt_memory
        self.accumulate = accumulate
        self.change_threshold = change_threshold
        self.rest_factor = rest_factor
        self.handover = handover
        self.fast_threshold = fast_threshold
        self.fast_short = fast_short
        self.random_state = random_state
        self.quality = quality

    # ---- parameters -------------------------------------------------------------------
    def _check_params(self) -> None:
        super()._check_params()
        groups = tuple(as_list(self.features, "features", f"names among {FEATURE_GROUPS}"))
        if not groups or any(g not in FEATURE_GROUPS for g in groups) \
                or len(set(groups)) != len(groups):
            raise ValidationError("features", f"distinct names among {FEATURE_GROUPS}",
                                  self.features)
        self._groups = groups
        windows = [w / self._sfreq for w in self._windows_n]
        short = ([w for w in windows if w <= 1.25 + 1e-9] if self.short is None
                 else sorted(check_numbers(self.short, "short", 0.0, low_open=True, min_len=0)))
        if any(not np.isclose(windows, w).any() for w in short):
            raise ValidationError("short", f"lengths among window={windows}", self.short)
        self._short = [int(np.argmin(np.abs(np.asarray(windows) - w))) for w in short]
        self._long = [i for i in range(len(windows)) if i not in self._short] or self._short
        if not self._short:
            self._short = self._long = list(range(len(windows)))
        if not isinstance(self.switch_margin, numbers.Real) \
                or not -1.0 < float(self.switch_margin) < 1.0:
            raise ValidationError("switch_margin", "a probability difference in (-1, 1)",
                                  self.switch_margin)
        if self.subspace_lags is not None:
            check_numbers(self.subspace_lags, "subspace_lags", 0, self._max_lag, integer=True)
        sub = self._lags if self.subspace_lags is None else np.asarray(self.subspace_lags)
        if sub.ndim != 1 or sub.size < 1 or not np.issubdtype(sub.dtype, np.integer) \
                or sub.min() < 0 or sub.max() > self._max_lag \
                or np.unique(sub).size != sub.size:
            raise ValidationError("subspace_lags", "distinct integer delays in "
                                  f"[0, max(lags)={self._max_lag}]", self.subspace_lags)
        self._subspace_lags = sub.astype(np.int64)
        for name in ("n_filters", "n_components"):
            check_int(getattr(self, name), name, 1, 10_000)
        check_number(self.min_proba, "min_proba", 0.0, 1.0, low_open=True)
        check_numbers(self.Cs, "Cs", 0.0, low_open=True)
        check_band(self.filter_band, "filter_band", self._sfreq)
        check_nonnegative(self.filter_start, "filter_start")
        check_number(self.shrinkage, "shrinkage", 0.0, 1.0)
        check_bool(self.calibrate, "calibrate")
        check_bool(self.adapt, "adapt")
        check_number(self.adapt_prior, "adapt_prior", 0.0, low_open=True)
        check_number(self.adapt_memory, "adapt_memory", 0.0, low_open=True, allow_none=True)
        check_bool(self.accumulate, "accumulate")
        check_number(self.change_threshold, "change_threshold", 0.0, low_open=True)
        check_number(self.rest_factor, "rest_factor", 0.0, low_open=True)
        self._check_handover()
        check_random_state(self.random_state, "random_state")

    def _check_handover(self) -> None:
        check_number(self.handover, "handover", 0.0, allow_none=True)
        check_number(self.fast_threshold, "fast_threshold", 0.0, low_open=True)
        windows = np.asarray(self._windows_n) / self._sfreq
        short = windows[self._short]
        # None: the short windows of at most 1 s, or the shortest window if none is
        fast = ((short[short <= 1.0 + 1e-9].tolist() or [float(windows.min())])
                if self.fast_short is None else sorted(
                    check_numbers(self.fast_short, "fast_short", 0.0, low_open=True)))
        if any(not np.isclose(windows, w).any() for w in fast):
            raise ValidationError("fast_short", f"lengths among window={windows.tolist()}",
                                  self.fast_short)
        self._fast = [int(np.argmin(np.abs(windows - w))) for w in fast]
        # window lengths in hops: the fast run pools those no longer than itself + 0.5 s
        self._window_hops = np.asarray(self._windows_n) / self._hop_n

    def _filter_bank(self):
        bands = self._default_bands if self.bands is None else self.bands
        if len(bands) < 1:
            raise ValidationError("bands", "at least one (low, high) band", bands)
        return bands_to_sos(bands, self._sfreq)

    def _spatial_matrix(self, n_in: int) -> np.ndarray | None:
        derive = super()._spatial_matrix(n_in)
        projection = getattr(self, "projection_", None)
        if projection is None:
            return derive
        return projection.T if derive is None else projection.T @ derive

    def _n_scores(self) -> int:
        return len(self.classes_) if self._fitted() else len(self._freqs) + 1

    # ---- components and features ------------------------------------------------------
    def _moment_channels(self) -> list[np.ndarray]:
        # nothing streams before the projection is learned (all channels would be costly)
        if getattr(self, "projection_", None) is None:
            return []
        n_f = self._n_filter_components()
        groups = [np.arange(n_f)] if n_f else []
        if "subspace" in self._groups:
            groups.append(np.arange(n_f, self._n_ch))
        return groups

    def _reduces(self) -> bool:
        return False  # the projection is learned at fit

    def _group_lags(self, group: int) -> np.ndarray:
        is_subspace = "subspace" in self._groups and group == len(self._moment_channels()) - 1
        return self._subspace_lags if is_subspace else self._lags

    def _n_filter_components(self) -> int:
        if getattr(self, "projection_", None) is None:
            return 0
        needs = "filters" in self._groups or "fourier" in self._groups
        return len(self._freqs) * int(self.n_filters) if needs else 0

    def _reset_items(self) -> None:
        super()._reset_items()
        self._recentring = None
        self._feature_recentring: list[FeatureRecentring] | None = None
        if self.adapt and self._fitted():
            memory = None if self.adapt_memory is None else self.adapt_memory / self.hop
            self._feature_recentring = [
                FeatureRecentring(mean, scale, self.adapt_prior / self.hop, memory)
                for mean, scale in zip(self.means_, self.scales_)]
        accumulate = self.accumulate and self._fitted()
        hop = self._hop_n / self._sfreq
        # the rest class (None in classes_), whose onset needs rest_factor times the evidence
        rest = next((i for i, c in enumerate(self.classes_) if c is None), None) \
            if accumulate else None
        # the hand-over holds its own slow run, so one of the two accumulates
        self._handover = (HandoverAccumulator(
            len(self.classes_), self.change_threshold, self.fast_threshold,
            float(self.handover) / hop, 0.5 / hop, rest, float(self.rest_factor))
            if accumulate and self.handover is not None else None)
        self._accumulator = (OnsetAccumulator(len(self.classes_), self.change_threshold,
                                              rest, float(self.rest_factor))
                             if accumulate and self._handover is None else None)

    def _group_features(self, group: int) -> tuple[np.ndarray, np.ndarray, tuple]:
        cov = self._covariances(group)
        rho, logvar = canonical_correlations(cov[0], cov[1], cov[2][:, None],
                                             len(self._ref_freqs), self.ridge)
        # power enters relative to the broad band: invariant to gain changes between sessions
        rel = logvar[:, 1:] - logvar[:, :1]
        return rho.reshape(len(rho), -1), rel, cov

    def _fourier(self, cov) -> np.ndarray:
        """Share of each filter component's variance at every reference frequency and
        harmonic (broad band, undelayed rows), log-scaled: ``(n_windows, n_f * n_ref/2)``."""
        cxx, cxy, cyy = cov
        n_lags = len(self._lags)
        at = int(np.argmin(self._lags))  # the least delayed copy of each component
        rows = np.arange(self._n_filter_components()) * n_lags + at
        var = np.einsum("wcc->wc", cxx[:, 0][:, rows][:, :, rows])
        xy = cxy[:, 0][:, rows]  # (n_windows, n_comp, n_ref)
        yvar = np.einsum("wrr->wr", cyy)
        share = (xy**2 / yvar[:, None, :]).reshape(xy.shape[0], xy.shape[1], -1, 2).sum(-1)
        return np.log(share / var[:, :, None] + 1e-12).reshape(xy.shape[0], -1)

    def _features(self) -> np.ndarray:
        """Features ``(n_windows, n_features)`` of every window."""
        parts, group = [], 0
        if self._n_filter_components():
            rho, rel, cov = self._group_features(0)
            if "filters" in self._groups:
                parts += [rho, rel]
            if "fourier" in self._groups:
                parts.append(self._fourier(cov))
            group = 1
        if "subspace" in self._groups:
            rho, rel, _ = self._group_features(group)
            parts += [rho, rel]
        return np.concatenate(parts, axis=1)

    # ---- decisions --------------------------------------------------------------------
    def _window_logits(self, features: np.ndarray) -> np.ndarray:
        """Logits ``(n_windows, n_classes)`` of each window's regression (no temperature)."""
        if self._feature_recentring is None:
            z = (features - self.means_) / self.scales_
        else:
            z = np.stack([r.update(f) for r, f in zip(self._feature_recentring, features)])
        return np.einsum("wf,wkf->wk", z, self.coefs_) + self.intercepts_

    @staticmethod
    def _pool(logits: np.ndarray) -> np.ndarray:
        """Normalised geometric mean of the softmax posteriors of some windows' logits."""
        logp = logits - logits.max(axis=1, keepdims=True)
        logp = logp - np.log(np.exp(logp).sum(axis=1, keepdims=True))
        pooled = logp.mean(axis=0)
        proba = np.exp(pooled - pooled.max())
        return proba / proba.sum()

    def _decide(self, features, t) -> Decision:
        logits = self._window_logits(features)
        pool = self._long
        if self._short != self._long:
            # the switch compares the regressions' own confidences: right after a gaze
            # shift the short windows are sure of the new target before the long ones
            short, long = self._pool(logits[self._short]), self._pool(logits[self._long])
            if short.max() > long.max() + self.switch_margin:
                pool = self._short
        # the scores: calibrated posteriors (each window's temperature) of the chosen pool
        proba = self._pool(logits[pool] / self.temperatures_[pool, None])
        if self._handover is not None:
            # a fast onset test decides until the accumulated run has lasted `handover`
            calibrated = logits / self.temperatures_[:, None]
            fits = self._handover.onset(np.log(np.maximum(
                self._pool(calibrated[self._fast]), 1e-300)))
            grown = [i for i, n in enumerate(self._window_hops) if n <= fits + 1e-9]
            mean = self._handover.update(np.log(np.maximum(proba, 1e-300)), np.log(np.maximum(
                self._pool(calibrated[grown or self._fast]), 1e-300)))
            proba = np.exp(mean - mean.max())
            proba /= proba.sum()
        elif self._accumulator is not None:
            # the evidence of every hop since the onset of the current attention
            mean = self._accumulator.update(np.log(np.maximum(proba, 1e-300)))
            proba = np.exp(mean - mean.max())
            proba /= proba.sum()
        i = int(np.argmax(proba))
        return Decision(self.classes_[i], proba, t, bool(proba[i] >= self.min_proba))

    def predict_proba(self, X) -> np.ndarray:
        """Offline use: class posteriors ``(n_epochs, n_classes)`` in ``classes_`` order,
        those of each epoch's last window (which ends on the epoch's last sample)."""
        return self.decision_function(X)

    # ---- calibration ------------------------------------------------------------------
    def fit(self, X, y):
        """Calibrate on epochs ``X (n_trials, n_channels, n_times)`` from cue onset.

        ``y`` is the target frequency of each trial in Hz, 0.0 for rest.
        """
        X, y = check_labelled_epochs(X, y)
        for name in ("projection_", "_classes"):
            vars(self).pop(name, None)
        if hasattr(self, "_buffer"):
            del self._buffer
        self._setup(X.shape[1])
        unknown = sorted(set(y.tolist()) - set(self._freqs.tolist()) - {0.0})
        if unknown:
            raise ValidationError("y", f"0.0 (rest) or one of {self._freqs.tolist()}", unknown)
        self._check_epochs_quality(X)
        if self._min_epoch_samples() > X.shape[2]:
            raise ValidationError("X", f"epochs of at least {self._min_epoch_samples()} "
                                  f"samples ({self._min_epoch_samples() / self._sfreq:g} s) "
                                  "for one window", X.shape[2])
        self.projection_ = self._learn_projection(X, y)
        self._setup(X.shape[1])
        feats, ends, epoch_of, epoch_starts = self._stream_calibration(X)
        self._fit_windows(feats, ends, epoch_of, epoch_starts, y)
        # rest is None in classes_ and in labels (one encoding); y keeps 0.0 for rest
        self.classes_ = np.array([None if c == 0.0 else float(c) for c in self._model_classes],
                                 dtype=object)
        self._reset_state()
        return self

    def _learn_projection(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Filters and subspace ``(n_derived_channels, n_components)`` from the epochs."""
        derive = self._spatial
        D = X if derive is None else np.einsum("dc,ict->idt", derive, X)
        low, high = self.filter_band
        sos = bandpass_sos(low, high, self._sfreq)
        start = int(round(float(self.filter_start) * self._sfreq))
        if not 0 <= start < D.shape[2] - self._hop_n:
            raise ValidationError("filter_start", f"a time in [0, {D.shape[2] / self._sfreq}) "
                                  "s inside the epochs", self.filter_start)
        warm = min(int(round(self._warmup * self._sfreq)), D.shape[2])
        lead = D[:, :, :warm][:, :, ::-1]
        filtered = scipy.signal.sosfilt(sos, np.concatenate([lead, D], axis=2), axis=2)
        filtered = filtered[:, :, warm + start:]
        targets = y != 0.0
        present = [f for f in self._freqs if (y == f).any()]
        S, Q = ssvep_scatter(filtered[targets], y[targets], present, self._sfreq,
                             int(self.n_harmonics), self.shrinkage)
        parts = []
        if "filters" in self._groups or "fourier" in self._groups:
            if len(present) != len(self._freqs):
                raise ValidationError("y", "calibration trials of every target",
                                      sorted(set(y.tolist())))
            parts.append(ssvep_filters(S, Q, int(self.n_filters)))
        if "subspace" in self._groups:
            parts.append(ssvep_subspace(S, Q, int(self.n_components)))
        return np.concatenate(parts, axis=1)

    def _stream_calibration(self, X: np.ndarray):
        """Features of every hop of the shuffled concatenation of the epochs."""
        order = np.random.default_rng(self.random_state).permutation(len(X))
        stream, bad = self._with_warmup(np.concatenate([X[i] for i in order], axis=1))
        lead = int(bad.sum())
        epoch_starts = lead + np.arange(len(X)) * X.shape[2]
        self._reset_state()
        feats, ends = [], []
        for features, t, window_bad in self._stream(stream, bad):
            if not window_bad:
                feats.append(features)
                ends.append(int(round(t * self._sfreq)) + 1)
        return np.asarray(feats), np.asarray(ends), order, epoch_starts

    def _fit_windows(self, feats, ends, order, epoch_starts, y) -> None:
        """One standardised logistic regression per window, on windows inside one epoch."""
        position = np.searchsorted(epoch_starts, ends - 1, side="right") - 1
        since = ends - epoch_starts[position]
        trial = order[position]
        means, scales, coefs, intercepts, Cs, temperatures = [], [], [], [], [], []
        model_classes: np.ndarray | None = None
        for i, w in enumerate(self._windows_n):
            inside = since >= w  # the window lies inside the epoch of its newest sample
            Xw, yw, gw = feats[inside, i], y[trial[inside]], trial[inside]
            if np.unique(yw).size < 2:
                raise ValidationError("y", "at least two classes among the calibration "
                                      "windows", np.unique(yw).tolist())
            mean, scale = Xw.mean(axis=0), Xw.std(axis=0) + 1e-12
            Z = (Xw - mean) / scale
            C, temperature = self._choose_C(Z, yw, gw)
            model = LogisticRegression(C=C, max_iter=5000).fit(Z, yw)
            means.append(mean)
            scales.append(scale)
            coefs.append(model.coef_ if model.coef_.shape[0] > 1
                         else np.vstack([-model.coef_, model.coef_]) / 2)
            intercepts.append(model.intercept_ if model.intercept_.size > 1
                              else np.array([-1.0, 1.0]) * model.intercept_[0] / 2)
            temperatures.append(temperature)
            Cs.append(C)
            classes = model.classes_.astype(np.float64)
            if model_classes is not None and not np.array_equal(classes, model_classes):
                raise ValidationError("y", "every class in the windows of every length",
                                      classes.tolist())
            model_classes = classes
        self.means_ = np.asarray(means)
        self.scales_ = np.asarray(scales)
        self.coefs_ = np.asarray(coefs)
        self.intercepts_ = np.asarray(intercepts)
        self._model_classes = model_classes
        self.C_ = np.asarray(Cs)
        self.temperatures_ = np.asarray(temperatures)

    def _choose_C(self, X, y, groups) -> tuple[float, float]:
        """Inverse regularisation with the best accuracy, cross-validated by trial, and
        the temperature that calibrates its out-of-fold posteriors (1.0 without folds)."""
        n_splits = min(5, np.unique(groups).size)
        splits = [] if n_splits < 2 else [
            (tr, te) for tr, te in GroupKFold(n_splits=n_splits).split(X, y, groups)
            if np.unique(y[tr]).size == np.unique(y).size]
        if not splits:
            return float(self.Cs[0]), 1.0
        best: tuple[float, float, np.ndarray] = (-np.inf, float(self.Cs[0]), np.empty(0))
        for C in self.Cs:
            logits = np.full((len(y), np.unique(y).size), np.nan)
            right = []
            for tr, te in splits:
                model = LogisticRegression(C=C, max_iter=5000).fit(X[tr], y[tr])
                logits[te] = _logits(model, X[te])
                right.append(model.score(X[te], y[te]))
            if np.mean(right) > best[0] + 1e-12:
                best = (float(np.mean(right)), float(C), logits)
        _, C, logits = best
        return C, _temperature(logits, y) if self.calibrate else 1.0


def _logits(model: LogisticRegression, X: np.ndarray) -> np.ndarray:
    """Class logits of a fitted logistic regression, two columns for a binary one."""
    z = model.decision_function(X)
    return np.stack([-z / 2, z / 2], axis=1) if z.ndim == 1 else z


def _temperature(logits: np.ndarray, y: np.ndarray) -> float:
    """Temperature ``T`` minimising the log-loss of ``softmax(logits / T)`` (Guo et al.
    2017), on the out-of-fold logits of the calibration windows."""
    classes = np.unique(y)
    ok = ~np.isnan(logits).any(axis=1)
    z, idx = logits[ok], np.searchsorted(classes, y[ok])

    def loss(log_t: float) -> float:
        s = z / np.exp(log_t)
        s = s - s.max(axis=1, keepdims=True)
        return float(np.mean(np.log(np.exp(s).sum(axis=1)) - s[np.arange(len(s)), idx]))

    res = scipy.optimize.minimize_scalar(loss, bounds=(np.log(0.05), np.log(20.0)),
                                         method="bounded")
    return float(np.exp(res.x))
