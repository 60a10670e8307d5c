"""Sources without a network: ArraySource, ArrayMarkerSource, marker parsing, check_chunk."""

from __future__ import annotations

import mne
import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.protocols import Source
from bcicore.stream.base import MAX_AMPLITUDE, MIN_CONSTANT_RUN, check_chunk
from bcicore.stream.sources import ArrayMarkerSource, ArraySource, Marker, parse_marker

SF = 256.0


def _data(n_channels=4, n=1000, seed=0):
    return np.random.default_rng(seed).standard_normal((n_channels, n)) * 1e-5


def _drain(src, timeout=0.0):
    chunks, stamps = [], []
    while not src.ended:
        c, t = src.read(timeout)
        chunks.append(c)
        stamps.append(t)
    return np.concatenate(chunks, axis=1), np.concatenate(stamps)


def test_array_source_delivers_every_sample_once_in_order_with_its_timestamp():
    x = _data(n=1000)
    src = ArraySource(x, SF, chunk_size=33, start_time=10.0)
    assert isinstance(src, Source)
    got, ts = _drain(src)
    np.testing.assert_array_equal(got, x)
    np.testing.assert_allclose(ts, 10.0 + np.arange(1000) / SF, rtol=0, atol=1e-12)
    assert src.position == 1000 and src.read()[0].shape == (4, 0)


def test_array_source_repeats_with_continuing_timestamps_and_chunks_never_straddle():
    x = _data(n=100)
    src = ArraySource(x, SF, chunk_size=64, n_repeat=3)
    got, ts = _drain(src)
    np.testing.assert_array_equal(got, np.tile(x, 3))
    np.testing.assert_allclose(np.diff(ts), 1 / SF)
    src2 = ArraySource(x, SF, chunk_size=64, n_repeat=3)
    sizes = [src2.read()[0].shape[1] for _ in range(6)]
    assert sizes == [64, 36] * 3


def test_array_source_reads_an_mne_raw_with_its_rate_and_names():
    x = _data(n=300)
    raw = mne.io.RawArray(x, mne.create_info(["Oz", "O1", "O2", "POz"], 250.0, "eeg"),
                          verbose="error")
    with ArraySource(raw, chunk_size=100) as src:
        assert src.sfreq == 250.0 and src.ch_names == ["Oz", "O1", "O2", "POz"]
        got, _ = _drain(src)
    np.testing.assert_array_equal(got, x)
    assert src.ended
    with pytest.raises(ValidationError, match="sfreq"):
        ArraySource(raw, 256.0)


def test_array_source_explicit_timestamps_are_returned_as_given():
    x = _data(n=50)
    ts = np.arange(50) / SF
    ts[25:] += 1.0  # a gap, as a recording with dropped samples has
    got, stamps = _drain(ArraySource(x, SF, chunk_size=7, timestamps=ts))
    np.testing.assert_array_equal(stamps, ts)


def test_realtime_source_waits_for_its_samples_on_its_clock():
    x = _data(n=40)
    src = ArraySource(x, 10.0, chunk_size=10, realtime=True)
    assert src.clock is not None
    c, t = src.read()  # first chunk: due 0.9 s after the first read
    assert c.shape == (4, 10)
    now = src.clock()
    assert t[-1] <= now + 1e-3
    c2, t2 = src.read(timeout=0.0)  # the next is due a second later: not yet
    assert c2.shape == (4, 0) and t2.size == 0
    assert ArraySource(x, 10.0).clock is None  # unpaced: stamps are not on a wall clock


@pytest.mark.parametrize("data, kwargs, argument", [
    ([[1.0, 2.0], [3.0]], {"sfreq": SF}, "data"),
    (np.zeros(10), {"sfreq": SF}, "data"),
    (np.zeros((2, 0)), {"sfreq": SF}, "data"),
    (np.array([["a", "b"]]), {"sfreq": SF}, "data"),
    (np.zeros((2, 10)), {}, "sfreq"),
    (np.zeros((2, 10)), {"sfreq": -1.0}, "sfreq"),
    (np.zeros((2, 10)), {"sfreq": SF, "chunk_size": 0}, "chunk_size"),
    (np.zeros((2, 10)), {"sfreq": SF, "ch_names": ["a"]}, "ch_names"),
    (np.zeros((2, 10)), {"sfreq": SF, "timestamps": np.zeros(3)}, "timestamps"),
    (np.zeros((2, 10)), {"sfreq": SF, "timestamps": np.zeros(10), "n_repeat": 2},
     "timestamps"),
    (np.zeros((2, 10)), {"sfreq": SF, "n_repeat": 0}, "n_repeat"),
])
def test_array_source_bad_input_names_the_argument(data, kwargs, argument):
    with pytest.raises(ValidationError, match=f"^{argument}"):
        ArraySource(data, **kwargs)


def test_array_markers_arrive_with_their_samples_and_timestamps():
    x = _data(n=100)
    src = ArraySource(x, SF, chunk_size=30, n_repeat=2, start_time=5.0)
    markers = ArrayMarkerSource(src, [50, 10, 99], ["b", "a", "c"])
    assert markers.read() == []  # nothing delivered yet
    src.read()  # samples 0-29
    assert markers.read() == [Marker(5.0 + 10 / SF, "a")]
    src.read()
    src.read()  # up to 89
    assert markers.read() == [Marker(5.0 + 50 / SF, "b")]
    src.read()  # 90-99: end of the first pass
    src.read()  # second pass 100-129
    got = markers.read()
    assert [m.code for m in got] == ["c", "a"]
    np.testing.assert_allclose([m.timestamp for m in got],
                               [5.0 + 99 / SF, 5.0 + 110 / SF])
    with pytest.raises(ValidationError, match="samples"):
        ArrayMarkerSource(src, [100], ["x"])
    with pytest.raises(ValidationError, match="codes"):
        ArrayMarkerSource(src, [1, 2], ["x"])


@pytest.mark.parametrize("value, codes, expected", [
    ("3", None, 3),
    (" 12 ", None, 12),
    (["7"], None, 7),
    (b"5", None, 5),
    (4.0, None, 4),
    (2.5, None, 2.5),
    ("cue-left", None, "cue-left"),
    ("3", {1, 2, 3}, 3),
    ("9", {1, 2, 3}, None),
    ("left", {"left": 1, "right": 2}, 1),
    ("up", {"left": 1}, None),
    (float("nan"), None, None),
    (None, None, None),
])
def test_parse_marker(value, codes, expected):
    assert parse_marker(value, codes) == expected


# ---- check_chunk: samples that cannot be EEG are marked bad ---------------------------

def test_clean_chunk_passes_unchanged():
    x = _data(8, 64)
    out, bad = check_chunk(x, 8, "raise")
    assert out is x and bad is None


def test_absurd_amplitudes_are_marked_bad_and_kept_out_of_the_signal():
    x = _data(8, 64)
    x[3, 10:20] = 1e30
    x[0, 40] = -2 * MAX_AMPLITUDE
    out, bad = check_chunk(x, 8, "raise")
    assert np.flatnonzero(bad).tolist() == [*range(10, 20), 40]
    assert np.all(out[:, bad] == 0.0) and np.array_equal(out[:, ~bad], x[:, ~bad])


def test_stuck_channel_marks_its_run_and_short_runs_pass():
    x = _data(8, 2 * MIN_CONSTANT_RUN)
    x[5] = 0.25
    _, bad = check_chunk(x, 8, "raise")
    assert bad is not None and bad.all()
    short = _data(8, MIN_CONSTANT_RUN - 1)
    short[5] = 0.25
    assert check_chunk(short, 8, "raise")[1] is None
    const_int8 = np.full((8, 64), 5, dtype=np.int8)  # the measured-on-main case
    assert check_chunk(const_int8, 8, "raise")[1].all()


def test_integer_samples_at_the_converter_rail_are_saturated():
    x = (np.random.default_rng(1).standard_normal((4, 32)) * 1000).astype(np.int16)
    x[2, 7] = np.iinfo(np.int16).min
    x[1, 9] = np.iinfo(np.int16).max
    _, bad = check_chunk(x, 4, "raise")
    assert np.flatnonzero(bad).tolist() == [7, 9]


def test_non_finite_samples_raise_or_are_skipped():
    x = _data(4, 32)
    x[1, 3] = np.nan
    with pytest.raises(ValidationError, match="channel 1, sample 3"):
        check_chunk(x, 4, "raise")
    out, bad = check_chunk(x, 4, "skip")
    assert np.flatnonzero(bad).tolist() == [3] and np.isfinite(out).all()
