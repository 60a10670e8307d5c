"""Input checks for the whole core: every failure names the argument, the expectation and
the value received (:class:`bcicore.errors.ValidationError`).

scikit-learn is imported inside the few checks that use it, so that importing this module
(and everything that only needs the plain checks) stays cheap.
"""

from __future__ import annotations

import math
import numbers
import warnings
from typing import Any, Literal, overload

import numpy as np

from .errors import InputTypeError, NotFittedError, ValidationError

__all__ = ["as_array", "as_list", "is_real", "check_positive", "check_nonnegative",
           "check_fraction", "check_number", "check_band", "check_numbers", "check_option",
           "check_bool", "check_random_state", "check_params", "check_int", "check_fitted",
           "as_2d", "check_xy", "check_more_xy", "check_format", "array_to_list", "check_epochs",
           "check_labelled_epochs", "check_labels", "check_channels", "n_features_in"]


def as_list(value: Any, argument: str, expected: str = "a sequence") -> list:
    """``value`` as a list (None gives an empty one); a scalar or string raises."""
    if value is None:
        return []
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise ValidationError(argument, expected, type(value).__name__)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        raise ValidationError(argument, expected, "a 0-d array")
    return list(value)


#: Largest magnitude :func:`as_2d` accepts: the square of anything larger overflows.
MAX_MAGNITUDE = 1e150


def as_array(value: Any, argument: str, dtype: Any = None) -> np.ndarray:
    """``np.asarray(value, dtype)`` that names ``argument`` when no array can be made.

    Ragged nested sequences, strings where numbers are expected and complex values
    converted to real ones raise :class:`ValidationError`; elements of a type that is no
    number at all (a dict) raise :class:`InputTypeError` (also a ``TypeError``).
    """
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged: "inhomogeneous shape"
        raise ValidationError(argument, "a rectangular array (not a ragged sequence)",
                              str(exc).split(". ")[0]) from None
    if dtype is None or arr.dtype == dtype:
        return arr
    if np.iscomplexobj(arr) and not np.issubdtype(np.dtype(dtype), np.complexfloating):
        raise ValidationError(argument, "real numbers (complex data not supported)",
                              str(arr.dtype))
    try:
        return arr.astype(dtype)
    except TypeError as exc:
        raise InputTypeError(argument, "an array of numbers", str(exc)) from None
    except ValueError as exc:
        raise ValidationError(argument, "an array of numbers", str(exc)) from None


def as_2d(X: Any, argument: str, min_rows: int = 1, n_cols: int | None = None,
          owner: str = "the_model") -> np.ndarray:
    """``X`` as a finite float64 C-contiguous 2-D array (1-D is read as one column)."""
    if hasattr(X, "tocsr") or hasattr(X, "toarray"):
        raise ValidationError(argument, "a dense array (sparse input is not supported)",
                              type(X).__name__)
    raw = as_array(X, argument)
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
    big = float(np.abs(arr).max()) if arr.size else 0.0
    if big > MAX_MAGNITUDE:  # squares and distances of such values overflow to inf
        raise ValidationError(argument, f"values of magnitude <= {MAX_MAGNITUDE:g}", big)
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


def check_nonnegative(value: Any, argument: str) -> float:
    """A finite float >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            np.isfinite(float(value)) and float(value) >= 0):
        raise ValidationError(argument, "a finite number >= 0", value)
    return float(value)


def check_fraction(value: Any, argument: str, of: str = "the thresholds") -> float:
    """A float in (0, 1]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            0 < float(value) <= 1):
        raise ValidationError(argument, f"a fraction of {of} in (0, 1]", value)
    return float(value)


@overload
def check_number(value: Any, argument: str, low: float = ..., high: float = ..., *,
                 low_open: bool = ..., high_open: bool = ...,
                 allow_none: Literal[False] = ..., allow_inf: bool = ...) -> float: ...


@overload
def check_number(value: Any, argument: str, low: float = ..., high: float = ..., *,
                 low_open: bool = ..., high_open: bool = ...,
                 allow_none: bool = ..., allow_inf: bool = ...) -> float | None: ...


def check_number(value: Any, argument: str, low: float = -np.inf, high: float = np.inf, *,
                 low_open: bool = False, high_open: bool = False,
                 allow_none: bool = False, allow_inf: bool = False) -> float | None:
    """A real number (not a bool, string or array) in ``[low, high]`` as a float.

    ``low_open`` / ``high_open`` exclude the bound; NaN is always refused, infinities
    unless ``allow_inf``; ``None`` passes through when ``allow_none``.
    """
    if value is None and allow_none:
        return None
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    expected = ("a finite number" if not allow_inf else "a number") + (
        f" in {lo}{low:g}, {high:g}{hi}" if np.isfinite(low) or np.isfinite(high) else "")
    if allow_none:
        expected += " or None"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(argument, expected, value)
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ValidationError(argument, expected, value)
    if v < low or v > high or (low_open and v == low) or (high_open and v == high):
        raise ValidationError(argument, expected, value)
    return v


def check_numbers(value: Any, argument: str, low: float = -np.inf, high: float = np.inf, *,
                  integer: bool = False, min_len: int = 1, distinct: bool = False,
                  low_open: bool = False, allow_none_items: bool = False) -> tuple:
    """A non-empty sequence (not a string) of numbers in range, as a tuple.

    Integers (``integer=True``) come back as ints, other values as floats; items may be
    None with ``allow_none_items``.
    """
    kind = "integers" if integer else "numbers"
    bounds = "" if not (np.isfinite(low) or np.isfinite(high)) else (
        f" in {'(' if low_open else '['}{low:g}, {high:g}]")
    expected = f"a sequence of at least {min_len} {kind}{bounds}" + (
        " (distinct)" if distinct else "")
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__iter__") or (
            isinstance(value, np.ndarray) and value.ndim != 1):
        raise ValidationError(argument, expected, value)
    items = list(value)
    out: list = []
    for item in items:
        if item is None and allow_none_items:
            out.append(None)
            continue
        if integer:
            if isinstance(item, bool) or not isinstance(item, numbers.Integral) or not (
                    low <= int(item) <= high) or (low_open and int(item) == low):
                raise ValidationError(argument, expected, value)
            out.append(int(item))
        else:
            out.append(check_number(item, argument, low, high, low_open=low_open)
                       if isinstance(item, numbers.Real) and not isinstance(item, bool)
                       else _refuse(argument, expected, value))
    if len(out) < min_len:
        raise ValidationError(argument, expected, value)
    if distinct and len(set(out)) != len(out):
        raise ValidationError(argument, expected, value)
    return tuple(out)


def check_band(value: Any, argument: str, sfreq: float) -> tuple:
    """A ``(low, high)`` pass band in Hz (None = open edge), ``0 < low < high < sfreq/2``."""
    nyq = sfreq / 2
    expected = f"a (low, high) band in Hz, 0 < low < high < Nyquist {nyq:g} (None = open)"
    band = check_numbers(value, argument, 0.0, nyq, low_open=True, allow_none_items=True)
    if len(band) != 2 or nyq in band or (None not in band and not band[0] < band[1]):
        raise ValidationError(argument, expected, value)
    return band


def check_random_state(value: Any, argument: str = "random_state") -> Any:
    """None, an integer seed in [0, 2**32) or a numpy Generator / RandomState."""
    if value is None or isinstance(value, np.random.Generator | np.random.RandomState):
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not (
            0 <= int(value) < 2**32):
        raise ValidationError(argument, "None, an integer seed in [0, 2**32) or a numpy "
                              "Generator", value)
    return int(value)


#: Checks of the parameters shared by several plugins, by name: ``check_params`` applies
#: the ones an estimator has (one place, so one name means one rule everywhere).
PARAM_CHECKS: dict[str, Any] = {
    "sfreq": lambda v, a: check_number(v, a, 0.0, 1e6, low_open=True),
    "l_freq": lambda v, a: check_number(v, a, 0.0),
    "h_freq": lambda v, a: check_number(v, a, 0.0, low_open=True),
    "decim": lambda v, a: check_int(v, a, 1, 10_000),
    "n_filters": lambda v, a: check_int(v, a, 1, 10_000),
    "weight": lambda v, a: check_option(v, a, ("hard", "smooth")),
    "C": lambda v, a: check_number(v, a, 0.0, low_open=True),
    "clip": lambda v, a: check_number(v, a, 0.0, low_open=True, allow_none=True),
    "window": lambda v, a: check_number(v, a, 0.0, low_open=True, allow_none=True),
    "n_sd": lambda v, a: check_number(v, a, 0.0, low_open=True),
    "alphas": lambda v, a: check_numbers(v, a, 0.0, low_open=True),
    "eta0_factors": lambda v, a: check_numbers(v, a, 0.0, low_open=True),
    "cv": lambda v, a: check_int(v, a, 2, 10_000),
    "n_epochs": lambda v, a: check_int(v, a, 1, 100_000),
    "random_state": check_random_state,
    "weight_step": lambda v, a: check_number(v, a, 0.0, 1.0, low_open=True, allow_none=True),
}


def check_params(est: Any, names: Any = None) -> None:
    """Validate ``est``'s parameters that have a rule in :data:`PARAM_CHECKS`."""
    params = est.get_params(deep=False)
    for name in (params if names is None else names):
        if name in PARAM_CHECKS:
            PARAM_CHECKS[name](params[name], name)


def _refuse(argument: str, expected: str, value: Any):
    raise ValidationError(argument, expected, value)


def check_option(value: Any, argument: str, options: Any) -> Any:
    """One of ``options`` (compared by equality; unhashable values are refused)."""
    options = list(options)
    try:
        ok = any(value == o and type(value) is type(o) or value is o for o in options)
    except Exception:  # an array compared to a string, ...
        ok = False
    if not ok:
        raise ValidationError(argument, f"one of {options}", value)
    return value


def check_bool(value: Any, argument: str) -> bool:
    """True or False (numpy bools too; not 0/1, strings or None)."""
    if not isinstance(value, bool | np.bool_):
        raise ValidationError(argument, "True or False", value)
    return bool(value)


def check_int(value: Any, argument: str, minimum: int = 1,
              maximum: int | None = None) -> int:
    """An integer >= ``minimum`` (and <= ``maximum`` when given)."""
    expected = f"an integer >= {minimum}" + ("" if maximum is None else f" and <= {maximum}")
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValidationError(argument, expected, value)
    if int(value) < minimum or (maximum is not None and int(value) > maximum):
        raise ValidationError(argument, expected, value)
    return int(value)


def check_fitted(est: Any, attribute: str) -> None:
    """Raise :class:`NotFittedError` if ``est`` lacks the learned ``attribute``."""
    if not hasattr(est, attribute):
        raise NotFittedError(
            f"This {type(est).__name__} instance is not fitted yet. Call 'fit' with "
            "appropriate arguments before using this estimator."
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




def is_real(value) -> bool:
    """True for a finite real number (not a bool, string or array)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    try:  # a Python int beyond float64 is no usable number either
        return math.isfinite(float(value))
    except OverflowError:
        return False


def check_epochs(X, name: str = "X", allow_2d: bool = False) -> np.ndarray:
    """Epochs as float64 ``(n_epochs, n_channels, n_times)``.

    A 2-D array raises: ``(n, m)`` could be n single-channel epochs of m samples or n
    flattened multi-channel epochs, and guessing wrong gives a model that runs but means
    nothing. ``allow_2d=True`` reads it as single-channel epochs (for internal callers
    that know they hold one derivation); flattened data goes through
    :class:`bcicore.p300.EpochsFromFlat`.
    """
    if hasattr(X, "get_data") and hasattr(X, "events"):  # mne.Epochs
        X = X.get_data()
    if X is None:
        raise ValidationError(name, "an array of epochs", None)
    if not (hasattr(X, "tocsr") or hasattr(X, "toarray")):
        raw = as_array(X, name)
        if raw.ndim == 0:
            raise ValidationError(name, "a 3-D (n_epochs, n_channels, n_times) array",
                                  f"a scalar {raw!r}")
    from sklearn.utils import check_array
    try:  # scikit-learn's own checks: sparse, complex, object, empty (their wording kept)
        arr = check_array(X, dtype=np.float64, allow_nd=True, ensure_all_finite=False,
                          ensure_2d=False, input_name=name)
    except TypeError as exc:  # a non-numeric element: Python's TypeError names it
        raise InputTypeError(name, "an array of numbers", str(exc)) from None
    except ValueError as exc:
        raise ValidationError(name, "a dense real numeric array of epochs", str(exc)) from None
    if arr.ndim == 1:
        raise ValidationError(name, "a 3-D (n_epochs, n_channels, n_times) array",
                              f"a 1-D array of shape {arr.shape}: Reshape your data, e.g. "
                              "X[None, None] for a single single-channel epoch")
    if arr.ndim == 2 and not allow_2d:
        raise ValidationError(name, "a 3-D (n_epochs, n_channels, n_times) array",
                              f"a 2-D array of shape {arr.shape}: for single-channel "
                              "epochs pass X[:, None, :]; for flattened epochs wrap the "
                              "estimator in bcicore.p300.EpochsFromFlat")
    if arr.ndim == 2 and arr.shape[1] == 0:
        raise ValidationError(name, "at least one sample per epoch",
                              f"0 feature(s) (shape={arr.shape}) while a minimum of 1 is "
                              "required.")
    if arr.ndim == 2:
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
    from sklearn.exceptions import DataConversionWarning
    from sklearn.utils.multiclass import type_of_target

    arr = as_array(y, name)
    if np.iscomplexobj(arr):
        raise ValidationError(name, "real class labels (complex data not supported)",
                              str(arr.dtype))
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
    try:
        classes, index = np.unique(arr, return_inverse=True)
    except TypeError:  # an object array mixing types that do not compare (1, "x", None)
        raise ValidationError(name, "class labels of one type (numbers or strings)",
                              "labels of mixed types") from None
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



def n_features_in(X_raw) -> int:
    """Size of axis 1 as scikit-learn counts features (channels, or samples for 2-D)."""
    shape = np.asarray(X_raw).shape
    return int(shape[1]) if len(shape) >= 2 else 1


def check_channels(est, X: np.ndarray, X_raw=None) -> None:
    """The epoch shape (channels, samples) seen at fit must match at transform time.

    The message names the axis that differs, so it never reads "expected 8 ... got 8".
    """
    n_ch, n_t = est.n_channels_, est.n_times_
    if X.shape[1] == n_ch and X.shape[2] == n_t:
        return
    wrong = []
    if X.shape[1] != n_ch:
        wrong.append(f"{X.shape[1]} channels instead of {n_ch}")
    if X.shape[2] != n_t:
        wrong.append(f"{X.shape[2]} samples per epoch instead of {n_t}")
    raise ValidationError(
        "X", f"epochs of {n_ch} channels x {n_t} samples, as at fit of "
        f"{type(est).__name__}", f"shape {tuple(X.shape)}: " + " and ".join(wrong))


def check_labelled_epochs(X, y) -> tuple[np.ndarray, np.ndarray]:
    """Validate training epochs ``(n_trials, n_channels, n_times)`` and labels ``(n_trials,)``."""
    X = as_array(X, "X")
    if X.ndim != 3:
        raise ValidationError("X", "a 3-D array (n_trials, n_channels, n_times)", X.shape)
    if not (np.issubdtype(X.dtype, np.floating) or np.issubdtype(X.dtype, np.integer)):
        raise ValidationError("X", "a real numeric dtype", str(X.dtype))
    X = X.astype(np.float64, copy=False)
    if not np.all(np.isfinite(X)):
        raise ValidationError("X", "finite values", "NaN or inf")
    y = as_array(y, "y", np.float64).ravel()
    if y.shape[0] != X.shape[0]:
        raise ValidationError("y", f"{X.shape[0]} labels (one per trial in X)", y.shape[0])
    if np.unique(y).size < 2:
        raise ValidationError("y", "at least two classes", np.unique(y).tolist())
    return X, y

