"""Ring buffer and the numba spectral kernels against their numpy references."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from bcicore.errors import ValidationError
from bcicore.signal.buffer import RingBuffer
from bcicore.signal.moments import lagged_moments_blas
from bcicore.signal.spectral import (
    dft_tables,
    lagged_moments_reference,
    segment_power,
    segment_power_reference,
    welch_scale,
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=20), st.integers(1, 50))
def test_ring_buffer_keeps_the_newest_samples_in_order(sizes, capacity):
    buf = RingBuffer(2, capacity)
    rng = np.random.default_rng(len(sizes) + capacity)
    history = np.zeros((2, 0))
    for n in sizes:
        chunk = rng.standard_normal((2, n))
        buf.write(chunk)
        history = np.concatenate([history, chunk], axis=1)
    k = min(capacity, history.shape[1])
    np.testing.assert_array_equal(buf.latest(k), history[:, -k:])
    assert buf.n_written == history.shape[1]


def test_ring_buffer_tracks_bad_samples_and_rejects_out_of_range_windows():
    buf = RingBuffer(1, 8)
    buf.write(np.zeros((1, 5)), bad=np.array([False, False, True, False, False]))
    assert buf.latest_bad(3) is True
    assert buf.latest_bad(2) is False
    with pytest.raises(ValidationError, match="capacity"):
        buf.latest(9)
    with pytest.raises(ValidationError, match="end"):
        buf.latest(6)  # only 5 samples written
    with pytest.raises(ValidationError, match="capacity"):
        RingBuffer(1, 0)


@pytest.mark.parametrize("n", [128, 256, 255])
def test_segment_power_matches_numpy_rfft_and_scipy_welch(n):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((8, n)) * 1e-5 + 3e-5  # offset: mean removal matters
    taper = np.hamming(n)
    bins = np.array([0, 3, 13, n // 2])
    cos_t, sin_t = dft_tables(n, bins, taper)
    scale = welch_scale(taper, 256.0, bins, n)
    ours = segment_power(x, cos_t, sin_t, scale)
    ref = segment_power_reference(x, taper, bins, scale)
    np.testing.assert_allclose(ours, ref, rtol=1e-10, atol=1e-10 * ref.max())
    _, psd = scipy.signal.welch(x, fs=256.0, window=taper, nperseg=n, noverlap=0, axis=-1)
    np.testing.assert_allclose(ours, psd[:, bins], rtol=1e-10, atol=1e-10 * ref.max())


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 6), st.lists(st.integers(0, 6), min_size=1, max_size=4, unique=True),
       st.integers(2, 80), st.integers(1, 6))
def test_lagged_moments_match_the_explicit_embedding(n_ch, lags, n, n_ref):
    rng = np.random.default_rng(n_ch * 100 + n)
    lags = np.array(lags)
    x = rng.standard_normal((n_ch, n + lags.max()))
    refs = rng.standard_normal((n_ref, n))
    n_bands = 2
    xb = np.stack([x, 2.0 * x[::-1]])  # two "bands" in one call
    ours = lagged_moments_blas(xb, lags, refs)
    for b in range(n_bands):
        ref = lagged_moments_reference(xb[b], lags, refs)[:3]
        for mine, expected in zip((o[b] for o in ours), ref):
            np.testing.assert_allclose(mine, expected, rtol=1e-10,
                                       atol=1e-10 * max(1.0, np.abs(expected).max()))


def test_ring_segment_power_matches_the_reference_across_the_wrap():
    from bcicore.signal.spectral import ring_segment_power

    rng = np.random.default_rng(11)
    n, cap, bins = 256, 300, np.array([5, 13, 17, 21])
    data = rng.standard_normal((4, cap)) + 2.0
    taper = np.hamming(n)
    cos_t, sin_t = dft_tables(n, bins, taper)
    tsum = np.stack([cos_t.sum(axis=1), sin_t.sum(axis=1)])
    scale = welch_scale(taper, 256.0, bins, n)
    for start in (0, 44, 200, 299):
        ring = rng.random((3, 4, len(bins)))
        mean = np.empty(len(bins))
        ring_segment_power(data, start, n, cos_t, sin_t, tsum, scale, ring, 1, mean)
        segment = data[:, (start + np.arange(n)) % cap]
        ref = segment_power_reference(segment, taper, bins, scale)
        np.testing.assert_allclose(ring[1], ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(mean, ring.mean(axis=(0, 1)), rtol=1e-12)


def test_all_finite_agrees_with_numpy():
    from bcicore.signal.spectral import all_finite

    x = np.zeros((3, 5))
    assert all_finite(x)
    for bad in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[2, 4] = bad
        assert not all_finite(y)


@pytest.mark.parametrize("chunks", [[1000], [1, 99, 400, 500], [7] * 143])
def test_stateful_sosfilt_matches_scipy_across_chunks(chunks):
    from bcicore.signal.filters import sosfilt_stateful

    rng = np.random.default_rng(len(chunks))
    x = rng.standard_normal((3, sum(chunks)))
    sos = scipy.signal.butter(4, [5.0, 45.0], "bandpass", fs=256.0, output="sos")
    expected = scipy.signal.sosfilt(sos, x, axis=1)
    zi = np.zeros((sos.shape[0], 3, 2))
    pos, out = 0, []
    for n in chunks:
        out.append(sosfilt_stateful(sos, np.ascontiguousarray(x[:, pos : pos + n]), zi))
        pos += n
    np.testing.assert_allclose(np.concatenate(out, axis=1), expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("chunks", [[640], [1, 99, 400, 140], [7] * 91 + [3], [9, 17] * 24 + [16]])
def test_channel_projection_is_the_same_whatever_the_chunks(chunks):
    """The same samples projected in any chunks give bit-identical results (a BLAS
    product does not: a live run and the offline decoding of its samples disagreed),
    equal to ``W @ x`` up to rounding."""
    from bcicore.signal.filters import project_channels

    rng = np.random.default_rng(len(chunks))
    W, x = rng.standard_normal((5, 8)), rng.standard_normal((8, sum(chunks))) * 1e-5
    whole = project_channels(W, x)
    pos, out = 0, []
    for n in chunks:
        out.append(project_channels(W, np.ascontiguousarray(x[:, pos : pos + n])))
        pos += n
    np.testing.assert_array_equal(np.concatenate(out, axis=1), whole)
    np.testing.assert_allclose(whole, W @ x, rtol=1e-12, atol=1e-20)
