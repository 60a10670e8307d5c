"""One online runner for every registered detector: source -> detector -> event bus.

:class:`OnlineRunner` pulls chunks from a :class:`~bcicore.protocols.Source`, feeds them
(with the markers of a marker source mapped onto sample indices) to any
:class:`~bcicore.protocols.StreamDetector`, and publishes every decision on an
:class:`~bcicore.events.EventBus` (topic ``"bci.decision"``, payload a
:class:`LiveDecision`: a :class:`~bcicore.protocols.Decision` with its time stamp and
latency), where a menu or an application subscribes (e.g. the live page:
``AppServer.attach(runner.bus)``).

Fault policy (see ``docs/online.md``)
-------------------------------------
* **Gaps.** Time stamps are checked between and within chunks; a jump of more than
  ``1 / sfreq + max_jitter`` seconds forward, any step backward (non-monotonic) and a
  NaN or infinite time stamp are gaps (dropped chunks, a restarted device, a broken
  clock); samples without a finite time stamp are withheld. At a gap the detector is
  **reset**: the next decision comes from a window that lies wholly after the gap,
  never from one that spans it. The gap is counted, logged and published
  (``"bci.gap"``).
* **Rate.** The stream's effective sampling rate is measured from its time stamps (the
  least-squares slope of time stamp against sample index over the last ``rate_window``
  seconds of the current segment). Until ``rate_min_span`` seconds are measured and the
  slope's uncertainty (three standard errors, from the stamps' scatter) resolves it, and
  while the rate is off the declared one by more than ``rate_tolerance`` (a fraction),
  decisions are **withheld** (counted in ``RunStats.n_withheld``); each change of that
  state is published as a :class:`RateCheck` (``"bci.rate"``), and with
  ``on_rate="raise"`` an off rate raises :class:`~bcicore.errors.ValidationError`
  naming both rates.
* **Bad channels.** A :class:`~bcicore.stream.quality.QualityMonitor` with the
  detector's own ``quality`` settings (the check every detector also applies to its
  input) marks samples at which a channel the detector uses is non-finite, saturated,
  stuck, flat or clipped. They are withheld from the detector, which is reset when good
  samples resume (``"bci.quality"`` is published when a bad span starts): no decision
  from a window holding one.
* **Silence.** A source that sends nothing for its ``stall_timeout`` raises
  :class:`~bcicore.errors.StreamTimeoutError`; the runner publishes ``"bci.stalled"``
  and reconnects (``source.reconnect``) until the stream is back, then carries on (the
  time stamps show the gap). With ``reconnect=False``, or after ``reconnect_timeout``,
  the error propagates.
* **Markers.** A marker is placed on the EEG sample whose time stamp is nearest to its
  own (both on one clock after LSL's time correction) and published as a
  :class:`~bcicore.protocols.StreamEvent` (``"bci.marker"``, sample counted from the
  last reset). Markers that arrive later than
  ``max_marker_delay`` after their sample, or that belong before the last reset, are
  logged, dropped and published as ``"bci.marker_dropped"`` (timestamp, code, why) so
  that a recording keeps them and its replay drops them too; the detector logs and
  ignores codes it does not know.

Latency
-------
``LiveDecision.latency`` is measured when the decision is delivered to ``on_decision``:
the delivery time minus the acquisition time stamp of the newest sample the decision
used. A sample cannot be processed before it arrived, so when a sender stamps samples in
the future (``mne_lsl``'s player stamps the last sample of each chunk at the time the
chunk is due, up to one chunk ahead) the arrival time is used instead. Sources without a
clock (arrays streamed as fast as possible) give the processing latency: delivery minus
the time the chunk was read.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .._validation import as_array, check_positive
from ..errors import StreamTimeoutError, ValidationError
from ..events import EventBus
from ..plugins import name_of
from ..protocols import Decision, ReconnectingSource, StreamEvent, expected_channels
from ..protocols import input_channels as detector_channels
from .messages import Gap, LiveDecision, RateCheck, RunStats
from .quality import QualityMonitor, quality_monitor
from .sources import Marker

__all__ = ["LiveDecision", "Gap", "RateCheck", "RunStats", "OnlineRunner", "run",
           "check_compatible", "detector_channels", "detector_quality"]

_ON_RATE = ("withhold", "raise")

logger = logging.getLogger(__name__)


#: Standard errors of the measured rate that must fit inside (or outside) the tolerance
#: before the rate counts as right (or off).
_RATE_Z = 3.0


def detector_quality(detector):
    """The detector's declared ``quality`` settings (None: the defaults); a wrapper
    declares those of the detector it wraps (:class:`~bcicore.ssvep.rest.RestStateDetector`)."""
    return getattr(detector, "quality", None)


def _name(obj) -> str:
    found = name_of(obj, ("detector",))
    return f"{found[1]!r}" if found else type(obj).__name__


def check_compatible(source, detector) -> None:
    """Raise if the stream's sampling rate or channel count is not the detector's.

    The message names the stream and the detector and both values.
    """
    src = getattr(source, "description", None) or repr(source)
    s_sfreq = float(source.sfreq)
    d_sfreq = getattr(detector, "sfreq", None)
    if d_sfreq is not None and not math.isclose(s_sfreq, float(d_sfreq), rel_tol=1e-9):
        raise ValidationError(
            "source", f"a stream at {float(d_sfreq):g} Hz, the sampling rate of detector "
            f"{_name(detector)}", f"{s_sfreq:g} Hz from stream {src}")
    n = len(source.ch_names)
    expected = expected_channels(detector)
    if expected is not None and n != expected:
        raise ValidationError(
            "source", f"a stream of {expected} channels, as detector {_name(detector)} "
            "was fitted on", f"{n} channels from stream {src}")
    used = detector_channels(detector)
    if used and used[-1] >= n:
        raise ValidationError(
            "source", f"at least {used[-1] + 1} channels for detector {_name(detector)} "
            f"(it reads channels {used})", f"{n} channels from stream {src}")


class OnlineRunner:
    """Drives one detector from one source live, with markers, faults and latency.

    Parameters
    ----------
    source : Source
        EEG source (:class:`~bcicore.stream.sources.LSLSource`, ``ArraySource``, ...).
    detector : StreamDetector
        Any registered online detector; its sampling rate and channel count are checked
        against the source here (a mismatch raises naming both).
    on_decision : callable, optional
        Called with each :class:`LiveDecision` (its ``latency`` filled in) through the
        bus subscription ``policy``.
    markers : marker source, optional
        ``read(timeout) -> list[Marker]`` on the EEG source's clock (P300 flashes, cues).
    bus : EventBus, optional
        Where decisions are published; a private bus is made (and closed) otherwise.
    topic : str
        Topic of the decisions.
    policy : {"sync", "drop", "queue"}
        Delivery policy of ``on_decision`` (see :class:`EventBus`).
    quality : bool or QualityMonitor
        Mark bad channels (True: a monitor with the detector's ``quality`` settings on
        the channels it reads).
    max_jitter : float
        Seconds of time-stamp jitter tolerated before a forward jump counts as a gap.
    rate_tolerance : float
        Largest relative difference between the measured and the declared sampling rate
        at which decisions are delivered (0.01: 1 %).
    rate_window : float
        Seconds of time stamps (of the current segment) the rate is measured over.
    rate_min_span : float
        Seconds of time stamps needed before the rate is known (decisions wait for it).
    on_rate : {"withhold", "raise"}
        An off rate withholds decisions (published on ``"bci.rate"``), or raises
        :class:`~bcicore.errors.ValidationError` naming both rates.
    on_quality : callable, optional
        Called as ``on_quality(topic, payload)`` with every quality event the runner
        publishes (``"bci.quality"``, ``"bci.rate"``, ``"bci.gap"``).
    poll : float
        Seconds each read waits for data (how fast :meth:`stop` is seen).
    reconnect : bool
        Reconnect a stalled source (else its StreamTimeoutError propagates).
    reconnect_timeout : float, optional
        Give up (raise) when the stream is not back after this many seconds.
    max_marker_delay : float
        Markers arriving later than this after their sample are dropped.
    history : float
        Seconds of sample time stamps kept to place markers and decisions.
    """

    def __init__(self, source, detector, on_decision: Callable | None = None, *,
                 markers=None, bus=None, topic: str = "bci.decision",
                 policy: str = "sync", quality: bool | QualityMonitor = True,
                 max_jitter: float = 0.05, poll: float = 0.05, reconnect: bool = True,
                 reconnect_timeout: float | None = None, max_marker_delay: float = 0.5,
                 history: float = 30.0, rate_tolerance: float = 0.01,
                 rate_window: float = 10.0, rate_min_span: float = 1.0,
                 on_rate: str = "withhold", on_quality: Callable | None = None):
        check_compatible(source, detector)
        if on_decision is not None and not callable(on_decision):
            raise ValidationError("on_decision", "a callable taking a LiveDecision",
                                  on_decision)
        self.source, self.detector, self.markers = source, detector, markers
        self.on_decision = on_decision
        self.sfreq = float(source.sfreq)
        self.n_channels = len(source.ch_names)
        self.max_jitter = check_positive(max_jitter, "max_jitter")
        self.poll = check_positive(poll, "poll")
        self.reconnect = bool(reconnect)
        self.reconnect_timeout = (None if reconnect_timeout is None
                                  else check_positive(reconnect_timeout, "reconnect_timeout"))
        self.max_marker_delay = check_positive(max_marker_delay, "max_marker_delay")
        self.rate_tolerance = check_positive(rate_tolerance, "rate_tolerance")
        self.rate_window = check_positive(rate_window, "rate_window")
        self.rate_min_span = check_positive(rate_min_span, "rate_min_span")
        if self.rate_min_span > self.rate_window:
            raise ValidationError("rate_min_span", f"at most rate_window={rate_window} s",
                                  rate_min_span)
        if on_rate not in _ON_RATE:
            raise ValidationError("on_rate", f"one of {_ON_RATE}", on_rate)
        self.on_rate = on_rate
        if on_quality is not None and not callable(on_quality):
            raise ValidationError("on_quality", "a callable taking (topic, payload)",
                                  on_quality)
        self.on_quality = on_quality
        if quality is True:
            settings = dict(detector_quality(detector) or {})
            if getattr(source, "rails", None) is not None:
                settings.setdefault("rails", source.rails)
            quality = quality_monitor(settings, self.n_channels, self.sfreq,
                                      detector_channels(detector))
        elif quality is not False and quality is not None \
                and not isinstance(quality, QualityMonitor):
            raise ValidationError("quality", "True, False or a QualityMonitor", quality)
        self.quality = quality or None
        self._own_bus = bus is None
        self.bus = EventBus() if bus is None else bus
        self.topic = topic
        source_clock = getattr(source, "clock", None)
        self._stamped = callable(source_clock)  # time stamps comparable with "now"
        self._clock: Callable[[], float] = (source_clock if callable(source_clock)
                                            else time.perf_counter)
        self.stats = RunStats()
        self._subscription = self.bus.subscribe(topic, self._deliver, policy=policy,
                                                name="runner.on_decision")
        self._cap = max(1024, int(check_positive(history, "history") * self.sfreq))
        self._ring = np.full(self._cap, np.nan)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending: list[Marker] = []
        self._last_ts: float | None = None
        self._newest_ts = -math.inf  # newest time stamp of the current segment
        self._in_bad = False
        self._markers_back = True
        self._next_marker_try = 0.0
        self._n_fed = 0
        self._segment = 0
        self._rate_points: deque = deque()  # (sample index in segment, time stamp)
        self._seg_n = 0
        self._rate_ok: bool | None = None  # None: not yet measured
        self._broken = False  # the last time stamp seen was not finite
        self.detector.reset()

    # ------------------------------------------------------------------ control
    def stop(self) -> None:
        """Ask the loop to end after the current chunk (thread-safe)."""
        self._stop.set()

    def start(self, **kwargs) -> OnlineRunner:
        """Run in a background thread (``stop()`` then ``join()`` to end it)."""
        self._thread = threading.Thread(target=self.run, kwargs=kwargs,
                                        name="bcicore-runner", daemon=True)
        self._thread.start()
        return self

    @property
    def running(self) -> bool:
        """True while a background run (:meth:`start`) is going on."""
        return self._thread is not None and self._thread.is_alive()

    def join(self, timeout: float | None = None) -> RunStats:
        """Wait for the background run to end."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.stats

    def run(self, duration: float | None = None, max_decisions: int | None = None,
            max_samples: int | None = None) -> RunStats:
        """Process the stream until ``stop()``, Ctrl-C, the end of the source or a limit.

        Parameters
        ----------
        duration : float, optional
            Wall-clock seconds.
        max_decisions, max_samples : int, optional
            Stop after this many decisions, or samples processed.

        Returns
        -------
        RunStats
            ``interrupted`` is True after Ctrl-C (which ends the run cleanly).
        """
        self._stop.clear()
        t0 = time.monotonic()
        stats = self.stats
        try:
            while not self._stop.is_set():
                if duration is not None and time.monotonic() - t0 >= duration:
                    break
                if max_decisions is not None and stats.n_decisions >= max_decisions:
                    break
                if max_samples is not None and stats.n_samples >= max_samples:
                    break
                try:
                    chunk, stamps = self.source.read(timeout=self.poll)
                except StreamTimeoutError as exc:
                    deadline = None if duration is None else t0 + duration
                    self._recover(exc, deadline)
                    continue
                if np.size(stamps):
                    self.process(chunk, stamps)
                elif getattr(self.source, "ended", False):
                    break
        except KeyboardInterrupt:
            stats.interrupted = True
            logger.info("OnlineRunner: interrupted, stopping cleanly")
        finally:
            stats.wall_time += time.monotonic() - t0
            self.bus.join(timeout=2.0)  # let asynchronous handlers see the last decisions
        return stats

    def close(self) -> None:
        """Detach from the bus (and close the private one); the source stays open."""
        self.stop()
        try:
            self._subscription.cancel()
        except ValidationError:  # already gone with a closed bus
            pass
        if self._own_bus:
            self.bus.close()

    def __enter__(self) -> OnlineRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ faults
    def _recover(self, exc: StreamTimeoutError, deadline: float | None = None) -> None:
        self.stats.n_stalls += 1
        self._markers_back = False
        logger.warning("OnlineRunner: %s", exc)
        self.bus.publish("bci.stalled", str(exc))
        if not self.reconnect or not isinstance(self.source, ReconnectingSource):
            raise exc
        t0 = time.monotonic()
        while not self._stop.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                return  # the run's duration is over
            if self.reconnect_timeout is not None \
                    and time.monotonic() - t0 > self.reconnect_timeout:
                raise StreamTimeoutError(f"{exc}; not back within "
                                         f"{self.reconnect_timeout:g} s") from None
            # markers first: their inlet subscribes at once, while the EEG inlet takes
            # about a second to open, so no marker of a restarted sender is missed
            self._markers_back = self._markers_back or self._reconnect_markers()
            if self.source.reconnect(timeout=0.2):
                self.stats.n_reconnects += 1
                logger.info("OnlineRunner: reconnected after %.1f s",
                            time.monotonic() - t0)
                self.bus.publish("bci.reconnected", getattr(self.source, "description",
                                                            None))
                return

    def _reconnect_markers(self) -> bool:
        if self.markers is None or not hasattr(self.markers, "reconnect"):
            return True
        self._next_marker_try = time.monotonic() + 0.5
        return bool(self.markers.reconnect(timeout=0.05))

    def _reset(self) -> None:
        self.detector.reset()
        self._n_fed = 0
        self._segment += 1
        self.stats.n_resets += 1

    def _gap(self, before: float, after: float) -> None:
        missing = int(round((after - before) * self.sfreq)) - 1
        gap = Gap(float(before), float(after), missing)
        self.stats.n_gaps += 1
        self.stats.gaps.append(gap)
        logger.warning("OnlineRunner: gap of %d samples (%.3f s) in the time stamps",
                       missing, after - before)
        self._event("bci.gap", gap, float(after))
        if self.quality is not None:
            self.quality.reset()
        self._rate_points.clear()  # the rate is measured over one segment
        self._seg_n = 0
        self._reset()

    def _event(self, topic: str, payload, time_: float | None) -> None:
        """Publish a quality event (and hand it to ``on_quality``)."""
        self.bus.publish(topic, payload, time=time_)
        if self.on_quality is not None:
            self.on_quality(topic, payload)

    # ------------------------------------------------------------------ rate
    def _measure_rate(self, ts: np.ndarray) -> None:
        """Add a piece of one segment's time stamps; update the rate state."""
        points = self._rate_points
        n0 = self._seg_n
        points.append((n0, float(ts[0])))
        if ts.size > 1:
            points.append((n0 + ts.size - 1, float(ts[-1])))
        self._seg_n += ts.size
        newest = float(ts[-1])
        while len(points) > 2 and newest - points[1][1] >= self.rate_window:
            points.popleft()
        while len(points) > 4096:  # a flood of tiny chunks: keep every other point
            kept = list(points)[::2] + [points[-1]]
            points.clear()
            points.extend(kept)
        idx = np.fromiter((p[0] for p in points), np.float64, len(points))
        t = np.fromiter((p[1] for p in points), np.float64, len(points))
        measured, spread = math.nan, 0.0
        if t[-1] - t[0] >= self.rate_min_span:
            di, dt = idx - idx.mean(), t - t.mean()
            ss = float(di @ di)
            slope = float(di @ dt) / ss if ss > 0 else 0.0
            measured = 1.0 / slope if slope > 0 else math.inf
            if slope > 0 and len(points) > 2:
                # the slope's standard error from the stamps' scatter about the line:
                # jittery stamps (a loaded machine, a board stamping per chunk) give a
                # rate that is not known to the tolerance yet
                resid = dt - slope * di
                se = math.sqrt(float(resid @ resid) / (len(points) - 2) / ss)
                spread = _RATE_Z * se / slope  # relative, as the tolerance
        self.stats.rate = measured
        ok: bool | None = None
        if not math.isnan(measured):
            off = abs(measured / self.sfreq - 1.0)
            if off + spread <= self.rate_tolerance:
                ok = True
            elif off - spread > self.rate_tolerance:
                ok = False  # off even at the edge of its uncertainty
        if ok is None or ok == self._rate_ok:
            return  # not resolved yet: the state stays (unknown at first: decisions wait)
        was = self._rate_ok
        self._rate_ok = ok
        off = measured / self.sfreq - 1.0
        check = RateCheck(measured, self.sfreq, off, ok, newest)
        if not ok:
            self.stats.n_rate_flags += 1
            logger.warning("OnlineRunner: the stream's time stamps give %.4g Hz, %+.2f %% "
                           "off the declared %.4g Hz; decisions withheld", measured,
                           100 * off, self.sfreq)
        else:
            logger.info("OnlineRunner: stream rate %.4g Hz (declared %.4g Hz)", measured,
                        self.sfreq)
        self._event("bci.rate", check, newest)
        if not ok and self.on_rate == "raise":
            raise ValidationError(
                "source", f"a stream at its declared {self.sfreq:g} Hz (within "
                f"{100 * self.rate_tolerance:g} %)", f"{measured:.6g} Hz measured from its "
                "time stamps")
        if ok and was is False:
            self._reset()  # no window straddles the off-rate stretch

    # ------------------------------------------------------------------ the stream
    def process(self, chunk, timestamps) -> None:
        """Handle one chunk ``(n_channels, n)`` with its time stamps (what :meth:`run`
        does with every read; call it directly to drive the runner yourself)."""
        origin = self._clock()
        x = as_array(chunk, "chunk", np.float64)
        ts = as_array(timestamps, "timestamps", np.float64).ravel()
        if x.ndim != 2 or x.shape[0] != self.n_channels or x.shape[1] != ts.size:
            raise ValidationError("chunk", f"({self.n_channels}, n) samples with n time "
                                  f"stamps", (x.shape, ts.shape))
        if ts.size == 0:  # an empty read: nothing to do
            return
        self.stats.n_chunks += 1
        self.stats.n_samples += ts.size
        finite = np.isfinite(ts)
        if finite.all():
            self._stamped_piece(x, ts, origin)
            return
        # a sample without a finite time stamp is a gap: withheld, the detector reset
        self.stats.n_bad_stamps += int((~finite).sum())
        edges = np.flatnonzero(np.diff(finite.astype(np.int8))) + 1
        for a, b in zip([0, *edges.tolist()], [*edges.tolist(), ts.size]):
            if finite[a]:
                self._stamped_piece(x[:, a:b], ts[a:b], origin)
            else:
                self._broken = True

    def _stamped_piece(self, x: np.ndarray, ts: np.ndarray, origin: float) -> None:
        """Samples with finite time stamps: cut at gaps, rate measured, then fed."""
        if self._last_ts is None and self._broken:  # no finite stamp before: no gap to
            self._rate_points.clear()                # measure, but a new segment
            self._seg_n = 0
            self._reset()
        cuts = _cuts(ts, self._last_ts, self._newest_ts, 1.0 / self.sfreq, self.max_jitter)
        if self._broken and self._last_ts is not None and (not cuts or cuts[0] != 0):
            cuts.insert(0, 0)
        self._broken = False
        bounds = [*cuts, ts.size] if cuts and cuts[0] == 0 else [0, *cuts, ts.size]
        for a, b in zip(bounds[:-1], bounds[1:]):
            if a in cuts:
                before = self._last_ts if a == 0 and self._last_ts is not None \
                    else float(ts[a - 1])
                self._gap(before, float(ts[a]))
            self._measure_rate(ts[a:b])
            self._segment_data(x[:, a:b], ts[a:b], origin)
        self._last_ts = float(ts[-1])
        last = bounds[-2]
        newest = float(ts[last:].max())
        self._newest_ts = newest if last in cuts else max(self._newest_ts, newest)

    def _segment_data(self, x: np.ndarray, ts: np.ndarray, origin: float) -> None:
        if self.quality is None:
            self._feed(x, ts, origin)
            return
        flags = self.quality.update(x)
        if not flags.any:
            if self._in_bad:
                self._end_bad()
            self._feed(x, ts, origin)
            return
        bad = flags.bad
        edges = np.flatnonzero(np.diff(bad.astype(np.int8))) + 1
        for a, b in zip([0, *edges.tolist()], [*edges.tolist(), bad.size]):
            if bad[a]:
                self.stats.n_bad_samples += b - a
                if not self._in_bad:
                    self._in_bad = True
                    self.stats.n_bad_spans += 1
                    logger.warning("OnlineRunner: bad channels %s at %.3f s; decisions "
                                   "held", flags.reasons, ts[a])
                    self._event("bci.quality", dict(flags.reasons), float(ts[a]))
            else:
                if self._in_bad:
                    self._end_bad()
                self._feed(x[:, a:b], ts[a:b], origin)

    def _end_bad(self) -> None:
        self._in_bad = False
        self._reset()

    def _feed(self, x: np.ndarray, ts: np.ndarray, origin: float) -> None:
        i0, n = self._n_fed, ts.size
        pos = (i0 + np.arange(n)) % self._cap
        self._ring[pos] = ts
        events = self._due_events(i0, i0 + n, ts)
        decisions = self.detector.update(x, events or None)
        self._n_fed = i0 + n
        for d in decisions:
            self._publish(d, origin)

    # ------------------------------------------------------------------ markers
    def _ordered_stamps(self, end: int) -> tuple[int, np.ndarray]:
        first = max(0, end - self._cap)
        pos = np.arange(first, end) % self._cap
        return first, self._ring[pos]

    def _due_events(self, start: int, end: int, ts: np.ndarray) -> list[StreamEvent]:
        if not self._markers_back and time.monotonic() >= self._next_marker_try:
            self._markers_back = self._reconnect_markers()
        if self.markers is not None:
            new = self.markers.read(timeout=0.0)
            if new:
                self._pending.extend(new)
                if len(self._pending) > 100_000:  # a marker flood must not eat memory
                    self._pending = self._pending[-100_000:]
        if not self._pending:
            return []
        half = 0.5 / self.sfreq
        newest = ts[-1]
        due = [m for m in self._pending if m.timestamp <= newest + half]
        if not due:
            return []
        self._pending = [m for m in self._pending if m.timestamp > newest + half]
        first, stamps = self._ordered_stamps(end)
        late_limit = start - int(round(self.max_marker_delay * self.sfreq))
        events = []
        for m in due:
            j = int(np.searchsorted(stamps, m.timestamp))
            if j == 0 and m.timestamp < stamps[0] - half - self.max_jitter:
                self._drop_marker(m, "before the stream", "is before the current stretch of "
                                  f"stream (at {m.timestamp:.3f} s)")
                continue
            j = min(j, stamps.size - 1)
            if j > 0 and abs(stamps[j - 1] - m.timestamp) <= abs(stamps[j] - m.timestamp):
                j -= 1
            if abs(stamps[j] - m.timestamp) > half + self.max_jitter:
                # its sample was in a gap or withheld
                self._drop_marker(m, "no sample", f"at {m.timestamp:.3f} s falls on no "
                                  "sample fed to the detector")
                continue
            sample = first + j
            if sample < late_limit:
                self._drop_marker(m, "late", f"arrived {(start - sample) / self.sfreq:.3f} "
                                  "s after its sample")
                continue
            event = StreamEvent(sample, m.code)
            events.append(event)
            self.stats.n_markers += 1
            self.bus.publish("bci.marker", event, time=m.timestamp)
        return events

    def _drop_marker(self, m: Marker, why: str, what: str) -> None:
        """A marker the detector never gets: counted, logged, and published as
        ``"bci.marker_dropped"`` (a recorder keeps it, so a replay drops it too: the
        replayed markers all come in time, the live one came too late)."""
        self.stats.n_late_markers += 1
        logger.warning("OnlineRunner: marker %r %s; dropped", m.code, what)
        self.bus.publish("bci.marker_dropped", {"timestamp": float(m.timestamp),
                                                "code": m.code, "why": why},
                         time=float(m.timestamp))

    # ------------------------------------------------------------------ decisions
    def _publish(self, d: Decision, origin: float) -> None:
        stats = self.stats
        if not self._rate_ok:  # rate unknown or off the declared one
            stats.n_withheld += 1
            return
        stats.n_decisions += 1
        if d.confident and d.label is not None:
            stats.n_confident += 1
        idx = int(round(d.time * self.sfreq))
        stamp = math.nan
        if max(0, self._n_fed - self._cap) <= idx < self._n_fed:
            stamp = float(self._ring[idx % self._cap])
        ref = origin
        if self._stamped and math.isfinite(stamp):
            ref = min(stamp, origin)
        live = LiveDecision(d.label, d.scores, d.time, d.confident, timestamp=stamp,
                            origin=ref, segment=self._segment, arrival=origin)
        self.bus.publish(self.topic, live, time=stamp if math.isfinite(stamp) else None)

    def _deliver(self, event) -> None:
        live: LiveDecision = event.payload
        latency = self._clock() - live.origin
        self.stats.record_latency(latency)
        self.stats.n_delivered += 1
        if self.on_decision is not None:
            self.on_decision(replace(live, latency=latency))


def _cuts(ts: np.ndarray, last: float | None, newest: float, step: float,
          tol: float) -> list[int]:
    """Indices of ``ts`` that start a new segment: a jump of more than ``step + tol``
    forward from the previous stamp, or a stamp more than ``tol`` before the newest one
    of its segment (the clock went back: jitter of up to ``tol`` is tolerated, a
    steadily falling clock is not)."""
    prev = np.concatenate([[np.nan if last is None else last], ts[:-1]])
    peak = np.maximum.accumulate(np.concatenate([[newest], ts]))[:-1]
    bad = (ts - prev > step + tol) | (ts < peak - tol)
    if not bad.any():
        return []
    cuts = []
    for i in range(ts.size):  # rare: the running maximum restarts at every cut
        if (ts[i] - prev[i] > step + tol) or ts[i] < newest - tol:
            cuts.append(i)
            newest = ts[i]
        newest = max(newest, ts[i])
    return cuts


def run(source, detector, on_decision: Callable | None = None, *,
        duration: float | None = None, max_decisions: int | None = None,
        max_samples: int | None = None, **kwargs) -> RunStats:
    """Run ``detector`` on ``source`` until stopped; see :class:`OnlineRunner`.

    Keyword arguments other than the limits go to :class:`OnlineRunner`.
    """
    with OnlineRunner(source, detector, on_decision, **kwargs) as runner:
        return runner.run(duration=duration, max_decisions=max_decisions,
                          max_samples=max_samples)
