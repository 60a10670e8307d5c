"""Tests of the simulated users (SimulatedSelector, ReplaySelector) and p300_epochs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bcicore.errors import ValidationError
from bcicore.interface.menu import HierarchicalMenu
from bcicore.interface.selectors import ReplaySelector, SimulatedSelector
from bcicore.protocols import Decision, Selector, StreamDetector
from bcicore.simulate import p300_epochs, ssvep_session


class PeakDetector:
    """A small real streaming detector: FFT power of the last second, every 0.5 s.

    label = the target frequency whose bin (fundamental + 2nd harmonic, relative to the
    neighbouring bins) is largest; None (rest) when no ratio exceeds ``threshold``.
    """

    def __init__(self, sfreq, freqs, threshold=2.0, window=2.0, hop=0.5):
        self.sfreq, self.freqs = float(sfreq), np.asarray(freqs, float)
        self.threshold, self.n, self.hop = threshold, int(window * sfreq), int(hop * sfreq)
        self.reset()

    @property
    def classes_(self):
        return tuple(float(f) for f in self.freqs)

    def reset(self):
        self.buf = np.zeros((0, 0))
        self.seen = 0
        self.next_at = self.n

    def update(self, chunk, events=None):
        chunk = np.asarray(chunk, float)
        self.buf = chunk if self.buf.size == 0 else np.concatenate([self.buf, chunk], 1)
        self.buf = self.buf[:, -self.n:]
        self.seen += chunk.shape[1]
        out = []
        while self.seen >= self.next_at:
            # a decision on the window ending at next_at (approximate: newest samples)
            x = self.buf[:, -self.n:] - self.buf[:, -self.n:].mean(1, keepdims=True)
            p = np.abs(np.fft.rfft(x * np.hanning(self.n), axis=1)) ** 2
            f = np.fft.rfftfreq(self.n, 1 / self.sfreq)
            scores = []
            for freq in self.freqs:
                s = 0.0
                for h in (1, 2):
                    k = int(np.argmin(np.abs(f - h * freq)))
                    nb = np.r_[p[:, k - 6:k - 2], p[:, k + 3:k + 7]].mean()
                    s += p[:, k].mean() / nb
                scores.append(s / 2)
            scores = np.asarray(scores)
            best = int(np.argmax(scores))
            label = float(self.freqs[best]) if scores[best] > self.threshold else None
            out.append(Decision(label, scores, self.next_at / self.sfreq,
                                bool(scores[best] > 2 * self.threshold)))
            self.next_at += self.hop
        return out


FREQS = (13.0, 17.0, 21.0)


@pytest.fixture(scope="module")
def session():
    s = ssvep_session(FREQS, n_per_class=6, snr=0.6, n_channels=4, random_state=3)
    return s.epochs(0.0, 5.0)


# ------------------------------------------------------------------------- SimulatedSelector
def test_simulated_selector_accuracy_and_uniform_errors():
    sel = SimulatedSelector(accuracy=0.8, selection_time=4.0, random_state=0)
    n, n_options = 4000, 4
    picks = np.array([sel.select(1, n_options).index for _ in range(n)])
    correct = np.mean(picks == 1)
    assert stats.binomtest(int(correct * n), n, 0.8).pvalue > 1e-3
    wrong = picks[picks != 1]
    counts = np.bincount(wrong, minlength=n_options)[[0, 2, 3]]
    assert stats.chisquare(counts).pvalue > 1e-3  # uniformly one of the others
    assert sel.elapsed == pytest.approx(4.0 * n) and sel.n_errors == len(wrong)
    assert SimulatedSelector(1.0).select(2, 3).correct
    assert not any(SimulatedSelector(0.0, random_state=1).select(0, 3).correct
                   for _ in range(50))
    assert SimulatedSelector(0.0).select(0, 1).index == 0  # nothing else to pick
    a = [SimulatedSelector(0.7, random_state=5).select(0, 3).index for _ in range(1)]
    b = [SimulatedSelector(0.7, random_state=5).select(0, 3).index for _ in range(1)]
    assert a == b


@pytest.mark.parametrize("kwargs, match", [({"accuracy": 1.5}, "accuracy"),
                                           ({"accuracy": "0.9"}, "accuracy"),
                                           ({"selection_time": -1.0}, "selection_time")])
def test_simulated_selector_bad_params(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        SimulatedSelector(**kwargs)


def test_simulated_selector_bad_select():
    sel = SimulatedSelector()
    with pytest.raises(ValidationError, match="intended"):
        sel.select(3, 3)
    with pytest.raises(ValidationError, match="n_options"):
        sel.select(0, 0)


def test_simulated_selector_steps_a_selection_per_selection_time_of_attention():
    sel = SimulatedSelector(accuracy=1.0, selection_time=4.0, random_state=0)
    assert isinstance(sel, Selector)
    got = [sel.step(1, 3, 0.25) for _ in range(32)]
    done = [i for i, g in enumerate(got) if g is not None]
    assert done == [15, 31]  # at the end of the 16th and 32nd quarter second
    assert all(got[i].index == 1 and got[i].correct and got[i].duration == 4.0 for i in done)
    # nothing while the user attends nothing, and attention to a new option starts over
    assert all(sel.step(None, 3, 0.25) is None for _ in range(40))
    for _ in range(10):
        assert sel.step(0, 3, 0.25) is None
    assert all(sel.step(2, 3, 0.25) is None for _ in range(15))
    assert sel.step(2, 3, 0.25).index == 2
    # a screen change voids the attention gathered so far
    for _ in range(15):
        sel.step(0, 3, 0.25)
    sel.reset()
    assert sel.step(0, 3, 0.25) is None
    assert sel.elapsed == pytest.approx(0.25 * (32 + 40 + 10 + 16 + 16))


def test_simulated_selector_steps_are_right_with_the_stated_accuracy():
    sel = SimulatedSelector(accuracy=0.775, selection_time=1.0, random_state=1)
    picks = [s.index for s in (sel.step(0, 3, 0.5) for _ in range(6000)) if s is not None]
    assert len(picks) == 3000
    hits = int(np.sum(np.asarray(picks) == 0))
    assert stats.binomtest(hits, 3000, 0.775).pvalue > 1e-3
    assert stats.chisquare(np.bincount(picks, minlength=3)[1:]).pvalue > 1e-3


def test_simulated_selector_bad_step():
    sel = SimulatedSelector()
    with pytest.raises(ValidationError, match="attended"):
        sel.step(3, 3, 0.25)
    with pytest.raises(ValidationError, match="dt"):
        sel.step(0, 3, 0.0)
    with pytest.raises(ValidationError, match="n_options"):
        sel.step(0, 0, 0.25)


def test_simulated_user_drives_menu_to_a_saved_demonstration():
    """With errors, the user recovers via Back / No and still saves a demonstration."""
    sel = SimulatedSelector(accuracy=0.75, selection_time=4.0, random_state=2)
    menu = HierarchicalMenu()
    plan = {"top": "Train", "train": "New", "navigate": "Stop", "save": "Save",
            "train_tasks": "Back", "test_tasks": "Back", "confirm": None}
    saved = False
    for _ in range(200):
        want = plan[menu.state]
        if menu.state == "confirm":  # confirm only what we meant to do
            want = "Yes" if menu.pending == "Save" else "No"
        cmds = menu.select(sel.select(menu.options.index(want), len(menu.options)).index)
        if any(c.name == "save_demonstration" for c in cmds):
            saved = True
            break
    assert saved and sel.n_selections >= 5


# ------------------------------------------------------------------------- ReplaySelector
def test_peak_detector_is_a_stream_detector():
    assert isinstance(PeakDetector(256.0, FREQS), StreamDetector)


def test_replay_selector_streams_real_trials_of_the_attended_class(session):
    X, y = session
    det = PeakDetector(256.0, FREQS)
    user = ReplaySelector(det, X, y, option_freqs=FREQS, random_state=0)
    results = [user.select(i % 3) for i in range(30)]
    acc = np.mean([r.correct for r in results])
    assert acc >= 0.8  # snr 0.6 is easy for the 2 s FFT
    for r in results:
        assert r.duration == pytest.approx(5.0)
        if r.index is not None:
            assert r.decision.label == FREQS[r.index]
    # the trial really is one of the attended class: replaying one by hand agrees
    det2 = PeakDetector(256.0, FREQS)
    k = int(np.flatnonzero(y == 17.0)[0])
    d = [dd for c in range(0, X.shape[2], 32) for dd in det2.update(X[k][:, c:c + 32])]
    assert d[-1].label == 17.0
    # every trial of a class is used before any repeats
    user2 = ReplaySelector(PeakDetector(256.0, FREQS), X, y, FREQS, random_state=1)
    used = [user2._draw(13.0) for _ in range(6)]
    assert sorted(used) == sorted(np.flatnonzero(y == 13.0).tolist())


def test_replay_selector_first_confident_decision_is_faster(session):
    X, y = session
    user = ReplaySelector(PeakDetector(256.0, FREQS), X, y, FREQS, decision="first",
                          random_state=0)
    results = [user.select(i % 3) for i in range(15)]
    durations = [r.duration for r in results if r.index is not None]
    assert durations and max(durations) < 5.0 and min(durations) >= 2.0
    assert np.mean([r.correct for r in results]) >= 0.6
    assert all(r.decision is None or r.decision.confident for r in results)


def test_replay_selector_steps_one_trial_per_attempt(session):
    X, y = session
    user = ReplaySelector(PeakDetector(256.0, FREQS), X, y, FREQS, random_state=0)
    assert isinstance(user, Selector)
    results = []
    for i in range(30 * 20):  # 30 trials of 5 s in steps of 0.25 s
        s = user.step(i // 20 % 3, 3, 0.25)
        if s is not None:
            results.append((i, s))
    assert [i % 20 for i, _ in results] == [19] * len(results) and len(results) == 30
    assert all(s.duration == pytest.approx(5.0) for _, s in results)
    assert np.mean([s.correct for _, s in results]) >= 0.8  # as select() on these trials
    # rest trials: a selection only if the rest EEG looks like an option (a false one)
    rest = [user.step(None, 3, 0.25) for _ in range(20 * 12)]
    false = [r for r in rest if r is not None]
    assert all(r.intended is None and r.index is not None for r in false)
    assert len(false) <= 3
    with pytest.raises(ValidationError, match="rest trials"):
        ReplaySelector(PeakDetector(256.0, FREQS), X[y > 0], y[y > 0], FREQS).step(
            None, 3, 0.25)


def test_replay_rest_while_watching_the_robot(session):
    X, y = session
    user = ReplaySelector(PeakDetector(256.0, FREQS, threshold=2.5), X, y, FREQS,
                          random_state=0)
    decisions = user.watch(20.0)
    assert len(decisions) >= 30
    rest_fraction = np.mean([d.label is None for d in decisions])
    assert rest_fraction >= 0.7  # a rest trial rarely looks like a target
    with pytest.raises(ValidationError, match="rest trials"):
        ReplaySelector(PeakDetector(256.0, FREQS), X[y > 0], y[y > 0], FREQS).watch(1.0)


def test_replay_selector_drives_the_menu(session):
    """The menu receives the detector's decision on real trials; it reaches navigation."""
    X, y = session
    user = ReplaySelector(PeakDetector(256.0, FREQS), X, y, FREQS, random_state=4)
    menu = HierarchicalMenu(n_options=3)
    steps = 0
    while menu.state != "navigate" and steps < 40:
        want = {"top": "Train", "train": "New"}.get(menu.state, "Back")
        sel = user.select(menu.options.index(want), len(menu.options))
        if sel.index is not None:
            menu.select(sel.index)
        steps += 1
    assert menu.state == "navigate" and menu.task == "task 1"


def test_replay_selector_bad_input(session):
    X, y = session
    det = PeakDetector(256.0, FREQS)
    with pytest.raises(ValidationError, match="detector"):
        ReplaySelector(object(), X, y, FREQS)
    with pytest.raises(ValidationError, match="X: expected trials"):
        ReplaySelector(det, X[0], y, FREQS)
    bad = X.copy()
    bad[0, 0, 5] = np.nan
    with pytest.raises(ValidationError, match="X: expected finite"):
        ReplaySelector(det, bad, y, FREQS)
    with pytest.raises(ValidationError, match="labels"):
        ReplaySelector(det, X, y[:-1], FREQS)
    with pytest.raises(ValidationError, match="option_freqs: expected frequencies with"):
        ReplaySelector(det, X, y, (13.0, 19.0))
    with pytest.raises(ValidationError, match="decision"):
        ReplaySelector(det, X, y, FREQS, decision="best")
    user = ReplaySelector(det, X, y, FREQS)
    with pytest.raises(ValidationError, match="intended"):
        user.select(3)
    with pytest.raises(ValidationError, match="n_options"):
        user.select(0, 4)


def test_replay_with_the_lead_detector_on_real_data(ssvep_exo_path):
    """ssvep-exo subject 1: a user whose selections are real trials through WelchSSVEP."""
    import bcicore.ssvep as ssvep
    from bcicore.io.datasets import load_ssvep_exo

    train, test = load_ssvep_exo(1, path=ssvep_exo_path)
    Xtr, ytr = train.epochs(0.0, 5.0)
    det = ssvep.WelchSSVEP(sfreq=256.0, freqs=FREQS, channels=[0]).fit(Xtr, ytr)
    user = ReplaySelector.from_session(det, test, FREQS, random_state=0)
    results = [user.select(i % 3) for i in range(24)]
    acc = np.mean([r.correct for r in results])
    assert acc > 1 / 3  # better than chance over the 3 options (rest-gated decisions)


# ------------------------------------------------------------------------- p300_epochs
def test_p300_epochs_shape_and_erp():
    X, y = p300_epochs(60, 300, n_channels=8, sfreq=256.0, random_state=0)
    assert X.shape == (360, 8, round(0.6 * 256)) and y.sum() == 60
    assert 5e-6 < X.std() < 2e-5  # the background dominates single epochs
    X, y = p300_epochs(60, 300, n_channels=8, noise_std=0.0, random_state=0)  # ERP only
    t = np.arange(X.shape[2]) / 256.0
    diff = X[y == 1].mean(0) - X[y == 0].mean(0)
    ch = int(np.argmax(diff.max(axis=1)))
    assert 3 <= ch <= 6  # parietal maximum of the P3
    assert 0.26 <= t[int(np.argmax(diff[ch]))] <= 0.40
    assert 4e-6 <= diff[ch].max() <= 6.5e-6
    # every flash evokes the occipital N1: present in the non-target average too
    nt = X[y == 0].mean(0)
    assert nt[-1, (t > 0.15) & (t < 0.19)].mean() < -1e-6


def test_p300_epochs_are_classifiable_but_not_trivially():
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import cross_val_score

    X, y = p300_epochs(100, 500, random_state=1)
    feats = X[:, :, ::8].reshape(len(X), -1)
    auc = cross_val_score(LogisticRegression(C=1e-2, max_iter=2000), feats / 1e-5, y,
                          cv=5, scoring="roc_auc").mean()
    assert 0.75 <= auc <= 0.995
    early = X[:, :, :int(0.15 * 256)].reshape(len(X), -1)  # before 150 ms: no information
    auc_early = cross_val_score(LogisticRegression(C=1e-2, max_iter=2000), early / 1e-5, y,
                                cv=5, scoring="roc_auc").mean()
    assert auc_early < 0.62


def test_p300_epochs_bad_input():
    with pytest.raises(ValidationError, match="n_target"):
        p300_epochs(-1, 5)
    with pytest.raises(ValidationError, match="n_target"):
        p300_epochs(0, 0)
    with pytest.raises(ValidationError, match="sfreq"):
        p300_epochs(5, 5, sfreq=0.0)
    with pytest.raises(ValidationError, match="tmax"):
        p300_epochs(5, 5, tmin=0.0, tmax=0.001)
