"""BrainFlowSource on BrainFlow's own synthetic and playback-file boards (no hardware,
the real library code paths)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

pytest.importorskip("brainflow")  # the optional extra, not our own module

from bcicore.errors import StreamTimeoutError, ValidationError
from bcicore.protocols import Source
from bcicore.stream.brainflow import UV_TO_V, BrainFlowSource, _brainflow, board_id
from bcicore.stream.runner import OnlineRunner

SRC = os.path.join(os.path.dirname(__file__), os.pardir, "src")


def _drain(source: BrainFlowSource, seconds: float):
    chunks, stamps = [], []
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        x, ts = source.read(timeout=0.05)
        assert x.shape == (len(source.ch_names), ts.size)
        chunks.append(x)
        stamps.append(ts)
    return np.concatenate(chunks, axis=1), np.concatenate(stamps)


@pytest.fixture(scope="module")
def playback_file(tmp_path_factory):
    """Two seconds of the synthetic board written by BrainFlow's own DataFilter."""
    bs = _brainflow()
    from brainflow.data_filter import DataFilter

    board = bs.BoardShim(int(bs.BoardIds.SYNTHETIC_BOARD), bs.BrainFlowInputParams())
    board.prepare_session()
    try:
        board.start_stream()
        time.sleep(2.0)
        data = board.get_board_data()
        board.stop_stream()
    finally:
        board.release_session()
    path = tmp_path_factory.mktemp("brainflow") / "synthetic.csv"
    DataFilter.write_file(data, str(path), "w")
    return path, DataFilter.read_file(str(path))


def test_synthetic_board_streams_eeg_in_volts():
    bs = _brainflow()
    descr = bs.BoardShim.get_board_descr(int(bs.BoardIds.SYNTHETIC_BOARD))
    with BrainFlowSource("synthetic") as source:
        assert isinstance(source, Source)
        assert source.sfreq == descr["sampling_rate"] == 250
        assert source.ch_names == descr["eeg_names"].split(",")
        assert source.connected
        x, ts = _drain(source, 1.5)
        now = source.clock()
    assert not source.connected
    assert x.dtype == np.float64 and x.shape[0] == len(descr["eeg_channels"])
    # about 375 samples in 1.5 s at 250 Hz; the bounds leave room for a busy machine
    assert 100 <= ts.size <= 500
    assert np.all(np.diff(ts) > -1e-9)  # in order
    assert abs(now - ts[-1]) < 1.0 and abs(time.time() - ts[-1]) < 2.0  # Unix seconds
    # BrainFlow's synthetic EEG is tens to hundreds of microvolts: in volts, 1e-6..1e-2
    peak = np.abs(x).max(axis=1)
    assert np.all(peak > 1e-6) and np.all(peak < 1e-2)


def test_playback_gives_every_sample_once_in_volts_then_stalls_and_reconnects(
        playback_file):
    path, data = playback_file
    bs = _brainflow()
    eeg_rows = bs.BoardShim.get_eeg_channels(int(bs.BoardIds.SYNTHETIC_BOARD))
    expected = data[eeg_rows] * UV_TO_V
    source = BrainFlowSource("playback", master_board="synthetic", file=str(path),
                             config=["loopback_false"], stall_timeout=0.5)
    assert source.board_id == board_id("playback_file") and source.data_board_id == -1
    got = []
    with pytest.raises(StreamTimeoutError, match="sent nothing for"):
        while True:
            x, _ = source.read(timeout=0.1)
            got.append(x)
    x = np.concatenate(got, axis=1)
    np.testing.assert_array_equal(x, expected)  # each sample once, in order, in volts
    assert source.reconnect(timeout=0.1) and source.n_reconnects == 1
    x2, _ = _drain(source, 0.5)
    assert x2.shape[1] > 0
    np.testing.assert_array_equal(x2, expected[:, :x2.shape[1]])  # the file from its start
    source.close()
    source.close()  # idempotent
    with pytest.raises(StreamTimeoutError, match="not connected"):
        source.read(0.0)


def test_lsl_clock_maps_stamps_onto_local_clock():
    lsl = pytest.importorskip("mne_lsl.lsl")
    with BrainFlowSource("synthetic", clock="lsl") as source:
        _, ts = _drain(source, 0.5)
        assert source.clock is lsl.local_clock
        assert abs(lsl.local_clock() - ts[-1]) < 1.0


def test_runner_drives_a_detector_and_reconnects_after_the_board_stops(playback_file):
    from bcicore import plugins

    path, data = playback_file
    source = BrainFlowSource("playback", master_board="synthetic", file=str(path),
                             config=["loopback_false"], stall_timeout=0.3)
    detector = plugins.create("detector", "ssvep-welch", sfreq=source.sfreq,
                              freqs=(12.0, 15.0, 20.0), n_average=2, on_bad="skip")
    decisions = []
    # About reconnecting, not the rate check: the playback board stamps samples as its
    # thread emits them, and a starved thread emits slower (247 Hz for 250 in one
    # second of a loaded run, which the default 1 % tolerance rightly withholds); the
    # rate check has its own tests (tests/test_quality.py)
    with source, OnlineRunner(source, detector, decisions.append, quality=False,
                              reconnect_timeout=10.0, rate_tolerance=0.1) as runner:
        stats = runner.run(duration=6.0)
    assert stats.n_stalls >= 1 and stats.n_reconnects >= 1  # the file ended, came back
    assert stats.n_samples >= data.shape[1]
    assert len(decisions) >= 2 and all(d.label in (12.0, 15.0, 20.0) for d in decisions)


def test_board_that_cannot_be_prepared_names_board_and_reason(tmp_path):
    missing = tmp_path / "none.csv"
    with pytest.raises(StreamTimeoutError, match=r"could not be prepared.*INVALID_ARG"):
        BrainFlowSource("playback", master_board="synthetic", file=str(missing))
    with pytest.raises(StreamTimeoutError, match=r"'Cyton'.*/dev/ttyNOPE.*could not be "
                                                 r"prepared"):
        BrainFlowSource("cyton", serial_port="/dev/ttyNOPE")


@pytest.mark.parametrize("kwargs, argument", [
    ({"board": "no-such-board"}, "board"),
    ({"board": 10_000}, "board"),
    ({"board": "playback"}, "master_board"),
    ({"board": "synthetic", "master_board": "synthetic"}, "master_board"),
    ({"board": "synthetic", "clock": "gps"}, "clock"),
    ({"board": "synthetic", "serial_prot": "/dev/ttyUSB0"}, "serial_prot"),
    ({"board": "synthetic", "ip_port": "6677"}, "ip_port"),
    ({"board": "synthetic", "ch_names": ["Oz"]}, "ch_names"),
    ({"board": "synthetic", "ch_names": ["Oz"] * 16}, "ch_names"),
    ({"board": "synthetic", "stall_timeout": 0}, "stall_timeout"),
])
def test_bad_arguments_are_named(kwargs, argument):
    with pytest.raises(ValidationError) as info:
        BrainFlowSource(**kwargs)
    assert info.value.argument == argument


def test_board_names():
    assert board_id("synthetic") == board_id("SYNTHETIC_BOARD") == -1
    assert board_id("playback") == -3
    assert board_id("cyton") == 0


def test_missing_brainflow_names_the_extra():
    code = textwrap.dedent("""
        import sys
        sys.modules["brainflow"] = None  # as if not installed
        from bcicore.errors import MissingDependencyError
        from bcicore.stream.brainflow import BrainFlowSource
        try:
            BrainFlowSource("synthetic")
        except MissingDependencyError as exc:
            assert isinstance(exc, ImportError)
            print(exc)
    """)
    env = {**os.environ, "PYTHONPATH": os.path.abspath(SRC)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "pip install 'bcicore[brainflow]'" in out.stdout
