"""Hypothesis strategies of junk input shared by the fuzz suites (test_fuzz*.py)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays

_DTYPES = [np.float64, np.float32, np.int8, np.int16, np.int64, np.uint8, np.bool_,
           np.complex128]


def _specials(dtype):
    """Non-finite, huge, subnormal and ordinary values, each exactly representable in
    ``dtype``: hypothesis (since 6.17x) refuses an array element that the dtype would
    round (1e30 or 1e-300 into float32) with ``InvalidArgument`` rather than a failing
    example, so every constant is cast to the dtype before it is offered."""
    info = np.finfo(dtype)
    values = [np.nan, np.inf, -np.inf, 0.0, 1e30, -float(info.max),
              float(info.smallest_subnormal), 5.0]
    return st.sampled_from([float(dtype(v)) if np.isfinite(v) and abs(v) <= info.max else v
                            for v in values])


def _filled(dtype, shape):
    """Arrays of ``shape``: random values, one constant, or specials mixed in."""
    if dtype == np.complex128:
        return arrays(dtype, shape)
    if np.issubdtype(dtype, np.floating):
        special = _specials(dtype)
        elements = st.one_of(st.floats(-2.0**-10, 2.0**-10, width=32), special,
                             st.floats(allow_nan=True, allow_infinity=True, width=32))
        return st.one_of(arrays(dtype, shape, elements=elements),
                         arrays(dtype, shape, elements=st.floats(-2.0**-13, 2.0**-13, width=32)),
                         special.map(lambda v: np.full(shape, v, dtype=dtype)))
    return arrays(dtype, shape)


def _near(hint):
    """Arrays of the hinted shape, or with one axis changed, or one axis more/less."""
    def variants(shape):
        out = [shape, shape[:-1], (*shape, 2), (1, *shape)]
        for i in range(len(shape)):
            for size in (0, 1, shape[i] + 3):
                out.append((*shape[:i], size, *shape[i + 1:]))
        return out

    return st.sampled_from(variants(tuple(hint))).flatmap(
        lambda shape: st.sampled_from(_DTYPES).flatmap(lambda dt: _filled(dt, shape)))


_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3),
                     st.complex_numbers(max_magnitude=1e3))
_RAGGED = st.one_of(
    st.lists(st.lists(st.floats(allow_nan=True), max_size=4), min_size=1, max_size=4),
    st.lists(st.lists(st.lists(st.integers(-3, 3), max_size=3), max_size=3), max_size=3),
    st.lists(st.one_of(st.floats(), st.text(max_size=2), st.none()), max_size=4),
    st.just([]), st.just([[]]), st.just([np.zeros(3), np.zeros((2, 2))]),
)
_ANY_ARRAY = st.sampled_from(_DTYPES).flatmap(
    lambda dt: arrays(dt, array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6)))


def junk(hint=None):
    """Anything a user might pass where an array is expected."""
    options = [_SCALARS, _RAGGED, _ANY_ARRAY,
               st.just(np.array([["a", "b"], ["c", "d"]])),
               st.just(np.array([1.0, "x", None], dtype=object))]
    if hint is not None:
        options += [_near(hint)] * 4
    return st.one_of(options)
