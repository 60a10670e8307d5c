"""Command grid, flash schedule (property-tested), speller decoder."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bcicore.errors import ValidationError
from bcicore.p300.speller import (
    BCI2000_LETTERS,
    ROBOT_COMMANDS,
    CommandGrid,
    FlashSchedule,
    SpellerDecoder,
)


def test_default_grid_is_the_seed_robot_grid():
    g = CommandGrid()
    assert (g.n_rows, g.n_cols) == (4, 4)
    assert g.label(0, 3) == "#HELLO" and g.label(3, 2) == "*SHAKE"
    assert g.labels == ROBOT_COMMANDS
    assert g.position("CPOSE") == (2, 1)
    assert g.codes_of("@TRHT") == (2, 7)
    assert g.cells_of_code(6) == [(0, 1), (1, 1), (2, 1), (3, 1)]


def test_bci2000_grid_and_any_shape():
    g = CommandGrid(BCI2000_LETTERS)
    assert (g.n_rows, g.n_cols) == (6, 6)
    assert g.codes_of("T") == (4, 8) and g.codes_of("?") == (6, 12)
    g2 = CommandGrid.from_flat(list("abcdef"), 2, 3)
    assert g2.label(1, 0) == "d" and g2.n_codes == 5


def test_grid_bad_input():
    with pytest.raises(ValidationError, match="non-empty string"):
        CommandGrid([["A", ""], ["C", "D"]])
    with pytest.raises(ValidationError, match="non-empty string"):
        CommandGrid([["A", "  "], ["C", "D"]])
    with pytest.raises(ValidationError, match="equal"):
        CommandGrid([["A", "B"], ["C"]])
    with pytest.raises(ValidationError, match="unique"):
        CommandGrid([["A", "B"], ["A", "D"]])
    with pytest.raises(ValidationError, match="labels"):
        CommandGrid([])
    with pytest.raises(ValidationError, match="label of the grid"):
        CommandGrid().position("@JUMP")
    with pytest.raises(ValidationError, match="code"):
        CommandGrid().cells_of_code(9)


@settings(max_examples=60, deadline=None)
@given(rows=st.integers(1, 7), cols=st.integers(1, 7), reps=st.integers(1, 6),
       seed=st.integers(0, 2**31 - 1))
def test_schedule_properties(rows, cols, reps, seed):
    if rows * cols < 2:
        return
    grid = CommandGrid([[f"{r}.{c}" for c in range(cols)] for r in range(rows)])
    n_items = (rows if rows > 1 else 0) + (cols if cols > 1 else 0)
    if n_items * 0.2 < 0.6 - 1e-9:
        with pytest.raises(ValidationError, match="min_gap"):
            FlashSchedule(grid, reps, random_state=seed)
        return
    s = FlashSchedule(grid, reps, random_state=seed)
    assert len(s) == reps * n_items
    np.testing.assert_allclose(np.diff(s.onsets), 0.2)  # 100 ms flash + 100 ms dark
    for k in range(reps):  # every row/column exactly once per repetition
        rep = s.codes[s.repetition == k]
        assert sorted(rep.tolist()) == sorted(s.items.tolist())
    for code in s.items:  # >= 600 ms between flashes of one row/column
        t = s.onsets[s.codes == code]
        assert np.all(np.diff(t) >= 0.6 - 1e-9)
    again = FlashSchedule(grid, reps, random_state=seed)  # seeded
    np.testing.assert_array_equal(again.codes, s.codes)


def test_schedule_is_random_and_bad_input():
    a = FlashSchedule(random_state=1, n_repetitions=5).codes
    b = FlashSchedule(random_state=2, n_repetitions=5).codes
    assert not np.array_equal(a, b)
    two_rows = CommandGrid([["GO"], ["STOP"]])  # 2 rows: 400 ms between repeats at best
    with pytest.raises(ValidationError, match="min_gap"):
        FlashSchedule(two_rows)
    assert len(FlashSchedule(two_rows, min_gap=0.4)) == 6
    with pytest.raises(ValidationError, match="n_repetitions"):
        FlashSchedule(n_repetitions=0)
    with pytest.raises(ValidationError, match="isi"):
        FlashSchedule(isi=-0.1)


def _simulated_scores(grid, target, reps, snr, rng):
    sched = FlashSchedule(grid, reps, random_state=rng)
    tcodes = grid.codes_of(target)
    scores = rng.standard_normal(len(sched)) + snr * np.isin(sched.codes, tcodes)
    return sched, scores


def test_decoder_selects_target_and_confidence_grows():
    rng = np.random.default_rng(0)
    grid = CommandGrid()
    sched, scores = _simulated_scores(grid, "*CLAP", 10, 2.0, rng)
    dec = SpellerDecoder(grid)
    conf = []
    for k in range(10):
        idx = sched.repetition == k
        dec.update(sched.codes[idx], scores[idx])
        conf.append(dec.select()[1])
    assert dec.select()[0] == "*CLAP"
    assert conf[-1] > 0.99 and conf[-1] >= conf[0]
    assert dec.n_repetitions == 10
    np.testing.assert_allclose(dec.posterior().sum(), 1.0)
    dec.reset()
    with pytest.raises(ValidationError, match="at least one flash"):
        dec.select()


def test_dynamic_stopping_stops_early_on_clear_signal():
    rng = np.random.default_rng(1)
    grid = CommandGrid(BCI2000_LETTERS)
    sched, scores = _simulated_scores(grid, "Q", 15, 3.0, rng)
    dec = SpellerDecoder(grid, threshold=0.99)
    used = 0
    for code, score in zip(sched.codes, scores, strict=True):
        dec.update(code, score)
        used += 1
        if dec.should_stop():
            break
    assert used < len(sched) and used % 12 == 0  # stops, at a repetition boundary
    assert dec.select()[0] == "Q" and dec.select()[1] >= 0.99
    assert not SpellerDecoder(grid).should_stop()  # no threshold: never stops


def test_decoder_bad_input():
    dec = SpellerDecoder()
    with pytest.raises(ValidationError, match="codes"):
        dec.update([0], [1.0])
    with pytest.raises(ValidationError, match="codes"):
        dec.update([9], [1.0])
    with pytest.raises(ValidationError, match="one score per code"):
        dec.update([1, 2], [1.0])
    with pytest.raises(ValidationError, match="NaN"):
        dec.update([1], [np.nan])
    with pytest.raises(ValidationError, match="threshold"):
        SpellerDecoder(threshold=1.5)
