"""Input checks shared by the P300 estimators (3-D epochs, labels)."""

from __future__ import annotations

import numpy as np

from ..errors import NotFittedError, ValidationError


def check_epochs(X, name: str = "X", allow_2d: bool = True) -> np.ndarray:
    """Epochs as float64 ``(n_epochs, n_channels, n_times)``.

    2-D input ``(n_epochs, n_times)`` is read as single-channel epochs, which keeps the
    estimators usable on one derivation and on scikit-learn's generic 2-D test data.
    """
    if hasattr(X, "get_data") and hasattr(X, "events"):  # mne.Epochs
        X = X.get_data()
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, "a numeric array of epochs", type(X).__name__) from exc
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


def check_labels(y, n: int, name: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """Binary labels of length ``n``; returns (classes, y as 0/1 with 1 = classes[1])."""
    if y is None:
        raise ValidationError(name, "labels (0 = non-target, 1 = target)", None)
    arr = np.asarray(y)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr.ravel()
    if arr.ndim != 1:
        raise ValidationError(name, "a 1-D array of labels", arr.shape)
    if arr.shape[0] != n:
        raise ValidationError(name, f"{n} labels, one per epoch of X", arr.shape[0])
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ValidationError(name, "finite labels (no NaN or inf)", "NaN/inf")
    classes = np.unique(arr)
    if classes.size < 2:
        raise ValidationError(name, "two classes (target and non-target)",
                              f"only class {classes.tolist()}")
    if classes.size > 2:
        raise ValidationError(name, "two classes (target and non-target)",
                              f"{classes.size} classes {classes[:5].tolist()}")
    return classes, (arr == classes[1]).astype(np.float64)


def check_fitted(est, attr: str) -> None:
    if not hasattr(est, attr):
        raise NotFittedError(
            f"This {type(est).__name__} instance is not fitted yet. Call 'fit' with "
            "appropriate arguments before using this estimator."
        )


def check_channels(est, X: np.ndarray) -> None:
    """The number of channels/samples seen at fit must match at transform time."""
    if X.shape[1] != est.n_channels_ or X.shape[2] != est.n_times_:
        raise ValidationError(
            "X", f"epochs of {est.n_channels_} channels x {est.n_times_} samples as at fit "
            f"(X has {X.shape[1]} features, but {type(est).__name__} is expecting "
            f"{est.n_features_in_} features as input)", X.shape)
