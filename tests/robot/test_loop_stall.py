"""The closed loop cannot stall: a timeout on every wait, tested with adversarial users.

Every wait of the loop has a bound: the pause of the stimuli after a selection
(``StreamSelector.max_blank``), the wait for a selection and the policy's refractory time
and release (``StreamSelector.max_wait``: the policy is reset after that long without a
selection), the user's anticipation of its own latency
(``SimulatedUser.max_selection_time``, and ``replan``: a turn that has not landed when
expected is re-planned). The adversarial synthetic users go through the real stream path
(synthetic EEG -> ssvep-cca-lr -> evidence policy -> menu -> pymunk robot): rest never
recognised (the rest EEG reads as 13 Hz), rest recognised while the user attends (lapses
of the response), very fast and very slow users. Closed-loop outcomes are asserted as
statistics over several trials with margins below what was measured (docs/robot.md §5.4).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from selection_helpers import select_within

from bcicore.errors import ValidationError
from bcicore.simulate.attention import SyntheticSSVEPStream
from bcicore.simulate.stream_users import (
    calibrate_synthetic_user,
    screen_stimuli_from_confusion,
    synthetic_stream_selector,
)
from bcicore.stream.selector import StreamSelector
from bcicore_robot.plants.navigation import Room
from bcicore_robot.session import Session
from bcicore_robot.user import SimulatedUser

FREQS = (13.0, 17.0, 21.0)


@pytest.fixture(scope="module")
def fast_user():
    """A very accurate, fast synthetic user (calibration median latency about 1.5 s)."""
    return calibrate_synthetic_user(1.0, n_per_class=4, n_folds=2, random_state=[0, 1])


@pytest.fixture(scope="module")
def slow_user():
    """A weak synthetic user (SNR 0.06: about 60 % of target trials right)."""
    return calibrate_synthetic_user(0.06, n_per_class=8, n_folds=4, random_state=[0, 1])


class Watched(StreamSelector):
    """A StreamSelector that logs, per step, what was attended and what it returned."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.steps: list[tuple[int | None, int, bool, bool]] = []

    def step(self, attended, n_options, dt):
        s = super().step(attended, n_options, dt)
        self.steps.append((attended, n_options, s is not None, self.autonomous))
        return s


def _watched(snr, calibrated, seed, **stream):
    det, pol, user_seed = calibrated
    base = synthetic_stream_selector(snr, calibrated=calibrated, blank="rest",
                                     random_state=[seed, 2, 1], **stream)
    sel = Watched(base.source, base.detector, base.policy, FREQS, blank="rest",
                  screen_stimuli=screen_stimuli_from_confusion(
                      pol.calibration_["stimulus_confusion"]))
    return sel, max(0.25, math.ceil(sel.expected_selection_time / 0.25 - 1e-9) * 0.25)


def _longest_unanswered(steps, dt=0.25) -> float:
    """Longest stretch (s) of attention to one option on one screen with no selection."""
    longest = run = 0.0
    prev = None
    for attended, n, selected, _ in steps:
        key = None if attended is None else (attended, n)
        run = run + dt if key is not None and key == prev else (dt if key else 0.0)
        prev = key
        if selected:
            run = 0.0
        longest = max(longest, run)
    return longest


def _trials(snr, calibrated, k, **stream):
    room = Room.study1()
    out = []
    for seed in range(k):
        sel, T = _watched(snr, calibrated, seed, **stream)
        sess = Session(room, sel, random_state=seed)
        r = sess.run_trial(SimulatedUser("low_level", save=False, selection_time=T), "S1")
        out.append((r, sel))
    return out


# ------------------------------------------------------------------ the selector's waits

def test_a_user_who_keeps_attending_gets_the_same_option_again_after_the_timeout(fast_user):
    # without a pause the evidence policy disarms what it selected until the user looks
    # away: without max_wait that wait never ends (test_stream_loop), with it the policy
    # is reset and the user who keeps looking gets the option again
    for seed in range(4):
        sel = synthetic_stream_selector(1.0, calibrated=fast_user, random_state=seed)
        sel.max_wait = None
        first, _ = select_within(sel, 1, 10.0)
        assert first is not None and first.index == 1
        assert select_within(sel, 1, 12.0)[0] is None  # the wait that has no end
        sel = synthetic_stream_selector(1.0, calibrated=fast_user, random_state=seed)
        sel.max_wait = 4.0
        first, _ = select_within(sel, 1, 10.0)
        again, t = select_within(sel, 1, 12.0)
        assert again is not None and again.index == 1, t
        assert 4.0 - 0.5 <= t <= 4.0 + 4.0
        assert sel.n_timeouts >= 1


def test_a_timeout_that_rearms_gives_the_same_option_again_at_once(fast_user):
    # on_timeout="rearm" forgets the disarmed class but keeps the evidence: the user who
    # kept looking is selected again right at the timeout, not after a fresh accumulation
    for seed in range(4):
        base = synthetic_stream_selector(1.0, calibrated=fast_user, random_state=seed)
        sel = StreamSelector(base.source, base.detector, base.policy, FREQS, max_wait=4.0,
                             on_timeout="rearm")
        first, _ = select_within(sel, 1, 10.0)
        assert first is not None and first.index == 1
        again, t = select_within(sel, 1, 12.0)
        assert again is not None and again.index == 1, t
        assert 4.0 - 0.5 <= t <= 4.0 + 0.75, t
        assert sel.n_timeouts >= 1


def test_rest_never_recognised_pauses_end_at_max_blank(fast_user):
    # the rest EEG reads as 13 Hz: the pause that waits for a rest decision ends at its cap
    sel = synthetic_stream_selector(1.0, calibrated=fast_user, random_state=3, blank="rest",
                                    rest_response=(0.6, 0.0, 0.0))
    pauses = []
    for _ in range(6):
        s, _ = select_within(sel, 2, 15.0)
        assert s is not None
        before = sel.blank_time
        while sel._blanking():  # the pause of this selection, the user still attending
            sel.step(2, 3, 0.25)
        pauses.append(sel.blank_time - before)
    assert max(pauses) <= sel.max_blank + 0.25 + 1e-9
    # rest was indeed not recognised: most pauses ran to their cap
    assert sum(p >= sel.max_blank - 1e-9 for p in pauses) >= 3, pauses


def test_hold_confirms_what_the_user_attends_and_drops_rest_bursts(fast_user):
    # while the robot drives itself a choice must hold for `hold` s: the attended option
    # still comes (later by about the hold), bursts of a stimulus in the rest EEG do not
    lat = {0.0: [], 1.0: []}
    false = {0.0: 0, 1.0: 0}
    right = {0.0: 0, 1.0: 0}
    for hold in lat:
        for seed in range(3):
            sel = synthetic_stream_selector(1.0, calibrated=fast_user, random_state=seed,
                                            blank="rest", rest_response=(0.2, 0.0, 0.0))
            sel.hold, sel.autonomous = hold, True
            for _ in range(int(90 / 0.25)):  # 90 s of watching
                false[hold] += sel.step(None, 3, 0.25) is not None
            for i in (1, 2, 1, 2):
                s, t = select_within(sel, i, 20.0)
                assert s is not None
                right[hold] += s.index == i
                lat[hold].append(t)
                sel.reset()
    assert right[1.0] >= 10 and right[1.0] >= right[0.0] - 1  # of 12 attempts
    assert np.mean(lat[1.0]) >= np.mean(lat[0.0]) + 0.5
    assert np.mean(lat[1.0]) <= np.mean(lat[0.0]) + 3.0
    assert false[1.0] <= false[0.0]


def test_new_selector_parameters_are_checked(fast_user):
    det, pol, seed = fast_user
    source = SyntheticSSVEPStream(FREQS, snr=1.0, random_state=seed)
    for bad in (0.0, -1.0, float("nan"), "10", True):
        with pytest.raises(ValidationError, match="max_wait") as e:
            StreamSelector(source, det, pol, FREQS, max_wait=bad)
        assert repr(bad) in str(e.value) or str(bad) in str(e.value)
    for bad in (-0.5, float("inf"), "1", True, None):
        with pytest.raises(ValidationError, match="hold"):
            StreamSelector(source, det, pol, FREQS, hold=bad)
    for bad in ("Reset", "", None, 1, ["rearm"], np.array(["rearm", "reset"])):
        with pytest.raises(ValidationError, match="on_timeout"):
            StreamSelector(source, det, pol, FREQS, on_timeout=bad)


def test_new_stream_parameters_are_checked():
    for bad in (2.0, -0.1, (0.1, 0.2), "x", True, [[0.1, 0.1, 0.1]], float("nan")):
        with pytest.raises(ValidationError, match="rest_response"):
            SyntheticSSVEPStream(FREQS, rest_response=bad)
    for bad in (-1.0, float("inf"), "0.2", True):
        with pytest.raises(ValidationError, match="lapse_rate"):
            SyntheticSSVEPStream(FREQS, lapse_rate=bad)
    for bad in (0.0, -2.0, float("nan")):
        with pytest.raises(ValidationError, match="lapse_duration"):
            SyntheticSSVEPStream(FREQS, lapse_rate=0.1, lapse_duration=bad)


def test_new_user_parameters_are_checked():
    for bad in (0.0, -4.0, float("nan"), "4"):
        with pytest.raises(ValidationError, match="max_selection_time"):
            SimulatedUser(max_selection_time=bad)
    for bad in (1, "yes", None):
        with pytest.raises(ValidationError, match="replan"):
            SimulatedUser(replan=bad)


def test_lapses_make_rest_decisions_while_the_user_attends():
    # the adversary "rest recognised while attending": the response drops out in lapses
    plain = SyntheticSSVEPStream(FREQS, snr=1.0, random_state=1, noise_state=2)
    lapsing = SyntheticSSVEPStream(FREQS, snr=1.0, random_state=1, noise_state=2,
                                   lapse_rate=0.3, lapse_duration=4.0)
    x, y = plain.read(13.0, 256 * 120), lapsing.read(13.0, 256 * 120)
    t = np.arange(x.shape[1]) / 256.0
    ref = np.exp(2j * np.pi * 13.0 * t)
    amp = lambda v: np.abs((v[0].reshape(-1, 256) * ref.reshape(-1, 256)).mean(axis=1))  # noqa: E731
    weak_plain = np.mean(amp(x) < 0.3 * np.median(amp(x)))
    weak_lapsing = np.mean(amp(y) < 0.3 * np.median(amp(x)))
    assert weak_plain < 0.05 and 0.25 < weak_lapsing < 0.75
    # without lapses or rest response the stream is the one it always was
    same = SyntheticSSVEPStream(FREQS, snr=1.0, random_state=1, noise_state=2,
                                rest_response=0.0, lapse_rate=0.0)
    assert np.array_equal(same.read(13.0, 256 * 120), x)


# ------------------------------------------------------------------ the closed loop

def test_the_session_tells_the_selector_when_the_robot_drives_itself(fast_user):
    from bcicore_robot.studies import study1_user

    made = []

    def make(seed, day=1):
        sel, _ = _watched(1.0, fast_user, seed)
        made.append(sel)
        return sel

    r = study1_user(0, make_selector=make)
    sel = made[0]
    assert r["hierarchical"][0]["success"]
    auto = [a for *_, a in sel.steps]
    assert any(auto) and not all(auto)
    # autonomous only on the autonomous screen (Light left | Light right | Stop)
    assert all(n == 3 for _, n, _, a in sel.steps if a)


@pytest.mark.parametrize("profile, stream, k, min_success, max_mean_time", [
    # measured (8 trials each, docs/robot.md §5.4): success 1.00 / 1.00 / 1.00, mean task
    # time 38 / 130 / 275 s
    ("very fast", {}, 4, 3, 120.0),
    ("rest recognised while attending", {"lapse_rate": 0.3, "lapse_duration": 4.0}, 4, 3,
     400.0),
])
def test_adversarial_fast_users_finish(fast_user, profile, stream, k, min_success,
                                       max_mean_time):
    runs = _trials(1.0, fast_user, k, **stream)
    ok = sum(r.success for r, _ in runs)
    times = [r.task_time for r, _ in runs]
    assert ok >= min_success, (profile, [(r.success, r.task_time, r.selections)
                                         for r, _ in runs])
    assert np.mean(times) <= max_mean_time
    # no state waits forever: every stretch of attention gets a selection or a re-plan
    for _, sel in runs:
        assert _longest_unanswered(sel.steps) <= 60.0, profile


def test_rest_never_recognised_still_makes_progress(fast_user):
    # the rest EEG reads as 13 Hz (Left): false Lefts while the user watches; the loop
    # does not stall (every wait ends) and most trials still reach the goal
    runs = _trials(1.0, fast_user, 3, rest_response=(0.6, 0.0, 0.0))
    assert sum(r.success for r, _ in runs) >= 1  # measured 6 of 8
    for r, sel in runs:
        assert r.false_selections > 0  # the adversary is real
        assert _longest_unanswered(sel.steps) <= 60.0


def test_a_very_slow_user_finishes(slow_user):
    runs = _trials(0.06, slow_user, 3)
    assert sum(r.success for r, _ in runs) >= 2
    for _, sel in runs:
        assert _longest_unanswered(sel.steps) <= 60.0


def test_anticipation_is_bounded():
    from bcicore.interface.selectors import SimulatedSelector

    # a user that expects 12 s per selection (e.g. learned on a slow stretch) from a BCI
    # that takes 4 s: unbounded its turns and Stop come too early (it waits for a Stop
    # due 12 s ahead); bounded at 4 s it crosses the room
    room = Room.study1()
    done = {}
    for bound in (None, 4.0):
        res = []
        for seed in range(3):
            sess = Session(room, SimulatedSelector(1.0, 4.0, random_state=seed),
                           random_state=seed, max_trial_time=300.0)
            user = SimulatedUser("low_level", save=False, selection_time=12.0,
                                 max_selection_time=bound, min_experience=100)
            res.append(sess.run_trial(user, "S1"))
            assert user.selection_time == (12.0 if bound is None else 4.0)
        done[bound] = res
    assert all(r.success for r in done[4.0])
    assert not any(r.success for r in done[None])
