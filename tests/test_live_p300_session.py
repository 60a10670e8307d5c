"""The live P300 session's parts with real components: the detector's schedule groups,
the page's flashes as the detector's markers, the grid robot's world in wall-clock time
(no stacking, the drawn walk, the task), the Fig. 4 user following the page, and what is
refused (the other paradigm's decoder, a world or a plant that is no grid robot).

The whole session (page in Chromium, LSL, the virtual subject in another process) is
tests/test_live_e2e.py's."""

from __future__ import annotations

import json
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from bcicore import plugins
from bcicore.cli import build_parser
from bcicore.errors import ValidationError
from bcicore.p300.calibration import CalibratedP300
from bcicore.p300.online import P300StreamDetector
from bcicore.persistence import save_decoder
from bcicore.protocols import StreamEvent
from bcicore.simulate import ssvep_session
from bcicore.simulate.p300 import p300_session

pytest.importorskip("aiohttp", reason="the session's page needs the app extra")

from bcicore.app.session_screens import P300SessionGrid  # noqa: E402
from bcicore.interface.menu import Command  # noqa: E402
from bcicore.live.session import load_world  # noqa: E402
from bcicore.live.session_p300 import (  # noqa: E402
    LiveP300Session,
    check_decoder_paradigm,
    flash_markers,
)

SF = 250.0


@pytest.fixture(scope="module")
def p300():
    train = p300_session(6, n_repetitions=5, amplitude=0.8, random_state=0)
    test = p300_session(3, n_repetitions=5, amplitude=0.8, random_state=5)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf = CalibratedP300(plugins.create("classifier", "xdawn-lda",
                                            sfreq=train.sfreq)).fit(X, y)
    return clf, test


def _events(test, group_of):
    return [(int(o), int(c), group_of(i)) for i, (o, c) in
            enumerate(zip(test.onsets.tolist(), test.codes.tolist(), strict=True))]


def _run(det, test, events, chunk=25):
    out, pending = [], list(events)
    for start in range(0, test.data.shape[1], chunk):
        stop = min(start + chunk, test.data.shape[1])
        batch = []
        while pending and pending[0][0] < stop:
            o, c, g = pending.pop(0)
            batch.append(StreamEvent(o, c if g is None else (g, c)))
        out += det.update(test.data[:, start:stop], batch)
    return out


def test_the_flashes_of_a_decided_schedule_never_start_the_next_selection(p300):
    clf, test = p300
    # every character's flashes are one schedule; the detector stops after 2 of its 5
    # repetitions, so 3 repetitions of each schedule come after its decision
    group = test.groups.tolist()
    plain = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=2)
    tagged = P300StreamDetector(clf, test.grid, test.sfreq, n_repetitions=2)
    untagged = _run(plain, test, _events(test, lambda i: None))
    decided = _run(tagged, test, _events(test, lambda i: group[i]))
    # one decision a schedule: the flashes after it are dropped, counted
    assert [d.label for d in decided] == test.target_text
    per_char = len(test.codes) // len(test.target_text)
    n_codes = test.grid.n_codes
    assert tagged.n_dropped_flashes == len(test.target_text) * (per_char - 2 * n_codes)
    # without the tags the rest of a schedule makes selections of its own
    assert len(untagged) > len(decided)
    # a reset (a gap) keeps the decided schedules decided
    tagged.reset()
    assert tagged.update(test.data[:, :10], [StreamEvent(0, (group[0], 1))]) == []
    assert tagged.n_dropped_flashes == len(test.target_text) * (per_char - 2 * n_codes) + 1


def test_the_page_flashes_become_the_detectors_markers_once_each():
    def ev(**kw):
        return json.dumps(kw, separators=(",", ":"))

    raw = [{"timestamp": 1.0, "code": ev(kind="flash", id=3, index=0, code=5)},
           {"timestamp": 1.0, "code": ev(kind="flash", id=3, index=0, code=5)},  # again
           {"timestamp": 1.2, "code": ev(kind="flash", id=3, index=1, code=2)},
           {"timestamp": 1.3, "code": ev(kind="screen", id=3)},
           {"timestamp": 1.4, "code": "not json"},
           {"timestamp": 1.5, "code": 7}]
    got = flash_markers(raw)
    assert [(m.timestamp, m.code) for m in got] == [(1.0, (3, 5)), (1.2, (3, 2))]
    assert flash_markers([(1.6, ev(kind="flash", id=4, index=0, code=1))]) \
        [0].code == (4, 1)  # live markers are (timestamp, code) pairs


def _world(tmp_path, **kw):
    pytest.importorskip("pymunk", reason="the grid robot needs the robot extra")
    return load_world("bcicore_robot.live_grid:LiveGrid", store=str(tmp_path / "g.db"),
                      **kw)


def _cmd(label):
    return Command("robot", {"label": label})


def test_the_grid_world_carries_one_command_at_a_time_in_wall_clock_time(tmp_path):
    world = _world(tmp_path)
    try:
        x0, y0, h0 = world.drawn_pose()
        world.execute(_cmd("@FWRD"))  # 0.6 m at 0.15 m/s: busy 4 s
        assert world.busy and world.walking
        world.execute(_cmd("@TRHT"))  # while busy: dropped, counted, not queued
        assert (world.n_executed, world.n_dropped) == (1, 1)
        world.advance(2.0)  # half-way along on the page
        x, y, _ = world.drawn_pose()
        assert 0.2 < x - x0 < 0.4 and abs(y - y0) < 1e-6
        assert world.advance(2.1) is True  # the command ended: the page's status changes
        assert not world.busy and world.drawn_pose()[0] - x0 == pytest.approx(0.6, abs=0.02)
        world.execute(_cmd("@TRHT"))
        world.advance(0.5)
        assert -np.pi / 4 < world.drawn_pose()[2] - h0 < 0  # turning
        status = world.status()
        assert status["executed"] == 2 and status["recent"] == ["@FWRD", "@TRHT"]
        assert status["next"] == "@FWRD" and status["progress"] == 2
        # the task's commands, gestures included, one after another end the task
        for label in world.task.commands[2:]:
            world.advance(10.0)
            world.execute(_cmd(label))
        assert len(world.trials) == 1 and world.trials[0]["success"]
        assert world.trials[0]["steps_done"] == len(world.task.commands)
    finally:
        world.close()


def test_the_page_draws_the_nao_arm_playing_its_gesture(tmp_path):
    from bcicore.app.plant import plant_state
    from bcicore_robot.gestures import REST_POSTURE

    world = _world(tmp_path)
    try:
        arm = world.robot.gestures.arm

        def views(q):
            p = arm.joint_positions(q)
            return [[round(float(a[1]), 4), round(float(a[2]), 4)] for a in p], \
                [[round(float(a[0]), 4), round(float(a[2]), 4)] for a in p]

        state = world.plant.arm_drawing
        assert state["gesture"] is None and state["last"] is None
        assert (state["front"], state["side"]) == views(REST_POSTURE)  # at rest
        world.execute(_cmd("*WAVE"))
        play = world.robot.gesture_plays[-1]
        duration = float(play.times[-1] - play.times[0])
        world.advance(duration / 2)
        state = world.plant.arm_drawing
        assert state["gesture"] == "*WAVE" and state["progress"] == pytest.approx(0.5,
                                                                                 abs=0.01)
        q = np.array([np.interp(duration / 2, play.times - play.times[0], play.joints[:, j])
                      for j in range(play.joints.shape[1])])
        assert (state["front"], state["side"]) == views(q)  # forward kinematics at t
        assert state["front"] != views(REST_POSTURE)[0]  # the arm moved
        hand = arm.joint_positions(play.joints[-1])[-1]
        assert 2 <= len(state["path_front"]) <= 40
        assert state["path_front"][-1] == [round(float(hand[1]), 4), round(float(hand[2]), 4)]
        sent = plant_state(world.plant)["arm"]  # what the page gets: checked, JSON-ready
        assert sent["front"] == state["front"] and sent["gesture"] == "*WAVE"
        json.dumps(sent, allow_nan=False)
        world.advance(duration)  # the gesture over: the arm keeps its last posture
        state = world.plant.arm_drawing
        assert state["gesture"] is None and state["last"] == "*WAVE"
        assert state["front"] == views(play.joints[-1])[0]
        world.execute(_cmd("CPOSE"))  # back to the rest posture in the command's second
        world.advance(0.5)
        mid = world.plant.arm_drawing["front"]
        assert mid not in (views(play.joints[-1])[0], views(REST_POSTURE)[0])
        world.advance(0.6)
        assert world.plant.arm_drawing["front"] == views(REST_POSTURE)[0]
    finally:
        world.close()


def test_a_plants_arm_drawing_reaches_the_page_only_as_finite_points():
    from bcicore.app.plant import MAX_ARM_POINTS, plant_state

    good = [[0.0, 0.1], [0.1, -0.2]]
    for bad in ([[0.0, float("nan")]], [[0.0]], [[0.0, 1.0, 2.0]], "points", [["a", 1]],
                [[0.0, 0.0]] * (MAX_ARM_POINTS + 1), [[float("inf"), 0.0]]):
        plant = SimpleNamespace(arm_drawing={"front": bad, "side": good,
                                             "gesture": "x" * 100, "progress": 7.0})
        arm = plant_state(plant)["arm"]
        assert arm["front"] == [] and arm["side"] == good
        assert arm["gesture"] == "x" * 40 and arm["progress"] == 1.0
    assert "arm" not in plant_state(SimpleNamespace(arm_drawing="not a dict"))


def test_the_fig4_user_follows_the_page_and_corrects_the_robot(tmp_path):
    pytest.importorskip("pymunk", reason="the grid robot needs the robot extra")
    from bcicore_robot.live_grid import GridTaskAttention

    world = _world(tmp_path)
    user = GridTaskAttention()
    view = SimpleNamespace(grid=None)
    try:
        assert user(view) is None  # no page yet
        view.grid = {"robot": world.status()}
        assert user(view) == "@FWRD"
        world.execute(_cmd("@TRNL"))  # a wrong turn: undone first
        view.grid = {"robot": world.status()}
        assert user(view) == "@TRHT"
        world.advance(5.0)
        world.execute(_cmd("@TRHT"))
        view.grid = {"robot": world.status()}
        assert user(view) == "@FWRD" == world.status()["next"]
    finally:
        world.close()


def test_the_grid_world_refuses_a_plant_that_is_no_grid_robot(tmp_path):
    pytest.importorskip("pymunk", reason="the plants need the robot extra")
    plant = plugins.create("plant", "home")
    with pytest.raises(ValidationError, match="plant: expected a GridRobot.*got 'HomePlant'"):
        _world(tmp_path, plant=plant)
    with pytest.raises(ValidationError, match="task"):
        _world(tmp_path, task="nowhere")


@pytest.fixture(scope="module")
def ssvep_detector():
    session = ssvep_session((13.0, 17.0, 21.0), n_per_class=4, snr=0.6, random_state=1)
    X, y = session.epochs(0.0, 5.0)
    return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=(13.0, 17.0, 21.0),
                          window=(1.0, 2.0), Cs=(0.01, 0.1)).fit(X, y)


def test_a_decoder_of_the_other_paradigm_is_refused_naming_both(tmp_path, p300,
                                                                 ssvep_detector):
    clf, test = p300
    names = [f"EEG{i:02d}" for i in range(test.data.shape[0])]
    p300_path, ssvep_path = tmp_path / "p300", tmp_path / "ssvep"
    save_decoder(P300StreamDetector(clf, test.grid, test.sfreq), p300_path, ch_names=names)
    save_decoder(ssvep_detector, ssvep_path, ch_names=names)
    check_decoder_paradigm(p300_path, "p300")
    check_decoder_paradigm(ssvep_path, "ssvep")
    with pytest.raises(ValidationError, match=r"--decoder: expected a P300 decoder.*got "
                       r".*an SSVEP decoder"):
        check_decoder_paradigm(ssvep_path, "p300")
    with pytest.raises(ValidationError, match=r"--decoder: expected an SSVEP decoder.*got "
                       r"'a P300 decoder"):
        check_decoder_paradigm(p300_path, "ssvep")
    with pytest.raises(ValidationError, match="detector: expected a P300 decoder"):
        LiveP300Session(None, ssvep_detector, object())
    with pytest.raises(ValidationError, match="world: expected a grid session's world"):
        LiveP300Session(None, P300StreamDetector(clf, test.grid, test.sfreq), object())


def test_the_session_grid_says_why_the_robot_stopped_and_takes_escape():
    status = {"busy": True, "command": "@FWRD", "executed": 1}
    grid = P300SessionGrid(status=lambda: status)
    assert "busy: @FWRD" in grid.grid_message()["title"]
    assert grid.key("Escape") is None and grid.emergency
    assert grid.key(" ") is None and not grid.paused  # no pause of the flashes
    update = grid.halt("emergency key")
    msg = update.messages[0]
    assert msg["halted"] == "emergency key" and "stopped: emergency key" in msg["title"]
    assert msg["robot"] == status
    grid.resume()
    assert grid.grid_message()["halted"] is None and not grid.emergency


def test_the_p300_session_and_subject_options(capsys):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    text = " ".join(sub.choices["session"].format_help().split())
    assert "--paradigm {ssvep,p300}" in text and "(default: home)" in text
    assert "(--paradigm p300: grid)" in text and "--flash-duration" in text
    args = parser.parse_args(["session", "--paradigm", "p300", "--decoder", "d", "--out",
                              "o", "--store", "s"])
    assert args.paradigm == "p300" and args.plant == "home" and args.world is None
    args = parser.parse_args(["session", "--decoder", "d", "--out", "o", "--store", "s"])
    assert args.paradigm == "ssvep"  # the SSVEP default unchanged
    args = parser.parse_args(["virtual-subject", "--paradigm", "p300", "--task", "session",
                              "--url", "http://127.0.0.1:1/?token=x"])
    assert (args.paradigm, args.task, args.attention) == ("p300", "session", None)
    for action in sub.choices["session"]._actions:
        assert action.help, action.dest  # every option says what it does


def test_a_safety_stop_of_the_p300_session_cancels_the_command_and_records_it(p300,
                                                                            tmp_path):
    """Through the session: a selection's walk, the emergency stop cuts it (the world's
    robot stands, the ``cancels`` stream and the figures say so), and the selection that
    resumes is carried out instead of being dropped as if the robot were still busy."""
    from bcicore.stream.recorder import Recorder
    from bcicore.stream.recording import read_events

    clf, test = p300
    world = _world(tmp_path)
    folder = tmp_path / "rec"
    rec = Recorder(folder, sfreq=test.sfreq, ch_names=test.ch_names, fsync=False)
    session = LiveP300Session(None, P300StreamDetector(clf, test.grid, test.sfreq), world,
                              recorder=rec)
    try:
        session.server.start()
        session._on_command(_cmd("@FWRD"))
        world.advance(1.0)
        assert world.busy
        session._halt("emergency key")
        assert not world.busy and world.status()["cancelled"] == 1
        session._on_command(_cmd("@FWRD"))  # the selection that resumes
        assert session.halted is None and world.busy and world.n_dropped == 0
    finally:
        session.server.stop()
        rec.close()
        world.close()
    cancels = [e["payload"]["data"] for e in read_events(folder, "cancels")]
    assert [c["label"] for c in cancels] == ["@FWRD"]
    assert cancels[0]["ran"] == pytest.approx(1.0)
    commands = [e["payload"]["data"] for e in read_events(folder, "commands")]
    assert [c["accepted"] for c in commands] == [True, True]  # no cancel among them
    stops = [e["payload"] for e in read_events(folder, "safety")]
    assert [s["event"] for s in stops] == ["stopped", "resumed"]


class _Arriving:
    """Markers on the EEG clock that reach the runner ``delay[i]`` s after their sample
    (a loaded machine's late flash): ``now`` is the newest sample's time stamp fed."""

    def __init__(self, markers, delay):
        self.queue = sorted(zip([m.timestamp + d for m, d in zip(markers, delay,
                                                                  strict=True)], markers))
        self.now = -np.inf

    def read(self, timeout=0.0):
        out = [m for t, m in self.queue if t <= self.now]
        self.queue = [(t, m) for t, m in self.queue if t > self.now]
        return out

    def close(self):
        pass


def _record_live(p300, tmp_path, chunk_ends, late=None):
    """A live run recorded as the session records it: the EEG read in the chunks that
    end at ``chunk_ends`` (through the recorder's tee), the flash markers through its
    marker tee (flash ``late`` 1 s after its sample), the runner's dropped markers and
    decisions as event streams. Returns the folder, the decoder, the live decisions, the
    flashes and the runner."""
    from bcicore.live.session_base import DROPPED_MARKERS
    from bcicore.stream.recorder import Recorder
    from bcicore.stream.runner import OnlineRunner
    from bcicore.stream.sources import Marker

    clf, test = p300
    names = list(test.ch_names)
    tmp_path.mkdir(parents=True, exist_ok=True)
    save_decoder(P300StreamDetector(clf, test.grid, test.sfreq), tmp_path / "decoder",
                 ch_names=names)
    stamps = 1000.0 + np.arange(test.data.shape[1]) / test.sfreq
    flashes = [Marker(float(stamps[o]), int(c)) for o, c in
               zip(test.onsets.tolist(), test.codes.tolist(), strict=True)]
    arriving = _Arriving(flashes, [1.0 if i == late else 0.0 for i in range(len(flashes))])
    folder = tmp_path / "rec"
    rec = Recorder(folder, sfreq=test.sfreq, ch_names=names, fsync=False)

    class _Fed:  # the runner is fed by process(): nothing is read
        sfreq, ch_names = test.sfreq, names

        def read(self, timeout=None):
            raise NotImplementedError

        def close(self):
            pass

    def note(live):
        rec.log("decisions", {"time": live.time, "label": live.label, "segment":
                              live.segment, "confident": bool(live.confident)}, live.timestamp)
        got.append(live)

    got: list = []
    runner = OnlineRunner(_Fed(), P300StreamDetector(clf, test.grid, test.sfreq), note,
                          markers=rec.tee_markers(arriving))
    rec.attach(runner.bus, {"bci.marker_dropped": DROPPED_MARKERS})
    a = 0
    for b in [*chunk_ends, stamps.size]:
        x, ts = test.data[:, a:b], stamps[a:b]
        rec.write(x, ts)  # as the tee: recorded, then the runner gets it
        arriving.now = float(ts[-1])
        runner.process(x, ts)
        a = b
    runner.bus.join(timeout=5.0)
    rec.close()
    runner.close()
    return folder, tmp_path / "decoder", got, flashes, runner


def _replay(folder, decoder, chunk=None):
    from bcicore.live.session_base import RecordedMarkers, replay_decisions
    from bcicore.stream.recording import read_markers
    from bcicore.stream.sources import Marker

    markers = RecordedMarkers(Marker(m["timestamp"], m["code"]) for m in read_markers(folder))
    return replay_decisions(folder, decoder, chunk, markers=markers)


def test_a_marker_the_live_runner_dropped_is_dropped_by_the_replay_too(p300, tmp_path):
    """A flash marker that reaches the runner 1 s after its sample is dropped live (the
    detector never scores it); the recording keeps it among the markers, with the
    samples recorded when it came (``fed``), and in ``dropped_markers``, so the replay
    leaves it out and gives the live decisions, from either record. A replay that feeds
    every marker at once (8-sample chunks, ``chunk=8``) scores it: without the
    ``dropped_markers`` record it gives other decisions."""
    from bcicore.live.session_base import DROPPED_MARKERS
    from bcicore.stream.recording import read_chunks, read_events, read_markers

    late = 2  # the first selection's third flash
    ends = list(range(16, p300[1].data.shape[1], 16))
    folder, decoder, got, flashes, runner = _record_live(p300, tmp_path, ends, late)
    assert runner.stats.n_late_markers == 1 and len(got) >= 3
    dropped = [e["payload"]["data"] for e in read_events(folder, DROPPED_MARKERS)]
    assert dropped == [{"timestamp": flashes[late].timestamp, "code": flashes[late].code,
                        "why": "late"}]
    recorded = read_markers(folder)
    assert len(recorded) == len(flashes)  # the late one is a recorded marker all the same
    assert read_chunks(folder).tolist() == [*ends, p300[1].data.shape[1]]
    late_fed = next(m["fed"] for m in recorded if m["timestamp"] == flashes[late].timestamp)
    onset = int(p300[1].onsets[late])
    assert late_fed >= onset + p300[1].sfreq  # it came 1 s after its sample
    for chunk in (None, 8):
        out = _replay(folder, decoder, chunk)
        assert out["matches"] and out["n_replay"] == out["n_live"] == len(got), (chunk, out)
    (folder / "events" / f"{DROPPED_MARKERS}.jsonl").unlink()  # as before the record
    assert _replay(folder, decoder)["matches"]  # the marker came as late as it came live
    assert _replay(folder, decoder, 8)["first_mismatch"] == 0  # all at once: scored


def test_the_replay_reads_the_samples_in_the_chunks_the_live_runner_got(p300, tmp_path):
    """A stalled process reads a backlog in one chunk: the P300 detector drops the
    flashes shown before the chunk that gave a decision (they belong to it), so a
    3-s chunk over the first decision drops the next selection's first flashes, and
    that selection is decided later. The replay feeds the recorded chunks and gives the
    live decisions; in 8-sample chunks it does not."""
    clf, test = p300
    n, sf = test.data.shape[1], test.sfreq
    ref_folder, decoder, ref, _, _ = _record_live(p300, tmp_path / "ref",
                                                  list(range(16, n, 16)))
    end = int(round(ref[0].time * sf)) + 1  # the first decision's last sample
    ends = [*range(16, end - 8, 16), end + int(3 * sf), *range(end + int(3 * sf) + 16, n, 16)]
    folder, decoder, got, _, _ = _record_live(p300, tmp_path / "stall", ends)
    assert [d.time for d in got][:1] == [ref[0].time]
    assert [(d.time, d.label) for d in got] != [(d.time, d.label) for d in ref]
    out = _replay(folder, decoder)
    assert out["matches"] and out["n_replay"] == len(got), out
    assert not _replay(folder, decoder, 8)["matches"]
    for bad in (0, -8, 2.5, True):  # a chunk is a positive number of samples
        with pytest.raises(ValidationError, match="chunk"):
            _replay(folder, decoder, bad)
