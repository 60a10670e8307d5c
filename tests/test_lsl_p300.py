"""BCI2000 eeg3_2 replayed over LSL with its stimulus codes as markers -> P300 stream
detector: the same characters as the offline decoder, every flash on its own sample."""

from __future__ import annotations

import uuid
import warnings

import mne
import numpy as np
import pytest

pytest.importorskip("mne_lsl")

from stream_helpers import Recorder, feed_in_chunks  # noqa: E402

from bcicore.io.datasets import load_bci2000  # noqa: E402
from bcicore.p300 import P300Classifier  # noqa: E402
from bcicore.p300.evaluation import spelling_accuracy  # noqa: E402
from bcicore.p300.online import P300StreamDetector  # noqa: E402
from bcicore.p300.speller import CommandGrid  # noqa: E402
from bcicore.replay import Recording, Replay  # noqa: E402
from bcicore.stream.runner import OnlineRunner  # noqa: E402
from bcicore.stream.sources import LSLMarkerSource, LSLSource  # noqa: E402

pytestmark = [pytest.mark.data, pytest.mark.filterwarnings(
    "ignore:.*End of file reached with an empty chunk")]  # mne-lsl player, harmless
N_REPS = 3  # row/column selection is reliable from 2-3 repetitions on these runs
N_CHARS = 2  # of the run's 4: the live path is the same for every character, and each
# one costs 10 s of real time


def condensed(test, n_reps: int, n_chars: int):
    """The first ``n_reps`` repetitions of the first ``n_chars`` characters of a run, back
    to back (the whole run lasts 222 s; this keeps the live replay near 10 s a
    character)."""
    sf, per_rep = test.sfreq, test.n_rows + test.n_cols
    pieces, samples, codes, pos = [], [], [], 0
    for g in np.unique(test.groups)[:n_chars]:
        idx = np.flatnonzero(test.groups == g)[: per_rep * n_reps]
        lead = 3.0 if g == 0 else 0.5  # both inlets open before the first flash
        a = test.onsets[idx[0]] - int(lead * sf)
        b = test.onsets[idx[-1]] + int(0.8 * sf)
        pieces.append(test.data[:, a:b] * 1e-6)  # volts, as the stream carries them
        samples += (test.onsets[idx] - a + pos).tolist()
        codes += test.codes[idx].tolist()
        pos += b - a
    data = np.concatenate(pieces, axis=1)
    raw = mne.io.RawArray(data, mne.create_info(test.ch_names, sf, "eeg"), verbose="error")
    return Recording(raw, np.asarray(samples), codes, "p300", "eeg3_2 (condensed)")


def test_bci2000_replay_spells_the_offline_characters(p300_bci2000_path):
    train = load_bci2000(p300_bci2000_path / "eeg3_1.dat")
    test = load_bci2000(p300_bci2000_path / "eeg3_2.dat")
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf = P300Classifier(train.sfreq).fit(X * 1e-6, y)
        # the offline decoder on the whole recording, after N_REPS repetitions
        acc, picks = spelling_accuracy(P300Classifier(train.sfreq), train, test, N_REPS)
    offline_text = picks[N_REPS - 1][:N_CHARS]
    grid = CommandGrid.from_flat(test.grid, test.n_rows, test.n_cols)
    rec = condensed(test, N_REPS, N_CHARS)
    data = rec.raw.get_data()
    name = f"bcicore-test-p300-{uuid.uuid4().hex[:10]}"
    live, flashes = [], []
    det = P300StreamDetector(clf, grid, test.sfreq, n_repetitions=N_REPS)
    with Replay(rec, name=name) as replay:
        with LSLMarkerSource(replay.marker_name) as markers, LSLSource(name) as eeg:
            source = Recorder(eeg)
            with OnlineRunner(source, det, live.append, markers=markers,
                              reconnect=False) as runner:
                runner.bus.subscribe("bci.marker", lambda e: flashes.append(e.payload),
                                     policy="sync")
                stats = runner.run(duration=data.shape[1] / test.sfreq + 10.0,
                                   max_decisions=len(offline_text))
    assert [d.decision.label for d in live] == offline_text == list(test.target_text)[:N_CHARS]
    # every flash marker was placed on the sample of its onset (this also pins the
    # player's annotation time-stamp convention the replay compensates for)
    received = np.concatenate(source.chunks, axis=1)
    offset = int(np.flatnonzero((data == received[:, :1]).all(axis=0))[0])
    placed = [(e.sample + offset, e.code) for e in flashes]
    assert placed == list(zip(rec.samples.tolist(), rec.codes))[: len(placed)]
    assert len(placed) == len(rec.codes) and stats.n_late_markers == 0
    # and the live detector equals the in-memory one fed the same samples and flashes
    # (in chunks: the detector drops flashes of a selection decided within the chunk)
    events = [(s - offset, c) for s, c in zip(rec.samples.tolist(), rec.codes)]
    offline = feed_in_chunks(P300StreamDetector(clf, grid, test.sfreq,
                                                n_repetitions=N_REPS), received, events)
    assert [d.label for d in offline] == [d.decision.label for d in live]
    assert [d.time for d in offline] == [d.decision.time for d in live]
