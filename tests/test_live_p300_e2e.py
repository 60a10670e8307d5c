"""The P300 calibration live, short: the virtual subject in another process, ``bcicore
calibrate --paradigm p300`` as a lab runs it, the page in headless Chromium, the EEG and
the markers over LSL on loopback.

4 cued cells x 2 repetitions (64 flashes, 16 of them targets); the subject follows the
page as a read-only tab and answers the page's own flash onsets. Nothing here asserts a
time: the limits are timeouts for a busy 2-core machine.
"""

from __future__ import annotations

import json
import os

import pytest

pytest.importorskip("aiohttp", reason="the page and the virtual subject need the app extra")
pytest.importorskip("mne_lsl", reason="the EEG and the markers go over LSL (lsl extra)")

from bcicore.app.browser import Browser, find_chromium  # noqa: E402
from bcicore.live.processes import page_address, start_command, stop_command  # noqa: E402
from bcicore.p300.calibration import CalibratedP300  # noqa: E402
from bcicore.p300.online import P300StreamDetector  # noqa: E402
from bcicore.persistence import load_decoder  # noqa: E402
from bcicore.stream.recording import read_recording  # noqa: E402

pytestmark = pytest.mark.skipif(find_chromium() is None,
                                reason="needs Chromium: apt-get install -y chromium")


def test_a_p300_calibration_on_the_page_with_the_virtual_subject(tmp_path):
    stream = f"vs3-{os.getpid()}"
    cal, url = tmp_path / "calibration", tmp_path / "cal.url"
    subject = start_command(["virtual-subject", "--paradigm", "p300", "--url-file",
                             str(url), "--snr", "2.0", "--name", stream, "--markers",
                             f"{stream}-cal", "--seed", "3"], log=tmp_path / "vs.log")
    calib = None
    try:
        calib = start_command(["calibrate", "--paradigm", "p300", "--stream", stream,
                               "--out", str(cal), "--port", "0", "--url-file", str(url),
                               "--sequences", "4", "--repetitions", "2", "--folds", "4",
                               "--stall-timeout", "10", "--marker-name", f"{stream}-cal"],
                              log=tmp_path / "cal.log")
        with Browser() as browser:
            page = browser.new_page(page_address(url, calib, 120))
            page.wait_for("window.bcicoreApp && bcicoreApp.role === 'controller'", timeout=60)
            page.wait_for("bcicoreApp.grid && bcicoreApp.grid.calibration", timeout=120)
            assert calib.wait(900) == 0, (tmp_path / "cal.log").read_text()[-3000:]
            page.close()
    finally:
        if calib is not None:
            stop_command(calib)  # a failed wait leaves no command behind
        stop_command(subject)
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
