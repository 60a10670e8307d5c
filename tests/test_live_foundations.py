"""The live parts together: a saved decoder runs on a stream while the recorder keeps
EEG, markers and decisions; the recording, replayed through the loaded decoder, gives
the live decisions again, hop for hop."""

from __future__ import annotations

import numpy as np

from bcicore import plugins
from bcicore.persistence import load_decoder, save_decoder
from bcicore.simulate import ssvep_session
from bcicore.stream.recorder import Recorder, read_events, read_recording, read_timestamps
from bcicore.stream.runner import OnlineRunner
from bcicore.stream.sources import ArraySource

FREQS = (13.0, 17.0, 21.0)
SF = 256.0


def _run(source, detector, **kwargs):
    decisions = []
    with OnlineRunner(source, detector, decisions.append, quality=False,
                      **kwargs) as runner:
        runner.run()
    return decisions


def test_recorded_session_replays_to_the_live_decisions(tmp_path):
    calibration = ssvep_session(FREQS, n_per_class=6, snr=0.6, random_state=1)
    X, y = calibration.epochs(0.0, 5.0)
    names = [f"O{i}" for i in range(X.shape[1])]
    det = plugins.create("detector", "ssvep-cca-lr", sfreq=SF, freqs=FREQS,
                         window=(1.0, 2.0)).fit(X, y)
    save_decoder(det, tmp_path / "decoder", ch_names=names)

    live = ssvep_session(FREQS, n_per_class=2, snr=0.6, random_state=9)
    cues = np.asarray(live.onsets, dtype=np.int64)
    source = ArraySource(live.data, SF, ch_names=names, chunk_size=16, start_time=500.0)
    markers = source.marker_source(cues, [f"cue-{f:g}" for f in live.freqs])
    saved = load_decoder(tmp_path / "decoder", source=source)
    with Recorder.for_source(tmp_path / "session", source,
                             protocol={"paradigm": "ssvep"}) as rec:
        bus_decisions = []
        runner = OnlineRunner(rec.tee(source), saved.detector, bus_decisions.append,
                              markers=rec.tee_markers(markers), quality=False)
        rec.attach(runner.bus, {"bci.decision": "decisions"})
        runner.run()
        runner.close()
    logged = read_events(tmp_path / "session", "decisions")
    assert len(logged) == len(bus_decisions) > 20

    raw = read_recording(tmp_path / "session")
    np.testing.assert_array_equal(raw.get_data(), live.data)
    onsets = np.round(raw.annotations.onset * SF).astype(int)
    np.testing.assert_array_equal(onsets, cues)
    # replay: the recording with its own time stamps, other chunks, the decoder loaded anew
    replay = ArraySource(raw, timestamps=read_timestamps(tmp_path / "session"),
                         chunk_size=23)
    again = _run(replay, load_decoder(tmp_path / "decoder", source=replay).detector)
    assert len(again) == len(logged)
    for d, entry in zip(again, logged):
        data = entry["payload"]["data"]
        assert (d.label, d.time, d.confident) == (data["label"], data["time"],
                                                  data["confident"])
        assert d.timestamp == data["timestamp"] == entry["time"]
        # other chunks sum the block moments in another order: equal to rounding
        np.testing.assert_allclose(d.scores, np.asarray(data["scores"], dtype=float),
                                   rtol=1e-9, atol=0)
