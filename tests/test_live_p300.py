"""The P300 calibration's parts without a browser: the protocol, the calibration grid, the
synthetic stream's page flashes, the recording's flashes, the fit (CV AUC, accuracy vs
repetitions, the saved detector, the report), the P300 virtual subject's attention and
the command's refusals."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bcicore.app.calibration import P300CalibrationGrid
from bcicore.cli import build_parser
from bcicore.errors import ValidationError
from bcicore.live.calibrate_p300 import P300CalibrationProtocol, p300_flashes
from bcicore.live.fitting_p300 import fit_p300_calibration, write_p300_report
from bcicore.live.virtual_p300 import p300_calibration_attention
from bcicore.live.virtual_subject import PageView
from bcicore.p300.calibration import CalibratedP300
from bcicore.p300.online import P300StreamDetector
from bcicore.p300.speller import FlashSchedule
from bcicore.persistence import load_decoder, save_decoder
from bcicore.protocols import Decision
from bcicore.simulate.p300 import p300_topography
from bcicore.simulate.p300_stream import SyntheticP300Stream
from bcicore.stream.recorder import Recorder


def test_the_default_protocol_is_the_seeds_copy_spelling_calibration():
    p = P300CalibrationProtocol()
    order = p.order()
    assert (p.n_sequences, p.n_repetitions, p.flash_duration, p.isi) == (5, 3, 0.1, 0.1)
    assert len(order) == p.n_trials == 5 and len(set(order)) == 5  # no cell twice
    assert p.n_codes == 8 and p.sequence_seconds == pytest.approx(1.0 + 4.8 + 1.0)
    assert p.order() == order and P300CalibrationProtocol(random_state=1).order() != order
    assert len(set(P300CalibrationProtocol(n_sequences=16).order())) == 16
    d = p.to_dict()
    assert d["paradigm"] == "p300" and json.loads(json.dumps(d)) == d


@pytest.mark.parametrize("kwargs, argument", [({"n_sequences": 0}, "n_sequences"),
                                              ({"n_repetitions": 0}, "n_repetitions"),
                                              ({"pause": -1.0}, "pause"),
                                              ({"cue": float("nan")}, "cue")])
def test_a_bad_p300_protocol_is_refused_by_name(kwargs, argument):
    with pytest.raises(ValidationError) as err:
        P300CalibrationProtocol(**kwargs)
    assert err.value.argument == argument


def test_the_calibration_grid_cues_a_cell_and_plays_one_schedule_per_sequence():
    screens = P300CalibrationGrid(n_repetitions=2, random_state=0)
    screens.configure(60.0)
    assert screens.paused  # nothing flashes before the first sequence
    msg = screens.cue(1, 5, "@FWRD").messages[0]
    label_cell = list(screens.grid.position("@FWRD"))
    assert msg["type"] == "grid" and msg["calibration"] == {
        "trial": 1, "n_trials": 5, "phase": "cue", "cue": "@FWRD", "cell": label_cell}
    assert "@FWRD" in msg["title"] and screens.paused
    screens.flash()
    assert not screens.paused
    flashes = screens.new_schedule()  # what the server's flash loop draws
    assert flashes["type"] == "flashes" and len(flashes["codes"]) == 16
    assert screens.paused  # one schedule: the loop waits for the next sequence
    assert screens.pause().messages[0]["calibration"]["phase"] == "pause"
    decided = Decision(label="@FWRD", scores=np.ones(16) / 16, time=1.0, confident=True)
    assert screens.decision(decided) is None
    assert screens.selection(3) is None and screens.key("Enter") is None
    done = screens.done().messages[0]
    assert done["calibration"]["phase"] == "done" and done["calibration"]["cell"] is None
    with pytest.raises(ValidationError):
        screens.cue(2, 5, "no such cell")


def test_page_flashes_evoke_what_the_streams_own_schedule_evokes():
    """``flash`` (the page's flashes) gives the EEG the stream's own schedule gives."""
    a = SyntheticP300Stream(snr=1.0, sfreq=256.0, random_state=4)
    b = SyntheticP300Stream(snr=1.0, sfreq=256.0, random_state=4)
    for s in (a, b):
        s.attend("@FWRD")
        s.read(64)
    sched = FlashSchedule(a.grid, 2, random_state=9)
    a.start_trial(2, random_state=9)
    for onset, code in zip(np.round(sched.onsets * 256.0).astype(int), sched.codes):
        b.flash(64 + int(onset), int(code))
    xa = np.concatenate([a.read(8)[0] for _ in range(120)], axis=1)
    xb = np.concatenate([b.read(8)[0] for _ in range(120)], axis=1)
    np.testing.assert_allclose(xa, xb)
    assert [(f.sample, f.code, f.target) for f in a.flashes] == \
        [(f.sample, f.code, f.target) for f in b.flashes]
    assert sum(f.target for f in b.flashes) == 4  # its row and column, twice
    # a marker that comes late adds the part of the ERP still to come
    c = SyntheticP300Stream(snr=2.0, sfreq=256.0, random_state=4)
    d = SyntheticP300Stream(snr=2.0, sfreq=256.0, random_state=4)
    for s in (c, d):
        s.attend("@FWRD")
    c.flash(0, c.grid.codes_of("@FWRD")[0])
    early = c.read(256)[0]
    d.read(32)
    d.flash(0, d.grid.codes_of("@FWRD")[0])
    late = d.read(224)[0]
    np.testing.assert_allclose(late, early[:, 32:])
    with pytest.raises(ValidationError):
        d.flash(0, 99)


_MAIN = "import sys; from bcicore.cli import main; sys.exit(main(sys.argv[1:]))"
_SRC = str(Path(__file__).resolve().parents[1] / "src")


def _bcicore(args, **kwargs):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([_SRC, os.environ.get("PYTHONPATH",
                                                                            "")]))
    return subprocess.run([sys.executable, "-c", _MAIN, *args], env=env,
                          capture_output=True, text=True, timeout=120, **kwargs)


def _record_p300(folder, protocol, snr=1.5, seed=0, drop_last=0, latency=0.004):
    """A P300 calibration recording as the command makes it: EEG in amplifier chunks on
    an LSL-like clock, the driver's cue and schedule markers, the page's flash onsets
    (``latency`` s after the EEG's time of the flash, as clock-synced frame times)."""
    sf, chunk, t0 = 256.0, 8, 1000.0
    eeg = SyntheticP300Stream(snr=snr, sfreq=sf, random_state=seed)
    rng = np.random.default_rng(seed)
    n = 0
    with Recorder(folder, sfreq=sf, ch_names=eeg.ch_names, protocol=protocol.to_dict(),
                  fsync=False) as rec:
        def run(seconds):
            nonlocal n
            for _ in range(int(round(seconds * sf / chunk))):
                rec.write(eeg.read(chunk)[0], t0 + (n + np.arange(chunk)) / sf)
                n += chunk

        run(1.0)
        order = protocol.order()
        for k, cell in enumerate(order[:len(order) - drop_last], start=1):
            eeg.attend(cell)
            rec.mark([(t0 + n / sf, json.dumps({"kind": "cue", "trial": k, "cell": cell,
                                                "codes": list(eeg.grid.codes_of(cell))}))])
            run(protocol.cue)
            rec.mark([(t0 + n / sf, json.dumps({"kind": "flashes", "trial": k,
                                                "schedule": k}))])
            sched = FlashSchedule(eeg.grid, protocol.n_repetitions, random_state=rng)
            marks = []
            for j, (onset, code) in enumerate(zip(sched.onsets, sched.codes)):
                sample = n + int(round(onset * sf))
                eeg.flash(sample, int(code))
                marks.append((t0 + sample / sf + latency, json.dumps(
                    {"kind": "flash", "id": k, "index": j, "code": int(code)})))
            rec.mark(marks)
            run(sched.onsets[-1] + 0.2 + protocol.pause)
        eeg.attend(None)
        run(1.0)
    return folder


def test_a_p300_recording_is_fitted_saved_and_reported(tmp_path):
    protocol = P300CalibrationProtocol(n_sequences=5, n_repetitions=3)
    folder = _record_p300(tmp_path / "recording", protocol)
    flashes = p300_flashes(folder)
    assert len(flashes.onsets) == 5 * 3 * 8 and flashes.n_cued == 5
    assert flashes.target.sum() == 5 * 3 * 2  # the cued cell's row and column
    assert set(flashes.repetition.tolist()) == {0, 1, 2}
    fit = fit_p300_calibration(folder, protocol, classifier="xdawn-lda", n_folds=5)
    s = fit.summary
    assert s["sequences_used"] == 5 and s["flashes_used"] == 120 and s["targets"] == 30
    assert s["cv_auc"] > 0.8  # a clean synthetic subject
    lo, hi = s["cv_auc_ci95"]
    assert lo <= s["cv_auc"] <= hi and len(s["cv_auc_folds"]) == 5
    reps = s["accuracy_vs_repetitions"]
    assert list(reps) == ["1", "2", "3"] and reps["3"]["accuracy"] >= 0.6
    assert isinstance(fit.detector, P300StreamDetector)
    assert isinstance(fit.detector.classifier, CalibratedP300)
    # saved (no pickle), loaded, and the same evidence for the same epochs
    save_decoder(fit.detector, tmp_path / "decoder", ch_names=[f"EEG{i + 1}" for i in
                                                                 range(8)], meta=s)
    saved = load_decoder(tmp_path / "decoder", sfreq=256.0)
    np.testing.assert_allclose(saved.detector.score_epochs(fit.X[:10]),
                               fit.detector.score_epochs(fit.X[:10]))
    with pytest.raises(ValidationError):
        load_decoder(tmp_path / "decoder", sfreq=250.0)
    report = write_p300_report(tmp_path / "report.html", fit, protocol, 256.0)
    text = report.read_text()
    assert "Target vs non-target ERPs" in text and "Accuracy vs repetitions" in text
    assert "CV AUC" in text


def test_too_few_cued_cells_for_the_cross_validation_are_refused(tmp_path):
    protocol = P300CalibrationProtocol(n_sequences=3, n_repetitions=2)
    folder = _record_p300(tmp_path / "recording", protocol, drop_last=1)
    with pytest.raises(ValidationError) as err:
        fit_p300_calibration(folder, protocol, classifier="xdawn-lda", n_folds=3)
    assert err.value.argument == "sequences" and "2 complete of 2 cued" in str(err.value)


def test_the_p300_subject_attends_the_cued_cell_from_cue_to_pause():
    view = PageView("http://127.0.0.1:1/?token=x")
    assert p300_calibration_attention(view) is None  # no page yet
    for phase, want in (("cue", "@FWRD"), ("flash", "@FWRD"), ("pause", "@FWRD"),
                        ("done", None)):
        view.grid = {"type": "grid", "calibration": {"phase": phase, "cue": "@FWRD"}}
        assert p300_calibration_attention(view) == want
    view.grid = {"type": "grid"}  # a grid that is no calibration
    assert p300_calibration_attention(view) is None


def test_the_p300_options_parse_with_the_seeds_defaults():
    args = build_parser().parse_args(["calibrate", "--paradigm", "p300", "--out", "x"])
    assert (args.sequences, args.repetitions, args.flash_duration, args.isi,
            args.min_gap, args.folds) == (5, 3, 0.1, 0.1, 0.6, 4)
    assert args.pause is None and args.classifier is None  # per paradigm: see --help
    args = build_parser().parse_args(["virtual-subject", "--paradigm", "p300", "--url",
                                      "http://127.0.0.1:1/?token=x"])
    assert (args.markers, args.latency) == ("bcicore-app", 0.3)


@pytest.mark.parametrize("extra, word", [
    (["--classifier", "no-such"], "--classifier"),
    (["--folds", "9"], "--folds"),
    (["--carry", "-1"], "--carry"),
    (["--param", "a=1"], "--param"),
    (["--detector", "ssvep-cca-lr"], "--detector"),
])
def test_bad_p300_calibration_options_exit_2_with_one_line(tmp_path, extra, word):
    run = _bcicore(["calibrate", "--paradigm", "p300", "--out", str(tmp_path / "out"),
                    "--timeout", "0.5", *extra])
    assert run.returncode == 2, run.stderr
    assert word in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # refused before anything is made


@pytest.mark.parametrize("extra, word", [(["--latency", "0"], "latency"),
                                         (["--accuracy", "0.99"], "accuracy"),
                                         (["--snr", "nan"], "snr")])
def test_a_bad_p300_subject_exits_2_with_one_line(extra, word):
    run = _bcicore(["virtual-subject", "--paradigm", "p300", "--duration", "1", "--url",
                    "http://127.0.0.1:1/?token=x", *extra])
    assert run.returncode == 2, run.stderr
    lines = [x for x in run.stderr.strip().splitlines() if "INFO|" not in x]
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in run.stderr


def test_an_unwritable_out_and_a_p300_session_subject_without_a_user_model_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for cmd in (["calibrate", "--paradigm", "p300", "--out", str(blocker / "cal"),
                 "--timeout", "0.5"],
                ["virtual-subject", "--paradigm", "p300", "--task", "session", "--url",
                 "http://127.0.0.1:1/?token=x", "--attention", "bcicore:NoSuchUser"]):
        run = _bcicore(cmd)
        assert run.returncode == 2, run.stderr
        assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_the_p300_subject_answers_the_pages_flashes_of_the_cued_cell(tmp_path):
    """A real page server (no browser: the test publishes the flash onsets as the page
    would), the subject following it as a read-only tab, its EEG read over LSL: the
    flashes of the cued cell's row and column carry the P300."""
    pytest.importorskip("aiohttp", reason="the page needs the app extra")
    pytest.importorskip("mne_lsl", reason="the EEG and the markers go over LSL")
    import threading
    import time

    from bcicore.app.markers import clock
    from bcicore.app.server import AppServer
    from bcicore.live.virtual_p300 import P300VirtualSubject
    from bcicore.stream.sources import LSLSource

    tag = f"p3vs-{os.getpid()}"
    screens = P300CalibrationGrid(random_state=0)
    server = AppServer(screens, port=0, marker_name=tag)
    url = server.start()
    # latency 1 s: every flash marker is in before its response is published even on a
    # busy machine (a marker later than the latency loses the part of its ERP before
    # it: the 0.3 s default missed the P3 gap by 3 % under a load average of 4.8)
    subject = P300VirtualSubject(url, snr=3.0, markers=tag, name=tag, random_state=1,
                                 latency=1.0, log=tmp_path / "attention.jsonl")
    runner = threading.Thread(target=subject.run, args=(60.0,), daemon=True)
    runner.start()
    source = None
    try:
        source = LSLSource(tag, timeout=30.0, stall_timeout=30.0)
        server.push(screens.cue(1, 1, "@FWRD"))
        chunks, stamps = [], []

        def read(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                x, ts = source.read(timeout=0.2)
                chunks.append(x)
                stamps.append(ts)

        read(4.0)  # the subject finds the page and the flash stream
        assert subject.view is not None and subject.view.grid is not None
        sched = FlashSchedule(screens.grid, 3, random_state=2)
        onsets = []
        start = clock() + 0.5
        for j, (t, code) in enumerate(zip(sched.onsets, sched.codes)):
            while clock() < start + t:
                read(0.01)
            onsets.append(clock())
            server.markers.push({"kind": "flash", "id": 1, "index": j, "code": int(code)},
                                onsets[-1])
        read(3.0)  # the last epoch, published 1 s late
    finally:
        subject.stop()
        runner.join(10.0)
        if source is not None:
            source.close()
        server.stop()
    assert subject.n_flashes == 24 and subject.n_samples > 0
    assert subject.chunk == 8 and subject.sfreq == 256.0
    data, ts = np.concatenate(chunks, axis=1), np.concatenate(stamps)
    samples = np.searchsorted(ts, onsets)
    from bcicore.p300 import epochs_from_events

    X = epochs_from_events(data, 256.0, samples, 0.0, 0.6)
    target = np.isin(sched.codes, screens.grid.codes_of("@FWRD"))
    p3 = slice(int(0.25 * 256), int(0.42 * 256))
    # on the channel where the subject's P3 is largest (its topography's peak: SNR 3 x
    # 10 µV background, ~20 µV expected over the window); the back channel the test read
    # before carries half of it (gain 0.52), which put 10 µV at the expected value there
    ch = int(np.argmax(p300_topography(X.shape[1])[0]))
    gap = X[target][:, ch, p3].mean() - X[~target][:, ch, p3].mean()
    assert gap > 10e-6
    log = [json.loads(line) for line in (tmp_path / "attention.jsonl").read_text()
           .splitlines()]
    assert {"t", "cell"} <= set(log[-1]) and log[-1]["cell"] == "@FWRD"


class _GridPage:
    """The page server as the P300 driver sees it: it plays every schedule the grid is
    asked for at once (the real server and page run in tests/test_live_e2e.py)."""

    url = "http://127.0.0.1:1/?token=x"

    def __init__(self, screens, interrupt_at=None):
        self.screens, self.interrupt_at = screens, interrupt_at
        self.shown, self.events = [], []
        self.markers = self  # push(event, t): the driver's markers

    def controller_state(self):
        return {"connected": True, "focused": True, "synced": True}

    def push(self, update, t=None):
        if t is not None:  # a marker
            self.events.append(update)
            return
        self.shown.append(update.messages[0])
        phase = update.messages[0].get("calibration", {}).get("phase")
        if phase == "cue" and update.messages[0]["calibration"]["trial"] == \
                self.interrupt_at:
            raise KeyboardInterrupt
        if phase == "flash":
            self.screens.new_schedule()
            self.screens.played = self.screens.schedule_id


def test_a_stalled_amplifier_or_ctrl_c_ends_the_p300_run_with_the_recording_readable(
        tmp_path):
    """A real LSL outlet that stops sending mid-calibration, read through LSLSource into
    the Recorder: the run stops and says why, the recording is closed and MNE reads it."""
    pytest.importorskip("mne_lsl", reason="the EEG goes over LSL")
    import threading
    import time

    from mne_lsl.lsl import StreamInfo, StreamOutlet, local_clock

    from bcicore.live.calibrate_command import stopped_status
    from bcicore.live.calibrate_p300 import run_sequences
    from bcicore.stream.recording import read_recording
    from bcicore.stream.sources import LSLSource

    name = f"p3stall-{os.getpid()}"
    info = StreamInfo(name, "EEG", 2, 256.0, "float32", f"{name}-uid")
    outlet = StreamOutlet(info, chunk_size=8)
    halt = threading.Event()

    def amplifier(seconds):
        t0, n = local_clock(), 0
        while not halt.is_set() and local_clock() - t0 < seconds:
            while n < (local_clock() - t0) * 256.0:
                outlet.push_chunk(np.zeros((8, 2), np.float32) + 1e-6,
                                  t0 + (n + np.arange(8)) / 256.0)
                n += 8
            time.sleep(0.01)

    sender = threading.Thread(target=amplifier, args=(4.0,), daemon=True)
    sender.start()
    protocol = P300CalibrationProtocol(n_sequences=16, n_repetitions=1, cue=0.2,
                                       pause=0.5)
    screens = P300CalibrationGrid(n_repetitions=1, random_state=0)
    screens.configure(60.0)
    source = LSLSource(name, timeout=20.0, stall_timeout=1.0)
    try:
        with Recorder.for_source(tmp_path / "recording", source,
                                 protocol=protocol.to_dict(), fsync=False) as rec:
            result = run_sequences(_GridPage(screens), screens, protocol,
                                   source=rec.tee(source), page_timeout=5)
    finally:
        halt.set()
        source.close()
    assert result.stopped.startswith("eeg stalled"), result.stopped
    assert 0 < result.n_shown < protocol.n_sequences
    with pytest.raises(Exception, match="eeg stalled"):
        stopped_status(result, 0, "sequences", tmp_path / "recording")
    raw = read_recording(tmp_path / "recording")  # closed and readable
    assert raw.n_times > 256 and raw.info["sfreq"] == 256.0
    # Ctrl-C at the second cue: the run ends "interrupted", the command exits 130
    screens = P300CalibrationGrid(n_repetitions=1, random_state=0)
    screens.configure(60.0)
    page = _GridPage(screens, interrupt_at=2)
    result = run_sequences(page, screens, P300CalibrationProtocol(cue=0.0, pause=0.0),
                           page_timeout=5)
    assert result.stopped == "interrupted" and result.n_shown == 1
    assert page.shown[-1]["calibration"]["phase"] == "done"
    assert [e["kind"] for e in page.events] == ["cue", "flashes"]  # sequence 1 only
    assert stopped_status(result, 1, "sequences", tmp_path) == 130


def test_the_p300_subject_takes_the_pages_layout_so_every_session_cell_can_be_attended():
    """The session grid has ``*KNOCK`` where the seed's grid has ``CPOSE``: a subject
    that kept its own layout rested at the Fig. 4 task's ``*KNOCK`` and the task could
    never finish (seen in a live experiment)."""
    from bcicore.live.virtual_p300 import P300VirtualSubject
    from bcicore_robot.grid_user import SESSION_GRID

    def wants_knock(view):
        return "*KNOCK"

    subject = P300VirtualSubject("http://127.0.0.1:1/?token=x", snr=1.0,
                                 attention=wants_knock, random_state=0)
    assert subject.view is not None
    subject.view.grid = {"type": "grid", "labels": [list(r) for r in SESSION_GRID]}
    assert subject._attend() == "*KNOCK"
    assert subject.eeg.grid.position("*KNOCK") == (2, 1)
    assert subject.n_unknown == 0
    # a malformed or differently shaped layout from the page is not taken
    subject.view.grid = {"type": "grid", "labels": [["A", "B"], ["C"]]}
    assert subject._attend() == "*KNOCK"
    subject.view.grid = {"type": "grid", "labels": [["A", "B"], ["C", "D"]]}
    assert subject._attend() == "*KNOCK" and subject.eeg.grid.n_rows == 4
