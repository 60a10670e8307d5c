"""Epoching and character grouping."""

from __future__ import annotations

import mne
import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.p300 import character_groups, epochs_from_events, flash_onsets


def _data():
    return np.arange(3 * 1000, dtype=float).reshape(3, 1000)


def test_epochs_shape_and_content():
    X = epochs_from_events(_data(), 100.0, [10, 500], tmin=0.0, tmax=0.6)
    assert X.shape == (2, 3, 60)
    np.testing.assert_array_equal(X[1, 2], _data()[2, 500:560])


def test_negative_tmin():
    X = epochs_from_events(_data(), 100.0, [100], tmin=-0.1, tmax=0.2)
    np.testing.assert_array_equal(X[0, 0], _data()[0, 90:120])


def test_out_of_range_raises_or_drops():
    with pytest.raises(ValidationError, match="inside the recording"):
        epochs_from_events(_data(), 100.0, [10, 980])
    with pytest.raises(ValidationError, match="inside the recording"):
        epochs_from_events(_data(), 100.0, [5], tmin=-0.1)
    with pytest.warns(UserWarning, match="dropped 1"):
        X, idx = epochs_from_events(_data(), 100.0, [10, 980, 300], on_missing="drop",
                                    return_index=True)
    assert X.shape[0] == 2
    np.testing.assert_array_equal(idx, [0, 2])


def test_bad_arguments():
    with pytest.raises(ValidationError, match="tmax"):
        epochs_from_events(_data(), 100.0, [10], tmin=0.5, tmax=0.2)
    with pytest.raises(ValidationError, match="sfreq"):
        epochs_from_events(_data(), None, [10])
    with pytest.raises(ValidationError, match="onsets"):
        epochs_from_events(_data(), 100.0, [])
    with pytest.raises(ValidationError, match="onsets"):
        epochs_from_events(_data(), 100.0, [1.5])
    with pytest.raises(ValidationError, match="on_missing"):
        epochs_from_events(_data(), 100.0, [1], on_missing="ignore")


def test_mne_raw_and_events():
    data = _data()
    raw = mne.io.RawArray(data, mne.create_info(3, 100.0, "eeg"), first_samp=50,
                          verbose="error")
    events = np.array([[60, 0, 1], [250, 0, 2]])  # MNE counts from first_samp
    X = epochs_from_events(raw, onsets=events, tmax=0.1)
    np.testing.assert_allclose(X[0], data[:, 10:20])
    np.testing.assert_allclose(X[1], data[:, 200:210])
    with pytest.raises(ValidationError, match="sfreq"):
        epochs_from_events(raw, 256.0, events)


def test_character_groups_and_onsets():
    onsets = np.array([0, 44, 88, 1000, 1044, 3000])
    np.testing.assert_array_equal(character_groups(onsets, 250.0), [0, 0, 0, 1, 1, 2])
    with pytest.raises(ValidationError, match="non-decreasing"):
        character_groups(onsets[::-1], 250.0)
    trig = np.array([0, 1, 1, 0, 0, 2, 0, -1])
    np.testing.assert_array_equal(flash_onsets(trig), [1, 5, 7])
