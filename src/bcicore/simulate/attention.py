"""EEG streams driven by attention: what a simulated user's brain sends while using the BCI.

Both streams implement the attention-source interface of
:class:`bcicore.stream.selector.StreamSelector`: ``read(attended, n_samples)`` returns the
next ``n_samples`` of EEG ``(n_channels, n_samples)`` in volts while the user attends the
stimulus flickering at ``attended`` Hz (None: rest, watching the robot).

* :class:`SyntheticSSVEPStream` — synthetic occipital EEG, continuous in time: a 1/f
  background and an alpha rhythm (both stateful IIR-filtered noise, so there are no block
  edges), plus the steady-state response of every stimulus with a smooth envelope that
  follows the attention after a visual latency (no clicks; each oscillator's phase runs
  on with stream time, so it is continuous per frequency). Per-user SNR.
* :class:`SplicedEEG` — real EEG of one subject: segments of that subject's recorded
  trials of the attended frequency (rest trials for rest), joined by short equal-power
  cross-fades, every trial used once before any is reused.

:func:`snr_for_accuracy` and :func:`draw_users` give per-user SNRs whose detector accuracy
matches a target distribution (see ``ACCURACY_CURVE``).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence

import numpy as np
import scipy.signal

from .. import plugins
from .._validation import check_positive
from ..errors import ValidationError
from ..evaluation.trials import evaluate_trials
from ..io.datasets import SSVEPSession
from ..signal.filters import sosfilt_stateful

__all__ = ["SyntheticSSVEPStream", "SplicedEEG", "ACCURACY_CURVE", "SELF_PACED_PARAMS",
           "accuracy_at_snr", "self_paced_params",
           "fit_accuracy_curve", "snr_for_accuracy", "measure_accuracy", "draw_users",
           "attention_session"]


def _check_n(n_samples) -> int:
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) \
            or n_samples < 0:
        raise ValidationError("n_samples", "a non-negative integer", n_samples)
    return int(n_samples)


def _check_attended(attended, freqs: np.ndarray) -> float | None:
    if attended is None:
        return None
    if attended in _as_set(freqs):  # exact match: the common case, no array work
        return float(attended)
    try:
        hz = float(attended)
    except (TypeError, ValueError):
        raise ValidationError("attended", f"None (rest) or one of {freqs.tolist()} Hz",
                              attended) from None
    hits = np.flatnonzero(np.isclose(freqs, hz, atol=1e-6))
    if hits.size == 0:
        raise ValidationError("attended", f"None (rest) or one of {freqs.tolist()} Hz", hz)
    return float(freqs[hits[0]])


def _as_set(freqs: np.ndarray) -> frozenset:
    return frozenset(float(f) for f in freqs)


def _rest_response(value, n: int) -> np.ndarray:
    """``rest_response`` as ``n`` envelope targets in [0, 1] (validation)."""
    expected = f"a number or {n} numbers in [0, 1] (response envelopes at rest)"
    if isinstance(value, bool | str):
        raise ValidationError("rest_response", expected, value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValidationError("rest_response", expected, value) from None
    if arr.ndim > 1 or arr.size not in (1, n) or not (
            np.isfinite(arr).all() and (arr >= 0).all() and (arr <= 1).all()):
        raise ValidationError("rest_response", expected, value)
    return np.broadcast_to(arr.reshape(-1), (n,)).copy()


# ---------------------------------------------------------------------------------------
# synthetic

def _pink_sos(sfreq: float) -> np.ndarray:
    """Alternating real poles and zeros, geometrically spaced from 0.3 Hz to 120 Hz (or
    near Nyquist): the power falls by about 3 dB per octave, i.e. as 1/f."""
    top = min(120.0, 0.45 * sfreq)
    poles = np.geomspace(0.3, top, 7)
    zeros = poles * math.sqrt(poles[1] / poles[0])
    z, p, k = scipy.signal.bilinear_zpk(-2 * np.pi * zeros, -2 * np.pi * poles, 1.0, sfreq)
    return scipy.signal.zpk2sos(z, p, k)


def _unit_gain(sos: np.ndarray, sfreq: float) -> float:
    """Standard deviation of the filter's output for unit white noise (impulse energy)."""
    impulse = np.zeros(int(60 * sfreq))
    impulse[0] = 1.0
    return float(np.sqrt(np.sum(scipy.signal.sosfilt(sos, impulse) ** 2)))


class SyntheticSSVEPStream:
    """Synthetic SSVEP EEG, continuous in time, driven by the attended stimulus.

    Model (per channel ``c``, stream time ``t``):

    .. math::

        x_c(t) = \\sigma \\Big[ \\frac{n_c(t) + g(t)\\, a\\, \\alpha_c(t)}{\\sqrt{1 + a^2}}
            + \\sum_k e_k(t)\\, m(t)\\, \\gamma_c\\, r \\sum_h A_h
              \\sin(2\\pi h f_k t + \\varphi_{k,h,c}) \\Big]

    with ``n`` unit 1/f noise and ``alpha_c`` unit 10 Hz alpha (IIR-filtered white noise
    whose filter state carries across reads), the alpha gain ``g`` = 1 while attending a
    stimulus and ``rest_alpha`` at rest (Berger effect), the response envelope ``e_k`` of
    stimulus ``k`` rising to 1 with time constant ``rise`` and falling with ``fall``,
    ``latency`` seconds after the attention changes (saccade plus visual latency), a slow
    amplitude fluctuation ``m`` (AR(1), 1 s, relative SD ``amplitude_jitter``), channel
    gains ``gamma_c = exp(-c/4)`` (channel 0 is Oz) and user-specific phases. The SSVEP
    amplitude ``r`` makes the response RMS on channel 0 ``snr`` times the background's
    (Herrmann, Exp. Brain Res. 2001; Regan 1989; the same SNR definition as
    :func:`bcicore.simulate.ssvep_eeg`).

    Parameters
    ----------
    freqs : sequence of float
        Stimulus frequencies in Hz the user can attend.
    snr : float
        The user's SSVEP SNR (see :func:`snr_for_accuracy`).
    sfreq : float
        Sampling frequency in Hz.
    n_channels : int
        Channels (occipital, gain falling from channel 0).
    harmonics : sequence of float
        Relative amplitudes at ``h * f`` for h = 1, 2, ...
    alpha, rest_alpha : float
        Alpha RMS relative to the 1/f background while attending, and its gain at rest.
    latency, rise, fall : float
        Seconds: delay of the response after an attention change, time constants of its
        rise and fall.
    amplitude_jitter : float
        Relative SD of the slow response-amplitude fluctuation.
    noise_std : float
        Background SD in volts.
    block : float
        Seconds of noise generated at once (the filters carry their state across
        blocks, so the block length changes nothing but the cost per read).
    random_state : int, Generator or None
        Seeds the user (phases) and, unless ``noise_state`` is given, the noise.
    noise_state : int, Generator or None
        Seeds the noise separately: the same user (``random_state``) in another
        recording (e.g. calibration, then use).
    rest_response : float or sequence of float
        Envelope target (0-1) of each stimulus's response while the user attends none
        (stimuli flickering in peripheral vision while the user watches the robot):
        0 (default) is a rest without SSVEP; a user whose rest a detector calibrated
        without it reads late or never as rest has e.g. ``(0.5, 0, 0)``.
    lapse_rate, lapse_duration : float
        Attention lapses per second of stream and their mean duration (s; both
        exponential): during a lapse the user's response is that of rest although it
        attends a stimulus (a weak or intermittent SSVEP the detector reads as rest).
        ``lapse_rate=0`` (default): none. Lapses are drawn from their own generator
        (seeded from the noise's), so a stream without lapses is unchanged.
    """

    def __init__(self, freqs=(13.0, 17.0, 21.0), snr: float = 0.3, sfreq: float = 256.0,
                 n_channels: int = 8, harmonics: Sequence[float] = (1.0, 0.5),
                 alpha: float = 0.5, rest_alpha: float = 2.0, latency: float = 0.15,
                 rise: float = 0.3, fall: float = 0.2, amplitude_jitter: float = 0.2,
                 noise_std: float = 10e-6, block: float = 2.0, random_state=None,
                 noise_state=None, rest_response: float | Sequence[float] = 0.0,
                 lapse_rate: float = 0.0, lapse_duration: float = 1.0):
        self.sfreq = check_positive(sfreq, "sfreq")
        self._block_seconds = check_positive(block, "block")
        self.freqs = np.atleast_1d(np.asarray(freqs, dtype=np.float64))
        if self.freqs.ndim != 1 or self.freqs.size < 1 or np.any(self.freqs <= 0):
            raise ValidationError("freqs", "positive stimulus frequencies in Hz", freqs)
        top = self.freqs.max() * len(harmonics)
        if top >= self.sfreq / 2:
            raise ValidationError("harmonics", f"harmonics below Nyquist {self.sfreq / 2} Hz",
                                  f"{len(harmonics)} (up to {top} Hz)")
        if not (isinstance(snr, int | float) and math.isfinite(snr) and snr >= 0):
            raise ValidationError("snr", "a non-negative ratio", snr)
        if isinstance(n_channels, bool) or not isinstance(n_channels, int) or n_channels < 1:
            raise ValidationError("n_channels", "an integer >= 1", n_channels)
        for name, v in (("latency", latency), ("amplitude_jitter", amplitude_jitter)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValidationError(name, "a non-negative number", v)
        self.snr = float(snr)
        self.n_channels = n_channels
        self.ch_names = [f"EEG{i:02d}" for i in range(n_channels)]
        self.harmonics = tuple(float(a) for a in harmonics)
        self.alpha = float(alpha)
        self.rest_alpha = float(rest_alpha)
        self.latency = float(latency)
        self.rise = check_positive(rise, "rise")
        self.fall = check_positive(fall, "fall")
        self.amplitude_jitter = float(amplitude_jitter)
        self.noise_std = check_positive(noise_std, "noise_std")
        self.rest_response = _rest_response(rest_response, self.freqs.size)
        if not (isinstance(lapse_rate, int | float) and not isinstance(lapse_rate, bool)
                and math.isfinite(lapse_rate) and lapse_rate >= 0):
            raise ValidationError("lapse_rate", "non-negative lapses per second", lapse_rate)
        self.lapse_rate = float(lapse_rate)
        self.lapse_duration = check_positive(lapse_duration, "lapse_duration")
        self._rng = np.random.default_rng(random_state)
        self._pink = _pink_sos(self.sfreq)
        self._pink_gain = _unit_gain(self._pink, self.sfreq)
        b, a = scipy.signal.iirpeak(10.0, Q=10.0 / 2.0, fs=self.sfreq)
        self._alpha_sos = scipy.signal.tf2sos(b, a)
        self._alpha_gain = _unit_gain(self._alpha_sos, self.sfreq)
        # the user: channel gains and phases of every (stimulus, harmonic) oscillator
        n_osc = self.freqs.size * len(self.harmonics)
        self._omega = 2 * np.pi * (self.freqs[:, None]
                                   * np.arange(1, len(self.harmonics) + 1)[None, :]).ravel()
        base = self._rng.uniform(0, 2 * np.pi, n_osc)
        phase = base[None, :] + 0.3 * self._rng.standard_normal((n_channels, n_osc))
        gain = np.exp(-0.25 * np.arange(n_channels))[:, None]
        amp = np.tile(np.asarray(self.harmonics), self.freqs.size)[None, :]
        rms = math.sqrt(sum(h * h for h in self.harmonics) / 2.0)
        scale = self.snr / rms if rms > 0 else 0.0
        # sin(wt + phi) = sin(wt) cos(phi) + cos(wt) sin(phi): two mixing matrices
        self._mix_sin = gain * amp * np.cos(phase) * scale  # (n_ch, n_osc)
        self._mix_cos = gain * amp * np.sin(phase) * scale
        self._n_harm = len(self.harmonics)
        if noise_state is not None:
            self._rng = np.random.default_rng(noise_state)
        self._lapse_rng = (np.random.default_rng(self._rng.integers(2**63))
                           if self.lapse_rate > 0 else None)
        self.reset()

    def reset(self) -> None:
        """Start a new stream at time 0 (the user and the noise generator are kept)."""
        n_ch = self.n_channels
        self._pink_zi = np.zeros((self._pink.shape[0], n_ch, 2))
        self._alpha_zi = np.zeros((self._alpha_sos.shape[0], n_ch, 2))
        # unit-variance AR(1) with a 1 s time constant, as one first-order section
        a = math.exp(-1.0 / self.sfreq)
        self._jitter_sos = np.array([[math.sqrt(1 - a * a), 0.0, 0.0, 1.0, -a, 0.0]])
        self._jitter_zi = np.zeros((1, 1, 2))
        # noise comes in blocks (cheap per read); the filters are warmed for a few blocks
        # so that the stream starts stationary
        self._block = max(1, int(round(self._block_seconds * self.sfreq)))
        for _ in range(max(1, int(np.ceil(5.0 / self._block_seconds)))):
            self._noise_block()
        self._buf_pos = self._block
        self._n = 0
        self._envelope = np.zeros(self.freqs.size)
        self._alpha_level = self.rest_alpha
        self._state: float | None = None  # attention in effect (after the latency)
        self._pending: list[tuple[int, float | None]] = []  # (sample, new attention)
        self._requested: float | None = None
        self._lapse = False  # in a lapse (the response is rest's whatever is attended)
        self._lapse_next = self._lapse_draw(0)  # sample of the next lapse start or end

    def _lapse_draw(self, sample: int) -> int | None:
        """Sample after ``sample`` where the lapse process toggles next (None: never)."""
        if self._lapse_rng is None:
            return None
        mean = self.lapse_duration if self._lapse else 1.0 / self.lapse_rate
        return sample + max(1, int(round(self._lapse_rng.exponential(mean) * self.sfreq)))

    def _noise_block(self) -> None:
        """Generate the next block of unit 1/f noise, unit alpha and amplitude jitter."""
        n, c = self._block, self.n_channels
        white = self._rng.standard_normal((2 * c + 1, n))
        pink = sosfilt_stateful(self._pink, white[:c], self._pink_zi)
        alpha = sosfilt_stateful(self._alpha_sos, white[c : 2 * c], self._alpha_zi)
        jitter = sosfilt_stateful(self._jitter_sos, white[2 * c :], self._jitter_zi)
        self._buf = np.concatenate([pink / self._pink_gain, alpha / self._alpha_gain,
                                    jitter])
        self._buf_pos = 0

    def _take(self, n: int) -> np.ndarray:
        """The next ``n`` columns of noise (rows: pink channels, alpha channels, jitter)."""
        parts, need = [], n
        while need > 0:
            if self._buf_pos >= self._block:
                self._noise_block()
            take = min(need, self._block - self._buf_pos)
            parts.append(self._buf[:, self._buf_pos : self._buf_pos + take])
            self._buf_pos += take
            need -= take
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    def _envelopes(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Response envelopes ``(n_freqs, n)`` and alpha gain ``(n,)``, exact first-order
        responses to the piecewise-constant attention (no clicks at any switch)."""
        env = np.empty((self.freqs.size, n))
        alpha = np.empty(n)
        start = 0
        while start < n:
            # switches due at or before this sample take effect
            while self._pending and self._pending[0][0] <= self._n + start:
                self._state = self._pending.pop(0)[1]
            while self._lapse_next is not None and self._lapse_next <= self._n + start:
                self._lapse = not self._lapse
                self._lapse_next = self._lapse_draw(self._lapse_next)
            stop = n if not self._pending else min(n, self._pending[0][0] - self._n)
            if self._lapse_next is not None:
                stop = min(stop, self._lapse_next - self._n)
            state = None if self._lapse else self._state
            targets = (self.rest_response if state is None
                       else (self.freqs == state).astype(np.float64))
            a_target = self.rest_alpha if state is None else 1.0
            settled = (np.abs(self._envelope - targets).max() < 1e-12
                       and abs(self._alpha_level - a_target) < 1e-12)
            if settled:  # nothing moves: no exponentials to evaluate
                env[:, start:stop] = targets[:, None]
                alpha[start:stop] = a_target
            else:
                t = np.arange(1, stop - start + 1) / self.sfreq
                tau = np.where(targets > self._envelope, self.rise, self.fall)
                decay = np.exp(-t[None, :] / tau[:, None])
                env[:, start:stop] = targets[:, None] + (self._envelope - targets)[:, None] * decay
                alpha[start:stop] = a_target + (self._alpha_level - a_target) * np.exp(-t / 0.5)
                # converged to float precision: snap, so the settled path takes over
                self._envelope = np.where(decay[:, -1] < 1e-13, targets, env[:, stop - 1])
                self._alpha_level = (a_target if math.exp(-t[-1] / 0.5) < 1e-13
                                     else float(alpha[stop - 1]))
            start = stop
        return env, alpha

    def read(self, attended: float | None, n_samples: int) -> np.ndarray:
        """The next ``n_samples`` of EEG while the user attends ``attended`` Hz (None: rest).

        Returns
        -------
        ndarray, shape (n_channels, n_samples)
            Volts.
        """
        n = _check_n(n_samples)
        hz = _check_attended(attended, self.freqs)
        if hz != self._requested:
            self._requested = hz
            self._pending.append((self._n + int(round(self.latency * self.sfreq)), hz))
        if n == 0:
            return np.zeros((self.n_channels, 0))
        env, alpha_gain = self._envelopes(n)
        noise = self._take(n)
        c = self.n_channels
        x = noise[:c] + (self.alpha * alpha_gain) * noise[c : 2 * c]
        x *= 1.0 / math.sqrt(1.0 + self.alpha**2)
        # envelopes are exactly zero once settled (snapped), so how a stream is cut into
        # reads never changes which oscillators contribute
        active = np.flatnonzero(env.max(axis=1) > 0.0)
        if active.size and self.snr > 0:
            t = (self._n + np.arange(n)) / self.sfreq
            rows = (active[:, None] * self._n_harm + np.arange(self._n_harm)).ravel()
            wt = self._omega[rows, None] * t[None, :]
            jitter = np.maximum(1.0 + self.amplitude_jitter * noise[2 * c], 0.0)
            weight = np.repeat(env[active], self._n_harm, axis=0) * jitter
            x += self._mix_sin[:, rows] @ (np.sin(wt) * weight)
            x += self._mix_cos[:, rows] @ (np.cos(wt) * weight)
        self._n += n
        return self.noise_std * x


def attention_session(stream, n_per_class: int = 8, duration: float = 5.0,
                      pause: float = 1.5, lead: float = 3.0, rest: bool = True,
                      session: int = 1, subject: int = 0, random_state=None):
    """A calibration recording from an attention stream, laid out like ssvep-exo.

    Trials of ``duration`` s attending each stimulus (and rest, if ``rest``) in a random
    order, each followed by ``pause`` s of rest, after ``lead`` s of rest. Returns an
    :class:`bcicore.io.datasets.SSVEPSession`.
    """
    import mne

    rng = np.random.default_rng(random_state)
    labels = [float(f) for f in stream.freqs] * n_per_class + ([0.0] * n_per_class
                                                                if rest else [])
    labels = [float(v) for v in rng.permutation(labels)]
    sf = float(stream.sfreq)
    pieces = [stream.read(None, int(round(lead * sf)))]
    onsets, position = [], pieces[0].shape[1]
    for label in labels:
        onsets.append(position)
        pieces.append(stream.read(label or None, int(round(duration * sf))))
        pieces.append(stream.read(None, int(round(pause * sf))))
        position += pieces[-2].shape[1] + pieces[-1].shape[1]
    info = mne.create_info(list(stream.ch_names), sf, "eeg")
    raw = mne.io.RawArray(np.concatenate(pieces, axis=1), info, verbose="error")
    return SSVEPSession(subject, session, raw, np.asarray(onsets, dtype=np.int64),
                        np.asarray(labels))


# ---------------------------------------------------------------------------------------
# per-user SNR

#: The detector parameters of the self-paced configuration: one 2 s window, and no
#: accumulation inside the detector, since the ``evidence`` policy on top accumulates the
#: posteriors itself (the registered default accumulates them for the 4-class decision).
SELF_PACED_PARAMS: dict = {"window": 2.0, "accumulate": False}


def self_paced_params(detector: str = "ssvep-cca-lr") -> dict:
    """The self-paced configuration for a detector plugin: :data:`SELF_PACED_PARAMS` for
    one that can accumulate evidence itself (an ``accumulate`` parameter), else the 2 s
    window alone (``ssvep-tdcca``, ``ssvep-welch`` take no ``accumulate``)."""
    accepts = inspect.signature(plugins.get_factory("detector", detector)).parameters
    return dict(SELF_PACED_PARAMS) if "accumulate" in accepts else {"window": 2.0}


#: Target-trial accuracy of the self-paced configuration (``ssvep-cca-lr``,
#: :data:`SELF_PACED_PARAMS`: one 2 s window, no accumulation in the detector; fitted on
#: one synthetic calibration session, scored pseudo-online at cue + 4 s on another) as a
#: function of the SSVEP SNR of :class:`SyntheticSSVEPStream`: a logistic function of
#: log SNR, ``lo + (1 - lo) / (1 + exp(-(log(snr) - mu) / scale))``, fitted by least
#: squares to 48 synthetic users at 8 SNRs with the detector as it is now
#: (``docs/results/study_stream_snr.json``, measured by ``examples/self_paced_ssvep.py
#: --calibrate-snr``; see docs/self_paced.md). Re-measure it when the detector changes:
#: the curve of the earlier ``ssvep-cca-lr`` gave users about 14 points above their drawn
#: accuracy.
ACCURACY_CURVE: dict = {
    "detector": "ssvep-cca-lr",
    "detector_params": dict(SELF_PACED_PARAMS),
    "lo": 0.329986,
    "mu": -2.726665,
    "scale": 0.223636,
}


def fit_accuracy_curve(snr, accuracy) -> dict:
    """Least-squares fit of the logistic accuracy curve to per-user ``(snr, accuracy)``.

    Returns ``{"lo", "mu", "scale", "residual_sd"}`` (see :data:`ACCURACY_CURVE`).
    """
    from scipy.optimize import curve_fit

    x = np.asarray(snr, dtype=np.float64)
    y = np.asarray(accuracy, dtype=np.float64)
    if x.shape != y.shape or x.size < 4 or np.any(x <= 0):
        raise ValidationError("snr", "at least 4 positive SNRs, one per accuracy", x.shape)
    (lo, mu, scale), _ = curve_fit(accuracy_at_snr, x, y,
                                   p0=[0.3, float(np.log(np.median(x))), 0.3],
                                   bounds=([0.0, -10.0, 1e-3], [0.99, 5.0, 5.0]))
    residual = y - accuracy_at_snr(x, lo, mu, scale)
    return {"lo": float(lo), "mu": float(mu), "scale": float(scale),
            "residual_sd": float(residual.std())}


def accuracy_at_snr(snr, lo: float, mu: float, scale: float):
    """The logistic accuracy curve at ``snr`` (see :data:`ACCURACY_CURVE`)."""
    return lo + (1.0 - lo) / (1.0 + np.exp(-(np.log(snr) - mu) / scale))


def snr_for_accuracy(accuracy, curve: dict | None = None) -> np.ndarray:
    """SNR at which the detector's target-trial accuracy is ``accuracy``.

    Parameters
    ----------
    accuracy : float or array
        Accuracies in ``(lo, 1)`` of the curve.
    curve : dict, optional
        ``{"lo", "mu", "scale"}`` (default: :data:`ACCURACY_CURVE`).
    """
    curve = ACCURACY_CURVE if curve is None else curve
    lo, mu, scale = float(curve["lo"]), float(curve["mu"]), float(curve["scale"])
    a = np.asarray(accuracy, dtype=np.float64)
    if not np.isfinite(a).all() or np.any(a <= lo) or np.any(a >= 1.0):
        raise ValidationError("accuracy", f"accuracies in ({lo:.3f}, 1) (the curve's range)",
                              a.tolist())
    u = (a - lo) / (1.0 - lo)
    return np.exp(mu + scale * np.log(u / (1.0 - u)))


def measure_accuracy(snr: float, n_users: int = 8, detector: str = "ssvep-cca-lr",
                     detector_params: dict | None = None, freqs=(13.0, 17.0, 21.0),
                     n_per_class: int = 8, random_state=None) -> np.ndarray:
    """Pseudo-online target-trial accuracy of ``n_users`` synthetic users at ``snr``.

    Each user (own phases and noise) records two sessions laid out like ssvep-exo
    (:func:`attention_session`); the detector is evaluated by
    :func:`bcicore.evaluation.trials.evaluate_trials` (fit on one session, the
    other's trials streamed in a shuffled order, each scored by the decision at cue + 4 s)
    and the accuracy over the target trials of both folds is returned per user.
    """
    params = (self_paced_params(detector) if detector_params is None
              else dict(detector_params))
    seeds = np.random.SeedSequence(random_state).spawn(n_users)
    out = []
    for seed in seeds:
        user, noise = seed.spawn(2)
        stream = SyntheticSSVEPStream(freqs, snr=snr, random_state=np.random.default_rng(user))
        sessions = [attention_session(stream, n_per_class=n_per_class, session=k + 1,
                                      random_state=np.random.default_rng(noise).integers(2**32))
                    for k in range(2)]
        def make(sfreq: float = stream.sfreq):
            return plugins.create("detector", detector, sfreq=sfreq, freqs=freqs, **params)

        result = evaluate_trials(make, sessions, fit=True)
        out.append(result.accuracy(targets_only=True))
    return np.asarray(out)


def draw_users(n: int, mean: float = 0.775, sd: float = 0.10, curve: dict | None = None,
               random_state=None) -> tuple[np.ndarray, np.ndarray]:
    """Accuracies of ``n`` users from a Beta distribution and their SNRs.

    The Beta distribution has the given mean and standard deviation, truncated by
    redrawing to the accuracies the curve can give (``lo + 0.01`` to 0.995).

    Returns
    -------
    accuracy, snr : ndarray, shape (n,)
    """
    if not (0 < mean < 1 and 0 < sd < math.sqrt(mean * (1 - mean))):
        raise ValidationError("sd", f"a spread in (0, {math.sqrt(mean * (1 - mean)):.3f}) "
                              f"for mean {mean}", sd)
    curve = ACCURACY_CURVE if curve is None else curve
    # accuracies the curve can give: above its floor, below 99.5 %
    lo, hi = float(curve["lo"]) + 0.01, 0.995
    k = mean * (1 - mean) / sd**2 - 1
    rng = np.random.default_rng(random_state)
    out = np.empty(0)
    while out.size < n:
        a = rng.beta(mean * k, (1 - mean) * k, size=2 * n)
        out = np.concatenate([out, a[(a >= lo) & (a <= hi)]])
    acc = out[:n]
    return acc, snr_for_accuracy(acc, curve)


# ---------------------------------------------------------------------------------------
# spliced real EEG

class SplicedEEG:
    """Real EEG of one subject, spliced by attention.

    While the user attends ``f`` Hz the stream plays a recorded trial of ``f`` Hz (its
    ``[cue + tmin, cue + tmax)`` part), then another, and so on; at rest it plays rest
    trials. A change of attention or the end of a segment starts the next segment with
    an equal-power cross-fade of ``crossfade`` seconds (``cos``/``sin`` weights, which keep
    the power of uncorrelated segments). Trials of a class are drawn without
    replacement: none is reused before all of its class were used.

    Parameters
    ----------
    segments : ndarray, shape (n_trials, n_channels, n_times)
        Recorded trial segments in volts (high-passed, see :meth:`from_sessions`).
    labels : ndarray, shape (n_trials,)
        Frequency of each trial in Hz, ``rest_label`` for rest.
    sfreq : float
    crossfade : float
        Cross-fade length in seconds.
    rest_label : float
    name : str
        What the segments come from (named in errors), e.g. ``"subject03 session 2"``.
    random_state : int, Generator or None
    """

    def __init__(self, segments, labels, sfreq: float, crossfade: float = 0.25,
                 rest_label: float = 0.0, name: str = "recording", random_state=None):
        self.sfreq = check_positive(sfreq, "sfreq")
        segments = np.asarray(segments, dtype=np.float64)
        labels = np.asarray(labels, dtype=np.float64).ravel()
        if segments.ndim != 3 or segments.shape[0] != labels.size or labels.size == 0:
            raise ValidationError("segments", f"(n_trials, n_channels, n_times) with one "
                                  f"label per trial ({labels.size})", segments.shape)
        if not np.isfinite(segments).all():
            raise ValidationError("segments", "finite samples", "NaN or inf")
        self.crossfade = check_positive(crossfade, "crossfade")
        self._xf = max(1, int(round(self.crossfade * self.sfreq)))
        if segments.shape[2] < 2 * self._xf + 1:
            raise ValidationError(
                "segments", f"{name}: trial segments longer than two cross-fades "
                f"({2 * self._xf + 1} samples) to splice", f"{segments.shape[2]} samples")
        rest = labels == rest_label
        if not rest.any():
            raise ValidationError("labels", f"{name}: rest trials (label {rest_label}) to "
                                  "stream while the user rests", sorted(set(labels.tolist())))
        self.name = name
        self.rest_label = rest_label
        self.n_channels = segments.shape[1]
        self.ch_names = [f"EEG{i:02d}" for i in range(self.n_channels)]
        self.freqs = np.unique(labels[~rest])
        self._segments = segments
        self._members: dict[float | None, np.ndarray] = {None: np.flatnonzero(rest)}
        for f in self.freqs:
            self._members[float(f)] = np.flatnonzero(labels == f)
        u = (np.arange(self._xf) + 0.5) / self._xf
        self._fade_out = np.cos(0.5 * np.pi * u)
        self._fade_in = np.sin(0.5 * np.pi * u)
        self._rng = np.random.default_rng(random_state)
        self.reset()

    @classmethod
    def from_sessions(cls, sessions, tmin: float = 1.0, tmax: float = 5.0,
                      highpass: float = 1.0, exclude: Sequence = (), **kwargs) -> SplicedEEG:
        """Segments ``[cue + tmin, cue + tmax)`` of every trial of ``sessions``.

        Each recording is first high-passed at ``highpass`` Hz (4th-order Butterworth,
        zero phase: the source is a recording, not the detector, and only the electrode
        drift below the detectors' bands is removed), so that segments join without
        steps. ``exclude`` lists session numbers never to stream (the calibration
        sessions); the first ``tmin`` seconds after a cue are skipped because they still
        hold the previous recorded trial's gaze.
        """
        if not isinstance(sessions, list | tuple):
            sessions = [sessions]
        excluded = {int(getattr(s, "session", s)) for s in exclude}
        use = [s for s in sessions if int(s.session) not in excluded]
        if not use:
            raise ValidationError("sessions", f"sessions besides the calibration sessions "
                                  f"{sorted(excluded)}", [int(s.session) for s in sessions])
        subjects = sorted({int(s.subject) for s in use})
        name = (f"subject{subjects[0]:02d} session(s) {[int(s.session) for s in use]}"
                if len(subjects) == 1 else f"subjects {subjects}")
        sf = float(use[0].sfreq)
        segs, labels = [], []
        for s in use:
            data = s.data
            a, b = int(round(tmin * sf)), int(round(tmax * sf))
            if b <= a:
                raise ValidationError("tmax", f"greater than tmin={tmin}", tmax)
            if np.asarray(s.onsets).max() + b > data.shape[1]:
                raise ValidationError(
                    "sessions", f"{name}: recordings holding [cue + {tmin}, cue + {tmax}) s "
                    f"of every trial to splice", f"session {s.session} ends at sample "
                    f"{data.shape[1]}, its last trial needs {int(np.max(s.onsets)) + b}")
            sos = scipy.signal.butter(4, highpass, "highpass", fs=sf, output="sos")
            data = scipy.signal.sosfiltfilt(sos, data, axis=1)
            segs += [data[:, o + a : o + b] for o in np.asarray(s.onsets)]
            labels += list(np.asarray(s.freqs, dtype=np.float64))
        return cls(np.stack(segs), np.asarray(labels), sf, name=name, **kwargs)

    def reset(self) -> None:
        """Start a new stream: no segment playing, pools refilled."""
        self._pools: dict[float | None, list[int]] = {}
        self._last_used: dict[float | None, int] = {}
        self._key: float | None | str = "none"  # nothing playing yet
        self._cur: np.ndarray | None = None
        self._pos = 0

    def _draw(self, key: float | None) -> np.ndarray:
        pool = self._pools.get(key)
        if not pool:
            pool = [int(i) for i in self._rng.permutation(self._members[key])]
            # a fresh round never starts with the trial that ended the previous one
            if len(pool) > 1 and pool[-1] == self._last_used.get(key):
                pool[0], pool[-1] = pool[-1], pool[0]
            self._pools[key] = pool
        i = pool.pop()
        self._last_used[key] = i
        return self._segments[i]

    def _start(self, key: float | None) -> None:
        new = self._draw(key).copy()
        if self._cur is not None:
            xf = self._xf
            tail = self._cur[:, self._pos : self._pos + xf]
            new[:, :xf] = tail * self._fade_out + new[:, :xf] * self._fade_in
        self._cur, self._pos, self._key = new, 0, key

    def read(self, attended: float | None, n_samples: int) -> np.ndarray:
        """The next ``n_samples`` while the user attends ``attended`` Hz (None: rest)."""
        n = _check_n(n_samples)
        hz = _check_attended(attended, self.freqs)
        if hz != self._key:
            self._start(hz)
        out = np.empty((self.n_channels, n))
        k = 0
        while k < n:
            assert self._cur is not None
            playable = self._cur.shape[1] - self._xf  # the last cross-fade is kept back
            if self._pos >= playable:
                self._start(hz)
                continue
            take = min(n - k, playable - self._pos)
            out[:, k : k + take] = self._cur[:, self._pos : self._pos + take]
            self._pos += take
            k += take
        return out
