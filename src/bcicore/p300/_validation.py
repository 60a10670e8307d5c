"""Input checks shared by the P300 estimators (3-D epochs, labels)."""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.exceptions import DataConversionWarning
from sklearn.utils import check_array
from sklearn.utils.multiclass import type_of_target

from ..errors import NotFittedError, ValidationError


def is_real(value) -> bool:
    """True for a finite real number (not a bool, string or array)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    return bool(np.isfinite(value))


def check_epochs(X, name: str = "X", allow_2d: bool = True) -> np.ndarray:
    """Epochs as float64 ``(n_epochs, n_channels, n_times)``.

    2-D input ``(n_epochs, n_times)`` is read as single-channel epochs, which keeps the
    estimators usable on one derivation and on scikit-learn's generic 2-D test data.
    """
    if hasattr(X, "get_data") and hasattr(X, "events"):  # mne.Epochs
        X = X.get_data()
    if X is None:
        raise ValidationError(name, "an array of epochs", None)
    try:  # scikit-learn's own checks: sparse, complex, object, empty (their wording kept)
        arr = check_array(X, dtype=np.float64, allow_nd=True, ensure_all_finite=False,
                          ensure_2d=False, input_name=name)
    except TypeError:
        raise  # a non-numeric element: Python's TypeError names it
    except ValueError as exc:
        raise ValidationError(name, "a dense real numeric array of epochs", str(exc)) from None
    if arr.ndim == 1:
        raise ValidationError(name, "a 3-D (n_epochs, n_channels, n_times) array",
                              f"a 1-D array of shape {arr.shape}: Reshape your data, e.g. "
                              "X[None] for a single epoch")
    if arr.ndim == 2 and arr.shape[1] == 0:
        raise ValidationError(name, "at least one sample per epoch",
                              f"0 feature(s) (shape={arr.shape}) while a minimum of 1 is "
                              "required.")
    if arr.ndim == 2 and allow_2d:
        arr = arr[:, None, :]
    if arr.ndim != 3:
        raise ValidationError(name, "a 3-D (n_epochs, n_channels, n_times) array", arr.shape)
    if arr.shape[0] < 1 or arr.shape[1] < 1 or arr.shape[2] < 1:
        raise ValidationError(name, "at least 1 epoch, 1 channel and 1 sample", arr.shape)
    if not np.isfinite(arr).all():
        n_bad = int((~np.isfinite(arr)).any(axis=(1, 2)).sum())
        raise ValidationError(name, "finite values (no NaN or inf)",
                              f"{n_bad} epochs with NaN or inf")
    return arr


def check_labels(y, n: int, name: str = "y", multiclass: bool = False):
    """Binary labels of length ``n``; returns (classes, y as 0/1 with 1 = classes[1]).

    With ``multiclass``, any number >= 2 of classes is allowed and the second value is the
    class index of each label.
    """
    if y is None:
        raise ValidationError(name, "labels (0 = non-target, 1 = target)",
                              "None: this estimator requires y to be passed, but the "
                              "target y is None")
    arr = np.asarray(y)
    if arr.ndim == 2 and arr.shape[1] == 1:
        warnings.warn("A column-vector y was passed when a 1d array was expected; it is "
                      "ravelled.", DataConversionWarning, stacklevel=3)
        arr = arr.ravel()
    if arr.ndim != 1:
        raise ValidationError(name, "a 1-D array of labels", arr.shape)
    if arr.shape[0] != n:
        raise ValidationError(name, f"{n} labels, one per epoch of X", arr.shape[0])
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ValidationError(name, "finite labels (no NaN or inf)", "NaN/inf")
    if arr.dtype.kind in "fc" and type_of_target(arr) == "continuous":
        raise ValidationError(name, "class labels", "Unknown label type: continuous")
    classes, index = np.unique(arr, return_inverse=True)
    if classes.size < 2:
        raise ValidationError(name, "two classes (target and non-target)",
                              f"one class only: {classes.tolist()}")
    if multiclass:
        return classes, index
    if classes.size > 2:
        raise ValidationError(name, "two classes (target and non-target)",
                              f"{classes.size} classes {classes[:5].tolist()}: Only binary "
                              "classification is supported")
    return classes, (arr == classes[1]).astype(np.float64)


def check_fitted(est, attr: str) -> None:
    if not hasattr(est, attr):
        raise NotFittedError(
            f"This {type(est).__name__} instance is not fitted yet. Call 'fit' with "
            "appropriate arguments before using this estimator."
        )


def n_features_in(X_raw) -> int:
    """Size of axis 1 as scikit-learn counts features (channels, or samples for 2-D)."""
    shape = np.asarray(X_raw).shape
    return int(shape[1]) if len(shape) >= 2 else 1


def check_channels(est, X: np.ndarray, X_raw=None) -> None:
    """The number of channels/samples seen at fit must match at transform time."""
    if X.shape[1] != est.n_channels_ or X.shape[2] != est.n_times_:
        n_in = n_features_in(X_raw) if X_raw is not None else X.shape[1]
        raise ValidationError(
            "X", f"epochs of {est.n_channels_} channels x {est.n_times_} samples as at fit",
            f"shape {X.shape} (X has {n_in} features, but {type(est).__name__} is "
            f"expecting {est.n_features_in_} features as input)")
