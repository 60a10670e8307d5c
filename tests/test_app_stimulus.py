"""Planning what the page draws: tile sequences, grey levels, flash frames, bad rates."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bcicore.app.stimulus import (
    MAX_PERIOD,
    encode_levels,
    nearest_renderable,
    nominal_refresh_rate,
    plan_flashes,
    plan_tiles,
    renderability,
    sequence_period,
)
from bcicore.errors import ValidationError
from bcicore.interface.stimuli import flicker
from bcicore.p300.speller import FlashSchedule


def test_the_seeds_tiles_at_60_hz_are_frame_counted_square_waves():
    tiles = plan_tiles(["Left", "Right", "Stop"], (12.0, 15.0, 20.0), 60.0)
    assert [t.method for t in tiles] == ["square"] * 3
    assert [t.period for t in tiles] == [5, 4, 3]
    for t in tiles:
        np.testing.assert_array_equal(t.luminance, flicker(t.freq, t.period, 60.0))
        assert set(t.levels) == {0, 255}
        assert t.message is None
    assert tiles[0].levels == (255, 255, 255, 0, 0)


def test_exo_frequencies_at_60_hz_are_sampled_sinusoids_of_one_second_period():
    tiles = plan_tiles(["a", "b", "c"], (13.0, 21.0, 17.0), 60.0)
    assert [t.method for t in tiles] == ["sine"] * 3
    assert [t.period for t in tiles] == [60, 20, 60]
    for t in tiles:
        # the page reads luminance[k % period]: equal to the stimuli for every k
        k = np.arange(600)
        np.testing.assert_allclose(np.asarray(t.luminance)[k % t.period],
                                   flicker(t.freq, 600, 60.0), atol=1e-9, rtol=0)
        np.testing.assert_array_equal(t.levels, encode_levels(np.asarray(t.luminance)))


def test_fewer_options_than_frequencies_use_the_first_positions():
    tiles = plan_tiles(["Train", "Test"], (12.0, 15.0, 20.0), 60.0)
    assert [t.freq for t in tiles] == [12.0, 15.0]
    with pytest.raises(ValidationError, match="labels"):
        plan_tiles(["a", "b", "c"], (12.0, 15.0), 60.0)


def test_a_rate_that_cannot_render_a_frequency_names_the_nearest_renderable_one():
    tiles = plan_tiles(["a", "b", "c"], (5.0, 7.0, 20.0), 30.0)
    assert [t.method for t in tiles] == ["square", "sine", None]
    bad = tiles[2]
    assert bad.luminance == () and bad.levels == ()
    assert "20 Hz cannot be rendered at 30 Hz" in bad.message
    assert "nearest renderable frequency 10 Hz" in bad.message


def test_square_wave_frame_counting_needs_whole_frames():
    msg = renderability(13.0, 60.0, "square")
    assert msg is not None and "4.615 frames" in msg
    assert "nearest renderable frequency 12 Hz" in msg
    assert renderability(13.0, 60.0, "auto") is None
    assert renderability(12.0, 60.0, "square") is None
    with pytest.raises(ValidationError, match="method"):
        renderability(12.0, 60.0, "triangle")


@pytest.mark.parametrize("freq, rate, nearest", [
    (13.0, 60.0, 12.0), (14.0, 60.0, 15.0), (29.0, 60.0, 20.0), (40.0, 60.0, 20.0),
    (8.0, 144.0, 8.0), (11.0, 75.0, 75.0 / 7),
])
def test_nearest_renderable_is_a_whole_number_of_frames_of_at_least_three(freq, rate, nearest):
    assert nearest_renderable(freq, rate) == pytest.approx(nearest)


@pytest.mark.parametrize("measured, nominal", [
    (60.006, 60.0), (59.94, 60.0), (143.86, 144.0), (74.9, 75.0), (30.2, 30.0)])
def test_the_measured_rate_is_rounded_to_the_nominal_one(measured, nominal):
    assert nominal_refresh_rate(measured) == nominal


@pytest.mark.parametrize("bad", [0.0, -60.0, float("nan"), float("inf"), "60", True, None])
def test_a_bad_measured_rate_is_refused(bad):
    with pytest.raises(ValidationError, match="refresh_rate"):
        nominal_refresh_rate(bad)


def test_grey_levels_follow_the_srgb_transfer_function_or_a_gamma():
    np.testing.assert_array_equal(encode_levels([0.0, 1.0, 0.5, 0.0031308 / 2]),
                                  [0, 255, 188, 5])  # linear segment: 12.92 L
    assert encode_levels([0.5], gamma=2.2)[0] == round(255 * 0.5 ** (1 / 2.2))
    assert encode_levels([-1.0, 2.0]).tolist() == [0, 255]
    for bad in ("linear", 0.0, -2.2, float("nan"), True):
        with pytest.raises(ValidationError, match="gamma"):
            encode_levels([0.5], gamma=bad)


def test_a_sequence_that_never_repeats_within_the_cap_is_refused():
    assert sequence_period(12.5, 60.0) == 24
    assert sequence_period(13.37, 60.0) == 6000
    with pytest.raises(ValidationError, match=f"within {MAX_PERIOD} frames"):
        sequence_period(13.3701, 60.0)


@settings(max_examples=60, deadline=None)
@given(rate=st.sampled_from([30.0, 50.0, 60.0, 72.0, 75.0, 100.0, 120.0, 144.0, 240.0]),
       centi=st.integers(100, 12000), method=st.sampled_from(["auto", "square", "sine"]))
def test_every_tile_is_the_stimuli_sequence_or_says_why_not(rate, centi, method):
    freq = centi / 100
    [tile] = plan_tiles(["x"], (freq,), rate, method)
    reason = renderability(freq, rate, method)
    if reason is not None:
        assert tile.method is None and tile.message == reason
        assert "nearest renderable frequency" in reason
        return
    k = np.arange(3 * tile.period)
    np.testing.assert_allclose(np.asarray(tile.luminance)[k % tile.period],
                               flicker(freq, k.size, rate, method), atol=1e-9, rtol=0)


def test_flash_plans_at_60_hz_are_the_seeds_six_plus_six_frames():
    sched = FlashSchedule(random_state=1)
    plan = plan_flashes(sched, 60.0)
    assert (plan.on_frames, plan.off_frames, plan.soa_frames) == (6, 6, 12)
    assert plan.codes == tuple(sched.codes)
    assert plan.messages == ()
    np.testing.assert_allclose(plan.onset_frames() / 60.0, sched.onsets, atol=1e-12)


def test_flash_durations_that_are_not_whole_frames_are_reported():
    plan = plan_flashes(FlashSchedule(random_state=1), 75.0)
    assert (plan.on_frames, plan.off_frames) == (8, 8)
    assert plan.flash_duration == pytest.approx(8 / 75)
    assert any("7.5 frames at 75 Hz: shown as 8 frames = 106.7 ms" in m for m in plan.messages)
    with pytest.raises(ValidationError, match="schedule"):
        plan_flashes("not a schedule", 60.0)
