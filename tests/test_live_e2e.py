"""The whole live experiment, short: cap on (the virtual subject in another process) to
robot walking.

``bcicore calibrate`` and ``bcicore session`` run as the commands a lab runs (child
processes), the page in headless Chromium, the EEG and the markers over LSL on loopback,
the virtual subject in a third process following the page as a read-only tab. The
calibration is short (3 trials per class of 3 s); the session runs ~50 s of wall-clock
time with the robot in Study I's room and the skill store in SQLite. Nothing here asserts
a time: the limits below are timeouts for a busy 2-core machine.

The P300 calibration the same way (``bcicore calibrate --paradigm p300``, 4 cued cells x
2 repetitions: 64 flashes, 16 of them targets), the P300 virtual subject answering the
page's own flash onsets; then the live P300 session (``bcicore session --paradigm
p300``, ~60 s): the virtual subject selects the Fig. 4 task's commands, the grid robot
carries them out.
"""

from __future__ import annotations

import json
import os
import time

import pytest

pytest.importorskip("aiohttp", reason="the page and the virtual subject need the app extra")
pytest.importorskip("mne_lsl", reason="the EEG and the markers go over LSL (lsl extra)")

from bcicore.app.browser import Browser, find_chromium  # noqa: E402
from bcicore.errors import ValidationError  # noqa: E402
from bcicore.live.processes import page_address, start_command, stop_command  # noqa: E402
from bcicore.live.session import replay_session  # noqa: E402
from bcicore.live.session_p300 import replay_p300_session  # noqa: E402
from bcicore.p300.calibration import CalibratedP300  # noqa: E402
from bcicore.p300.online import P300StreamDetector  # noqa: E402
from bcicore.persistence import load_decoder  # noqa: E402
from bcicore.stream.recording import read_events, read_recording  # noqa: E402

pytestmark = pytest.mark.skipif(find_chromium() is None,
                                reason="needs Chromium: apt-get install -y chromium")


def _calibrate_on_page(tmp_path, subject_argv, calibrate_argv, url_file, shown):
    """The virtual subject and ``bcicore calibrate`` as child processes, the page in
    Chromium (the controlling tab) until the calibration has ended with status 0."""
    subject = start_command(subject_argv, log=tmp_path / "vs1.log")
    calib = None
    try:
        calib = start_command(calibrate_argv, log=tmp_path / "cal.log")
        with Browser() as browser:
            page = browser.new_page(page_address(url_file, calib, 120))
            page.wait_for("window.bcicoreApp && bcicoreApp.role === 'controller'", timeout=60)
            page.wait_for(shown, timeout=120)
            assert calib.wait(900) == 0, (tmp_path / "cal.log").read_text()[-3000:]
            page.close()
    finally:
        if calib is not None:
            stop_command(calib)  # a failed wait leaves no command behind
        stop_command(subject)


def test_calibrate_then_a_session_with_the_virtual_subject(tmp_path):
    pytest.importorskip("pymunk", reason="the session's robot needs the robot extra")
    stream = f"vs-{os.getpid()}"
    cal, ses = tmp_path / "calibration", tmp_path / "session"
    store = tmp_path / "skills.db"
    url_cal, url_ses = tmp_path / "cal.url", tmp_path / "ses.url"
    _calibrate_on_page(tmp_path, ["virtual-subject", "--url-file", str(url_cal), "--snr",
                                  "1.0", "--name", stream, "--seed", "3"],
                       ["calibrate", "--stream", stream, "--out", str(cal), "--port", "0",
                        "--url-file", str(url_cal), "--trials-per-class", "3", "--duration",
                        "3", "--pause", "1", "--cue", "0.5", "--folds", "3",
                        "--stall-timeout", "10", "--marker-name", f"{stream}-cal"],
                       url_cal, "bcicoreApp.screen && bcicoreApp.screen.calibration")
    summary = json.loads((cal / "calibration.json").read_text())
    assert summary["trials_used"] == 12 and summary["trials_page_onset"] >= 10
    assert summary["cv_accuracy"] >= 0.5  # 4 classes: chance 0.25; an SNR-1 subject
    assert (cal / "report.html").stat().st_size > 10_000
    # the page's onsets mark the flicker the virtual subject saw: the check finds its
    # response after them, inside the expected range (LSL, page and subject in the loop)
    check = summary["marker_check"]
    assert check["status"] == "ok", check
    raw = read_recording(cal / "recording")
    assert raw.info["sfreq"] == 256.0 and len(raw.ch_names) == 8
    # a decoder fitted at another rate or montage is refused before anything moves
    with pytest.raises(ValidationError):
        load_decoder(cal / "decoder", sfreq=250.0, ch_names=raw.ch_names)
    with pytest.raises(ValidationError):
        load_decoder(cal / "decoder", sfreq=256.0, ch_names=raw.ch_names[::-1])

    subject = start_command(["virtual-subject", "--url-file", str(url_ses), "--snr", "1.0",
                             "--name", stream, "--seed", "3", "--task", "session"],
                            log=tmp_path / "vs2.log")
    session = None
    try:
        # the robot as a plant plugin with its parameters (the default's, said out loud)
        session = start_command(["session", "--stream", stream, "--decoder",
                                 str(cal / "decoder"), "--out", str(ses), "--store",
                                 str(store), "--port", "0", "--url-file", str(url_ses),
                                 "--duration", "60", "--marker-name", f"{stream}-ses",
                                 "--plant", "home", "--plant-param", "room=study1",
                                 "--replay-check"], log=tmp_path / "ses.log")
        with Browser() as browser:
            page = browser.new_page(page_address(url_ses, session, 120))
            page.wait_for("window.bcicoreApp && bcicoreApp.role === 'controller'", timeout=60)
            page.wait_for("bcicoreApp.screen && bcicoreApp.screen.menu", timeout=60)
            # the virtual subject selects: the menu moves on from the top screen
            page.wait_for("bcicoreApp.screen.state !== 'top'", timeout=120)
            page.evaluate("window.dispatchEvent(new Event('blur'))")  # the tab loses focus
            time.sleep(3)
            page.evaluate("window.dispatchEvent(new Event('focus'))")
            time.sleep(3)
            page.close()  # the controlling tab closes: the robot stops
            assert session.wait(600) == 0, (tmp_path / "ses.log").read_text()[-3000:]
    finally:
        if session is not None:
            stop_command(session)
        stop_command(subject)
    out = json.loads((ses / "session.json").read_text())
    assert out["selections"] >= 1 and out["decisions"] > 50
    plant = {"name": "home", "params": {"room": "study1"}, "room": "study1"}
    assert out["plant"] == plant
    sidecar = json.loads((ses / "recording" / "recording.json").read_text())
    assert sidecar["protocol"]["plant"] == plant
    stops = [e["payload"] for e in read_events(ses / "recording", "safety")]
    reasons = [s.get("reason") for s in stops if s["event"] == "stopped"]
    assert "the controlling tab lost focus" in reasons
    assert "the controlling tab closed" in reasons
    for name in ("decisions", "selections", "screens", "poses"):
        assert read_events(ses / "recording", name), name
    assert read_recording(ses / "recording").n_times > 256 * 20
    # the recording replays through the saved decoder to the live decisions, hop for hop
    assert out["replay"]["matches"], out["replay"]
    assert replay_session(ses / "recording", cal / "decoder")["matches"]


def test_a_p300_calibration_on_the_page_with_the_virtual_subject(tmp_path):
    stream = f"vs3-{os.getpid()}"
    cal, url = tmp_path / "calibration", tmp_path / "cal.url"
    _calibrate_on_page(tmp_path, ["virtual-subject", "--paradigm", "p300", "--url-file",
                                  str(url), "--snr", "2.0", "--name", stream, "--markers",
                                  f"{stream}-cal", "--seed", "3"],
                       ["calibrate", "--paradigm", "p300", "--stream", stream, "--out",
                        str(cal), "--port", "0", "--url-file", str(url), "--sequences", "4",
                        "--repetitions", "2", "--folds", "4", "--stall-timeout", "10",
                        "--marker-name", f"{stream}-cal"],
                       url, "bcicoreApp.grid && bcicoreApp.grid.calibration")
    summary = json.loads((cal / "calibration.json").read_text())
    print("P300 e2e summary:", json.dumps({k: summary[k] for k in (
        "cv_auc", "cv_auc_ci95", "cv_auc_folds", "accuracy_vs_repetitions", "flashes_used",
        "targets", "threshold")}))
    assert summary["sequences_used"] == 4 and summary["flashes_used"] == 64
    assert summary["targets"] == 16 and summary["classifier"] == "p300-ensemble"
    assert summary["cv_auc"] >= 0.75  # chance 0.5; an SNR-2 subject
    assert list(summary["accuracy_vs_repetitions"]) == ["1", "2"]
    assert (cal / "report.html").stat().st_size > 10_000
    raw = read_recording(cal / "recording")  # MNE reads it back, flashes annotated
    assert raw.info["sfreq"] == 256.0 and len(raw.ch_names) == 8
    flashes = [d for d in raw.annotations.description if '"kind":"flash"' in d]
    assert len(flashes) == 64
    sidecar = json.loads((cal / "recording" / "recording.json").read_text())
    assert sidecar["protocol"]["paradigm"] == "p300"
    saved = load_decoder(cal / "decoder", sfreq=256.0, ch_names=raw.ch_names)
    assert isinstance(saved.detector, P300StreamDetector)
    assert isinstance(saved.detector.classifier, CalibratedP300)
    assert saved.detector.n_repetitions == 2


def test_a_p300_calibration_then_a_p300_session_with_the_virtual_subject(tmp_path):
    pytest.importorskip("pymunk", reason="the grid robot needs the robot extra")
    stream = f"vs4-{os.getpid()}"
    cal, ses = tmp_path / "calibration", tmp_path / "session"
    url_cal, url_ses = tmp_path / "cal.url", tmp_path / "ses.url"
    _calibrate_on_page(tmp_path, ["virtual-subject", "--paradigm", "p300", "--url-file",
                                  str(url_cal), "--snr", "2.0", "--name", stream, "--markers",
                                  f"{stream}-cal", "--seed", "4"],
                       ["calibrate", "--paradigm", "p300", "--stream", stream, "--out",
                        str(cal), "--port", "0", "--url-file", str(url_cal), "--sequences",
                        "4", "--repetitions", "2", "--folds", "4", "--stall-timeout", "10",
                        "--marker-name", f"{stream}-cal"],
                       url_cal, "bcicoreApp.grid && bcicoreApp.grid.calibration")
    assert json.loads((cal / "calibration.json").read_text())["sequences_used"] == 4

    subject = start_command(["virtual-subject", "--paradigm", "p300", "--task", "session",
                             "--url-file", str(url_ses), "--snr", "2.0", "--name", stream,
                             "--markers", f"{stream}-ses", "--seed", "4",
                             "--log", str(tmp_path / "attention.jsonl")],
                            log=tmp_path / "vs2.log")
    session = None
    try:
        session = start_command(["session", "--paradigm", "p300", "--stream", stream,
                                 "--decoder", str(cal / "decoder"), "--out", str(ses),
                                 "--store", str(tmp_path / "gestures.db"), "--port", "0",
                                 "--url-file", str(url_ses), "--duration", "60",
                                 "--marker-name", f"{stream}-ses", "--stall", "3",
                                 "--quality", "3", "--replay-check"],
                                log=tmp_path / "ses.log")
        with Browser() as browser:
            page = browser.new_page(page_address(url_ses, session, 300))
            page.wait_for("window.bcicoreApp && bcicoreApp.role === 'controller'", timeout=60)
            page.wait_for("bcicoreApp.grid && bcicoreApp.grid.robot", timeout=60)
            # the virtual subject selects: the robot carries a command out
            page.wait_for("bcicoreApp.grid.robot.executed >= 1", timeout=180)
            page.evaluate("document.dispatchEvent(new KeyboardEvent('keydown', "
                          "{key: 'Escape'}))")  # the emergency key: the robot stops
            page.wait_for("bcicoreApp.grid.halted === 'emergency key'", timeout=60)
            # the next selection resumes
            page.wait_for("bcicoreApp.grid.halted === null", timeout=120)
            assert session.wait(600) == 0, (tmp_path / "ses.log").read_text()[-3000:]
            page.close()
    finally:
        if session is not None:
            stop_command(session)
        stop_command(subject)
    out = json.loads((ses / "session.json").read_text())
    commands = [e["payload"]["data"] for e in read_events(ses / "recording", "commands")]
    carried = [c for c in commands if c["accepted"]]
    correct = sum(c["correct"] for c in carried) / max(1, len(carried))
    print("P300 session e2e:", json.dumps({
        "selections": out["selections"], "decisions": out["decisions"],
        "unconfident": out["unconfident"], "executed": out["executed"],
        "dropped": out["dropped"], "correct_fraction": correct, "halts": out["halts"],
        "latency_ms": out["latency_ms"], "replay": out["replay"],
        "commands": [(c["label"], c["intended"], c["accepted"]) for c in commands]}))
    assert out["selections"] >= 3 and out["selections"] == len(commands)
    # every command is accepted or dropped (busy); an accepted one may not be carried out
    # (a PAUSE while the robot stands), or be cancelled by the Escape's safety stop:
    # executed counts the carried-out ones the stop did not cut
    cancels = [e["payload"]["data"] for e in read_events(ses / "recording", "cancels")]
    assert len(carried) + out["dropped"] == len(commands)
    assert out["cancelled"] == len(cancels) <= out["halts"]  # a stop cuts at most one
    assert out["executed"] == sum(bool(c["carried_out"]) for c in carried) - len(cancels)
    assert out["executed"] >= 2
    assert correct >= 0.5  # chance 1/16; an SNR-2 subject, 2 repetitions
    stops = [e["payload"] for e in read_events(ses / "recording", "safety")]
    assert any(s.get("reason") == "emergency key" for s in stops if s["event"] == "stopped")
    assert any(s["event"] == "resumed" for s in stops)
    for name in ("decisions", "selections", "commands", "poses"):
        assert read_events(ses / "recording", name), name
    raw = read_recording(ses / "recording")  # MNE reads it back, flashes annotated
    assert raw.info["sfreq"] == 256.0 and raw.n_times > 256 * 30
    assert sum('"kind":"flash"' in d for d in raw.annotations.description) > 100
    sidecar = json.loads((ses / "recording" / "recording.json").read_text())
    assert sidecar["protocol"]["paradigm"] == "p300"
    # the recording replays through the saved decoder to the live selections
    assert out["replay"]["matches"], out["replay"]
    assert replay_p300_session(ses / "recording", cal / "decoder")["matches"]
