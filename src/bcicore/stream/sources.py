"""Sources of continuous EEG and of markers: arrays in memory and live LSL streams.

Every EEG source has one interface (:class:`bcicore.protocols.Source`)::

    chunk, timestamps = source.read(timeout)   # (n_channels, n) float64, (n,) seconds
    source.sfreq, source.ch_names, source.close()   # and ``with source: ...``

``read`` returns the next samples in order, each exactly once, with the time stamp at
which each sample was acquired; it returns an empty chunk ``(n_channels, 0)`` when
nothing arrived within ``timeout`` seconds, and raises
:class:`~bcicore.errors.StreamTimeoutError` when a live stream has sent nothing for
its ``stall_timeout`` (the runner then reconnects). Sources that can tell "now" on the
clock of their time stamps have a ``clock`` attribute (a callable), which the runner
uses to measure end-to-end latency.

Marker sources (:class:`ArrayMarkerSource`, :class:`LSLMarkerSource`) return
``list[Marker]``: the time stamp (same clock as the EEG after LSL's time correction)
and the code (a P300 stimulus code, a cue). The runner maps each time stamp onto the
index of the EEG sample acquired at that time.
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Callable, Collection, Hashable, Mapping
from typing import Any, NamedTuple

import numpy as np

from .._validation import as_array, as_list, check_int, check_positive
from ..errors import StreamTimeoutError, ValidationError

__all__ = ["Marker", "parse_marker", "ArraySource", "ArrayMarkerSource", "LSLSource",
           "LSLMarkerSource", "describe_stream"]

logger = logging.getLogger(__name__)

_INT = re.compile(r"^[+-]?\d+$")


class Marker(NamedTuple):
    """One marker: when it happened and what.

    Attributes
    ----------
    timestamp : float
        Seconds on the EEG source's clock (LSL: the local clock after time correction).
    code : hashable
        E.g. the P300 stimulus code of the flashed row/column, or a cue name.
    """

    timestamp: float
    code: Hashable


def parse_marker(value: Any, codes: Mapping | Collection | None = None) -> Hashable | None:
    """The code of one marker value, or None when ``codes`` does not know it.

    Strings holding an integer (``"3"``, as BCI2000 and most stimulus programs send
    them) become ``int``; integral numbers become ``int``; other strings are kept.

    Parameters
    ----------
    value : str, number or one-element sequence
        A marker sample as it came off the stream.
    codes : mapping or collection, optional
        A mapping ``marker -> code`` (looked up with the parsed and the raw value), or
        the collection of accepted codes; None accepts every code.
    """
    if isinstance(value, np.ndarray):
        value = value.ravel()[0] if value.size == 1 else None
    elif isinstance(value, list | tuple) and len(value) == 1:
        value = value[0]
    raw = value
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, str):
        text = value.strip()
        code: Hashable = int(text) if _INT.match(text) else text
    elif isinstance(value, bool | np.bool_):
        code = int(value)
    elif isinstance(value, int | np.integer):
        code = int(value)
    elif isinstance(value, float | np.floating) and math.isfinite(value):
        code = int(value) if float(value).is_integer() else float(value)
    else:
        return None
    if codes is None:
        return code
    if isinstance(codes, Mapping):
        for key in (code, raw):
            try:
                if key in codes:
                    return codes[key]
            except TypeError:  # an unhashable raw value
                continue
        return None
    return code if code in codes else None


def _check_clock(clock) -> Callable[[], float]:
    if not callable(clock):
        raise ValidationError("clock", "a callable returning seconds", clock)
    return clock


def _as_data(data, sfreq, ch_names) -> tuple[np.ndarray, float, list[str]]:
    """``data`` (array or mne Raw) as float64 ``(n_channels, n)``, its rate and names."""
    if hasattr(data, "get_data") and hasattr(data, "info"):  # mne.io.Raw
        raw_sfreq = float(data.info["sfreq"])
        if sfreq is not None and not math.isclose(float(sfreq), raw_sfreq):
            raise ValidationError("sfreq", f"None or the Raw's {raw_sfreq} Hz", sfreq)
        names = list(data.ch_names) if ch_names is None else ch_names
        arr = np.asarray(data.get_data(), dtype=np.float64)
        sfreq = raw_sfreq
    else:
        if sfreq is None:
            raise ValidationError("sfreq", "the sampling rate in Hz of an array source",
                                  None)
        arr = as_array(data, "data")
        if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating)
                                       or np.issubdtype(arr.dtype, np.integer)):
            raise ValidationError("data", "a real numeric array", str(arr.dtype))
        if arr.ndim != 2:
            raise ValidationError("data", "a 2-D array (n_channels, n_samples)", arr.shape)
        arr = arr.astype(np.float64, copy=False)
        names = ch_names
    sfreq = check_positive(sfreq, "sfreq")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValidationError("data", "at least 1 channel and 1 sample", arr.shape)
    if names is None:
        names = [f"ch{i + 1}" for i in range(arr.shape[0])]
    names = [str(n) for n in names]
    if len(names) != arr.shape[0]:
        raise ValidationError("ch_names", f"{arr.shape[0]} names (one per row)", len(names))
    return arr, sfreq, names


class ArraySource:
    """Stream an array or an ``mne.io.Raw`` in chunks, optionally paced in real time.

    Parameters
    ----------
    data : array ``(n_channels, n_samples)`` or mne.io.Raw
        The signal (a Raw gives its ``sfreq`` and channel names). Non-finite samples are
        streamed as they are: catching them is the consumer's job.
    sfreq : float, optional
        Sampling rate in Hz (required for arrays).
    ch_names : list of str, optional
    chunk_size : int
        Samples per :meth:`read`.
    realtime : bool
        Pace reads so that sample ``i`` is delivered no earlier than ``i / sfreq``
        seconds after the first read (as an amplifier would); time stamps are then on
        ``clock``. Otherwise reads return at once and time stamps are
        ``start_time + i / sfreq``.
    start_time : float
        Time stamp of sample 0 when not ``realtime``.
    timestamps : array ``(n_samples,)``, optional
        Explicit time stamps (e.g. to replay a recording's own, gaps included); not
        with ``realtime`` or ``n_repeat > 1``.
    n_repeat : int or inf
        Passes over the data; time stamps run on across passes (the data restarts, the
        clock does not), so one recording can stand for an hour of stream.
    clock : callable
        Seconds, monotonic; the pacing clock.

    Attributes
    ----------
    position : int
        Samples delivered so far.
    ended : bool
        True once every pass was delivered (or after :meth:`close`).
    """

    def __init__(self, data, sfreq: float | None = None, *, ch_names=None,
                 chunk_size: int = 32, realtime: bool = False, start_time: float = 0.0,
                 timestamps=None, n_repeat: float = 1,
                 clock: Callable[[], float] = time.perf_counter):
        self._data, self.sfreq, self.ch_names = _as_data(data, sfreq, ch_names)
        self.chunk_size = check_int(chunk_size, "chunk_size")
        self.realtime = bool(realtime)
        if not (isinstance(start_time, int | float) and math.isfinite(start_time)):
            raise ValidationError("start_time", "a finite time in seconds", start_time)
        self.start_time = float(start_time)
        if n_repeat != math.inf:
            n_repeat = check_int(n_repeat, "n_repeat")
        self.n_repeat = n_repeat
        self._clock = _check_clock(clock)
        n = self._data.shape[1]
        if timestamps is not None:
            ts = as_array(timestamps, "timestamps", np.float64)
            if ts.shape != (n,) or not np.all(np.isfinite(ts)):
                raise ValidationError("timestamps", f"{n} finite times (one per sample)",
                                      ts.shape)
            if realtime or n_repeat != 1:
                raise ValidationError("timestamps", "None with realtime or n_repeat > 1",
                                      "explicit time stamps")
            self._timestamps: np.ndarray | None = ts
        else:
            self._timestamps = None
        self.position = 0
        self.ended = False
        self._t0: float | None = None

    @property
    def n_channels(self) -> int:
        return int(self._data.shape[0])

    @property
    def clock(self) -> Callable[[], float] | None:
        """``now`` on the clock of the time stamps (only when paced in real time)."""
        return self._clock if self.realtime else None

    @property
    def total_samples(self) -> float:
        """Samples over all passes (inf for endless repetition)."""
        return self._data.shape[1] * self.n_repeat

    def timestamp_of(self, index) -> np.ndarray:
        """Time stamps of absolute sample indices (across passes)."""
        index = np.asarray(index)
        if self._timestamps is not None:
            return self._timestamps[index]
        origin = self._t0 if self.realtime else self.start_time
        if origin is None:  # realtime and not started: the clock starts at the first read
            origin = self._clock()
            self._t0 = origin
        return origin + index / self.sfreq

    def read(self, timeout: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The next chunk and its time stamps (empty when ended or not yet due)."""
        n = self._data.shape[1]
        if self.ended or self.position >= self.total_samples:
            self.ended = True
            return np.zeros((self.n_channels, 0)), np.zeros(0)
        start = self.position
        offset = start % n
        k = min(self.chunk_size, n - offset)  # a chunk never straddles two passes
        if self.realtime:
            if self._t0 is None:
                self._t0 = self._clock()
            due = self._t0 + (start + k - 1) / self.sfreq
            wait = due - self._clock()
            if wait > 0:
                if timeout is not None and wait > timeout:
                    time.sleep(max(0.0, timeout))
                    return np.zeros((self.n_channels, 0)), np.zeros(0)
                time.sleep(wait)
        chunk = self._data[:, offset:offset + k].copy()
        stamps = self.timestamp_of(np.arange(start, start + k))
        self.position += k
        if self.position >= self.total_samples:
            self.ended = True
        return chunk, stamps

    def marker_source(self, samples, codes) -> ArrayMarkerSource:
        """Markers at sample indices of one pass, delivered as their samples are read."""
        return ArrayMarkerSource(self, samples, codes)

    def close(self) -> None:
        """Stop streaming (idempotent)."""
        self.ended = True

    def __enter__(self) -> ArraySource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"ArraySource({self.n_channels} channels, {self.sfreq:g} Hz, "
                f"{self._data.shape[1]} samples x {self.n_repeat}, "
                f"realtime={self.realtime})")


class ArrayMarkerSource:
    """Markers at known sample indices of an :class:`ArraySource`, on its clock.

    A marker is returned by :meth:`read` once the EEG source has delivered its sample
    (every pass, when the source repeats), with that sample's time stamp.

    Parameters
    ----------
    source : ArraySource
    samples : array of int
        Sample index of each marker within one pass of the data.
    codes : sequence
        Code of each marker.
    """

    def __init__(self, source: ArraySource, samples, codes):
        if not isinstance(source, ArraySource):
            raise ValidationError("source", "an ArraySource", type(source).__name__)
        s = as_array(samples, "samples")
        if s.ndim != 1 or not np.issubdtype(s.dtype, np.integer):
            raise ValidationError("samples", "a 1-D array of integer sample indices",
                                  getattr(s, "dtype", s))
        n = source._data.shape[1]
        if s.size and (s.min() < 0 or s.max() >= n):
            raise ValidationError("samples", f"indices in [0, {n})", (int(s.min()),
                                                                      int(s.max())))
        codes = as_list(codes, "codes", "a sequence of marker codes")
        if len(codes) != s.size:
            raise ValidationError("codes", f"{s.size} codes (one per sample index)",
                                  len(codes))
        order = np.argsort(s, kind="stable")
        self.source = source
        self._samples = s[order].astype(np.int64)
        self._codes = [codes[i] for i in order]
        self._next = 0  # index into the infinite sequence pass * n_markers + k

    def read(self, timeout: float | None = 0.0) -> list[Marker]:
        """Markers whose sample the EEG source has delivered since the last call."""
        m = self._samples.size
        if m == 0:
            return []
        n = self.source._data.shape[1]
        out = []
        while True:
            p, k = divmod(self._next, m)
            index = p * n + int(self._samples[k])
            if index >= self.source.position:
                break
            ts = float(self.source.timestamp_of(index))
            out.append(Marker(ts, self._codes[k]))
            self._next += 1
        return out

    def close(self) -> None:
        """Nothing to release."""


# ---------------------------------------------------------------------------------------
# LSL


def lsl_module():
    """``mne_lsl.lsl`` (the optional ``lsl`` extra); ImportError saying how to install it."""
    try:
        from mne_lsl import lsl
    except ImportError as exc:  # the optional extra
        raise ImportError("live LSL streams need mne-lsl: pip install 'bcicore[lsl]'") \
            from exc
    return lsl


def describe_stream(name=None, stype=None, source_id=None) -> str:
    """``name='X', type='EEG', source_id='Y'`` for messages (only the given fields)."""
    parts = [f"{key}={value!r}" for key, value in
             (("name", name), ("type", stype), ("source_id", source_id)) if value]
    return ", ".join(parts) or "any stream"


def _resolve_one(timeout: float, name, stype, source_id, kind: str):
    """The one stream matching the identifiers; raises naming what was looked for."""
    lsl = lsl_module()
    desc = describe_stream(name, stype, source_id)
    infos = lsl.resolve_streams(timeout=timeout, name=name, stype=stype,
                                source_id=source_id)
    if not infos:
        raise StreamTimeoutError(f"no LSL {kind} stream {desc} appeared within "
                                 f"{timeout:g} s")
    if len(infos) > 1:
        raise ValidationError("name", f"identifiers that match one {kind} stream ({desc})",
                              [(i.name, i.stype, i.source_id) for i in infos])
    return infos[0]


class LSLSource:
    """A live EEG stream: an LSL inlet through ``mne_lsl.stream.StreamLSL``.

    Parameters
    ----------
    name, stype, source_id : str, optional
        Identify the stream (at least one; together they must match one stream).
    timeout : float
        Seconds to wait for the stream to appear at connection; a stream that never
        appears raises :class:`~bcicore.errors.StreamTimeoutError` naming it.
    stall_timeout : float
        Seconds without a new sample after which :meth:`read` raises
        :class:`~bcicore.errors.StreamTimeoutError` (call :meth:`reconnect`).
    bufsize : float
        Seconds the StreamLSL ring buffer holds; a consumer slower than that loses
        samples, which shows as a gap in the time stamps.
    processing_flags : sequence of str
        LSL post-processing. ``"clocksync"`` (default) adds LSL's time correction, so
        time stamps are on this machine's :func:`mne_lsl.lsl.local_clock` like those of
        the marker stream. ``"dejitter"`` is left out on purpose: it smooths the time
        stamps over seconds and would hide gaps.
    poll : float
        Seconds between polls of the inlet by the acquisition thread and by :meth:`read`.

    Attributes
    ----------
    sfreq : float
    ch_names : list of str
    rails : (float, float) or None
        The dtype limits of an integer stream (saturated converter codes).
    n_reconnects : int
    """

    def __init__(self, name: str | None = None, *, stype: str | None = None,
                 source_id: str | None = None, timeout: float = 5.0,
                 stall_timeout: float = 2.0, bufsize: float = 10.0,
                 processing_flags=("clocksync",), poll: float = 0.001):
        if not any((name, stype, source_id)):
            raise ValidationError("name", "a stream name, type or source_id", None)
        for arg, value in (("name", name), ("stype", stype), ("source_id", source_id)):
            if value is not None and not isinstance(value, str):
                raise ValidationError(arg, "a string", value)
        self.name, self.stype, self.source_id = name, stype, source_id
        self.stall_timeout = check_positive(stall_timeout, "stall_timeout")
        self.bufsize = check_positive(bufsize, "bufsize")
        self.poll = check_positive(poll, "poll")
        flags = list(processing_flags or ())
        if "dejitter" in flags:
            logger.warning("LSLSource: 'dejitter' smooths time stamps and hides gaps")
        self.processing_flags = flags
        self.clock = lsl_module().local_clock
        self.sfreq = math.nan
        self.ch_names: list[str] = []
        self.rails: tuple[float, float] | None = None
        self.n_reconnects = 0
        self._stream: Any = None
        self.connect(check_positive(timeout, "timeout"))

    @property
    def description(self) -> str:
        return describe_stream(self.name, self.stype, self.source_id)

    @property
    def connected(self) -> bool:
        return self._stream is not None and self._stream.connected

    def connect(self, timeout: float = 5.0, open_timeout: float | None = None) -> LSLSource:
        """Find the stream and open it (a second call after :meth:`close` reopens).

        ``timeout`` bounds the search for the stream; ``open_timeout`` (default: at least
        3 s) bounds opening the inlet and the first time-correction estimate, which
        take about 1.2 s on loopback (mne-lsl 1.14).
        """
        from mne_lsl.stream import StreamLSL

        info = _resolve_one(timeout, self.name, self.stype, self.source_id, "EEG")
        timeout = max(timeout, 3.0) if open_timeout is None else open_timeout
        if info.dtype == "string" or not info.sfreq > 0:
            raise ValidationError("stream", "a regularly sampled numeric EEG stream",
                                  f"{self.description}: dtype {info.dtype}, "
                                  f"{info.sfreq} Hz (a marker stream? use LSLMarkerSource)")
        stream = StreamLSL(self.bufsize, name=info.name, stype=info.stype,
                           source_id=info.source_id)
        try:
            stream.connect(acquisition_delay=self.poll,
                           processing_flags=self.processing_flags or None, timeout=timeout)
        except (RuntimeError, TimeoutError) as exc:
            raise StreamTimeoutError(f"LSL EEG stream {self.description} could not be "
                                     f"opened within {timeout:g} s ({exc})") from None
        sfreq, names = float(stream.info["sfreq"]), list(stream.ch_names)
        if self.ch_names and (sfreq != self.sfreq or names != self.ch_names):
            stream.disconnect()
            raise ValidationError(
                "stream", f"{self.description} back with {self.sfreq:g} Hz and "
                f"{len(self.ch_names)} channels", f"{sfreq:g} Hz and {len(names)} channels")
        self.sfreq, self.ch_names = sfreq, names
        dtype = np.dtype(stream.dtype)
        self.rails = ((float(np.iinfo(dtype).min), float(np.iinfo(dtype).max))
                      if np.issubdtype(dtype, np.integer) else None)
        self._stream = stream
        self._last_ts: float | None = None
        self._last_data = time.monotonic()
        return self

    def read(self, timeout: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """New samples since the last read, in order, with their LSL time stamps.

        Returns an empty chunk after ``timeout`` seconds without samples; raises
        :class:`~bcicore.errors.StreamTimeoutError` once nothing arrived for
        ``stall_timeout`` seconds or the inlet was lost.
        """
        if self._stream is None:
            raise StreamTimeoutError(f"LSL EEG stream {self.description} is not connected")
        start = time.monotonic()
        while True:
            stream = self._stream
            if not stream.connected:  # the acquisition thread gave up on the inlet
                raise StreamTimeoutError(f"LSL EEG stream {self.description} was lost")
            n = stream.n_new_samples
            if n:
                chunk, stamps = self._fetch(stream, n)
                if stamps.size:
                    self._last_data = time.monotonic()
                    return chunk, stamps
            now = time.monotonic()
            if now - self._last_data > self.stall_timeout:
                raise StreamTimeoutError(
                    f"LSL EEG stream {self.description} sent nothing for "
                    f"{now - self._last_data:.1f} s (stall_timeout={self.stall_timeout:g} s)")
            if timeout is not None and now - start >= timeout:
                return np.zeros((len(self.ch_names), 0)), np.zeros(0)
            time.sleep(self.poll)

    def _fetch(self, stream, n: int) -> tuple[np.ndarray, np.ndarray]:
        # get_data hands out the newest samples and resets the new-sample count; samples
        # that arrived between reading the count and the call are caught by the time
        # stamps (everything newer than the last one returned).
        margin = 2 * n + 64
        data, stamps = stream.get_data(winsize=margin / self.sfreq)
        if self._last_ts is None:
            keep = slice(max(0, stamps.size - n), None)
        else:
            first = int(np.searchsorted(stamps, self._last_ts, side="right"))
            if first == 0 and stamps.size >= margin:  # more arrived: take the whole buffer
                data, stamps = stream.get_data()
                first = int(np.searchsorted(stamps, self._last_ts, side="right"))
            keep = slice(first, None)
        data, stamps = data[:, keep], stamps[keep]
        valid = stamps > 0  # slots of the buffer never written hold time stamp 0
        if not valid.all():
            data, stamps = data[:, valid], stamps[valid]
        if stamps.size:
            self._last_ts = float(stamps[-1])
        return np.asarray(data, dtype=np.float64), np.asarray(stamps, dtype=np.float64)

    def reconnect(self, timeout: float = 0.5) -> bool:
        """Drop the inlet and open the stream again if it is back; False if not yet.

        ``timeout`` bounds the search; opening a stream that is back takes about 1.2 s.
        """
        self._disconnect()
        try:
            self.connect(timeout)
        except StreamTimeoutError as exc:
            logger.debug("LSLSource: %s", exc)
            return False
        self.n_reconnects += 1
        return True

    def _disconnect(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            try:
                stream.disconnect()
            except Exception as exc:  # a half-dead inlet must not stop the reconnect
                logger.debug("LSLSource: disconnect of %s failed: %s", self.description, exc)

    def close(self) -> None:
        """Disconnect (idempotent)."""
        self._disconnect()

    def __enter__(self) -> LSLSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "connected" if self.connected else "closed"
        return f"LSLSource({self.description}, {self.sfreq:g} Hz, {state})"


class LSLMarkerSource:
    """A live LSL marker stream (string or numeric codes) as timestamped markers.

    Parameters
    ----------
    name, stype, source_id : str, optional
        Identify the marker stream.
    codes : mapping or collection, optional
        Known codes (see :func:`parse_marker`); markers with other codes are logged and
        ignored (counted in ``n_unknown``).
    timeout : float
        Seconds to wait for the stream at connection.
    processing_flags : sequence of str
        ``"clocksync"`` (default): LSL's time correction maps the sender's clock to this
        machine's, as for the EEG stream, so markers land on the right samples when the
        stimulus program runs on another computer.

    Attributes
    ----------
    n_markers, n_unknown : int
        Markers returned, and markers ignored for an unknown code.
    """

    def __init__(self, name: str | None = None, *, stype: str | None = None,
                 source_id: str | None = None, codes=None, timeout: float = 5.0,
                 processing_flags=("clocksync",)):
        if not any((name, stype, source_id)):
            raise ValidationError("name", "a marker stream name, type or source_id", None)
        self.name, self.stype, self.source_id = name, stype, source_id
        self.codes = codes
        self.processing_flags = list(processing_flags or ())
        self.n_markers = 0
        self.n_unknown = 0
        self.n_reconnects = 0
        self.time_correction = math.nan  # LSL's estimate at connection (s)
        self._inlet: Any = None
        self.connect(check_positive(timeout, "timeout"))

    @property
    def description(self) -> str:
        return describe_stream(self.name, self.stype, self.source_id)

    def connect(self, timeout: float = 5.0, wait: bool = True) -> LSLMarkerSource:
        """Find the marker stream and open an inlet on it.

        With ``wait`` the inlet is opened and the first time-correction estimate made
        before returning (about 0.6 s on loopback); without, the inlet subscribes at once
        and markers flow as soon as LSL has the estimate (used when reconnecting, so that
        no marker of a restarted sender is missed while the EEG inlet opens).
        """
        lsl = lsl_module()
        info = _resolve_one(timeout, self.name, self.stype, self.source_id, "marker")
        inlet = lsl.StreamInlet(info, processing_flags=self.processing_flags or None)
        if wait:
            open_timeout = max(timeout, 3.0)
            try:
                inlet.open_stream(timeout=open_timeout)
                self.time_correction = float(inlet.time_correction(timeout=open_timeout))
            except (RuntimeError, TimeoutError) as exc:
                raise StreamTimeoutError(f"LSL marker stream {self.description} could not "
                                         f"be opened within {open_timeout:g} s ({exc})") \
                    from None
        # one-hot encodings (e.g. mne-lsl's player default): the channel names are codes;
        # they are in the full stream description, which the inlet fetches (lazily after
        # a reconnect, so the subscription is not delayed)
        self._onehot = (info.dtype != "string" and info.n_channels > 1)
        self._names = None
        if self._onehot and wait:
            self._names = inlet.get_sinfo(timeout=max(timeout, 3.0)).get_channel_names()
        self._uid = info.uid
        self._inlet = inlet
        return self

    def read(self, timeout: float | None = 0.0) -> list[Marker]:
        """Markers received since the last call (waits up to ``timeout`` for one)."""
        if self._inlet is None:
            return []
        try:
            data, stamps = self._inlet.pull_chunk(timeout=0.0 if timeout is None
                                                  else timeout)
        except Exception as exc:  # a lost inlet: the runner reconnects with the EEG
            logger.warning("LSLMarkerSource %s: %s", self.description, exc)
            return []
        out = []
        if self._onehot and self._names is None and len(stamps):
            self._names = self._inlet.get_sinfo(timeout=3.0).get_channel_names()
        for value, ts in zip(data, np.asarray(stamps, dtype=np.float64).tolist()):
            if self._onehot:
                hot = np.flatnonzero(np.asarray(value) != 0)
                value = self._names[hot[0]] if hot.size and self._names else None
            code = parse_marker(value, self.codes)
            if code is None:
                self.n_unknown += 1
                logger.warning("LSLMarkerSource %s: marker %r at %.3f s is not a known "
                               "code; ignored", self.description, value, ts)
                continue
            out.append(Marker(ts, code))
        self.n_markers += len(out)
        return out

    def reconnect(self, timeout: float = 0.5) -> bool:
        """Make sure the inlet is on the live marker stream; False if it is not back yet.

        An inlet still on the same outlet (same LSL uid) is kept; a restarted sender gets
        a new inlet, subscribed at once.
        """
        try:
            info = _resolve_one(timeout, self.name, self.stype, self.source_id, "marker")
        except StreamTimeoutError:
            return False
        if self._inlet is not None and info.uid == getattr(self, "_uid", None):
            return True
        self.close()
        try:
            self.connect(timeout, wait=False)
        except StreamTimeoutError:
            return False
        self.n_reconnects += 1
        return True

    def close(self) -> None:
        """Close the inlet (idempotent)."""
        inlet, self._inlet = self._inlet, None
        if inlet is not None:
            try:
                inlet.close_stream()
            except Exception as exc:
                logger.debug("LSLMarkerSource: close of %s failed: %s", self.description, exc)

    def __enter__(self) -> LSLMarkerSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
