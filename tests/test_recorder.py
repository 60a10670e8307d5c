"""Recorder: EEG + markers to rolling FIF segments as they arrive, read back by MNE.

Real components: ArraySource, the online runner and its event bus, MNE's FIF reader, a
recording subprocess killed with SIGKILL or interrupted with SIGINT, LSL on loopback.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid

import mne
import numpy as np
import pytest

from bcicore import plugins
from bcicore.errors import DataFormatError, DataNotFoundError, ValidationError
from bcicore.interface.events import EventBus
from bcicore.stream.recorder import (
    Recorder,
    read_events,
    read_markers,
    read_recording,
    read_timestamps,
)
from bcicore.stream.runner import OnlineRunner
from bcicore.stream.sources import ArraySource, Marker

SRC = os.path.abspath(os.path.join(os.path.dirname(__file__), os.pardir, "src"))
SFREQ = 256.0


def _signal(n_channels=4, seconds=10.0, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_channels, int(seconds * SFREQ))) * 1e-5


def _record_all(folder, x, samples, codes, chunk=16, **kwargs):
    src = ArraySource(x, SFREQ, chunk_size=chunk, start_time=1000.0)
    mk = src.marker_source(samples, codes)
    with Recorder.for_source(folder, src, **kwargs) as rec:
        source, markers = rec.tee(src), rec.tee_markers(mk)
        while not src.ended:
            source.read()
            markers.read()
    return rec


def test_recording_reads_back_exactly_with_markers_on_their_samples(tmp_path):
    x = _signal()
    samples, codes = [10, 300, 767, 768, 1000, 2559], ["cue", 2, "a", "b", 7, "end"]
    folder = tmp_path / "run"
    rec = _record_all(folder, x, samples, codes, segment_length=3.0,
                      protocol={"paradigm": "ssvep", "trials": 2})
    raw = read_recording(folder)
    np.testing.assert_array_equal(raw.get_data(), x)  # fmt="double": bit for bit
    assert raw.ch_names == rec.ch_names and raw.info["sfreq"] == SFREQ
    onsets = np.round(raw.annotations.onset * SFREQ).astype(int)
    assert onsets.tolist() == samples
    assert list(raw.annotations.description) == [str(c) for c in codes]
    # four 3-s segments, each a FIF file that MNE opens on its own
    side = json.loads((folder / "recording.json").read_text())
    assert side["segments"] == [f"eeg_{k:03d}_raw.fif" for k in range(4)]
    seg1 = mne.io.read_raw_fif(folder / "eeg_001_raw.fif", preload=True, verbose=False)
    assert seg1.first_samp == 768 and seg1.n_times == 768
    np.testing.assert_array_equal(seg1.get_data(), x[:, 768:1536])
    assert list(seg1.annotations.description) == ["b", "7"]
    # the sidecar: what a later analysis needs
    assert side["status"] == "closed" and side["n_samples"] == x.shape[1]
    assert side["sfreq"] == SFREQ and side["ch_names"] == ["ch1", "ch2", "ch3", "ch4"]
    assert side["units"] == "V" and side["protocol"] == {"paradigm": "ssvep", "trials": 2}
    assert side["software"]["bcicore"] and side["software"]["mne"] == mne.__version__
    assert side["stream_name"].startswith("ArraySource") and side["start_time"]
    ts = read_timestamps(folder)
    np.testing.assert_array_equal(ts, 1000.0 + np.arange(x.shape[1]) / SFREQ)
    arrived = read_markers(folder)
    assert [m["code"] for m in arrived] == codes
    assert [m["timestamp"] for m in arrived] == [1000.0 + s / SFREQ for s in samples]


def test_gaps_are_annotated_and_listed(tmp_path):
    x = _signal(seconds=4.0)
    ts = 50.0 + np.arange(x.shape[1]) / SFREQ
    ts[600:] += 0.5  # 128 samples lost by the amplifier
    folder = tmp_path / "gap"
    with Recorder(folder, sfreq=SFREQ, ch_names=["a", "b", "c", "d"]) as rec:
        for i in range(0, x.shape[1], 100):
            rec.write(x[:, i:i + 100], ts[i:i + 100])
    raw = read_recording(folder)
    assert list(raw.annotations.description) == ["BAD_gap"]
    assert int(round(raw.annotations.onset[0] * SFREQ)) == 600
    side = json.loads((folder / "recording.json").read_text())
    assert side["gaps"] == [{"sample": 600, "before": ts[599], "after": ts[600],
                             "n_missing": 128}]


def test_markers_before_and_after_their_samples_land_on_them(tmp_path):
    x = _signal(seconds=5.0)
    ts = np.arange(x.shape[1]) / SFREQ
    with Recorder(tmp_path / "m", sfreq=SFREQ, ch_names=list("abcd"),
                  segment_length=2.0) as rec:
        rec.mark([Marker(ts[700], "early")])  # arrives before its sample: waits for it
        rec.write(x[:, :600], ts[:600])
        rec.write(x[:, 600:1100], ts[600:1100])  # segment 1 (512-1023) is the previous one
        rec.flush()
        # late: the flushed previous segment is written again; older: markers.jsonl only
        rec.mark([(ts[600], "late"), (ts[1000], 3), (ts[100], "too late")])
        rec.write(x[:, 1100:], ts[1100:])
        rec.mark([(ts[-1] + 10.0, "after the end")])  # never gets a sample
    raw = read_recording(tmp_path / "m")
    got = sorted(zip(np.round(raw.annotations.onset * SFREQ).astype(int).tolist(),
                     raw.annotations.description))
    assert got == [(600, "late"), (700, "early"), (1000, "3")]
    assert rec.n_markers == 5 and rec.n_annotated == 3 and rec.n_late_markers == 2
    assert len(read_markers(tmp_path / "m")) == 5  # every arrival is in markers.jsonl


def test_event_streams_from_the_runners_bus(tmp_path):
    x = _signal(n_channels=2, seconds=6.0)
    src = ArraySource(x, SFREQ, chunk_size=32)
    det = plugins.create("detector", "ssvep-welch", sfreq=SFREQ, freqs=(12.0, 15.0, 20.0),
                         n_average=2)
    bus = EventBus()
    with Recorder.for_source(tmp_path / "ev", src) as rec:
        rec.attach(bus, {"bci.decision": "decisions", "robot.*": "poses"})
        with OnlineRunner(rec.tee(src), det, bus=bus, quality=False) as runner:
            stats = runner.run()
        bus.publish("robot.pose", {"x": 1.5, "y": np.float64(2.0)}, time=3.0)
        rec.log("selections", {"index": 1, "intended": None}, time=4.0)
    bus.close()
    decisions = read_events(tmp_path / "ev", "decisions")
    assert len(decisions) == stats.n_decisions > 0
    first = decisions[0]
    assert first["payload"]["topic"] == "bci.decision"
    assert first["payload"]["data"]["label"] in (12.0, 15.0, 20.0)
    assert len(first["payload"]["data"]["scores"]) == 3
    assert read_events(tmp_path / "ev", "poses")[0]["payload"]["data"] == {"x": 1.5, "y": 2.0}
    assert read_events(tmp_path / "ev", "selections") == [
        {"time": 4.0, "wall": pytest.approx(time.time(), abs=60),
         "payload": {"index": 1, "intended": None}}]
    side = json.loads((tmp_path / "ev" / "recording.json").read_text())
    assert side["event_streams"] == ["decisions", "poses", "selections"]
    np.testing.assert_array_equal(read_recording(tmp_path / "ev").get_data(), x)


def test_folder_checked_before_recording(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(ValidationError, match="folder: expected a folder that can be "
                                              "created") as info:
        Recorder(blocker / "run", sfreq=SFREQ, ch_names=["a"])
    assert info.value.argument == "folder"
    with pytest.raises(ValidationError, match="MB free"):
        Recorder(tmp_path / "full", sfreq=SFREQ, ch_names=["a"], min_free=1e18)
    with pytest.raises(ValidationError, match="MB free"):  # a year of 64 channels
        Recorder(tmp_path / "long", sfreq=SFREQ, ch_names=[f"c{i}" for i in range(64)],
                 min_free=0, expected_duration=3.2e7 * 1e4)
    with Recorder(tmp_path / "once", sfreq=SFREQ, ch_names=["a"]):
        pass
    with pytest.raises(ValidationError, match="without a recording"):
        Recorder(tmp_path / "once", sfreq=SFREQ, ch_names=["a"])
    if os.geteuid() != 0:  # root writes anywhere; the read-only case needs a user
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(ValidationError, match="a writable folder"):
            Recorder(ro, sfreq=SFREQ, ch_names=["a"])


@pytest.mark.parametrize("kwargs, argument", [
    ({"ch_names": []}, "ch_names"),
    ({"ch_names": ["a", "a"]}, "ch_names"),
    ({"ch_names": "abc"}, "ch_names"),
    ({"ch_types": ["eeg"]}, "ch_types"),
    ({"ch_types": "brain"}, "ch_types"),
    ({"sfreq": 0}, "sfreq"),
    ({"fmt": "int"}, "fmt"),
    ({"protocol": [1, 2]}, "protocol"),
    ({"segment_length": -1}, "segment_length"),
])
def test_bad_arguments_are_named(tmp_path, kwargs, argument):
    params = {"sfreq": SFREQ, "ch_names": ["a", "b"], **kwargs}
    with pytest.raises(ValidationError) as info:
        Recorder(tmp_path / "bad", **params)
    assert info.value.argument == argument
    assert not (tmp_path / "bad" / "recording.json").exists()


def test_bad_input_while_recording(tmp_path):
    with Recorder(tmp_path / "r", sfreq=SFREQ, ch_names=["a", "b"]) as rec:
        with pytest.raises(ValidationError, match="chunk"):
            rec.write(np.zeros((3, 4)), np.arange(4.0))
        with pytest.raises(ValidationError, match="markers"):
            rec.mark([(float("nan"), "x")])
        with pytest.raises(ValidationError, match="stream"):
            rec.log("../escape", {})
    with pytest.raises(ValidationError, match="closed"):
        rec.write(np.zeros((2, 4)), np.arange(4.0))


def test_reading_what_is_not_a_recording(tmp_path):
    with pytest.raises(DataNotFoundError):
        read_recording(tmp_path)
    (tmp_path / "recording.json").write_text(json.dumps({"format": "someone-else/3"}))
    with pytest.raises(DataFormatError, match="format"):
        read_recording(tmp_path)


_CHILD = """
import signal, sys, time
# Ctrl-C as in a terminal, even when this test runs where SIGINT is ignored (a shell's
# background job)
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
from bcicore.stream.recorder import Recorder
from bcicore.stream.sources import ArraySource
from bcicore import plugins
from bcicore.stream.runner import OnlineRunner

x = np.random.default_rng(0).standard_normal((4, 256 * 120)) * 1e-5
src = ArraySource(x, 256.0, chunk_size=8, realtime=True)
markers = src.marker_source(np.arange(64, 256 * 120, 128), list(range(240)))
with Recorder.for_source(sys.argv[1], src, segment_length=2.0, flush_interval=0.25) as rec:
    source, mk = rec.tee(src), rec.tee_markers(markers)
    if sys.argv[2] == "loop":
        print("started", flush=True)
        while True:
            source.read()
            mk.read()
    det = plugins.create("detector", "ssvep-welch", sfreq=256.0, freqs=(12., 15., 20.))
    runner = OnlineRunner(source, det, markers=mk, quality=False)
    print("started", flush=True)
    stats = runner.run()
print("samples", stats.n_samples, "interrupted", stats.interrupted, flush=True)
"""


def _start_child(folder, mode):
    env = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(folder), mode],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "started", proc.stderr.read()
    return proc


def _flushed(folder, at_least, deadline=60.0):
    """Samples the sidecar says are on disk, once at least ``at_least`` are."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < deadline:
        try:
            n = json.loads((folder / "recording.json").read_text())["n_samples"]
        except (OSError, ValueError):
            n = 0
        if n >= at_least:
            return n
        time.sleep(0.05)
    raise AssertionError(f"fewer than {at_least} samples flushed in {deadline} s")


def test_a_killed_recorder_leaves_a_readable_recording(tmp_path):
    folder = tmp_path / "killed"
    proc = _start_child(folder, "loop")
    try:
        n_on_disk = _flushed(folder, at_least=int(3.5 * SFREQ))  # past one segment
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    x = np.random.default_rng(0).standard_normal((4, 256 * 120)) * 1e-5
    raw = read_recording(folder)
    n = raw.n_times
    assert n >= n_on_disk  # what the sidecar had announced is there (flushed on)
    np.testing.assert_array_equal(raw.get_data(), x[:, :n])  # a clean prefix, bit for bit
    # every marker whose sample made it to disk before the last flush is annotated
    onsets = np.round(raw.annotations.onset * SFREQ).astype(int)
    expected = np.arange(64, n_on_disk, 128)
    assert set(expected.tolist()) <= set(onsets.tolist())
    assert np.all(onsets < n)
    # each segment is a FIF of its own; the sidecar says the recording was not closed
    for f in sorted(folder.glob("eeg_*_raw.fif")):
        mne.io.read_raw_fif(f, verbose=False)
    assert json.loads((folder / "recording.json").read_text())["status"] == "recording"
    assert read_timestamps(folder).size >= n_on_disk


def test_ctrl_c_closes_the_recording_with_everything_read(tmp_path):
    folder = tmp_path / "interrupted"
    proc = _start_child(folder, "runner")
    try:
        _flushed(folder, at_least=int(1.5 * SFREQ))
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    words = out.split()
    assert words[words.index("interrupted") + 1] == "True"
    n_read = int(words[words.index("samples") + 1])
    side = json.loads((folder / "recording.json").read_text())
    # every sample the runner read is on disk (and at most the one chunk it was reading
    # when Ctrl-C came)
    assert side["status"] == "closed" and n_read <= side["n_samples"] <= n_read + 8
    assert read_recording(folder).n_times == side["n_samples"]


def test_lsl_stream_and_markers_recorded_as_they_arrive(tmp_path):
    pytest.importorskip("mne_lsl")
    import threading

    from mne_lsl.lsl import StreamInfo, StreamOutlet, local_clock

    from bcicore.stream.sources import LSLMarkerSource, LSLSource

    name = f"bcicore-rec-{uuid.uuid4().hex[:8]}"
    eeg_info = StreamInfo(name, "EEG", 3, SFREQ, "float64", name)
    eeg_info.set_channel_names(["Oz", "O1", "O2"])
    eeg_out = StreamOutlet(eeg_info, chunk_size=8)
    mk_out = StreamOutlet(StreamInfo(name + "-markers", "Markers", 1, 0.0, "string",
                                     name + "-m"))
    x = _signal(n_channels=3, seconds=8.0, seed=3)
    stop = threading.Event()
    pushed: list[float] = []  # time stamp of every sample pushed

    def push():
        t0, i = local_clock(), 0
        while not stop.is_set() and i < x.shape[1]:
            due = int((local_clock() - t0) * SFREQ)
            if due > i + 1:  # chunks of 2+ samples, as amplifiers send
                k = min(due, x.shape[1]) - i
                stamps = t0 + (i + np.arange(k)) / SFREQ
                eeg_out.push_chunk(np.ascontiguousarray(x[:, i:i + k].T), stamps)
                pushed.extend(stamps.tolist())
                if i // 256 != (i + k) // 256:  # a marker on each whole second
                    s = (i + k) // 256 * 256
                    mk_out.push_sample([f"s{s}"], t0 + s / SFREQ)
                i += k
            time.sleep(0.004)

    thread = threading.Thread(target=push, daemon=True)
    thread.start()
    try:
        src = LSLSource(name, timeout=10.0)
        mk = LSLMarkerSource(name + "-markers", timeout=10.0)
        folder = tmp_path / "lsl"
        with src, mk, Recorder.for_source(folder, src) as rec:
            source, markers = rec.tee(src), rec.tee_markers(mk)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 4.0:
                source.read(timeout=0.05)
                markers.read()
    finally:
        stop.set()
        thread.join(timeout=10)
    raw = read_recording(folder)
    assert raw.ch_names == ["Oz", "O1", "O2"] and raw.n_times > SFREQ
    ts = read_timestamps(folder)
    # the recorded samples are a contiguous run of the pushed ones, bit for bit
    first = int(np.argmin(np.abs(np.asarray(pushed) - ts[0])))
    np.testing.assert_array_equal(raw.get_data(), x[:, first:first + raw.n_times])
    assert raw.n_times == ts.size
    # each second marker sits on the sample pushed at that second
    for onset, text in zip(raw.annotations.onset, raw.annotations.description):
        assert first + int(round(onset * SFREQ)) == int(text[1:])
    assert len(raw.annotations) >= 1


def test_a_disk_that_goes_away_keeps_the_data_in_memory_and_close_says_so(tmp_path):
    folder = tmp_path / "gone"
    x = _signal(seconds=2.0)
    rec = Recorder(folder, sfreq=SFREQ, ch_names=list("abcd"), flush_interval=0.05)
    rec.write(x[:, :256], np.arange(256) / SFREQ)
    rec.flush()
    import shutil

    shutil.rmtree(folder)  # the USB disk pulled out
    rec.write(x[:, 256:], np.arange(256, 512) / SFREQ)
    with pytest.raises(OSError):
        rec.flush()
    assert isinstance(rec.write_error, OSError)  # the background thread keeps trying
    assert rec.n_samples == 512
    folder.mkdir()  # back: the next flush writes the current segment whole again
    rec.flush()
    assert rec.write_error is None
    seg = mne.io.read_raw_fif(folder / "eeg_000_raw.fif", preload=True, verbose=False)
    np.testing.assert_array_equal(seg.get_data(), x[:, :512])
    shutil.rmtree(folder)
    with pytest.raises(OSError):
        rec.close()  # the final write failed: said, not swallowed
    assert rec.closed


def test_a_recorded_folder_is_served_by_replay_with_its_markers(tmp_path):
    from bcicore.replay import load_recording

    x = _signal(seconds=6.0)
    samples, codes = [10, 300, 1000], ['{"kind":"cue","freq":13.0}', 2, "end"]
    folder = tmp_path / "run"
    _record_all(folder, x, samples, codes, segment_length=2.0)
    rec = load_recording(folder)
    assert rec.kind == "eeg" and rec.source == str(folder)
    np.testing.assert_array_equal(rec.raw.get_data(), x)
    assert rec.samples.tolist() == samples
    assert rec.codes == ['{"kind":"cue","freq":13.0}', "2", "end"]
    # a gap is not an event to serve
    ts = 50.0 + np.arange(x.shape[1]) / SFREQ
    ts[600:] += 0.5
    gap = tmp_path / "gap"
    with Recorder(gap, sfreq=SFREQ, ch_names=["a", "b", "c", "d"]) as r:
        r.write(x, ts)
    assert load_recording(gap).codes == []
    with pytest.raises(DataNotFoundError):
        load_recording(tmp_path)  # a folder, but not a recording
