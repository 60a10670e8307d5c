"""The live experiment's parts without a browser: protocol, calibration screens, the
calibration recording's trials, the fit (nested CV, report), saved policies, the world
of a session and the planning user that follows the page."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bcicore.app.calibration import CalibrationScreens
from bcicore.app.plant_factory import make_plant, parse_plant_params
from bcicore.cli import build_parser
from bcicore.errors import DataFormatError, DataNotFoundError, ValidationError
from bcicore.live.calibrate import CalibrationProtocol, calibration_trials
from bcicore.live.commands import WORLD, check_out_folder
from bcicore.live.fitting import (
    EXPECTED_ONSET_S,
    fit_calibration,
    marker_check,
    wilson_interval,
    write_report,
)
from bcicore.live.session import load_world
from bcicore.live.virtual_subject import PageView, calibration_attention
from bcicore.persistence import load_decoder, load_policy, save_decoder, save_policy
from bcicore.simulate.attention import SyntheticSSVEPStream
from bcicore.stream.recorder import Recorder


def test_the_default_protocol_is_the_ssvep_exo_one():
    p = CalibrationProtocol()
    order = p.order()
    assert p.n_trials == len(order) == 32
    assert (p.duration, p.pause) == (5.0, 3.0)
    counts = {c: order.count(c) for c in p.classes}
    assert counts == {0: 8, 1: 8, 2: 8, None: 8}
    for b in range(8):  # blocks of one trial per class
        assert sorted(order[4 * b:4 * b + 4], key=str) == sorted(p.classes, key=str)
    assert p.order() == order and CalibrationProtocol(random_state=1).order() != order


@pytest.mark.parametrize("kwargs, argument", [({"n_per_class": 0}, "n_per_class"),
                                              ({"duration": 0.0}, "duration"),
                                              ({"pause": -1.0}, "pause"),
                                              ({"freqs": (13.0, -1.0)}, "freqs")])
def test_a_bad_protocol_is_refused_by_name(kwargs, argument):
    with pytest.raises(ValidationError) as err:
        CalibrationProtocol(**kwargs)
    assert err.value.argument == argument


def test_calibration_screens_cue_flicker_pause():
    s = CalibrationScreens((13.0, 17.0, 21.0))
    s.configure(60.0)
    cue = s.cue(3, 12, 1).messages[0]
    assert cue["paused"] and cue["calibration"] == {"trial": 3, "n_trials": 12,
                                                    "phase": "cue", "cue": 1}
    assert cue["screen"] == 3 and "17 Hz" in cue["title"]
    flick = s.flicker().messages[0]
    assert not flick["paused"] and flick["calibration"]["phase"] == "flicker"
    assert flick["tiles"] and flick["freqs"] == [13.0, 17.0, 21.0]
    assert s.pause().messages[0]["paused"]
    rest = s.cue(4, 12, None).messages[0]
    assert rest["calibration"]["cue"] is None and "cross" in rest["title"]
    assert s.key("1") is None and s.select(0) is None  # nothing to select
    with pytest.raises(ValidationError):
        s.cue(5, 12, 3)


class _View:
    def __init__(self, screen):
        self.screen = screen


def test_the_virtual_subject_attends_the_cued_tile_only_while_it_flickers():
    s = CalibrationScreens((13.0, 17.0, 21.0))
    s.configure(60.0)
    assert calibration_attention(_View(s.cue(1, 4, 2).messages[0])) is None
    assert calibration_attention(_View(s.flicker().messages[0])) == 21.0
    assert calibration_attention(_View(s.pause().messages[0])) is None
    s.cue(2, 4, None)
    assert calibration_attention(_View(s.flicker().messages[0])) is None  # rest
    assert calibration_attention(_View(None)) is None


def test_the_page_view_needs_the_token_address():
    with pytest.raises(ValidationError):
        PageView("http://127.0.0.1:8765/")
    v = PageView("http://127.0.0.1:8765/?token=abc")
    assert v.ws_url == "ws://127.0.0.1:8765/ws?token=abc"
    assert v.origin == "http://127.0.0.1:8765"


def test_wilson_interval():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.490, abs=1e-3) and hi == pytest.approx(0.943, abs=1e-3)
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0


def test_an_unwritable_output_folder_is_refused_at_start(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValidationError) as err:
        check_out_folder(blocker / "calibration")
    assert err.value.argument == "--out"


def _record_calibration(folder, protocol, snr=1.5, seed=0, drop_last=0, marker_lag=0.0):
    """A calibration recording as the command makes it: EEG in amplifier chunks with
    LSL-like time stamps, the driver's cue and flicker markers, the page's onsets
    (``marker_lag`` s after the flicker really starts: a late marker stream)."""
    sf, chunk = 256.0, 8
    eeg = SyntheticSSVEPStream(protocol.freqs, snr=snr, sfreq=sf, random_state=seed)
    t0 = 1000.0
    n = 0
    with Recorder(folder, sfreq=sf, ch_names=eeg.ch_names, protocol=protocol.to_dict(),
                  fsync=False) as rec:
        def run(seconds, attended):
            nonlocal n
            for _ in range(int(round(seconds * sf / chunk))):
                x = eeg.read(attended, chunk)
                rec.write(x, t0 + (n + np.arange(chunk)) / sf)
                n += chunk

        run(2.0, None)
        order = protocol.order()
        for k, index in enumerate(order[:len(order) - drop_last], start=1):
            freq = 0.0 if index is None else protocol.freqs[index]
            now = t0 + n / sf
            rec.mark([(now, json.dumps({"kind": "cue", "trial": k, "cue": index,
                                        "freq": freq}))])
            run(protocol.cue, None)
            now = t0 + n / sf
            late = now + marker_lag
            rec.mark([(late, json.dumps({"kind": "flicker", "trial": k, "freq": freq})),
                      (late + 0.01, json.dumps({"kind": "ssvep_start", "screen": k}))])
            run(protocol.duration, None if index is None else freq)
            run(protocol.pause, None)
        run(max(0.0, marker_lag), None)  # the last late-marked trial ends in the EEG
    return folder


def test_a_calibration_recording_is_fitted_saved_and_reported(tmp_path):
    protocol = CalibrationProtocol(n_per_class=4, duration=3.0, pause=1.0, cue=0.5)
    folder = _record_calibration(tmp_path / "recording", protocol)
    trials = calibration_trials(folder, protocol.duration)
    assert len(trials.onsets) == trials.n_cued == 16 and trials.page_onset.all()
    fit = fit_calibration(folder, protocol, n_folds=4)
    s = fit.summary
    assert s["trials_used"] == 16 and s["per_class"] == {"13": 4, "17": 4, "21": 4,
                                                         "rest": 4}
    # a clean synthetic subject: far above chance (4 classes), the CI holds the estimate
    assert s["cv_accuracy"] >= 0.75
    lo, hi = s["cv_accuracy_ci95"]
    assert lo <= s["cv_accuracy"] <= hi
    assert np.asarray(s["confusion"]).sum() == 16
    assert set(s["operating_point"]) == {"alpha", "hazard", "threshold", "release"}
    assert s["expected_false_per_min"] is not None
    # saved, loaded, and the same decisions
    save_decoder(fit.detector, tmp_path / "decoder", ch_names=fit.raw.ch_names)
    save_policy(fit.policy, tmp_path / "policy")
    saved = load_decoder(tmp_path / "decoder", sfreq=256.0, ch_names=fit.raw.ch_names)
    policy = load_policy(tmp_path / "policy")
    assert policy.operating_point() == fit.policy.operating_point()
    assert list(policy.classes_) == list(fit.policy.classes_)
    with pytest.raises(ValidationError):
        load_decoder(tmp_path / "decoder", sfreq=250.0, ch_names=fit.raw.ch_names)
    data = fit.raw.get_data()[:, :2048]
    a = fit.detector.update(data)
    b = saved.detector.update(data)
    assert [(d.label, d.time) for d in a] == [(d.label, d.time) for d in b]
    report = write_report(tmp_path / "report.html", fit, protocol)
    text = report.read_text()
    assert "Confusion matrix" in text and "Accuracy vs window length" in text
    assert "Per-class spectra" in text and "operating point" in text
    # the markers mark the flicker: the check says so, and shows the course
    check = s["marker_check"]
    assert check["status"] == "ok", check
    assert EXPECTED_ONSET_S[0] <= check["onset_s"] <= 1.5 and check["n_trials"] >= 10
    assert "SSVEP time course around the markers" in text and "marker check" in text
    json.dumps(s, allow_nan=False)  # calibration.json stays plain JSON


def test_the_calibration_flags_markers_that_lag_the_flicker(tmp_path):
    # a marker stream 2 s late (ssvep-exo subject 08's case): the response is there
    # before the trial onsets; the fit still runs, and the check says what to look at
    protocol = CalibrationProtocol(n_per_class=4, duration=3.0, pause=1.0, cue=0.5)
    folder = _record_calibration(tmp_path / "recording", protocol, marker_lag=2.0)
    fit = fit_calibration(folder, protocol, n_folds=4)
    check = fit.summary["marker_check"]
    assert check["status"] == "early", check
    assert check["censored"] or check["onset_s"] <= -1.0
    assert "marker stream" in check["message"]
    text = write_report(tmp_path / "report.html", fit, protocol).read_text()
    assert "early" in text


class _Recording:
    """The few attributes marker_check reads (a calibration's session)."""

    def __init__(self, session, onsets=None, keep=None):
        keep = slice(None) if keep is None else keep
        self.data, self.sfreq = session.data, session.sfreq
        self.freqs = np.asarray(session.freqs)[keep]
        self.onsets = np.asarray(session.onsets if onsets is None else onsets)[keep]


def test_the_marker_check_names_late_markers_no_response_and_what_it_cannot_measure():
    from bcicore.simulate import ssvep_session

    protocol = CalibrationProtocol(n_per_class=8, duration=5.0, pause=1.5, cue=0.5)
    clean = ssvep_session(n_per_class=8, snr=1.0, pause=3.0, random_state=3)
    _, ok = marker_check(_Recording(clean), protocol)
    assert ok["status"] == "ok", ok
    # markers 3.5 s early: the response appears late relative to them
    early = clean.onsets - int(3.5 * clean.sfreq)
    timing, late = marker_check(_Recording(clean, early, keep=early >= 0), protocol)
    assert late["status"] == "late" and late["onset_s"] > EXPECTED_ONSET_S[1], late
    assert timing is not None and timing.onset == late["onset_s"]
    # no SSVEP at all: no onset, and the check says it could not tell
    flat = ssvep_session(n_per_class=8, snr=0.0, pause=3.0, random_state=4)
    _, none = marker_check(_Recording(flat), protocol)
    assert none["status"] == "none" and none["onset_s"] is None, none
    # trials too close to the recording's ends for the windows: not measured, no raise
    timing, miss = marker_check(_Recording(clean, _distinct_near_end(clean)), protocol)
    assert timing is None and miss["status"] == "not measured", miss
    assert "onsets" in miss["message"]


def _distinct_near_end(session):
    """Onsets whose target trials all start in the recording's last second."""
    n = session.data.shape[1]
    onsets = np.asarray(session.onsets).copy()
    targets = np.flatnonzero(np.asarray(session.freqs) > 0)
    onsets[targets] = n - 1 - np.arange(targets.size)
    return onsets


def test_fewer_trials_than_the_fit_needs_are_refused_with_the_counts(tmp_path):
    protocol = CalibrationProtocol(n_per_class=2, duration=3.0, pause=0.5, cue=0.5)
    folder = _record_calibration(tmp_path / "recording", protocol, drop_last=1)
    with pytest.raises(ValidationError) as err:
        fit_calibration(folder, protocol, n_folds=2)
    assert err.value.argument == "trials" and "7 complete of 7 cued" in str(err.value)


def test_an_accumulating_detector_under_the_evidence_policy_is_refused(tmp_path):
    # the policy accumulates the posteriors: a detector that also does would count the
    # evidence twice; refused before the fit, naming the detector and the fix
    protocol = CalibrationProtocol(n_per_class=2, duration=3.0, pause=0.5, cue=0.5)
    folder = _record_calibration(tmp_path / "recording", protocol)
    with pytest.raises(ValidationError) as err:
        fit_calibration(folder, protocol, n_folds=2, detector_params={"accumulate": True})
    assert err.value.argument == "detector" and "accumulate=False" in str(err.value)


def test_a_foreign_or_corrupt_policy_file_is_refused(tmp_path):
    with pytest.raises(DataNotFoundError):
        load_policy(tmp_path / "nothing")
    (tmp_path / "p.json").write_text("{not json")
    with pytest.raises(DataFormatError):
        load_policy(tmp_path / "p")
    (tmp_path / "q.json").write_text(json.dumps({"format": "bcicore.policy/1",
                                                 "plugin": "detector:ssvep-welch",
                                                 "params": {}, "operating_point": {},
                                                 "learned": {}}))
    with pytest.raises(DataFormatError):
        load_policy(tmp_path / "q")


class _Plant:
    speed = 0.25

    def __init__(self):
        self.walking, self.applied = True, []

    def apply(self, command):
        self.applied.append(command)
        self.walking = {"stop": False, "go": True}.get(command, self.walking)


class _World:
    """The smallest world a live session drives (the robot package's is tested e2e)."""

    def __init__(self):
        from bcicore.interface.events import EventBus
        from bcicore.interface.menu import HierarchicalMenu

        self.menu, self.plant, self.bus = HierarchicalMenu(n_options=3), _Plant(), EventBus()
        self.trials, self.executed, self.advanced = [], [], 0.0

    def execute(self, command):
        self.executed.append(command.name)

    def advance(self, dt):
        self.advanced += dt
        return False

    def halt(self):
        self.plant.apply("stop")

    def resume(self, walking):
        if walking:
            self.plant.apply("go")

    @property
    def walking(self):
        return self.plant.walking

    def pose(self):
        return {"walking": self.plant.walking}

    def cut_trial(self, reason):
        self.trials.append({"success": False, "failure": reason})
        return True


def _served_session(world):
    """A live session of ``world`` without EEG (no runner), its page server started: the
    server steps the world and checks the safety rules 30 times a second."""
    from bcicore.live.session import LiveSession
    from bcicore.stream.policies import DwellPolicy

    detector = type("D", (), {"freqs": (13.0, 17.0, 21.0)})()
    live = LiveSession(None, detector, DwellPolicy(k=2), world, stall=0.5, quality=0.2)
    live.server.markers.close()
    live.server.start()
    return live


def _wait(condition, timeout=30.0):
    import time

    end = time.monotonic() + timeout  # a limit for a busy machine, not a claim
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_the_robot_stops_on_a_stall_and_the_emergency_key_and_resumes_on_a_selection():
    pytest.importorskip("aiohttp", reason="the page server needs the app extra")
    import time

    from bcicore.stream.runner import LiveDecision

    world = _World()
    live = _served_session(world)
    wait = _wait

    def decide(label, scores=(0.1, 0.9)):
        live._on_decision(LiveDecision(label, np.array(scores), 1.0, True,
                                       timestamp=float("nan")))

    try:  # the page server steps the world (and checks the rules) 30 times a second
        decide(None)
        wait(lambda: world.advanced > 0)
        wait(lambda: live.halted is not None)  # no decision for longer than the limit
        assert live.halted.startswith("EEG stalled") and world.plant.applied[-1] == "stop"
        frozen = world.advanced
        time.sleep(0.2)
        assert world.advanced == frozen  # the world stands still while stopped
        decide(None)
        time.sleep(0.05)
        assert live.halted is not None  # data again: stopped until a selection
        decide(None)
        live.screens.select(0)  # Train
        assert live.halted is None and world.plant.applied[-1] == "go"
        live.screens.key("Escape")
        wait(lambda: live.halted is not None)
        assert live.halted == "emergency key" and not world.plant.walking
        decide(None)
        live.screens.select(0)
        assert live.halted is None and world.plant.walking
        for _ in range(40):  # bad windows (non-finite scores) past the quality limit
            decide(None, (np.nan, np.nan))
            time.sleep(0.01)
            if live.halted is not None:
                break
        assert live.halted.startswith("EEG quality failed")
    finally:
        live.server.stop()


def test_a_failing_world_stops_the_robot_says_why_and_resumes_on_a_selection():
    pytest.importorskip("aiohttp", reason="the page server needs the app extra")
    import time

    class _FailingWorld(_World):
        fail = False

        def advance(self, dt):
            super().advance(dt)
            if self.fail:
                raise RuntimeError("the skill broke")
            return False

    world = _FailingWorld()
    live = _served_session(world)
    wait = _wait
    try:
        wait(lambda: world.advanced > 0)  # no decision yet: no stall to stop for
        assert world.plant.walking  # this world's robot walks from the start
        world.fail = True
        wait(lambda: live.halted is not None)
        assert live.halted == "the robot's world failed (RuntimeError: the skill broke)"
        assert world.plant.applied[-1] == "stop"
        frozen = world.advanced
        time.sleep(0.2)
        assert world.advanced == frozen  # stopped: the world is not stepped
        assert live.screens.screen_message()["halted"] == live.halted  # the page says it
        world.fail = False
        live.screens.select(0)  # a selection resumes: the robot walks again
        assert live.halted is None and world.plant.applied[-1] == "go"
        wait(lambda: world.advanced > frozen)  # and the page server steps it again
    finally:
        live.server.stop()


def test_a_session_ended_by_its_duration_counts_the_trial_it_cut_and_one_done_does_not():
    pytest.importorskip("aiohttp", reason="the page server needs the app extra")
    world = _World()
    live = _served_session(world)
    live.run(0.2)  # the duration ends, the trial runs: it is cut short
    summary = live.close()
    cut = {"success": False, "failure": "session ended", "selections": 0}
    assert world.trials == summary["trials"] == [cut]  # noted with its selections

    world = _World()
    live = _served_session(world)
    live.run(5.0, until=lambda s: True)  # what was asked is done: nothing is cut
    summary = live.close()
    assert world.trials == [] and summary["trials"] == []


def test_a_world_that_fails_to_record_the_cut_trial_still_closes_with_its_figures():
    pytest.importorskip("aiohttp", reason="the page server needs the app extra")

    class _BrokenWorld(_World):
        def cut_trial(self, reason):
            raise RuntimeError("the skill store is gone")

    world = _BrokenWorld()
    live = _served_session(world)
    live.run(0.2)
    summary = live.close()  # logged, not raised: the recording and the figures are kept
    assert summary["trials"] == [] and summary["decisions"] == 0


def _session_args(*extra):
    return build_parser().parse_args(["session", "--decoder", "d", "--out", "o",
                                      "--store", "s", *extra])


def test_the_session_robot_is_a_plant_plugin_with_its_own_parameters(capsys):
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = " ".join(sub.choices["session"].format_help().split())  # unwrapped
    assert "--plant NAME" in text and "--plant-param KEY=VALUE" in text
    assert "(default: home)" in text and "--room" not in text
    args = _session_args()
    assert (args.plant, args.plant_param) == ("home", [])  # the plant's own room: study1
    args = _session_args("--plant-param", "room=study2", "--plant-param", "speed=0.3")
    assert parse_plant_params(args.plant_param) == {"room": "study2", "speed": 0.3}
    with pytest.raises(SystemExit):
        _session_args("--room", "study2")  # the room is no option of the core
    assert "unrecognized arguments: --room" in capsys.readouterr().err


_MAIN = "import sys; from bcicore.cli import main; sys.exit(main(sys.argv[1:]))"
_SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.mark.parametrize("param, said", [
    ("room=nowhere", "--plant-param room: expected a Room or the name of a built-in room "
                     "['study1', 'study2'], got 'nowhere'"),
    ("noequals", "--plant-param: expected KEY=VALUE with KEY a parameter name (e.g. "
                 "room=study1), got 'noequals'"),
])
def test_a_bad_plant_parameter_stops_the_session_at_once_without_a_traceback(tmp_path, param,
                                                                             said):
    for module, extra in (("aiohttp", "app"), ("mne_lsl", "lsl"), ("pymunk", "robot")):
        pytest.importorskip(module, reason=f"bcicore session needs the {extra} extra")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([_SRC, os.environ.get("PYTHONPATH",
                                                                            "")]))
    done = subprocess.run([sys.executable, "-c", _MAIN, "session", "--decoder",
                           str(tmp_path / "decoder"), "--out", str(tmp_path / "out"),
                           "--store", str(tmp_path / "skills.db"), "--plant-param", param],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == f"bcicore session: {said}"
    # refused before anything is made: no output folder, no skill store, no stream wait
    assert not (tmp_path / "out").exists() and not (tmp_path / "skills.db").exists()


def test_the_session_world_drives_the_plant_it_is_given(tmp_path):
    pytest.importorskip("pymunk", reason="the navigation plant needs the robot extra")
    plant = make_plant("home", {"room": "study2", "start": "S3"})  # as --plant-param
    world = load_world(WORLD, plant=plant, store=str(tmp_path / "skills.db"))
    try:
        assert world.plant is plant and plant.room.name == "study2"
        assert world.start == "S3"  # the plant's own start: trials begin there again
        assert np.allclose(plant.position, plant.room.starts["S3"][:2])
        assert not plant.walking  # waits for the first command
    finally:
        world.close()
    default = load_world(WORLD, store=":memory:")  # without a plant: Study I's room
    try:
        assert default.plant.room.name == "study1" and default.start == "S1"
    finally:
        default.close()
    with pytest.raises(ValidationError, match="room"):
        load_world(WORLD, plant=plant, room="study1")
    from bcicore_robot.grid_setup import task_robot

    with pytest.raises(ValidationError) as err:  # --plant grid: not a navigation robot
        load_world(WORLD, plant=task_robot(), store=str(tmp_path / "grid.db"))
    assert err.value.argument == "plant" and err.value.actual == "GridRobot"
    assert not (tmp_path / "grid.db").exists()  # refused before the store is opened


def test_the_commands_run_as_child_processes_of_a_script(tmp_path):
    from bcicore.errors import BcicoreError
    from bcicore.live.processes import page_address, start_command, stop_command

    done = start_command(["--help"], log=tmp_path / "help.log")  # this bcicore, any cwd
    with pytest.raises(BcicoreError, match="exited with status 0 before writing"):
        page_address(tmp_path / "none.url", done, timeout=120)
    assert "usage: bcicore" in (tmp_path / "help.log").read_text()
    stop_command(done)  # ended already: nothing to do
    for module, extra in (("aiohttp", "app"), ("mne_lsl", "lsl")):
        pytest.importorskip(module, reason=f"bcicore virtual-subject needs the {extra} extra")
    url = tmp_path / "page.url"
    waiting = start_command(["virtual-subject", "--url-file", str(url), "--name",
                             f"vs-{os.getpid()}-children"], log=tmp_path / "vs.log")
    try:
        with pytest.raises(BcicoreError, match="no page address"):
            page_address(url, waiting, timeout=0.5)
        url.write_text("http://127.0.0.1:1/?token=x\n")
        assert page_address(url, waiting, timeout=120) == "http://127.0.0.1:1/?token=x"
    finally:
        stop_command(waiting)
    assert waiting.poll() is not None


class _Page:
    """The page server's side of a calibration driver, for the driver's own logic (the
    real server and page run in tests/test_live_e2e.py)."""

    url = "http://127.0.0.1:1/?token=x"

    def __init__(self):
        self.updates, self.events = [], []
        page = self

        class Markers:
            def push(self, event, t):
                page.events.append(event)

        self.markers = Markers()

    def controller_state(self):
        return {"connected": True, "focused": True, "synced": True}

    def push(self, update):
        self.updates.append(update)


def test_an_amplifier_unplugged_mid_calibration_stops_the_trials_and_says_so():
    from bcicore.errors import StreamTimeoutError
    from bcicore.live.calibrate import run_trials

    class Unplugged:
        """EEG for a while, then silence: what LSLSource raises after its stall timeout."""

        def __init__(self):
            self.reads = 0

        def read(self, timeout=None):
            self.reads += 1
            if self.reads > 30:
                raise StreamTimeoutError("sent nothing for 2.0 s (stall_timeout=2 s)")
            import time
            time.sleep(timeout or 0)
            return np.zeros((1, 0)), np.zeros(0)

    page = _Page()
    protocol = CalibrationProtocol(n_per_class=4, duration=0.5, pause=0.2, cue=0.1)
    screens = CalibrationScreens(protocol.freqs)
    screens.configure(60.0)
    result = run_trials(page, screens, protocol, source=Unplugged(), page_timeout=5)
    assert result.stopped.startswith("eeg stalled") and "stall_timeout" in result.stopped
    assert 0 < result.n_shown < protocol.n_trials  # the trials shown until then
    assert page.updates[-1].messages[0]["calibration"]["phase"] == "done"
    assert [e["kind"] for e in page.events[:2]] == ["cue", "flicker"]


def test_calibrate_fits_the_self_paced_configuration_by_default(capsys):
    # the live decoder is the one the self-paced evaluation and the simulated users run
    from bcicore.cli import build_parser
    from bcicore.live.fitting import DEFAULT_DETECTOR, DEFAULT_DETECTOR_PARAMS
    from bcicore.simulate.stream_users import DEFAULT_DETECTOR as EVALUATED

    assert (DEFAULT_DETECTOR, DEFAULT_DETECTOR_PARAMS) == EVALUATED
    with pytest.raises(SystemExit):
        build_parser().parse_args(["calibrate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    # as the option takes them: NAME=JSON
    assert all(f"{k}={json.dumps(v)}" in text for k, v in DEFAULT_DETECTOR_PARAMS.items())


@pytest.mark.data
def test_the_marker_check_flags_subject_08_of_ssvep_exo_and_passes_the_others(
        ssvep_exo_path):
    # docs/ssvep.md: subject 08's response comes before its markers; a lab calibrating
    # with such a marker stream is warned (the exo protocol: 5 s flicker, ~1.5 s apart)
    from bcicore.io.datasets import load_ssvep_exo

    protocol = CalibrationProtocol(duration=5.0, pause=1.5, cue=0.0)
    for subject in range(1, 9):
        for session in load_ssvep_exo(subject, path=ssvep_exo_path):
            status = marker_check(session, protocol)[1]["status"]
            if subject == 8:
                assert status == "early", session.session
            else:  # S02's course never holds above its midpoint: no onset, no warning
                assert status == ("none" if subject == 2 else "ok"), (subject, status)
