"""DTW: numba vs numpy, dtaidistance parity, path properties, alignment, bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bcicore.errors import ValidationError
from bcicore.learners import align_demonstrations, dtw_path
from bcicore.learners.dtw import _dtw_diagonals, _dtw_rows, dtw_path_numpy


@pytest.mark.parametrize("metric", ["euclidean", "sqeuclidean"])
@pytest.mark.parametrize("n,m,w", [(30, 41, None), (50, 50, 4), (37, 20, 3), (1, 6, None),
                                   (90, 70, 30), (64, 64, 24), (5, 80, None), (80, 1, None)])
def test_matches_numpy_reference(metric, n, m, w):
    rng = np.random.default_rng(n + m)
    a, b = rng.normal(size=(n, 2)).cumsum(0), rng.normal(size=(m, 2)).cumsum(0)
    c1, p1 = dtw_path(a, b, w, metric)
    c2, p2 = dtw_path_numpy(a, b, w, metric)
    assert abs(c1 - c2) < 1e-10
    np.testing.assert_array_equal(p1, p2)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(1, 3), st.integers(0, 45),
       st.booleans(), st.booleans(), st.integers(0, 2**32 - 1))
def test_row_and_diagonal_kernels_are_bit_identical(n, m, d, w, squared, ties, seed):
    # the dispatcher picks one kernel by band width; both must give the same cost and path
    # to the bit, ties included (small integers make many equal costs)
    rng = np.random.default_rng(seed)
    if ties:
        a, b = (rng.integers(0, 3, size=(k, d)).astype(float) for k in (n, m))
    else:
        a, b = (rng.normal(size=(k, d)).cumsum(0) for k in (n, m))
    w = max(w, abs(n - m))
    c1, p1 = _dtw_rows(a, b, w, squared)
    c2, p2 = _dtw_diagonals(a, b, w, squared)
    assert c1 == c2 or (np.isnan(c1) and np.isnan(c2))
    np.testing.assert_array_equal(p1, p2)
    c3, p3 = dtw_path_numpy(a, b, w, "sqeuclidean" if squared else "euclidean")
    np.testing.assert_array_equal(p1, p3)
    assert abs(c1 - c3) <= 1e-10 * max(1.0, c3)


def test_matches_dtaidistance_c():
    from dtaidistance import dtw_ndim

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(120, 3)).cumsum(0), rng.normal(size=(90, 3)).cumsum(0)
    path, dist = dtw_ndim.warping_path(a, b, include_distance=True, use_c=True)
    cost, ours = dtw_path(a, b, metric="sqeuclidean")
    assert abs(np.sqrt(cost) - dist) < 1e-9
    np.testing.assert_array_equal(ours, np.array(path))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)),
              elements=st.floats(-10, 10)),
       arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)),
              elements=st.floats(-10, 10)))
def test_path_properties(a, b):
    cost, p = dtw_path(a, b)
    assert tuple(p[0]) == (0, 0) and tuple(p[-1]) == (len(a) - 1, len(b) - 1)
    steps = np.diff(p, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(1) >= 1).all()
    local = np.linalg.norm(a[p[:, 0]] - b[p[:, 1]], axis=1).sum()
    assert abs(local - cost) <= 1e-9 * max(1.0, cost)
    assert abs(dtw_path(b, a)[0] - cost) <= 1e-9 * max(1.0, cost)  # symmetric


def test_align_recovers_time_warp():
    t = np.linspace(0, 1, 200)
    base = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)])
    warped = [np.column_stack([np.sin(2 * np.pi * t**p), np.cos(2 * np.pi * t**p)])
              for p in (0.8, 1.25)]
    aligned, ref = align_demonstrations([base] + warped, reference=0)
    assert ref == 0 and aligned.shape == (3, 200, 2)
    assert np.abs(aligned[1:] - base).max() < 0.1
    assert np.abs(np.array(warped) - base).max() > 0.3  # raw demos do disagree
    _, med = align_demonstrations([base] + warped)
    assert med == 0  # the un-warped demo is the medoid


def test_bad_input():
    with pytest.raises(ValidationError, match="columns"):
        dtw_path(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValidationError, match="finite"):
        dtw_path(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValidationError, match="window"):
        dtw_path(np.zeros(3), np.zeros(3), window=-1)
    with pytest.raises(ValidationError, match=r"demos\[1\]"):
        align_demonstrations([np.zeros((4, 2)), np.zeros((1, 2))])
    with pytest.raises(ValidationError, match="demos"):
        align_demonstrations([])
    with pytest.raises(ValidationError, match="reference"):
        align_demonstrations([np.zeros((4, 2))] * 2, reference=5)
