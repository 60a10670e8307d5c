"""Live LSL on loopback (real liblsl through mne-lsl): replayed SSVEP session -> LSLSource
-> runner -> detector equals the offline decisions; connect-time checks; markers."""

from __future__ import annotations

import logging
import uuid

import numpy as np
import pytest

pytest.importorskip("mne_lsl")
# mne-lsl's player warns when a recording's length is a multiple of its chunk size
pytestmark = pytest.mark.filterwarnings("ignore:.*End of file reached with an empty chunk")

from mne_lsl.lsl import StreamInfo, StreamOutlet, local_clock  # noqa: E402
from stream_helpers import Recorder  # noqa: E402

from bcicore import plugins  # noqa: E402
from bcicore.errors import DataNotFoundError, StreamTimeoutError, ValidationError  # noqa: E402
from bcicore.io.datasets import dataset_path  # noqa: E402
from bcicore.replay import Recording, Replay, load_recording  # noqa: E402
from bcicore.stream.runner import OnlineRunner  # noqa: E402
from bcicore.stream.sources import LSLMarkerSource, LSLSource  # noqa: E402

FREQS = (13.0, 17.0, 21.0)


def unique(prefix: str) -> str:
    """A stream name no other test (or parallel run) uses."""
    return f"bcicore-test-{prefix}-{uuid.uuid4().hex[:10]}"


def exo_or_synthetic() -> Recording:
    """Subject 1 session 1 of ssvep-exo; a synthetic session like it when absent."""
    try:
        path = dataset_path("ssvep-exo") / "subject01" / "session1_raw.fif"
    except DataNotFoundError:
        return load_recording("synthetic")
    return load_recording(path) if path.is_file() else load_recording("synthetic")


def test_replayed_session_gives_the_offline_decisions_of_the_same_samples():
    rec = exo_or_synthetic().crop(10.0, 26.0)  # ssvep-exo: two cues, at 15.5 and 22 s
    data = rec.raw.get_data()
    name = unique("ssvep")
    live, cues = [], []
    with Replay(rec, name=name) as replay:
        with LSLMarkerSource(replay.marker_name) as markers, LSLSource(name) as eeg:
            assert eeg.sfreq == rec.sfreq and eeg.ch_names == rec.raw.ch_names
            source = Recorder(eeg)
            det = plugins.create("detector", "ssvep-tdcca", sfreq=rec.sfreq, freqs=FREQS)
            with OnlineRunner(source, det, live.append, markers=markers,
                              reconnect=False) as runner:
                runner.bus.subscribe("bci.marker", lambda e: cues.append(e.payload),
                                     policy="sync")
                stats = runner.run(duration=30.0, max_samples=data.shape[1] - 512)
    received = np.concatenate(source.chunks, axis=1)
    # where the live stream started in the recording (float64 samples travel exactly)
    first = np.flatnonzero((data == received[:, :1]).all(axis=0))
    assert first.size == 1
    offset = int(first[0])
    np.testing.assert_array_equal(received, data[:, offset:offset + received.shape[1]])
    offline = plugins.create("detector", "ssvep-tdcca", sfreq=rec.sfreq,
                             freqs=FREQS).update(received)
    # alignment: 0 hops; the offline detector starts on the first sample received
    assert stats.n_gaps == 0 and len(live) == len(offline) >= 30
    for a, b in zip(live, offline, strict=True):
        assert a.decision.label == b.label and a.decision.time == b.time
        np.testing.assert_array_equal(a.decision.scores, b.scores)
    # every cue landed on its own sample
    expected = [(int(s) - offset, c) for s, c in zip(rec.samples, rec.codes)
                if offset <= s < offset + received.shape[1]]
    assert [(e.sample, e.code) for e in cues] == expected and len(expected) >= 1
    assert np.all(np.isfinite(stats.latencies)) and stats.n_delivered == len(live)


def test_a_stream_that_never_appears_raises_a_timeout_naming_it():
    name = unique("absent")
    with pytest.raises(StreamTimeoutError, match=name):
        LSLSource(name, timeout=0.3)
    with pytest.raises(StreamTimeoutError, match=name):
        LSLMarkerSource(name, timeout=0.3)
    with pytest.raises(ValidationError, match="name"):
        LSLSource()


def test_rate_and_channel_mismatch_raise_at_connect_naming_both():
    rec = load_recording("synthetic").crop(0.0, 10.0)
    name = unique("mismatch")
    with Replay(rec, name=name), LSLSource(name) as eeg:
        det = plugins.create("detector", "ssvep-tdcca", sfreq=250.0, freqs=FREQS)
        with pytest.raises(ValidationError, match=rf"250 Hz.*256 Hz from stream.*{name}"):
            OnlineRunner(eeg, det)
        X = np.random.default_rng(0).standard_normal((6, 4, 5 * 256)) * 1e-5
        fitted = plugins.create("detector", "ssvep-tdcca", sfreq=256.0,
                                freqs=FREQS).fit(X, [0.0, 13.0, 17.0, 21.0, 0.0, 13.0])
        with pytest.raises(ValidationError, match=r"4 channels.*8 channels from stream"):
            OnlineRunner(eeg, fitted)


def _string_outlet(name: str) -> StreamOutlet:
    info = StreamInfo(name, "Markers", 1, 0.0, "string", name)
    return StreamOutlet(info)


def test_unknown_marker_codes_are_logged_and_ignored(caplog):
    name = unique("markers")
    outlet = _string_outlet(name)
    with LSLMarkerSource(name, codes={1, 2, 3}) as markers:
        for value in ("2", "junk", "7", "3"):
            outlet.push_sample([value])
        got = []
        deadline = local_clock() + 3.0
        with caplog.at_level(logging.WARNING):
            while len(got) < 2 and local_clock() < deadline:
                got += markers.read(timeout=0.2)
    assert [m.code for m in got] == [2, 3] and markers.n_unknown == 2
    assert "'junk'" in caplog.text and "'7'" in caplog.text
    del outlet


def test_marker_timestamps_carry_lsl_time_correction():
    """On loopback the clock offset is tens of microseconds, so this checks the path: the
    marker source returns sender time stamps plus LSL's own time-correction estimate."""
    name = unique("clock")
    outlet = _string_outlet(name)
    corrected = LSLMarkerSource(name)
    raw = LSLMarkerSource(name, processing_flags=())
    # LSL's estimates of the clock offset, before and after: each is a round trip, so on
    # a busy machine they spread by milliseconds, and the source's own estimate lies among
    # them (the tolerance is 1 ms beyond their spread)
    offsets = [raw._inlet.time_correction(timeout=3.0)]
    sent = local_clock() - 100.0  # an event that happened 100 s ago on the sender
    outlet.push_sample(["1"], timestamp=sent)
    got_c, got_r = [], []
    deadline = local_clock() + 3.0
    while (not got_c or not got_r) and local_clock() < deadline:
        got_c += corrected.read(timeout=0.1)
        got_r += raw.read(timeout=0.1)
    offsets += [inlet.time_correction(timeout=3.0) for inlet in (raw._inlet,
                                                                 corrected._inlet)]
    assert got_r[0].timestamp == pytest.approx(sent, abs=1e-9)
    lo, hi = min(offsets) - 1e-3, max(offsets) + 1e-3
    assert lo <= got_c[0].timestamp - sent <= hi, (got_c[0].timestamp - sent, offsets)
    corrected.close()
    raw.close()
    del outlet


def test_one_hot_annotation_streams_give_their_channel_names_as_codes():
    """mne-lsl's player sends annotations one-hot by default: one channel per label."""
    import mne
    from mne_lsl.player import PlayerLSL

    raw = mne.io.RawArray(np.zeros((2, 256 * 10)), mne.create_info(2, 256.0, "eeg"),
                          verbose="error")
    raw.set_annotations(mne.Annotations([2.0, 3.0], [0.0, 0.0], ["left", "right"]))
    name = unique("onehot")
    player = PlayerLSL(raw, chunk_size=16, n_repeat=1, name=name, source_id=name,
                       annotations=True)
    player.start()  # its outlets exist from here; the markers come 2 s later
    with LSLMarkerSource(f"{name}-annotations", timeout=5.0) as markers:
        got = []
        deadline = local_clock() + 8.0
        while len(got) < 2 and local_clock() < deadline:
            got += markers.read(timeout=0.2)
    player.stop()
    assert [m.code for m in got] == ["left", "right"]
    assert got[1].timestamp - got[0].timestamp == pytest.approx(1.0, abs=1e-3)
