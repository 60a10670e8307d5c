"""The closed loop on an EEG stream: the selector's stimulus pause, the stream users, and
false selections that reach the robot through the detector and policy.

Closed-loop outcomes are asserted only as statistics with margins (see
``test_stream_study_statistics``); everything else here is a property of one stream that
does not depend on chaotic robot motion.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from selection_helpers import select_within

from bcicore.errors import ValidationError
from bcicore.protocols import Selector
from bcicore.simulate.attention import SplicedEEG, SyntheticSSVEPStream
from bcicore.simulate.stream_users import StreamUsers, synthetic_stream_selector
from bcicore.stream.selector import StreamSelector

FREQS = (13.0, 17.0, 21.0)


@pytest.fixture(scope="module")
def users():
    """Stream users of the studies (calibrations cached in this one factory)."""
    return StreamUsers()


@pytest.fixture(scope="module")
def clear_user(users):
    """A well-calibrated synthetic user (high SNR): detector, policy, user seed."""
    from bcicore.simulate.stream_users import calibrate_synthetic_user

    return calibrate_synthetic_user(0.4, n_per_class=4, n_folds=2, random_state=21)


class Recorder:
    """An attention source that records what it is asked to render (a real source)."""

    def __init__(self, inner):
        self.inner, self.asked = inner, []
        self.sfreq, self.freqs, self.ch_names = inner.sfreq, inner.freqs, inner.ch_names

    def read(self, attended, n_samples):
        self.asked.append((attended, n_samples))
        return self.inner.read(attended, n_samples)


def test_without_a_pause_the_same_option_twice_needs_the_user_to_look_away(clear_user):
    # the evidence policy selects once per onset of attention: a user who keeps looking
    # at the option it just selected does not select it again (what deadlocked menus)
    # (without the selector's max_wait timeout: tests/robot/test_loop_stall.py)
    sel = synthetic_stream_selector(0.4, calibrated=clear_user, random_state=1)
    sel.max_wait = None
    first, _ = select_within(sel, 1)
    assert first is not None and first.index == 1
    again, t = select_within(sel, 1, timeout=10.0)
    assert again is None, (again, t)


def test_the_pause_after_a_selection_lets_the_same_option_be_selected_again(clear_user):
    sel = synthetic_stream_selector(0.4, calibrated=clear_user, random_state=1, blank="rest")
    got = [select_within(sel, 1) for _ in range(8)]
    assert all(s is not None and s.index == 1 for s, _ in got)
    # each takes the pause (until the detector sees rest) plus a new selection
    assert all(1.0 < t < 10.0 for _, t in got)
    assert 0.0 < sel.blank_time < sel.time


def test_during_the_pause_the_stimuli_do_not_flicker_and_nothing_is_selected(clear_user):
    det, pol, seed = clear_user
    source = Recorder(SyntheticSSVEPStream(FREQS, snr=0.4, random_state=seed,
                                           noise_state=3))
    sel = StreamSelector(source, det, pol, FREQS, blank=2.0)
    first, _ = select_within(sel, 2)
    assert first is not None and sel.blank_time == 0.0
    n_before, t_sel = len(source.asked), sel.time
    while sel.time < t_sel + 2.0 - 1e-9:  # the fixed 2 s pause, the user still attending
        assert sel.step(2, 3, 0.25) is None
    assert [hz for hz, _ in source.asked[n_before:]] == [None] * (len(source.asked) - n_before)
    assert sel.blank_time == pytest.approx(2.0, abs=1e-9)
    second, _ = select_within(sel, 2)  # the stimuli flicker again: the same option again
    assert second is not None and second.index == 2
    assert source.asked[-1][0] == 21.0


def test_pause_parameters_are_checked(clear_user):
    det, pol, seed = clear_user
    source = SyntheticSSVEPStream(FREQS, snr=0.4, random_state=seed)
    for bad in (-1.0, "sometimes", True, float("nan")):
        with pytest.raises(ValidationError, match="blank"):
            StreamSelector(source, det, pol, FREQS, blank=bad)
    with pytest.raises(ValidationError, match="max_blank"):
        StreamSelector(source, det, pol, FREQS, blank="rest", max_blank=0.0)


def test_stream_users_are_the_same_user_on_both_days_with_new_noise(users):
    a1, a2 = users(5), users(5, day=2)
    assert isinstance(a1, Selector) and a1.user == a2.user
    assert a1.user["accuracy"] == users.draw(5)[0]
    assert users.draw(5) != users.draw(6)
    xa, xb = (s.source.read(13.0, 256) for s in (a1, a2))
    assert not np.allclose(xa, xb)
    again = users(5)  # the same user and day: the same stream
    np.testing.assert_array_equal(again.source.read(13.0, 256), users(5).source.read(13.0, 256))
    # the user anticipates its calibration's median latency, on the session's 0.25 s grid
    t = a1.expected_selection_time
    latency = a1.user["calibration"]["median_latency_s"]
    assert t >= latency and t - latency < 0.25 and (t / 0.25) == int(t / 0.25)


def test_stream_users_pickle_without_their_calibrations(users):
    users(5)
    assert users._cache
    clone = pickle.loads(pickle.dumps(users))
    assert clone._cache == {} and repr(clone) == repr(users)


def test_the_population_of_users_has_the_stated_accuracy(users):
    acc = np.array([users.draw(s)[0] for s in range(400)])
    assert abs(acc.mean() - 0.775) < 0.015 and abs(acc.std() - 0.10) < 0.015


def test_stream_users_bad_input():
    with pytest.raises(ValidationError, match="eeg"):
        StreamUsers("fake")
    with pytest.raises(ValidationError, match="subject"):
        StreamUsers("real")
    for bad in ("Rearm", None, ["reset"]):
        with pytest.raises(ValidationError, match="on_timeout"):
            StreamUsers(on_timeout=bad)


def test_stream_users_hand_the_timeout_rule_to_their_selectors():
    users = StreamUsers(on_timeout="rearm", max_wait=7.0)
    sel = users(3)
    assert (sel.on_timeout, sel.max_wait) == ("rearm", 7.0)
    assert "on_timeout='rearm'" in repr(users)
    assert StreamUsers()(3).on_timeout == "reset"


def test_a_false_stop_from_the_rest_eeg_stops_the_skill(clear_user):
    """A false selection while watching reaches the robot through detector and policy.

    The user's "rest" EEG is a recording whose rest trials really hold the 21 Hz response
    (the Stop option of the auto screen): while the skill drives and the user watches,
    the detector and the policy select Stop, and the skill stops.
    """
    from bcicore_robot.plants.navigation import Room
    from bcicore_robot.session import Session
    from bcicore_robot.user import SimulatedUser

    det, pol, seed = clear_user
    stream = SyntheticSSVEPStream(FREQS, snr=0.4, random_state=seed, noise_state=7)
    recorded = [13.0, 17.0, 21.0] * 3 + [21.0] * 6  # "rest" trials: 21 Hz
    labels = [13.0, 17.0, 21.0] * 3 + [0.0] * 6
    segs = np.stack([stream.read(hz, 1024) for hz in recorded])
    source = SplicedEEG(segs, labels, 256.0, random_state=0)
    room = Room.study1()
    sess = Session(room, StreamSelector(source, det, pol, FREQS, blank="rest"),
                   random_state=0, max_trial_time=120.0)
    # a perfect demonstration gives the skill (scripted through the same menu)
    from bcicore.interface.selectors import SimulatedSelector

    stream_selector = sess.selector
    sess.selector = SimulatedSelector(1.0, 4.0, random_state=0)
    sess.run_trial(SimulatedUser("low_level"), "S1", restart_on_discard=True)
    task = sess.menu.tasks[0]
    sess.selector = stream_selector
    stops = []
    sess.bus.subscribe("menu.stop_skill", stops.append, policy="sync")
    t = sess.run_trial(SimulatedUser("hierarchical", task=task, save=False), "S1")
    assert t.false_selections >= 1 and t.watch_time > 0
    # each false Stop ended the skill's run (the user started it again from the top)
    assert len(stops) >= 1 and not t.success


def _sessions(rest=(True, True), n_per_class=1, subject=4):
    stream = SyntheticSSVEPStream(FREQS, snr=0.3, random_state=3)
    from bcicore.simulate.attention import attention_session

    return [attention_session(stream, n_per_class=n_per_class, rest=r, session=k + 1,
                              subject=subject, random_state=k)
            for k, r in enumerate(rest)]


def test_closed_loop_bad_input_names_the_recording_or_label(clear_user):
    from bcicore.simulate.stream_users import real_eeg_stream_selector

    det, pol, _ = clear_user
    # a subject folder whose streamed session has no rest trials: nothing to stream while
    # the user watches (and no false selections could be counted)
    with pytest.raises(ValidationError, match=r"subject04 session 2.*rest trials"):
        real_eeg_stream_selector(_sessions(rest=(True, False)), 1, calibrated=(det, pol))
    # a calibration session that does not exist, or nothing besides it to stream
    with pytest.raises(ValidationError, match="calibration"):
        real_eeg_stream_selector(_sessions(), 3, calibrated=(det, pol))
    with pytest.raises(ValidationError, match="calibration"):
        real_eeg_stream_selector(_sessions()[:1], 1, calibrated=(det, pol))
    # a recording too short to splice: its last trial is cut off
    short = _sessions()
    raw = short[1].raw
    short[1].raw = raw.copy().crop(tmax=raw.times[int(short[1].onsets[-1]) + 300])
    with pytest.raises(ValidationError, match=r"subject04.*splice"):
        real_eeg_stream_selector(short, 1, calibrated=(det, pol))
    # an attention label the detector does not know
    sel = real_eeg_stream_selector(_sessions(), 1, calibrated=(det, pol), blank="rest")
    with pytest.raises(ValidationError, match="option_freqs.*detector knows"):
        real_eeg_stream_selector(_sessions(), 1, option_freqs=(13.0, 15.0),
                                 calibrated=(det, pol))
    with pytest.raises(ValidationError, match="attended"):
        sel.step(3, 3, 0.25)  # option 3 of a 3-option screen
    with pytest.raises(ValidationError, match="attended"):
        sel.source.read(15.0, 32)  # a stimulus the recording does not hold


def test_stream_selections_over_users_have_the_population_accuracy_and_few_false():
    """Statistics of the stream selector over 6 synthetic users of the studies' population
    (90 selections, 12 minutes of rest): the selections' accuracy is that of users drawn
    around 77.5 % (here with a small calibration: 4 trials per class), their latency a few
    seconds, false selections while the user watches rare. Margins are wide: pooled
    counts, not any one user's."""
    from bcicore.simulate.attention import draw_users
    from bcicore.simulate.stream_users import STREAM_USERS_CURVE, calibrate_synthetic_user

    drawn, snr = draw_users(6, curve=STREAM_USERS_CURVE, random_state=11)
    rng = np.random.default_rng(0)
    right = n = false = 0
    latencies = []
    for i, s in enumerate(snr):
        cal = calibrate_synthetic_user(float(s), n_per_class=4, n_folds=2,
                                       random_state=[i, 5])
        sel = synthetic_stream_selector(float(s), calibrated=cal, blank="rest",
                                        random_state=[i, 6])
        for _ in range(15):
            target = int(rng.integers(3))
            got, t = select_within(sel, target, timeout=20.0)
            sel.reset()  # the next screen
            n += 1
            right += got is not None and got.index == target
            latencies.append(t)
        before = sel.n_false
        for _ in range(480):  # 2 minutes of watching
            sel.step(None, 3, 0.25)
        false += sel.n_false - before
    accuracy = right / n
    assert 0.55 < accuracy < 0.95, (accuracy, drawn.mean())
    assert 2.0 < float(np.median(latencies)) < 8.0
    assert false / 12.0 < 2.5  # per minute of watching, pooled


def test_a_two_option_screen_flickers_at_the_stimuli_it_is_given(clear_user):
    det, pol, seed = clear_user
    source = Recorder(SyntheticSSVEPStream(FREQS, snr=0.4, random_state=seed, noise_state=3))
    sel = StreamSelector(source, det, pol, FREQS, blank="rest", screen_stimuli={2: (0, 2)})
    got = None
    for _ in range(80):
        got = sel.step(1, 2, 0.25)  # option 1 of a two-option screen: the 21 Hz stimulus
        if got is not None:
            break
    assert got is not None and got.index == 1 and got.intended == 1
    assert {hz for hz, _ in source.asked} <= {None, 21.0}
    first = [hz for hz, _ in source.asked if hz is not None]
    assert first and set(first) == {21.0}
    # three-option screens keep every stimulus in order
    source.asked.clear()
    sel.step(1, 3, 1.0)
    assert {hz for hz, _ in source.asked} <= {None, 17.0}
    for bad in ({2: (0, 0)}, {2: (0, 3)}, {2: (1,)}):
        with pytest.raises(ValidationError, match="screen_stimuli"):
            StreamSelector(source, det, pol, FREQS, screen_stimuli=bad)


def test_calibration_confusion_chooses_the_least_confused_pair():
    from bcicore.simulate.stream_users import screen_stimuli_from_confusion, stimulus_confusion
    from bcicore.stream.records import DecisionRecord, TrialLayout

    # 13 Hz trials decided 13, 17, 17, 13; 17 Hz trials 13, 17; 21 Hz trials 21, 21
    times = np.arange(1.5, 30.0, 1.0)
    labels = np.full(times.size, np.nan)
    cues = np.array([0.0, 10.0, 20.0])
    for cue, seq in zip(cues, ([13.0, 17.0, 17.0, 13.0], [13.0, 17.0], [21.0, 21.0]),
                        strict=True):
        idx = np.flatnonzero(times > cue + 1.0)[: len(seq)]
        labels[idx] = seq
    rec = DecisionRecord(times, np.zeros((times.size, 4)), labels, np.isfinite(labels),
                         np.array([0.0, 13.0, 17.0, 21.0]))
    layout = TrialLayout(cues, np.array([13.0, 17.0, 21.0]), duration=5.0)
    c = stimulus_confusion([rec], [layout], FREQS)
    np.testing.assert_allclose(c, [[0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    assert screen_stimuli_from_confusion(c) == {2: (0, 2)}
