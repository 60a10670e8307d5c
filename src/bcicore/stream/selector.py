"""A Selector driven by an EEG stream: attention -> EEG -> detector -> policy -> Selection.

:class:`StreamSelector` implements :class:`bcicore.protocols.Selector`. The session tells
it, step by step, which option the user attends (or None while the user rests or watches
the robot); an *attention source* turns that into EEG (a synthetic user, a real subject's
recordings spliced by attention — :mod:`bcicore.simulate.attention` — or anything with the
same ``read``), the real streaming detector turns the EEG into decisions and a selection
policy (:mod:`bcicore.stream.policies`) decides when they make a selection. Selections,
their latency, their errors and the false selections while the user rests all come out of
the signal; nothing is drawn from an assumed accuracy.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Protocol, runtime_checkable

import numpy as np

from .._validation import check_int, check_positive
from ..errors import ValidationError
from ..protocols import Selection

__all__ = ["AttentionSource", "StreamSelector", "check_evidence_counted_once"]


def check_evidence_counted_once(detector, policy) -> None:
    """Refuse a policy that accumulates posteriors over a detector that already does.

    Both mark it with ``accumulates_evidence`` (``ssvep-cca-lr`` with ``accumulate``, the
    ``evidence`` policy): together they would count every hop's evidence twice, and the
    policy's operating point, calibrated on one accumulation, would not hold.
    """
    if getattr(policy, "accumulates_evidence", False) \
            and getattr(detector, "accumulates_evidence", False):
        raise ValidationError(
            "detector", f"a detector that does not accumulate evidence itself under the "
            f"{type(policy).__name__}, which does (ssvep-cca-lr: accumulate=False)",
            f"{type(detector).__name__} with accumulates_evidence=True")


@runtime_checkable
class AttentionSource(Protocol):
    """EEG of a user whose attention is given: what :class:`StreamSelector` streams."""

    sfreq: float
    freqs: np.ndarray  # the stimulus frequencies (Hz) the source can render

    def read(self, attended: float | None, n_samples: int) -> np.ndarray:
        """The next ``n_samples`` ``(n_channels, n_samples)`` while ``attended`` Hz (None:
        rest) holds the user's attention."""
        ...


class StreamSelector:
    """Selections out of a continuous EEG stream driven by the user's attention.

    Parameters
    ----------
    source : AttentionSource
        Produces the EEG for the attended stimulus (``read(hz or None, n)``).
    detector : StreamDetector
        A fitted streaming detector whose labels are stimulus frequencies in Hz.
    policy : selection policy
        A fitted policy (plugin kind ``"selection"``): ``update(decisions) -> choices``.
    option_freqs : sequence of float
        Stimulus frequency of menu option ``i``, in Hz.
    block : int or None
        Samples streamed at once (default: the detector's hop, or 32), as an amplifier
        delivers them: the session's steps are gathered into such blocks (a change of
        attention flushes what is owed first), so the EEG runs at most one block behind
        the session and a selection is reported at most one block after its decision.
    rest_label : float
        The detector's rest class, if it has one (never an option).
    blank : None, float or "rest"
        The gaze-shift pause of SSVEP menus (e.g. Chen et al., PNAS 2015: 0.5 s without
        flicker after each selection): after a selection the stimuli stop flickering, so
        the EEG is that of rest whatever the user attends, and nothing can be selected.
        None: no pause (the stimuli flicker on); seconds: a fixed pause; ``"rest"``: until
        the detector's first rest decision (``label`` None), at most ``max_blank``
        seconds. The policy is not fed during the pause and is reset at its end, so the
        next selection starts afresh from rest, as every trial of the calibration did —
        also when the user wants the option just selected, which a policy that selects
        once per onset of attention (the ``evidence`` policy's release) would otherwise
        refuse until the user looks away. A fixed pause shorter than the detector's window
        leaves the old stimulus in it (a stale selection may follow): prefer ``"rest"``.
    max_blank : float
        Longest ``"rest"`` pause, in seconds.
    screen_stimuli : mapping or None
        For a screen of ``n`` options, the stimuli (indices into ``option_freqs``) its
        options flicker at, e.g. ``{2: (0, 2)}``: a two-option screen uses the first and
        the last stimulus (the pair the user's calibration confuses least, see
        :func:`bcicore.simulate.stream_users.screen_stimuli_from_confusion`). Screens not
        listed use the first ``n`` stimuli.
    max_wait : float or None
        The timeout of the wait for a selection: after this many seconds of flickering
        stimuli without a selection the policy is reset (its evidence, refractory time
        and disarmed classes forgotten), and again every ``max_wait`` seconds. Without
        it a policy state can outlast the user's attention: a class disarmed until its
        evidence falls below the release level is never selected by a user who keeps
        looking at it (the same stimulus wanted on the next screen, without a pause),
        and rest evidence accumulated over minutes of watching must be overturned before
        the first command. With it (and ``on_timeout="reset"``) a user who attends gets a
        selection at most ``max_wait`` seconds plus the policy's latency from a fresh
        start after the detector shows the attended stimulus; with ``"rearm"`` the kept
        evidence must be overturned first, which the policy's hazard bounds. None: no
        timeout.
    on_timeout : {"reset", "rearm"}
        What the timeout does to the policy. ``"reset"``: everything is forgotten, the
        evidence restarts uniform. ``"rearm"``: only the refractory time and the disarmed
        classes are forgotten (the policy's ``rearm()``; a policy without it is reset),
        the evidence is kept: what stalls a user who attends is the disarmed class, and
        the evidence policy's hazard already bounds how long old evidence lasts, while a
        uniform restart every ``max_wait`` seconds of watching is what lets a burst of
        stimulus-like EEG select.
    hold : float
        Seconds a choice of the policy must be confirmed while the robot drives itself
        (:attr:`autonomous` True, set by the session): the choice becomes a selection
        only if every decision of the next ``hold`` seconds names the same stimulus (a
        confident or unconfident decision of it); otherwise it is dropped and counted in
        :attr:`n_held_back`. The user watches the robot then, so a short burst of
        stimulus-like EEG is more likely rest than a command (the light switches and
        the Stop of the autonomous screen wait ``hold`` seconds longer). 0: no hold.

    Attributes
    ----------
    time : float
        Seconds of EEG streamed.
    n_selections, n_errors, n_false, n_offscreen : int
        Selections returned; those of another option than the attended one; those made
        while no option was attended; selections of a stimulus not on the current screen
        (dropped).
    log : list of Selection
        Every selection returned.
    blank_time : float
        Seconds of EEG streamed while the stimuli paused after a selection.
    n_timeouts : int
        Policy resets by the ``max_wait`` timeout.
    n_held_back : int
        Choices dropped by the ``hold`` confirmation.
    autonomous : bool
        The robot drives itself (set by the session every step): choices are held
        ``hold`` seconds for confirmation.
    expected_selection_time : float or None
        The median latency (s) of the policy's selections on its calibration streams
        (from the onset of attention; ``policy.calibration_``), what a user who calibrated
        this BCI expects a selection to take; None when the policy has no calibration.
    user : dict or None
        A description of the user behind the stream (set by its maker, e.g.
        :class:`bcicore.simulate.stream_users.StreamUsers`), reported with the results.
    """

    def __init__(self, source, detector, policy, option_freqs, block: int | None = None,
                 rest_label: float = 0.0, blank: float | str | None = None,
                 max_blank: float = 3.0, screen_stimuli=None, max_wait: float | None = 10.0,
                 hold: float = 0.0, on_timeout: str = "reset"):
        for name, obj, methods in (("source", source, ("read",)),
                                   ("detector", detector, ("update", "reset")),
                                   ("policy", policy, ("update", "reset", "void"))):
            missing = [m for m in methods if not callable(getattr(obj, m, None))]
            if missing:
                raise ValidationError(name, f"an object with {', '.join(methods)}()",
                                      f"{type(obj).__name__} without {missing}")
        freqs = np.asarray(option_freqs, dtype=np.float64).ravel()
        if freqs.size == 0 or not np.isfinite(freqs).all():
            raise ValidationError("option_freqs", "a non-empty sequence of frequencies in Hz",
                                  option_freqs)
        try:
            # rest (None in classes_) reads as NaN: never a stimulus frequency
            classes = np.asarray([np.nan if c is None else c for c in detector.classes_],
                                 dtype=np.float64)
        except AttributeError:
            raise ValidationError("detector", "a fitted detector (classes_ set)",
                                  type(detector).__name__) from None
        check_evidence_counted_once(detector, policy)
        known = classes[(classes != rest_label) & np.isfinite(classes)]
        unknown = [float(f) for f in freqs if not np.isclose(known, f, atol=1e-6).any()]
        if unknown:
            raise ValidationError("option_freqs", f"stimulus frequencies the detector "
                                  f"knows {known.tolist()}", unknown)
        rendered = np.asarray(source.freqs, dtype=np.float64)
        unrendered = [float(f) for f in freqs if not np.isclose(rendered, f, atol=1e-6).any()]
        if unrendered:
            raise ValidationError("option_freqs", f"stimulus frequencies the source renders "
                                  f"{rendered.tolist()}", unrendered)
        policy_classes = getattr(policy, "classes_", None)
        if policy_classes is not None and not np.array_equal(
                np.asarray([np.nan if c is None else c for c in policy_classes],
                           dtype=np.float64), classes, equal_nan=True):
            raise ValidationError("policy", f"a policy fitted on decisions of this detector "
                                  f"(classes {classes.tolist()})",
                                  np.asarray(policy_classes).tolist())
        sfreq = float(source.sfreq)
        det_sfreq = float(getattr(detector, "sfreq", sfreq))
        if not math.isclose(sfreq, det_sfreq):
            raise ValidationError("source", f"EEG at the detector's {det_sfreq} Hz", sfreq)
        if block is None:
            hop = getattr(detector, "hop", None)
            block = int(round(hop * sfreq)) if isinstance(hop, int | float) else 32
        self.block = check_int(block, "block", 1)
        if not (blank is None or blank == "rest" or (
                isinstance(blank, int | float) and not isinstance(blank, bool)
                and math.isfinite(blank) and blank >= 0)):
            raise ValidationError("blank", 'None, non-negative seconds or "rest"', blank)
        self.blank = blank
        self.max_blank = check_positive(max_blank, "max_blank")
        self.max_wait = None if max_wait is None else check_positive(max_wait, "max_wait")
        if not isinstance(on_timeout, str) or on_timeout not in ("reset", "rearm"):
            raise ValidationError("on_timeout", '"reset" or "rearm"', on_timeout)
        self.on_timeout = on_timeout
        if not (isinstance(hold, int | float) and not isinstance(hold, bool)
                and math.isfinite(hold) and hold >= 0):
            raise ValidationError("hold", "non-negative seconds", hold)
        self.hold = float(hold)
        self.autonomous = False
        calibration = getattr(policy, "calibration_", None) or {}
        latency = calibration.get("median_latency_s")
        self.expected_selection_time = (float(latency) if isinstance(latency, int | float)
                                        and math.isfinite(latency) else None)
        screens: dict[int, tuple[int, ...]] = {}
        for n, stim in dict(screen_stimuli or {}).items():
            stim = tuple(int(i) for i in stim)
            if (len(stim) != int(n) or len(set(stim)) != len(stim)
                    or not all(0 <= i < len(freqs) for i in stim)):
                raise ValidationError("screen_stimuli", f"for n options, n distinct stimulus "
                                      f"indices in 0..{len(freqs) - 1}", {n: stim})
            screens[int(n)] = stim
        self.screen_stimuli = screens
        self.user: dict | None = None  # who streams (set by e.g. StreamUsers)
        self.source = source
        self.detector = detector
        self.policy = policy
        self.option_freqs = freqs
        self.sfreq = sfreq
        self.rest_label = rest_label
        self._index = {float(f): i for i, f in enumerate(freqs)}
        self._start()

    def _start(self) -> None:
        self.detector.reset()
        self.policy.reset()
        self.time = 0.0
        self.n_selections = self.n_errors = self.n_false = self.n_offscreen = 0
        self.log: list[Selection] = []
        self._samples = 0
        self._owed = 0.0  # fractional samples the session's steps have asked for
        self._due = 0  # whole samples asked for and not yet streamed (< one block)
        self._hz: float | None = None
        self._attended: int | None = None
        self._pending: list[Selection] = []
        self._since = 0.0  # stream time of the last selection or screen change
        self._n_options = len(self.option_freqs)
        self._screen = tuple(range(self._n_options))  # stimulus of each option on screen
        self.blank_time = 0.0
        self._blank_until: int | None = -1  # sample where the pause ends (None: at rest)
        self._blank_cap = 0
        self.n_timeouts = self.n_held_back = 0
        self._fresh = 0  # sample of the last selection, pause end or timeout reset
        self._held: tuple | None = None  # (choice, selection, sample where hold ends)

    def restart(self) -> None:
        """A new stream from time 0 (the detector and policy are reset, stats cleared)."""
        self._start()

    def reset(self) -> None:
        """The screen changed: evidence toward the old options and pending selections are
        void; the EEG stream (and the detector's window) goes on."""
        self.policy.void()
        self._pending.clear()
        self._held = None
        self._since = self._samples / self.sfreq

    def _option_of(self, label) -> int | None:
        i = self._index.get(float(label))
        if i is None:
            hits = np.flatnonzero(np.isclose(self.option_freqs, float(label), atol=1e-6))
            i = int(hits[0]) if hits.size else None
        return i

    def _blanking(self) -> bool:
        until = self._blank_until
        return until is None or self._samples < until

    def _stream(self, n: int) -> None:
        """Stream ``n`` samples of the owed attention through detector and policy."""
        if self._blank_until is not None and self._samples < self._blank_until:
            # a fixed pause may end inside the block: the rest of it flickers again
            m = min(n, self._blank_until - self._samples)
            self._stream_part(m, True)
            n -= m
        if n > 0:
            self._stream_part(n, self._blanking())

    def _stream_part(self, n: int, blank: bool) -> None:
        attended = self._attended
        eeg = self.source.read(None if blank else self._hz, n)
        self._samples += n
        self._due -= n
        decisions = self.detector.update(eeg)
        if blank:
            # no stimulus flickers: nothing can be selected, the policy waits
            self.blank_time += n / self.sfreq
            if self._blank_until is None and (
                    any(d.label is None for d in decisions) or self._samples >= self._blank_cap):
                self._blank_until = self._samples  # the detector sees rest: flicker again
            if not self._blanking():
                self.policy.reset()  # selection starts afresh, as after a calibration cue
                self._fresh = self._samples
            return
        if self._held is not None and self._confirm(decisions):
            return  # the held choice became a selection: the pause began
        if self.max_wait is not None and (
                self._samples - self._fresh >= self.max_wait * self.sfreq - 1e-6):
            # the timeout: no refractory or disarmed class outlasts max_wait
            rearm = getattr(self.policy, "rearm", None) if self.on_timeout == "rearm" else None
            (rearm if callable(rearm) else self.policy.reset)()
            self._fresh = self._samples
            self._held = None
            self.n_timeouts += 1
        for choice in self.policy.update(decisions):
            stimulus = self._option_of(choice.label)
            index = None if stimulus is None or stimulus not in self._screen \
                else self._screen.index(stimulus)
            if index is None:
                self.n_offscreen += 1  # a stimulus that is not on this screen
                continue
            sel = Selection(index, attended, max(0.0, choice.time - self._since),
                            choice.decision)
            if self.autonomous and self.hold > 0:
                if self._held is None:  # confirmed by the decisions of the next blocks
                    self._held = (choice.label, sel,
                                  self._samples + int(round(self.hold * self.sfreq)))
                continue
            self._deliver(sel, choice.time)
            if self.blank is not None:
                return  # the rest of this block's decisions fall in the pause

    def _deliver(self, sel: Selection, time: float) -> None:
        self._pending.append(sel)
        self._since = time
        self._fresh = self._samples
        if self.blank is not None:
            self._pause()

    def _confirm(self, decisions) -> bool:
        """Check the held choice against new decisions; True if it was delivered."""
        assert self._held is not None
        label, sel, until = self._held
        if any(d.label is None or float(d.label) != float(label) for d in decisions):
            self._held = None
            self.n_held_back += 1
            # re-armed: a user who does attend that stimulus gets it from a fresh start
            self.policy.reset()
            self._fresh = self._samples
            return False
        if self._samples < until:
            return False
        self._held = None
        # the selection is the user's if it attends that option now (not at the choice)
        self._deliver(replace(sel, intended=self._attended), self._samples / self.sfreq)
        return self.blank is not None

    def _pause(self) -> None:
        """The stimuli stop flickering after a selection (see ``blank``)."""
        if self.blank == "rest":
            self._blank_until = None
            self._blank_cap = self._samples + int(round(self.max_blank * self.sfreq))
        else:
            assert isinstance(self.blank, int | float)  # checked in __init__
            self._blank_until = self._samples + int(round(float(self.blank) * self.sfreq))

    def step(self, attended: int | None, n_options: int, dt: float) -> Selection | None:
        """Stream ``dt`` seconds of EEG while the user attends option ``attended``.

        Parameters
        ----------
        attended : int or None
            Index of the attended option, None while the user rests / watches the robot.
        n_options : int
            Options on the current screen (the first ``n_options`` of ``option_freqs``).
        dt : float
            Seconds to advance.

        Returns
        -------
        Selection or None
            The first selection completed (selections that complete in the same step
            queue for the next steps).
        """
        n_opt = check_int(n_options, "n_options", 1)
        if n_opt > len(self.option_freqs):
            raise ValidationError("n_options", f"at most {len(self.option_freqs)} (options "
                                  "with a stimulus frequency)", n_options)
        if attended is not None:
            if isinstance(attended, bool) or not isinstance(attended, int | np.integer) \
                    or not 0 <= attended < n_opt:
                raise ValidationError("attended", f"None or an option index in 0..{n_opt - 1}",
                                      attended)
            attended = int(attended)
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt >= 0):
            raise ValidationError("dt", "non-negative seconds", dt)
        screen = self.screen_stimuli.get(n_opt) or tuple(range(n_opt))
        hz = None if attended is None else float(self.option_freqs[screen[attended]])
        if (hz, attended) != (self._hz, self._attended) and self._due > 0:
            self._stream(self._due)  # what is owed was attended the old way
        self._hz, self._attended = hz, attended
        self._n_options = n_opt
        self._screen = screen
        self._owed += dt * self.sfreq
        whole = int(math.floor(self._owed + 1e-9))
        self._owed -= whole
        self._due += whole
        while self._due >= self.block:
            self._stream(self.block)
        self.time = self._samples / self.sfreq
        if not self._pending:
            return None
        sel = self._pending.pop(0)
        self.n_selections += 1
        if sel.intended is None:
            self.n_false += 1
        elif sel.index != sel.intended:
            self.n_errors += 1
        self.log.append(sel)
        return sel
