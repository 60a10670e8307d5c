"""bcicore's SSVEP decoders as scikit-learn classifiers on epochs, for MOABB pipelines.

:class:`SSVEPClassifier` wraps any registered SSVEP detector (``ssvep-cca-lr``,
``ssvep-tdcca``, ``ssvep-welch``) as a classifier of epochs ``(n_trials, n_channels,
n_times)`` with arbitrary class labels, so it drops into a scikit-learn pipeline, a
cross-validation or a MOABB evaluation. The module needs neither MOABB nor its extra to
import: only :func:`moabb_pipelines` imports scikit-learn's pipeline helper, and the
pipeline files in ``pipelines/`` reach it through MOABB's own YAML loader.

Labels. MOABB's SSVEP paradigms name the classes by their frequency (``"13"``, ``"17"``,
``"rest"``); with ``return_epochs=True, mne_labels=True`` those names reach ``fit``
and the default ``freqs=None`` reads them. MOABB's default evaluation hands a
LabelEncoder's ``0 .. k-1`` instead: then give ``freqs``, the frequency of each class.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.metaestimators import available_if

from .. import plugins
from .._validation import check_epochs, check_fitted, check_positive
from ..errors import ValidationError
from ..io.datasets import EXO_EVENT_FREQS, exo_subjects, load_ssvep_exo

__all__ = ["SSVEPClassifier", "label_frequency", "moabb_pipelines", "prepare_kalunga2016",
           "with_cue_channel",
           "local_kalunga2016", "kalunga2016_layout"]

#: Label that means rest (no target attended) when labels are read as frequencies.
REST_LABELS = ("rest", "reject", "idle")


def label_frequency(label) -> float:
    """Frequency in Hz that a class label names (0.0 for rest).

    Numbers are frequencies; strings are ``"13"``, ``"13.5"``, ``"13Hz"``, ``"13 Hz"`` or
    one of :data:`REST_LABELS` (any case).
    """
    if isinstance(label, bool | np.bool_):
        raise ValidationError("y", "frequencies in Hz or 'rest'", label)
    if isinstance(label, numbers.Real):
        value = float(label)
    else:
        text = str(label).strip().lower()
        if text in REST_LABELS:
            return 0.0
        try:
            value = float(text.removesuffix("hz").strip())
        except ValueError:
            raise ValidationError(
                "y", "class labels that name a frequency in Hz ('13', '13 Hz', 13.0) or "
                f"rest ({', '.join(REST_LABELS)}); otherwise pass freqs", label) from None
    if not np.isfinite(value) or value < 0:
        raise ValidationError("y", "a frequency >= 0 Hz (0 = rest)", label)
    return value


def _has_proba(self) -> bool:
    """``predict_proba`` exists when the detector's scores are class posteriors."""
    det = getattr(self, "detector_", None)
    if det is None:
        det = plugins.get_factory("detector", self.detector)
    return hasattr(det, "predict_proba")


class SSVEPClassifier(ClassifierMixin, BaseEstimator):
    """A bcicore SSVEP detector as a classifier of epochs with any class labels.

    ``fit`` builds the detector ``plugins.create("detector", detector, sfreq=sfreq,
    freqs=<the target frequencies>, **params)`` and calibrates it when it needs
    calibration (``ssvep-cca-lr``) or when rest trials are present (the training-free
    detectors then learn their rest threshold); a training-free detector on target
    trials only is not fitted at all. ``predict`` decides each epoch on its last window,
    which ends on the epoch's last sample (a 2 s epoch of 513 samples at 256 Hz is
    decided with a 2 s window), and maps the detected frequency back to its label.

    Parameters
    ----------
    detector : str
        Name of a registered SSVEP detector plugin: ``"ssvep-cca-lr"`` (calibrated),
        ``"ssvep-tdcca"`` (training-free), ``"ssvep-welch"`` (the seed's FFT power).
    freqs : None, sequence of float or mapping
        Frequency in Hz of each class, 0.0 for rest. None: the labels name their
        frequency (see :func:`label_frequency`). A sequence: one frequency per class,
        classes in sorted order (what a ``LabelEncoder`` gives). A mapping: label -> Hz.
    sfreq : float, optional
        Sampling frequency of the epochs in Hz; None takes it from ``mne.Epochs`` (an
        array then raises).
    params : dict, optional
        Further parameters of the detector (e.g. ``{"window": [1.5, 2.0]}``); windows
        must fit in the epochs.

    Attributes
    ----------
    classes_ : ndarray
        The class labels seen at fit, sorted.
    freqs_ : ndarray of float
        Frequency in Hz of each class of ``classes_`` (0.0 = rest).
    detector_ : StreamingDetector
        The detector (fitted when it was calibrated).
    fitted_detector_ : bool
        Whether ``detector_`` was calibrated on the training epochs.
    n_features_in_ : int
        Channels of the training epochs.
    sfreq_ : float
        Sampling frequency used, Hz.

    References
    ----------
    Jayaram, Barachant, "MOABB: trustworthy algorithm benchmarking for BCIs",
    J. Neural Eng. 15(6), 2018 (the framework these pipelines run in).
    """

    def __init__(self, detector="ssvep-cca-lr", freqs=None, sfreq=None, params=None):
        self.detector = detector
        self.freqs = freqs
        self.sfreq = sfreq
        self.params = params

    # ---- input ------------------------------------------------------------------------
    def _epochs(self, X) -> tuple[np.ndarray, float | None]:
        sfreq = None
        if hasattr(X, "get_data") and hasattr(X, "info"):  # mne.Epochs
            sfreq = float(X.info["sfreq"])
        return check_epochs(X, "X"), sfreq

    def _class_freqs(self, classes: np.ndarray) -> np.ndarray:
        if self.freqs is None:
            if np.issubdtype(classes.dtype, np.integer) \
                    and np.array_equal(classes, np.arange(len(classes))):
                raise ValidationError(
                    "y", "labels that name frequencies (or pass freqs)",
                    f"class indices {classes.tolist()} (a LabelEncoder's): pass freqs, one "
                    "frequency per class, or use MOABB with return_epochs=True, "
                    "mne_labels=True")
            return np.array([label_frequency(c) for c in classes])
        if isinstance(self.freqs, Mapping):
            missing = [c for c in classes.tolist() if c not in self.freqs]
            if missing:
                raise ValidationError("freqs", "a frequency for every class label",
                                      f"none for {missing}")
            values = [self.freqs[c] for c in classes.tolist()]
        else:
            try:
                values = list(self.freqs)
            except TypeError:
                raise ValidationError("freqs", "None, a sequence or a mapping of Hz",
                                      self.freqs) from None
            if len(values) != len(classes):
                raise ValidationError("freqs", f"{len(classes)} frequencies, one per class "
                                      f"of {classes.tolist()}", len(values))
        try:
            out = np.array([label_frequency(float(v)) for v in values])
        except (TypeError, ValueError):
            raise ValidationError("freqs", "frequencies in Hz (0.0 = rest)",
                                  self.freqs) from None
        return out

    # ---- scikit-learn -----------------------------------------------------------------
    def fit(self, X, y):
        """Build (and calibrate where needed) the detector on epochs ``X`` with labels ``y``.

        Parameters
        ----------
        X : ndarray (n_trials, n_channels, n_times) or mne.Epochs
            Epochs, in any unit (the detectors are scale-invariant).
        y : array-like (n_trials,)
            Class labels (see ``freqs``).

        Returns
        -------
        self : SSVEPClassifier
        """
        X, sfreq = self._epochs(X)
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != X.shape[0]:
            raise ValidationError("y", f"{X.shape[0]} labels (one per epoch)", y.shape)
        classes, index = np.unique(y, return_inverse=True)
        if classes.size < 2:
            raise ValidationError("y", "at least two classes", classes.tolist())
        freqs = self._class_freqs(classes)
        if np.unique(freqs).size != freqs.size:
            raise ValidationError("freqs", "a distinct frequency per class", freqs.tolist())
        targets = np.sort(freqs[freqs != 0.0])
        if targets.size < 2:
            raise ValidationError("y", "at least two target frequencies besides rest",
                                  freqs.tolist())
        if self.sfreq is not None:
            sfreq = check_positive(self.sfreq, "sfreq")
        if sfreq is None:
            raise ValidationError("sfreq", "the sampling frequency in Hz (or mne.Epochs)",
                                  None)
        params = dict(self.params or {})
        for reserved in ("sfreq", "freqs"):
            if reserved in params:
                raise ValidationError("params", f"detector parameters other than {reserved!r}"
                                      " (set by the classifier)", sorted(params))
        detector = plugins.create("detector", self.detector, sfreq=sfreq,
                                  freqs=tuple(targets.tolist()), **params)
        fit_it = bool(getattr(detector, "requires_fit", False)) or bool((freqs == 0.0).any())
        if fit_it:
            detector.fit(X, freqs[index])
        else:  # training-free: only the epochs' shape is learned, checked by one decision
            detector.predict(X[:1])
        self.classes_ = classes
        self.freqs_ = freqs
        self.detector_ = detector
        self.fitted_detector_ = fit_it
        self.n_features_in_ = int(X.shape[1])
        self.sfreq_ = float(sfreq)
        return self

    def _check_X(self, X) -> np.ndarray:
        check_fitted(self, "detector_")
        X, sfreq = self._epochs(X)
        if X.shape[1] != self.n_features_in_:
            raise ValidationError("X", f"{self.n_features_in_} channels (axis 1), as at fit",
                                  X.shape[1])
        if sfreq is not None and sfreq != self.sfreq_:
            raise ValidationError("X", f"epochs at {self.sfreq_} Hz, as at fit", sfreq)
        return X

    def predict(self, X) -> np.ndarray:
        """The label of each epoch, decided on its last window.

        A detected rest (0.0) maps to the rest class; where there is none (a
        training-free detector fitted on targets only never says rest), it cannot occur.
        """
        X = self._check_X(X)  # first: NotFittedError before any attribute of the fit
        hz = self.detector_.predict(X)
        lookup = dict(zip(self.freqs_.tolist(), range(len(self.classes_))))
        unknown = sorted(set(hz.tolist()) - set(lookup))
        if unknown:  # cannot happen with the bcicore detectors; a plugin may differ
            raise ValidationError("X", f"decisions among {self.freqs_.tolist()} Hz", unknown)
        return self.classes_[[lookup[f] for f in hz.tolist()]]

    @available_if(_has_proba)
    def predict_proba(self, X) -> np.ndarray:
        """Class posteriors ``(n_epochs, n_classes)`` in ``classes_`` order (the calibrated
        detector's posteriors of each epoch's last window)."""
        X = self._check_X(X)
        proba = self.detector_.predict_proba(X)
        # the detector's classes: rest is None (bcicore.protocols), the others in Hz
        hz = [0.0 if c is None else float(c) for c in self.detector_.classes_]
        return proba[:, [hz.index(float(f)) for f in self.freqs_]]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.input_tags.three_d_array = True
        return tags


def moabb_pipelines(freqs=None, sfreq=None, windows=None) -> dict:
    """bcicore's three SSVEP pipelines, named as in ``pipelines/``, for a MOABB evaluation.

    Parameters
    ----------
    freqs, sfreq
        As in :class:`SSVEPClassifier` (None: labels and ``mne.Epochs`` tell).
    windows : dict, optional
        Detector parameters by pipeline name (default: windows for 2 s epochs, MOABB's
        ``interval=[2, 4]`` of ssvep-exo / Kalunga2016).

    Returns
    -------
    dict of str -> sklearn.pipeline.Pipeline
    """
    from sklearn.pipeline import make_pipeline

    params = {
        # each 2 s epoch decided by its last windows, as docs/results/moabb.json measured
        "bcicore ssvep-cca-lr": ("ssvep-cca-lr", {"window": [1.0, 1.25, 1.5],
                                                  "accumulate": False}),
        "bcicore ssvep-tdcca": ("ssvep-tdcca", {"window": [1.5, 2.0]}),
        "bcicore ssvep-welch": ("ssvep-welch", {"window": 1.0, "hop": 0.5, "n_average": 3}),
    }
    for name, extra in (windows or {}).items():
        if name not in params:
            raise ValidationError("windows", f"names among {sorted(params)}", name)
        params[name] = (params[name][0], extra)
    return {name: make_pipeline(SSVEPClassifier(det, freqs=freqs, sfreq=sfreq, params=p))
            for name, (det, p) in params.items()}


# ---------------------------------------------------------------------------------------
# ssvep-exo as MOABB's Kalunga2016, from the local recordings (no download)

#: MOABB's Zenodo record of Kalunga2016 (its files' folder in the MNE_DATA layout).
KALUNGA_RECORD = "2392979"


def kalunga2016_layout(mne_data) -> Path:
    """Folder in which MOABB 1.7.2 looks for Kalunga2016's ``subjectNN_runK_raw.fif``."""
    return Path(mne_data) / "MNE-ssvepexo-data" / "zenodo" / KALUNGA_RECORD


def with_cue_channel(session):
    """A copy of an ssvep-exo-style session's ``raw`` with a ``STI 014`` stim channel
    holding its cue codes at their onsets (1 rest, 2 13 Hz, 3 21 Hz, 4 17 Hz: the
    recordings' codes, which MOABB's Kalunga2016 reads as its ``events``)."""
    import mne

    code_of = {hz: code for code, hz in EXO_EVENT_FREQS.items()}
    raw = session.raw.copy().load_data()
    stim = np.zeros((1, raw.n_times))
    stim[0, session.onsets] = [code_of[float(f)] for f in session.freqs]
    info = mne.create_info(["STI 014"], raw.info["sfreq"], ["stim"])
    raw.add_channels([mne.io.RawArray(stim, info, verbose="error")], force_update_info=True)
    return raw


def prepare_kalunga2016(mne_data, subjects=None, path=None) -> dict[int, list]:
    """Lay ssvep-exo out under ``mne_data`` as MOABB's Kalunga2016 files; no download.

    Each session of :func:`bcicore.io.datasets.load_ssvep_exo` (subject 08 session 1
    left out, as the dataset's authors and MOABB's copy do) becomes
    ``subjectNN_run{K}_raw.fif``: its 8 EEG channels plus a ``STI 014`` stim channel
    holding the cue codes (1 rest, 2 13 Hz, 3 21 Hz, 4 17 Hz, MOABB's ``events``).
    Files already there are kept (delete the folder to rebuild).

    Parameters
    ----------
    mne_data : path-like
        The folder to use as ``MNE_DATA`` (a cache: never the repository).
    subjects : sequence of int, optional
        Subjects (default: every one present).
    path : path-like, optional
        The ``ssvep-exo`` folder (default: found as :func:`bcicore.io.datasets.dataset_path`).

    Returns
    -------
    dict of int -> list of Path
        The run files of each subject.
    """


    folder = kalunga2016_layout(mne_data)
    folder.mkdir(parents=True, exist_ok=True)
    subjects = list(exo_subjects(path) if subjects is None else subjects)
    runs: dict[int, list] = {}
    for subject in subjects:
        runs[subject] = []
        sessions = load_ssvep_exo(subject, path=path)
        for k, session in enumerate(sessions if isinstance(sessions, list) else [sessions],
                                    start=1):
            target = folder / f"subject{subject:02d}_run{k}_raw.fif"
            runs[subject].append(target)
            if target.is_file():
                continue
            raw = with_cue_channel(session)
            tmp = target.with_name(target.stem + ".part_raw.fif")
            raw.save(tmp, overwrite=True, verbose="error")
            tmp.replace(target)
    return runs


def local_kalunga2016(mne_data, subjects=None):
    """MOABB's ``Kalunga2016`` dataset reading the runs that :func:`prepare_kalunga2016`
    laid out (it never downloads: a missing file raises).

    MOABB's own class asks for 3 runs of subject 07 (the third is a copy of subject 03's
    second session) and for subjects 09-12, which are not in the local data; this
    subclass lists the runs present, everything else (events, interval, code) is
    MOABB's.
    """
    import os

    from moabb.datasets import Kalunga2016

    folder = kalunga2016_layout(mne_data)
    os.environ["MNE_DATA"] = str(mne_data)
    os.environ["MNE_DATASETS_SSVEPEXO_PATH"] = str(mne_data)

    class Local(Kalunga2016):
        __doc__ = Kalunga2016.__doc__
        nemar_id = None  # MOABB would otherwise try to fetch the NEMAR copy first

        def data_path(self, subject, path=None, force_update=False, update_path=None,
                      verbose=None):
            files = sorted(folder.glob(f"subject{subject:02d}_run*_raw.fif"))
            if not files:
                raise ValidationError("subject", f"a subject laid out in {folder} "
                                      "(prepare_kalunga2016)", subject)
            return [str(f) for f in files]

    present = sorted({int(f.name[7:9]) for f in folder.glob("subject*_run*_raw.fif")})
    # MOABB wants a dataset's class name to abbreviate its code: keep MOABB's name
    Local.__name__ = Local.__qualname__ = "Kalunga2016"
    dataset = Local()
    dataset.subject_list = list(present if subjects is None else subjects)
    return dataset
