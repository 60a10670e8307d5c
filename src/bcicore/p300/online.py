"""Streaming P300 detection: chunks of EEG with flash markers in, selections out.

Flash markers travel with the stream: each call ``update(chunk, events)`` carries the
:class:`~bcicore.protocols.StreamEvent` markers ``(sample, code)`` received since the
previous call, ``sample`` counted from the first sample after :meth:`reset` (so a marker
that arrives after its samples is placed exactly). As soon as the ``[tmin, tmax)``
window after a flash is complete, the epoch is scored by the fitted classifier and the
score added to a :class:`~bcicore.p300.speller.SpellerDecoder`. A calibrated classifier
(one with ``log_likelihood_ratio``, e.g. :class:`~bcicore.p300.calibration.CalibratedP300`)
contributes its log-likelihood ratios, so the posterior, the dynamic stopping and
``Decision.scores`` are the same calibrated posterior as offline; any other classifier
contributes its raw ``decision_function`` (an uncalibrated posterior). After
``n_repetitions`` complete repetitions, or earlier when dynamic stopping fires, one
:class:`~bcicore.protocols.Decision` is emitted whose label is the command of the chosen
cell, and the decoder starts over. Flashes whose onset lies before the newest sample of
the ``update`` call that returned a decision belonged to that selection (they were shown
before the application could know of the decision and stop the flashing, while the
user still attended the decided target): they are dropped, never carried into the next
selection, and counted in ``n_dropped_flashes``. So chunks must be shorter than the pause
the application makes between selections (an epoch length less), which any live stream
and any replay in chunks of a fraction of a second are.

A page that flashes on after a decision (it plays each selection's schedule to its end)
tags every flash with its schedule: a marker code may be a pair ``(group, code)``. Once
flashes of a group gave a decision, the group's later flashes are dropped too (counted
in ``n_dropped_flashes``), wherever the chunks fall, so that they never start the next
selection.
"""

from __future__ import annotations

import logging
import sys

import numpy as np

from .._validation import as_list, check_fitted, check_int, check_number, check_option, is_real
from ..errors import ValidationError
from ..protocols import Decision
from ..stream.base import validate_chunk
from ..stream.quality import quality_monitor
from .speller import CommandGrid, SpellerDecoder

__all__ = ["P300StreamDetector", "DECISIVE"]

logger = logging.getLogger(__name__)
_ON_BAD = ("raise", "skip")
#: A posterior is decisive when its best cell is more probable than all others together:
#: only then is a decision ``confident`` (a uniform 1/16 posterior never is).
DECISIVE = 0.5


class P300StreamDetector:
    """Online row/column selection from a fitted P300 classifier.

    Parameters
    ----------
    classifier : fitted estimator with ``log_likelihood_ratio`` or ``decision_function``
        Trained on epochs ``[tmin, tmax)`` of the same channels and sampling rate.
    grid : CommandGrid
    sfreq : float
        Sampling rate of the stream in Hz.
    tmin, tmax : float
        Epoch window relative to each flash (as the classifier was trained).
    n_repetitions : int
        Complete repetitions after which a selection is always made.
    threshold : float or None
        Dynamic stopping threshold on the best cell's posterior (checked after complete
        repetitions); ``Decision.confident`` is ``posterior >= threshold`` and the
        posterior decisive (the best cell's above :data:`DECISIVE`, i.e. more probable
        than all the others together), and only decisive without a threshold.
    on_bad : {"raise", "skip"}
        Non-finite samples raise, or are kept out of every epoch: a flash whose epoch
        holds one is not scored (counted in ``n_bad_epochs``).
    carry : int
        Unconfident decisions in a row whose evidence the next flashes build on: after
        such a decision the summed scores are kept (the page flashes the grid again) and
        the next decision comes after ``n_repetitions`` more repetitions or the
        threshold, whichever is first. The decision after ``carry`` carried ones is
        confident when its posterior is decisive (the threshold only stops early), and
        the one after it starts afresh. 0 (default, the seed's rule): every decision
        starts afresh, so where unconfident decisions are not selected (the live
        session) a user whose ``n_repetitions`` never pass the threshold never selects.
    quality : dict, optional
        Signal-quality settings (:data:`~bcicore.stream.quality.QUALITY_PARAMS`): a flash
        whose epoch holds a sample the
        :class:`~bcicore.stream.quality.QualityMonitor` flags (non-finite, saturated,
        stuck, flat, clipped; a run's first samples included) is not scored. An epoch is
        scored once the monitor's ``lookahead`` samples after it arrived (125 ms by
        default), so a run starting inside it is always recognised first.

    Attributes
    ----------
    classes_ : tuple of str
        The grid's commands, row-major; ``Decision.scores`` holds the posterior of every
        cell in this order and ``Decision.label`` is one of them.
    n_ignored_events : int
        Markers whose code is not a stimulus code of the grid (logged and ignored).
    n_bad_epochs : int
        Flashes not scored because their epoch held bad samples.
    calibrated : bool
        True when the classifier's log-likelihood ratios are accumulated.
    n_dropped_flashes : int
        Flashes of an already decided selection (onset before its decision) left out.
    """

    #: ``Decision.scores`` are the posterior of every cell (see bcicore.protocols).
    scores_kind = "probability"

    def __init__(self, classifier, grid: CommandGrid | None = None, sfreq: float = 250.0,
                 tmin: float = 0.0, tmax: float = 0.6, n_repetitions: int = 3,
                 threshold: float | None = None, on_bad: str = "raise", quality=None,
                 carry: int = 0):
        check_fitted(classifier, "classes_")
        if not (is_real(sfreq) and sfreq > 0):
            raise ValidationError("sfreq", "a positive sampling rate in Hz", sfreq)
        if not (is_real(tmin) and is_real(tmax)) or not tmax > tmin:
            raise ValidationError("tmax", f"a time greater than tmin={tmin}", tmax)
        check_number(sfreq, "sfreq", 0.0, 1e6, low_open=True)  # validation
        check_number(tmax - tmin, "tmax", 0.0, 60.0, low_open=True)
        check_int(n_repetitions, "n_repetitions", 1, 10_000)
        check_int(carry, "carry", 0, 1_000)
        check_option(on_bad, "on_bad", _ON_BAD)
        check_number(threshold, "threshold", 0.0, 1.0, low_open=True, allow_none=True)
        if grid is not None and not isinstance(grid, CommandGrid):
            raise ValidationError("grid", "a CommandGrid or None", type(grid).__name__)
        self.classifier = classifier
        self.grid = CommandGrid() if grid is None else grid
        self.sfreq = float(sfreq)
        self.tmin = float(tmin)
        self.tmax = float(tmax)
        self.start = int(round(tmin * self.sfreq))
        self.n_times = int(round((tmax - tmin) * self.sfreq))
        self.n_repetitions = int(n_repetitions)
        self.carry = int(carry)
        self.threshold = threshold
        self.on_bad = on_bad
        self.quality = quality
        self.decoder = SpellerDecoder(self.grid, threshold=threshold)
        self.n_channels = getattr(classifier, "n_channels_", None)
        self._monitor = (None if self.n_channels is None else
                         quality_monitor(quality, int(self.n_channels), self.sfreq))
        self.calibrated = hasattr(classifier, "log_likelihood_ratio")
        self._score = classifier.log_likelihood_ratio if self.calibrated \
            else classifier.decision_function
        self.classes_ = tuple(lab for row in self.grid.labels for lab in row)
        self.n_ignored_events = 0
        self.n_bad_epochs = 0
        self.n_dropped_flashes = 0
        self._decided_groups: set = set()  # kept across reset(): a page's schedules
        self.reset()

    def score_epochs(self, epochs) -> np.ndarray:
        """The evidence each epoch ``(n, n_channels, n_times)`` adds to its flash's
        row/column: the calibrated log-likelihood ratio when the classifier has one,
        its decision function otherwise."""
        return np.asarray(self._score(epochs), dtype=np.float64)

    def reset(self, keep_carried: bool = False) -> None:
        """Forget samples, pending flashes and accumulated scores (``keep_carried``: all
        but the scores an unconfident decision carried, see ``carry``)."""
        carried: int = getattr(self, "_carried", 0) if keep_carried else 0
        self._buf = np.zeros((self.n_channels or 0, 0))
        self._bad = np.zeros(0, dtype=bool)
        self._buf_start = 0  # absolute index of self._buf[:, 0]
        self.n_samples = 0  # samples received since reset
        # [epoch start sample, code, samples received when its epoch was complete, group]
        self._pending: list[list] = []
        if self._monitor is not None:
            self._monitor.reset()
        self._decided_at = -1  # sample count when the last decision was returned
        self._groups: set = set()  # groups of the flashes in the decoder
        self._carried = carried  # unconfident decisions whose evidence the decoder holds
        if not carried:
            self.decoder.reset()

    def _add_event(self, event) -> None:
        try:
            sample, code = event
        except (TypeError, ValueError):
            raise ValidationError("events", "(sample, code) pairs", event) from None
        check_int(sample, "events", minimum=-sys.maxsize)  # sample index since reset
        group = None
        if isinstance(code, tuple) and len(code) == 2:  # (group, code): a page's schedule
            group, code = code
            if group in self._decided_groups:
                self.n_dropped_flashes += 1
                return
        try:
            check_int(code, "code", 1, self.grid.n_codes)
        except ValidationError:  # a code the grid does not have: ignored, wherever it is
            logger.warning("P300StreamDetector: marker code %r is not a stimulus code "
                           "1..%d of the grid; ignored", code, self.grid.n_codes)
            self.n_ignored_events += 1
            return
        # a flash whose epoch start is still buffered
        check_int(sample, "events", minimum=self._buf_start - self.start)
        self._pending.append([int(sample) + self.start, int(code), -1, group])

    def update(self, chunk, events=None) -> list[Decision]:
        """Append ``chunk`` ``(n_channels, n_samples)`` and its flash markers.

        Parameters
        ----------
        chunk : array, shape (n_channels, n_samples)
        events : sequence of StreamEvent or (sample, code) pairs, optional
            Flashes since the previous call; ``sample`` counts from the first sample
            after :meth:`reset` and may point into this chunk or earlier ones still
            buffered. Codes the grid does not have are logged and ignored.

        Returns
        -------
        decisions : list of Decision
            The selections this chunk completed.
        """
        x, rails = validate_chunk(chunk, self.n_channels, self.on_bad)
        if self.n_channels is None:
            self.n_channels = x.shape[0]
            self._buf = np.zeros((x.shape[0], 0))
        if self._monitor is None:
            self._monitor = quality_monitor(self.quality, int(self.n_channels), self.sfreq)
        for event in as_list(events, "events", "a sequence of (sample, code) pairs"):
            self._add_event(event)
        self._pending.sort(key=lambda p: p[:3])
        flags = self._monitor.update(x, rails)
        bad = flags.onset_bad | ~np.isfinite(x).all(axis=0)
        if flags.back and self._bad.size:  # a run recognised now began in earlier chunks
            self._bad[-min(flags.back, self._bad.size):] = True
        self._buf = np.concatenate([self._buf, np.where(bad[None, :], 0.0, x)], axis=1)
        self._bad = np.concatenate([self._bad, bad])
        self.n_samples += x.shape[1]
        for p in self._pending:  # when each epoch was complete (the old decision point)
            if p[2] < 0 and p[0] + self.n_times <= self.n_samples:
                p[2] = self.n_samples
        # scored only once a quality run starting inside the epoch must have been seen
        due = self.n_samples - self._monitor.lookahead
        ready = [p for p in self._pending if p[0] + self.n_times <= due]
        decisions: list[Decision] = []
        if ready:
            self._pending = self._pending[len(ready):]
            good = [p for p in ready if not self._epoch_bad(p[0])]
            self.n_bad_epochs += len(ready) - len(good)
            if good:
                epochs = np.stack([self._epoch(p[0]) for p in good])
                scores = np.asarray(self._score(epochs), dtype=np.float64)
                for (first, code, complete, group), score in zip(good, scores,
                                                                 strict=True):
                    if first - self.start < self._decided_at \
                            or (group is not None and group in self._decided_groups):
                        self.n_dropped_flashes += 1
                        continue
                    self.decoder.update(code, score)
                    if group is not None:
                        self._groups.add(group)
                    done = self.decoder.should_stop() or (
                        self.decoder.n_repetitions
                        >= self.n_repetitions * (1 + self._carried))
                    if done:
                        # flashes before the chunk that completed its epoch: this one's
                        self._decided_at = complete
                        decisions.append(self._decide(first + self.n_times - 1))
        self._trim()
        return decisions

    def _epoch(self, first: int) -> np.ndarray:
        i = first - self._buf_start
        return self._buf[:, i:i + self.n_times]

    def _epoch_bad(self, first: int) -> bool:
        i = first - self._buf_start
        return bool(self._bad[i:i + self.n_times].any())

    def _decide(self, last_sample: int) -> Decision:
        post = self.decoder.posterior()
        r, c = np.unravel_index(int(np.argmax(post)), post.shape)
        best = float(post[r, c])
        self._decided_groups |= self._groups
        self._groups = set()
        # the decision that ends a carry needs only a decisive posterior: the threshold
        # chose when to stop early (ITR-optimal: 0.999 for a weak user means "use every
        # repetition"), and a user it never lets through would never select
        last = self.carry > 0 and self._carried >= self.carry
        confident = best > DECISIVE and (self.threshold is None or best >= self.threshold
                                         or last)
        if not confident and self._carried < self.carry:
            self._carried += 1  # the next flashes add to this evidence
        else:
            self._carried = 0
            self.decoder.reset()
        return Decision(label=self.grid.label(int(r), int(c)), scores=post.ravel(),
                        time=last_sample / self.sfreq, confident=bool(confident))

    def _trim(self) -> None:
        """Keep only samples a pending or future flash can still need."""
        lookahead = 0 if self._monitor is None else self._monitor.lookahead
        keep_from = self.n_samples - self.n_times - lookahead - max(0, -self.start)
        if self._pending:
            keep_from = min(keep_from, self._pending[0][0])
        cut = max(0, keep_from - self._buf_start)
        if cut > 0:
            self._buf = self._buf[:, cut:]
            self._bad = self._bad[cut:]
            self._buf_start += cut
