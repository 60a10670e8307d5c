"""Input checks shared by the learners: every failure names argument, expectation, value."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from ..errors import NotFittedError, ValidationError

__all__ = ["as_2d", "check_positive", "check_int", "check_fitted", "check_xy", "check_more_xy",
           "check_format"]


def as_2d(X: Any, argument: str, min_rows: int = 1, n_cols: int | None = None,
          owner: str = "the_model") -> np.ndarray:
    """``X`` as a finite float64 C-contiguous 2-D array (1-D is read as one column)."""
    if hasattr(X, "tocsr") or hasattr(X, "toarray"):
        raise ValidationError(argument, "a dense array (sparse input is not supported)",
                              type(X).__name__)
    raw = np.asarray(X)
    if np.iscomplexobj(raw):
        raise ValidationError(argument, "real numbers (Complex data not supported)",
                              raw.dtype)
    try:
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError):
        raise ValidationError(argument, "a numeric array", f"dtype {raw.dtype}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValidationError(argument, "a 2-D array (n_samples, n_features)", arr.shape)
    if arr.shape[0] < min_rows:
        raise ValidationError(argument, f"at least {min_rows} samples (rows)",
                              f"n_samples = {arr.shape[0]}, shape {arr.shape}")
    if arr.shape[1] < 1:
        raise ValidationError(argument, "at least 1 feature (column)",
                              f"0 feature(s) (shape={arr.shape}) while a minimum of 1 is "
                              "required")
    if n_cols is not None and arr.shape[1] != n_cols:
        raise ValidationError(argument, f"{n_cols} columns (as in fit)",
                              f"X has {arr.shape[1]} features, but {owner} is expecting "
                              f"{n_cols} features as input")
    if not np.isfinite(arr).all():
        n_bad = int(arr.size - np.isfinite(arr).sum())
        raise ValidationError(argument, "finite values (no NaN/inf)", f"{n_bad} non-finite")
    return np.ascontiguousarray(arr)


def check_xy(X: Any, Y: Any, min_rows: int = 2) -> tuple[np.ndarray, np.ndarray, bool]:
    """Validate a training pair; returns X, Y as 2-D and whether Y was 1-D."""
    Xa = as_2d(X, "X", min_rows=min_rows)
    if Y is None:
        raise ValidationError("y", "targets: this model requires y to be passed, but the "
                              "target y is None", None)
    Ya = as_2d(Y, "Y", min_rows=min_rows)
    y_was_1d = np.asarray(Y).ndim == 1
    if Ya.shape[0] != Xa.shape[0]:
        raise ValidationError("Y", f"{Xa.shape[0]} rows (as X)", Ya.shape)
    return Xa, Ya, y_was_1d


def check_positive(value: Any, argument: str) -> float:
    """A finite strictly positive float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(argument, "a positive number", value)
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValidationError(argument, "a finite number > 0", value)
    return v


def check_int(value: Any, argument: str, minimum: int = 1) -> int:
    """An integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValidationError(argument, f"an integer >= {minimum}", value)
    if int(value) < minimum:
        raise ValidationError(argument, f"an integer >= {minimum}", value)
    return int(value)


def check_fitted(est: Any, attribute: str) -> None:
    """Raise :class:`NotFittedError` if ``est`` lacks the learned ``attribute``."""
    if not hasattr(est, attribute):
        raise NotFittedError(
            f"{type(est).__name__} is not fitted yet: call fit(...) before this method"
        )


def array_to_list(a: np.ndarray) -> list:
    """JSON-ready nested lists (floats keep full precision through ``repr``)."""
    return np.asarray(a, dtype=np.float64).tolist()


def check_more_xy(X: Any, Y: Any, n_features: int, n_outputs: int,
                  owner: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate data added by ``partial_fit``: as many columns and outputs as in ``fit``."""
    Xn, Yn, _ = check_xy(X, Y, min_rows=1)
    if Xn.shape[1] != n_features:
        raise ValidationError("X", f"{n_features} columns (as in fit)",
                              f"X has {Xn.shape[1]} features, but {owner} is expecting "
                              f"{n_features} features as input")
    if Yn.shape[1] != n_outputs:
        raise ValidationError("y", f"{n_outputs} outputs (as in fit)", Yn.shape)
    return Xn, Yn


def check_format(data: Any, fmt: str) -> dict:
    """``data`` as written by a learner's ``to_dict`` with format tag ``fmt``."""
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise ValidationError("data", f"a dict with format {fmt!r}",
                              data.get("format") if isinstance(data, dict) else data)
    return data
