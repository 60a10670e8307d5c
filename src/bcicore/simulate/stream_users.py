"""Ready-made stream-driven selectors for closed-loop simulations.

Each returns a :class:`bcicore.stream.selector.StreamSelector` whose detector and selection
policy were calibrated the way a user's would be — the detector on a calibration
recording, the policy on out-of-fold decision streams of that same recording
(:func:`bcicore.evaluation.selfpaced.nested_calibration`) — and whose EEG then comes from a
recording the calibration never saw:

* :func:`synthetic_stream_selector` — a synthetic user of a given SNR
  (:class:`~bcicore.simulate.attention.SyntheticSSVEPStream`; see
  :func:`~bcicore.simulate.attention.draw_users` for SNRs matching an accuracy);
* :func:`real_eeg_stream_selector` — one ssvep-exo subject: calibrated on one session,
  streaming the other sessions spliced by attention
  (:class:`~bcicore.simulate.attention.SplicedEEG`).

Calibration costs a few detector fits (seconds); :func:`calibrate_synthetic_user` returns
the calibrated pair so that several simulations of one user can share it.

:class:`StreamUsers` is the ``make_selector(seed, day=1)`` of the closed-loop studies
(:mod:`bcicore_robot.studies`): user ``seed`` of a population of synthetic users (accuracy
drawn by :func:`~bcicore.simulate.attention.draw_users`) or a real subject's EEG, each
calibrated once per process and streamed with new noise (or a new splice order) per day.
The selectors it builds pause the stimuli after every selection until the detector sees
rest (``blank="rest"``, the gaze-shift pause of SSVEP menus; see
:class:`~bcicore.stream.selector.StreamSelector`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np

from .. import plugins
from ..errors import ValidationError
from ..evaluation.selfpaced import nested_calibration
from ..io.datasets import load_ssvep_exo
from ..stream.records import TrialLayout, check_rest_trials
from ..stream.selector import StreamSelector, check_evidence_counted_once
from .attention import (
    ACCURACY_CURVE,
    SELF_PACED_PARAMS,
    SplicedEEG,
    SyntheticSSVEPStream,
    attention_session,
    draw_users,
)

__all__ = ["DEFAULT_DETECTOR", "DEFAULT_POLICY", "STREAM_USERS_CURVE", "calibrate",
           "calibrate_synthetic_user", "synthetic_stream_selector", "real_eeg_stream_selector",
           "stimulus_confusion", "screen_stimuli_from_confusion", "StreamUsers"]

#: The configuration evaluated in docs/self_paced.md.
DEFAULT_DETECTOR: tuple[str, dict] = ("ssvep-cca-lr", dict(SELF_PACED_PARAMS))
DEFAULT_POLICY: tuple[str, dict] = ("evidence", {})

#: The accuracy curve the closed-loop studies draw their users' SNRs from: the one curve of
#: :data:`~bcicore.simulate.attention.ACCURACY_CURVE` (fitted for :data:`DEFAULT_DETECTOR`).
STREAM_USERS_CURVE: dict = ACCURACY_CURVE


def _detector_factory(detector, freqs, sfreq):
    name, params = detector

    def make():
        return plugins.create("detector", name, sfreq=sfreq, freqs=tuple(freqs), **params)

    return make


def calibrate(sessions: Sequence, freqs, sfreq: float = 256.0,
              detector=DEFAULT_DETECTOR, policy=DEFAULT_POLICY, n_folds: int = 8,
              duration: float = 5.0):
    """Detector fitted on ``sessions`` and policy fitted on their nested streams.

    Parameters
    ----------
    sessions : sequence of SSVEPSession
        Calibration recordings (cue onsets, labels in Hz, 0.0 = rest).
    freqs : sequence of float
        Stimulus frequencies in Hz.
    detector, policy : (plugin name, parameters)
    n_folds : int
        Folds of the nested calibration (at most the trials of the rarest class).
    duration : float
        Seconds of each calibration trial fitted on (from its cue).

    Returns
    -------
    detector, policy
    """
    make = _detector_factory(detector, freqs, sfreq)
    pol = plugins.create("selection", policy[0], **policy[1])
    check_evidence_counted_once(make(), pol)
    records, layouts = zip(*nested_calibration(make, list(sessions), n_folds=n_folds,
                                               tmax=duration))
    pol.fit(records, layouts)
    # which stimuli the user's detector confuses, out of fold on the calibration session
    pol.calibration_["stimulus_confusion"] = stimulus_confusion(
        records, layouts, freqs).round(4).tolist()
    X, y = zip(*(s.epochs(0.0, duration) for s in sessions))
    return make().fit(np.concatenate(X), np.concatenate(y)), pol


def stimulus_confusion(records, layouts, freqs, tmin: float = 1.0) -> np.ndarray:
    """Confusion of the stimuli in calibration streams: ``C[i, j]`` is the share of the
    detector's confident stimulus decisions during target trials of ``freqs[i]`` (from
    cue + ``tmin`` to the trial's end) that were ``freqs[j]``.

    ``records``/``layouts`` are the out-of-fold decision streams of the calibration
    (:func:`bcicore.evaluation.selfpaced.nested_calibration`): training data only.
    """
    freqs = np.asarray(freqs, dtype=np.float64)
    counts = np.zeros((freqs.size, freqs.size))
    for rec, lay in zip(records, layouts, strict=True):
        labels = np.where(np.asarray(rec.confident, bool), rec.labels, np.nan)
        for cue, label in zip(lay.cues, lay.labels, strict=True):
            i = np.flatnonzero(np.isclose(freqs, label))
            if i.size == 0:
                continue  # rest
            inside = (rec.times >= cue + tmin) & (rec.times < cue + lay.duration)
            for j, f in enumerate(freqs):
                counts[i[0], j] += np.count_nonzero(np.isclose(labels[inside], f))
    totals = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)


def screen_stimuli_from_confusion(confusion) -> dict[int, tuple[int, int]]:
    """Stimuli of two-option screens: the pair the calibration confuses least.

    ``confusion`` from :func:`stimulus_confusion`; the pair ``(i, j)`` minimising
    ``C[i, j] + C[j, i]`` (ties: the first), for :class:`StreamSelector`'s
    ``screen_stimuli``. Screens of three or more options keep all stimuli.
    """
    c = np.asarray(confusion, dtype=np.float64)
    pairs = [(i, j) for i in range(c.shape[0]) for j in range(i + 1, c.shape[0])]
    if not pairs:
        return {}
    best = min(pairs, key=lambda p: c[p[0], p[1]] + c[p[1], p[0]])
    return {2: best}


def calibrate_synthetic_user(snr: float, freqs=(13.0, 17.0, 21.0), n_per_class: int = 8,
                             n_folds: int = 4, detector=DEFAULT_DETECTOR,
                             policy=DEFAULT_POLICY, random_state=None, duration: float = 5.0,
                             pause: float = 1.5):
    """Calibrate detector and policy on a synthetic user's calibration session.

    The session holds ``n_per_class`` trials of every class (rest included) of
    ``duration`` s, each followed by ``pause`` s (:func:`attention_session`).

    ``random_state`` seeds the user (its phases); the calibration session's noise is
    drawn from it too. Returns ``(detector, policy, user_seed)``: pass ``user_seed`` to
    :func:`synthetic_stream_selector` to stream the *same* user.
    """
    seed = np.random.SeedSequence(random_state)
    user_seed, cal_seed = (int(s.generate_state(1)[0]) for s in seed.spawn(2))
    stream = SyntheticSSVEPStream(freqs, snr=snr, random_state=user_seed, noise_state=cal_seed)
    session = attention_session(stream, n_per_class=n_per_class, duration=duration,
                                pause=pause, random_state=cal_seed)
    det, pol = calibrate([session], freqs, stream.sfreq, detector, policy,
                         n_folds=min(n_folds, n_per_class), duration=duration)
    return det, pol, user_seed


def synthetic_stream_selector(snr: float, freqs=(13.0, 17.0, 21.0), option_freqs=None,
                              calibrated=None, n_per_class: int = 8, n_folds: int = 4,
                              detector=DEFAULT_DETECTOR, policy=DEFAULT_POLICY,
                              random_state=None, blank=None, screen_stimuli=None,
                              **stream_params) -> StreamSelector:
    """A synthetic user of SSVEP SNR ``snr`` behind a calibrated stream selector.

    Parameters
    ----------
    snr : float
        The user's SNR (:func:`bcicore.simulate.attention.snr_for_accuracy`).
    freqs : sequence of float
        Stimulus frequencies in Hz.
    option_freqs : sequence of float, optional
        Frequency of each menu option (default: ``freqs``).
    calibrated : (detector, policy, user_seed), optional
        The output of :func:`calibrate_synthetic_user` to reuse (copies are used, so
        several selectors may share one calibration).
    n_per_class, n_folds, detector, policy
        Calibration settings when ``calibrated`` is None.
    random_state : int or None
        Seeds the user and the calibration (when not given) and the streamed noise.
    blank : None, float or "rest"
        The selector's pause of the stimuli after a selection
        (:class:`~bcicore.stream.selector.StreamSelector`).
    screen_stimuli : mapping or None
        The stimuli of screens with fewer options (``StreamSelector``).
    stream_params
        Further :class:`~bcicore.simulate.attention.SyntheticSSVEPStream` parameters.
    """
    seed = np.random.SeedSequence(random_state)
    cal_seed, noise_seed = seed.spawn(2)
    if calibrated is None:
        calibrated = calibrate_synthetic_user(snr, freqs, n_per_class, n_folds, detector,
                                              policy, random_state=cal_seed)
    det, pol, user_seed = calibrated
    source = SyntheticSSVEPStream(freqs, snr=snr, random_state=user_seed,
                                  noise_state=noise_seed, **stream_params)
    return StreamSelector(source, copy.deepcopy(det), copy.deepcopy(pol),
                          freqs if option_freqs is None else option_freqs, blank=blank,
                          screen_stimuli=screen_stimuli)


def real_eeg_stream_selector(sessions: Sequence, calibration: int, option_freqs=None,
                             detector=DEFAULT_DETECTOR, policy=DEFAULT_POLICY,
                             n_folds: int = 8, crossfade: float = 0.25,
                             random_state=None, calibrated=None,
                             blank=None, screen_stimuli=None) -> StreamSelector:
    """One subject's real EEG: calibrated on session ``calibration``, the others spliced.

    Parameters
    ----------
    sessions : sequence of SSVEPSession
        The subject's sessions (``load_ssvep_exo(subject)``), at least two.
    calibration : int
        Session number the detector and policy are calibrated on; it is never streamed.
    option_freqs : sequence of float, optional
        Frequency of each menu option (default: the recorded stimuli, ascending).
    random_state : int or None
        Seeds the order in which recorded trials are spliced.
    calibrated : (detector, policy), optional
        A calibration on session ``calibration`` to reuse (copies are used).
    blank : None, float or "rest"
        The selector's pause of the stimuli after a selection.
    screen_stimuli : mapping or None
        The stimuli of screens with fewer options (``StreamSelector``).
    """
    sessions = list(sessions)
    cal = [s for s in sessions if int(s.session) == int(calibration)]
    if not cal:
        raise ValidationError("calibration", f"one of the sessions "
                              f"{[int(s.session) for s in sessions]}", calibration)
    for s in sessions:
        check_rest_trials(TrialLayout.from_session(s),
                          f"subject{int(s.subject):02d} session {s.session}")
    source = SplicedEEG.from_sessions(sessions, exclude=[calibration], crossfade=crossfade,
                                      random_state=random_state)
    freqs = tuple(float(f) for f in source.freqs)
    if calibrated is None:
        det, pol = calibrate(cal, freqs, source.sfreq, detector, policy, n_folds)
    else:
        det, pol = (copy.deepcopy(obj) for obj in calibrated)
    return StreamSelector(source, det, pol, freqs if option_freqs is None else option_freqs,
                          blank=blank, screen_stimuli=screen_stimuli)


def _ready_at(step: float, seconds: float | None) -> float | None:
    """``seconds`` rounded up to the session's step (what the loop can resolve)."""
    if seconds is None:
        return None
    return max(step, math.ceil(seconds / step - 1e-9) * step)


class StreamUsers:
    """``make_selector(seed, day=1)`` of the closed-loop studies: stream-driven users.

    User ``seed`` is, with ``eeg="synthetic"``, a synthetic user whose target-trial
    accuracy is drawn from the population of :func:`~bcicore.simulate.attention.draw_users`
    (Beta, mean ``mean``, SD ``sd``; seeded by ``seed`` alone, so user ``seed`` is the same
    user in every study and on both days), calibrated on its own synthetic calibration
    session; with ``eeg="real"``, ssvep-exo subject ``subject`` calibrated on its first
    session, the other sessions spliced by attention in an order seeded by
    ``(seed, day)``. Each call returns a new
    :class:`~bcicore.stream.selector.StreamSelector` (new EEG noise or splice order per
    ``(seed, day)``); the calibration is done once per user and process and shared
    (copied). The selector's ``user`` attribute describes the user (accuracy, SNR,
    subject, calibration), its ``expected_selection_time`` the calibration's median
    latency rounded up to ``step`` (what the user anticipates when it steers).

    Instances hold only their parameters when pickled (joblib, dask): each worker
    calibrates the users it runs.

    Parameters
    ----------
    eeg : {"synthetic", "real"}
    subject : int or None
        ssvep-exo subject (``eeg="real"``).
    mean, sd : float
        Population of synthetic users' target-trial accuracies.
    screens : {"calibrated", "first"}
        Stimuli of two-option screens (Yes/No, Guide/Exit): ``"calibrated"`` the pair the
        user's calibration confuses least (:func:`screen_stimuli_from_confusion`, from
        the calibration session only), ``"first"`` the first two stimuli.
    curve : dict or None
        Accuracy-vs-SNR curve that maps a drawn accuracy to the user's SNR (default
        :data:`STREAM_USERS_CURVE`, fitted for :data:`DEFAULT_DETECTOR`; give the curve of
        another detector when ``detector`` is changed).
    detector, policy : (plugin name, parameters)
        The detector (by plugin name, so a better detector plugs in) and the policy.
    blank : None, float or "rest"
        Pause of the stimuli after a selection (default ``"rest"``).
    data_path : path-like or None
        The ``ssvep-exo`` folder (default: found as :func:`bcicore.io.load_ssvep_exo`
        finds it).
    step : float
        The session's step (s), to which the expected selection time is rounded up.
    hold : float
        :class:`~bcicore.stream.selector.StreamSelector` ``hold``: seconds a choice must be
        confirmed while the robot drives itself (default 1.0 s, chosen leave one subject
        out on ssvep-exo subjects 1-8: docs/robot.md §5.4).
    max_wait : float or None
        :class:`~bcicore.stream.selector.StreamSelector` ``max_wait`` (default 10 s).
    on_timeout : {"reset", "rearm"}
        :class:`~bcicore.stream.selector.StreamSelector` ``on_timeout`` (default
        ``"reset"``: docs/robot.md §5.2 measures both).
    calibration : dict or None
        The synthetic users' calibration protocol: ``n_per_class`` (default 8),
        ``duration`` (s of a trial, 5.0), ``pause`` (s after it, 1.5), as
        :func:`calibrate_synthetic_user` takes them (a live calibration's protocol, to
        simulate the same users as a live experiment does).
    """

    def __init__(self, eeg: str = "synthetic", subject: int | None = None,
                 mean: float = 0.775, sd: float = 0.10, detector=DEFAULT_DETECTOR,
                 policy=DEFAULT_POLICY, blank="rest", data_path=None, step: float = 0.25,
                 curve: dict | None = None, screens: str = "calibrated", hold: float = 1.0,
                 max_wait: float | None = 10.0, calibration: dict | None = None,
                 on_timeout: str = "reset"):
        if eeg not in ("synthetic", "real"):
            raise ValidationError("eeg", "'synthetic' or 'real'", eeg)
        if eeg == "real" and (isinstance(subject, bool) or not isinstance(subject, int)
                              or subject < 1):
            raise ValidationError("subject", "an ssvep-exo subject number for eeg='real'",
                                  subject)
        if screens not in ("calibrated", "first"):
            raise ValidationError("screens", "'calibrated' or 'first'", screens)
        self.screens = screens
        known = {"n_per_class", "duration", "pause"}
        if calibration is not None and (not isinstance(calibration, dict)
                                        or not set(calibration) <= known):
            raise ValidationError("calibration", f"None or a dict of {sorted(known)}",
                                  calibration)
        self.calibration = None if calibration is None else dict(calibration)
        if not (isinstance(hold, int | float) and not isinstance(hold, bool)
                and math.isfinite(hold) and hold >= 0):
            raise ValidationError("hold", "non-negative seconds", hold)
        if max_wait is not None and not (isinstance(max_wait, int | float)
                                         and not isinstance(max_wait, bool)
                                         and math.isfinite(max_wait) and max_wait > 0):
            raise ValidationError("max_wait", "positive seconds or None", max_wait)
        self.hold = float(hold)
        self.max_wait = None if max_wait is None else float(max_wait)
        if not isinstance(on_timeout, str) or on_timeout not in ("reset", "rearm"):
            raise ValidationError("on_timeout", '"reset" or "rearm"', on_timeout)
        self.on_timeout = on_timeout
        self.eeg = eeg
        self.subject = subject
        self.mean = mean
        self.sd = sd
        self.detector = detector
        self.policy = policy
        self.blank = blank
        self.data_path = data_path
        self.step = step
        self.curve = STREAM_USERS_CURVE if curve is None else dict(curve)
        self._cache: dict = {}

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_cache"] = {}  # calibrations stay in the process that made them
        return state

    def __repr__(self) -> str:
        who = (f"subject {self.subject}" if self.eeg == "real"
               else f"accuracy ~ Beta(mean {self.mean}, sd {self.sd})")
        return (f"StreamUsers({self.eeg} EEG, {who}, {self.detector[0]} "
                f"{self.detector[1]}, {self.policy[0]}, blank={self.blank!r}, "
                f"screens={self.screens!r}, hold={self.hold!r}, max_wait={self.max_wait!r}"
                + (f", on_timeout={self.on_timeout!r})" if self.on_timeout != "reset" else ")"))

    def draw(self, seed: int) -> tuple[float, float]:
        """The drawn target-trial accuracy and the SNR of synthetic user ``seed``."""
        acc, snr = draw_users(1, self.mean, self.sd, curve=self.curve,
                              random_state=[int(seed), 775])
        return float(acc[0]), float(snr[0])

    def _screens(self, policy) -> dict:
        confusion = (policy.calibration_ or {}).get("stimulus_confusion")
        if self.screens == "first" or confusion is None:
            return {}
        return screen_stimuli_from_confusion(confusion)

    def _synthetic(self, seed: int, day: int) -> StreamSelector:
        key = ("synthetic", int(seed))
        if key not in self._cache:
            accuracy, snr = self.draw(seed)
            calibrated = calibrate_synthetic_user(snr, detector=self.detector,
                                                  policy=self.policy,
                                                  random_state=[int(seed), 1],
                                                  **(self.calibration or {}))
            self._cache[key] = (accuracy, snr, calibrated)
        accuracy, snr, calibrated = self._cache[key]
        sel = synthetic_stream_selector(snr, calibrated=calibrated, blank=self.blank,
                                        screen_stimuli=self._screens(calibrated[1]),
                                        random_state=[int(seed), 2, int(day)])
        sel.user = {"eeg": "synthetic", "accuracy": accuracy, "snr": snr,
                    "policy": calibrated[1].operating_point(),
                    "calibration": dict(calibrated[1].calibration_)}
        return sel

    def _real(self, seed: int, day: int) -> StreamSelector:
        subject = int(self.subject or 0)  # checked in __init__
        key = ("real", subject)
        if key not in self._cache:
            loaded = load_ssvep_exo(subject, path=self.data_path)
            sessions = loaded if isinstance(loaded, list) else [loaded]
            calibration = min(int(s.session) for s in sessions)
            cal = [s for s in sessions if int(s.session) == calibration]
            freqs = tuple(sorted({float(f) for f in cal[0].freqs if f != 0.0}))
            det, pol = calibrate(cal, freqs, float(cal[0].sfreq), self.detector, self.policy)
            self._cache[key] = (sessions, calibration, (det, pol))
        sessions, calibration, calibrated = self._cache[key]
        sel = real_eeg_stream_selector(sessions, calibration, calibrated=calibrated,
                                       blank=self.blank,
                                       screen_stimuli=self._screens(calibrated[1]),
                                       random_state=[int(seed), 2, int(day)])
        sel.user = {"eeg": "real", "subject": subject,
                    "calibration_session": calibration,
                    "streamed": sel.source.name,
                    "policy": calibrated[1].operating_point(),
                    "calibration": dict(calibrated[1].calibration_)}
        return sel

    def __call__(self, seed: int, day: int = 1) -> StreamSelector:
        """The selector of user ``seed`` on ``day`` (1, 2, ...)."""
        sel = self._synthetic(seed, day) if self.eeg == "synthetic" else self._real(seed, day)
        sel.hold, sel.max_wait, sel.on_timeout = self.hold, self.max_wait, self.on_timeout
        sel.user = {**(sel.user or {}), "screen_stimuli": {
            str(n): list(v) for n, v in sel.screen_stimuli.items()}}
        sel.expected_selection_time = _ready_at(self.step, sel.expected_selection_time)
        return sel
