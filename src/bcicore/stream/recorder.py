"""Record a live session as it arrives: EEG + markers to FIF, event streams to JSON lines.

:class:`Recorder` writes one folder::

    recording.json          sidecar: stream, sfreq, channels, units, software, protocol,
                            start time, segments, status ("recording" / "closed")
    eeg_000_raw.fif ...     the EEG in rolling segments of ``segment_length`` seconds,
                            each a complete FIF file (volts, annotations = markers, gaps)
    eeg_times.f8            every sample's source time stamp (float64, little-endian)
    eeg_chunks.i8           samples recorded at the end of every chunk (int64): how the
                            live reader got them, so that a replay feeds the same chunks
    markers.jsonl           every marker as it arrived: time stamp, code, arrival time,
                            ``fed``: the samples recorded when it came
    events/NAME.jsonl       optional event streams (decisions, selections, commands,
                            poses), one JSON object a line

Nothing waits for the end: a background thread rewrites the current segment (all of its
samples and annotations, to a temporary file then atomically renamed over the old one)
every ``flush_interval`` seconds, and JSON lines go to the OS as they are written. So a
Ctrl-C, a killed process or a killed amplifier loses at most the last flush interval
(plus one write): everything before is on disk and each segment opens with
:func:`mne.io.read_raw_fif`. :func:`read_recording` joins the segments into one Raw.

Feed it from the live path with :meth:`Recorder.tee` / :meth:`Recorder.tee_markers`,
which wrap a source so that every chunk the runner reads is recorded first::

    with Recorder.for_source("runs/s01", source, protocol={"paradigm": "ssvep"}) as rec:
        runner = OnlineRunner(rec.tee(source), detector, markers=rec.tee_markers(markers))
        rec.attach(runner.bus, {"bci.decision": "decisions"})
        runner.run(duration=600)
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import math
import os
import platform
import shutil
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .._validation import as_array, check_positive
from ..errors import ValidationError
from .recording import (
    CHUNKS,
    FORMAT,
    GAP,
    MARKERS,
    SIDECAR,
    TIMES,
    read_events,
    read_markers,
    read_recording,
    read_timestamps,
    segment_name,
    valid_name,
)
from .sources import Marker

__all__ = ["Recorder", "RecordingSource", "RecordingMarkerSource", "read_recording",
           "read_timestamps", "read_markers", "read_events"]

logger = logging.getLogger(__name__)

def _jsonable(obj: Any) -> Any:
    """Payloads of event streams as JSON values (dataclasses, arrays, numpy scalars)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    elif hasattr(obj, "_asdict"):  # NamedTuple
        obj = obj._asdict()
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, list | tuple | set | frozenset):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    return repr(obj)


def _write_atomic(path: Path, text: str, fsync: bool) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())
    os.replace(tmp, path)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class _Segment:
    """Samples, time stamps and annotations of one FIF segment (preallocated)."""

    def __init__(self, index: int, first: int, n_channels: int, capacity: int):
        self.index, self.first = index, first
        self.data = np.empty((n_channels, capacity))
        self.times = np.empty(capacity)
        self.n = 0
        self.annotations: list[tuple[int, float, str]] = []  # (sample, duration, text)
        self.written = -1  # samples (+ annotations) in the file on disk
        self.written_ann = 0
        self.final = False

    @property
    def dirty(self) -> bool:
        return self.n != self.written or len(self.annotations) != self.written_ann


class Recorder:
    """Record EEG, markers and event streams to a folder, flushed as they arrive.

    Parameters
    ----------
    folder : str or Path
        Created if missing; must not already hold a recording. Checked before anything
        is recorded: creatable, writable and with ``min_free`` bytes free (plus room
        for ``expected_duration``), else :class:`~bcicore.errors.ValidationError`.
    sfreq : float
        Sampling rate of the EEG in Hz.
    ch_names : sequence of str
        Channel names (the montage a saved decoder is checked against).
    stream_name : str
        Name of the EEG stream (LSL name, BrainFlow board), for the sidecar.
    protocol : mapping, optional
        What was run (paradigm, classes, trial timing, ...): stored in the sidecar.
    ch_types : str or sequence of str
        MNE channel types (``"eeg"``; ``"misc"`` for a trigger or a bipolar channel).
    segment_length : float
        Seconds per FIF segment. Every flush rewrites the current segment: measured
        here, a full 30-s segment costs 60 ms (16 channels at 256 Hz) to 200 ms (64
        channels at 1 kHz) in the background thread, about 40 ms of it MNE's fixed cost.
    flush_interval : float
        Seconds between flushes: at most this much (plus one write) is lost on a kill.
    fmt : {"double", "single"}
        FIF sample format; double keeps the samples exactly as streamed, so the replay
        gives the decisions of the live run.
    max_jitter : float
        Seconds of time-stamp jitter tolerated before a jump counts as a gap.
        A marker is annotated on the sample whose time stamp is within half a sample
        plus ``max_jitter`` of its own; one that arrives before its sample waits for
        it, one whose sample is older than the previous segment or fell in a gap is
        only in ``markers.jsonl`` (counted in ``n_late_markers``).
    min_free : float
        Bytes that must be free on the disk at start.
    expected_duration : float, optional
        Seconds the recording is expected to last: that much EEG must fit on the disk
        too (checked at start).
    fsync : bool
        Force each flush to the disk (survives a power cut, not only a killed process).
    """

    def __init__(self, folder, *, sfreq: float, ch_names: Sequence[str],
                 stream_name: str = "EEG", protocol: Mapping | None = None,
                 ch_types: str | Sequence[str] = "eeg", segment_length: float = 30.0,
                 flush_interval: float = 1.0, fmt: str = "double",
                 max_jitter: float = 0.05,
                 min_free: float = 100e6, expected_duration: float | None = None,
                 fsync: bool = True):
        import mne

        self.sfreq = check_positive(sfreq, "sfreq")
        if isinstance(ch_names, str) or not ch_names \
                or not all(isinstance(n, str) and n for n in ch_names) \
                or len(set(ch_names)) != len(ch_names):
            raise ValidationError("ch_names", "distinct non-empty channel names", ch_names)
        self.ch_names = list(ch_names)
        types = [ch_types] * len(self.ch_names) if isinstance(ch_types, str) else \
            list(ch_types)
        if len(types) != len(self.ch_names):
            raise ValidationError("ch_types", f"{len(self.ch_names)} channel types", types)
        try:
            self._info = mne.create_info(self.ch_names, self.sfreq, types, verbose=False)
        except (ValueError, KeyError, TypeError) as exc:
            raise ValidationError("ch_types", "MNE channel types ('eeg', 'misc', ...)",
                                  f"{types} ({exc})") from None
        if fmt not in ("double", "single"):
            raise ValidationError("fmt", "'double' or 'single'", fmt)
        self.fmt = fmt
        self.segment_length = check_positive(segment_length, "segment_length")
        self.flush_interval = check_positive(flush_interval, "flush_interval")
        self.max_jitter = check_positive(max_jitter, "max_jitter")
        self.fsync = bool(fsync)
        if protocol is not None and not isinstance(protocol, Mapping):
            raise ValidationError("protocol", "a mapping (JSON object)", protocol)
        self.protocol = _jsonable(dict(protocol or {}))
        self.stream_name = str(stream_name)
        self._seg_n = max(1, int(round(self.segment_length * self.sfreq)))
        self.folder = self._prepare_folder(folder, min_free, expected_duration)
        self._meas_date = _dt.datetime.now(_dt.UTC)
        self._info.set_meas_date(self._meas_date)
        self._info["description"] = f"bcicore recording of {self.stream_name}"
        self._lock = threading.RLock()
        self._io_lock = threading.Lock()
        self._unsaved: list[_Segment] = []  # full segments not yet written as they are
        self._current = _Segment(0, 0, len(self.ch_names), self._seg_n)
        self._previous: _Segment | None = None
        self._pending: list[Marker] = []
        self._new_times: list[np.ndarray] = []
        self._new_chunks: list[int] = []  # samples recorded at each chunk's end
        self._streams: dict[str, Any] = {}
        self._subscriptions: list[Any] = []
        self.n_samples = 0
        self.n_markers = 0
        self.n_annotated = 0
        self.n_late_markers = 0
        self.gaps: list[dict] = []
        self.first_timestamp: float | None = None
        self.last_timestamp: float | None = None
        self.write_error: OSError | None = None
        self.closed = False
        self._times_fh = open(self.folder / TIMES, "ab")
        self._chunks_fh = open(self.folder / CHUNKS, "ab")
        self._markers_fh = open(self.folder / MARKERS, "a", encoding="utf-8")
        self._write_sidecar("recording")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._writer, name="bcicore-recorder",
                                        daemon=True)
        self._thread.start()

    @classmethod
    def for_source(cls, folder, source, **kwargs) -> Recorder:
        """A recorder with the sampling rate, channel names and name of ``source``."""
        name = kwargs.pop("stream_name", None) or getattr(source, "description", None) \
            or getattr(source, "name", None) or type(source).__name__
        return cls(folder, sfreq=source.sfreq, ch_names=source.ch_names,
                   stream_name=str(name), **kwargs)

    # ------------------------------------------------------------------ start checks
    def _prepare_folder(self, folder, min_free: float, expected: float | None) -> Path:
        path = Path(folder)
        if not isinstance(min_free, int | float) or min_free < 0:
            raise ValidationError("min_free", "bytes >= 0", min_free)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValidationError("folder", "a folder that can be created",
                                  f"{path} ({type(exc).__name__}: {exc.strerror or exc})") \
                from None
        if (path / SIDECAR).exists():
            raise ValidationError("folder", "a folder without a recording (a new one for "
                                  "each run)", f"{path} holds {SIDECAR}")
        probe = path / f".bcicore-write-test-{os.getpid()}"
        try:
            with open(probe, "wb") as fh:
                fh.write(b"\0" * 4096)
                fh.flush()
                os.fsync(fh.fileno())
            probe.unlink()
        except OSError as exc:
            raise ValidationError("folder", "a writable folder",
                                  f"{path} ({type(exc).__name__}: {exc.strerror or exc})") \
                from None
        need = float(min_free)
        if expected is not None:
            per_second = len(self.ch_names) * self.sfreq * (8 if self.fmt == "double" else 4)
            need += check_positive(expected, "expected_duration") * per_second * 1.1
        free = shutil.disk_usage(path).free
        if free < need:
            raise ValidationError("folder", f"a disk with at least {need / 1e6:.0f} MB free",
                                  f"{free / 1e6:.0f} MB free at {path}")
        return path

    # ------------------------------------------------------------------ input
    def write(self, chunk, timestamps) -> None:
        """Record a chunk ``(n_channels, n)`` of EEG and its source time stamps."""
        x = as_array(chunk, "chunk", np.float64)
        ts = as_array(timestamps, "timestamps", np.float64).ravel()
        if x.ndim != 2 or x.shape[0] != len(self.ch_names) or x.shape[1] != ts.size:
            raise ValidationError("chunk", f"({len(self.ch_names)}, n) samples with n "
                                  "time stamps", (x.shape, ts.shape))
        if ts.size == 0:
            return
        with self._lock:
            self._check_open()
            gaps = self._find_gaps(ts)
            pos = 0
            while pos < ts.size:
                seg = self._current
                take = min(ts.size - pos, self._seg_n - seg.n)
                seg.data[:, seg.n:seg.n + take] = x[:, pos:pos + take]
                seg.times[seg.n:seg.n + take] = ts[pos:pos + take]
                seg.n += take
                pos += take
                if seg.n == self._seg_n:
                    self._roll()
            self._new_times.append(ts.copy())
            if self.first_timestamp is None:
                self.first_timestamp = float(ts[0])
            self.last_timestamp = float(ts[-1])
            self.n_samples += ts.size
            self._new_chunks.append(self.n_samples)
            for gap in gaps:  # annotated once their sample is held
                self.gaps.append(gap)
                self._annotate(gap["sample"], GAP, 0.0)
            self._place_markers()

    def _find_gaps(self, ts: np.ndarray) -> list[dict]:
        step, tol = 1.0 / self.sfreq, self.max_jitter
        prev = self.last_timestamp
        d = np.diff(ts) if prev is None else np.diff(np.concatenate([[prev], ts]))
        at = np.flatnonzero((d > step + tol) | (d < -tol))
        offset = 0 if prev is None else 1
        gaps = []
        for i in at:
            j = int(i) + 1 - offset  # index into ts of the first sample after the gap
            before = float(ts[j - 1]) if j > 0 else float(prev)  # type: ignore[arg-type]
            sample = self.n_samples + j
            gap = {"sample": sample, "before": before, "after": float(ts[j]),
                   "n_missing": int(round((ts[j] - before) * self.sfreq)) - 1}
            gaps.append(gap)
            logger.warning("Recorder: gap of %d samples at sample %d", gap["n_missing"],
                           sample)
        return gaps

    def _roll(self) -> None:
        seg = self._current
        seg.final = True
        self._unsaved.append(seg)  # until its last samples are on disk
        self._previous = seg  # held for markers that arrive late
        self._current = _Segment(seg.index + 1, seg.first + seg.n, len(self.ch_names),
                                 self._seg_n)

    def mark(self, markers) -> None:
        """Record markers (:class:`~bcicore.stream.sources.Marker` or ``(timestamp,
        code)``): written to ``markers.jsonl`` at once, annotated on their sample."""
        if isinstance(markers, Marker):
            markers = [markers]
        items = []
        for m in markers:
            try:
                ts, code = m
                ts = float(ts)
            except (TypeError, ValueError):
                raise ValidationError("markers", "(timestamp, code) pairs", m) from None
            if not math.isfinite(ts):
                raise ValidationError("markers", "finite time stamps", ts)
            items.append(Marker(ts, code))
        if not items:
            return
        wall = time.time()
        with self._lock:
            self._check_open()
            lines = "".join(json.dumps({"timestamp": m.timestamp, "code": _jsonable(m.code),
                                        "arrival": wall, "fed": self.n_samples}) + "\n"
                            for m in items)
            self._markers_fh.write(lines)
            self._markers_fh.flush()
            self.n_markers += len(items)
            self._pending.extend(items)
            self._place_markers()

    def _place_markers(self, final: bool = False) -> None:
        if not self._pending or self.last_timestamp is None:
            return
        half = 0.5 / self.sfreq
        keep = []
        for m in self._pending:
            if m.timestamp > self.last_timestamp + half and not final:
                keep.append(m)  # its sample has not arrived yet
                continue
            sample = self._sample_of(m.timestamp)
            if sample is None:
                self.n_late_markers += 1
                logger.warning("Recorder: marker %r at %.3f s falls on no held sample; "
                               "in markers.jsonl only", m.code, m.timestamp)
                continue
            self._annotate(sample, str(m.code), 0.0)
            self.n_annotated += 1
        self._pending = keep

    def _sample_of(self, timestamp: float) -> int | None:
        """Index (from the start) of the held sample nearest to ``timestamp``."""
        held = [seg for seg in (self._previous, self._current) if seg is not None and seg.n]
        if not held or timestamp < held[0].times[0] - 0.5 / self.sfreq:
            return None  # its sample is older than the samples still held
        best: tuple[float, int] | None = None
        for seg in held:
            ts = seg.times[:seg.n]
            j = int(np.searchsorted(ts, timestamp))
            for k in (j - 1, j):
                if 0 <= k < seg.n:
                    d = abs(ts[k] - timestamp)
                    if best is None or d < best[0]:
                        best = (d, seg.first + k)
        if best is None or best[0] > 0.5 / self.sfreq + self.max_jitter:
            return None  # before the held samples, or in a gap
        return best[1]

    def _annotate(self, sample: int, text: str, duration: float) -> None:
        for seg in (self._current, self._previous):
            if seg is not None and seg.first <= sample < seg.first + max(seg.n, 1):
                seg.annotations.append((sample, duration, text))
                if seg is not self._current and seg not in self._unsaved:
                    self._unsaved.append(seg)  # a late marker: write the segment again
                return
        self.n_late_markers += 1

    def log(self, stream: str, payload: Any = None, time: float | None = None) -> None:
        """Append one event to ``events/<stream>.jsonl`` (written to the OS at once).

        ``payload`` may be a mapping, a dataclass (a Decision, a Selection), a
        NamedTuple, arrays or plain values; ``time`` is its stream time (e.g. the EEG
        time stamp a decision came from).
        """
        if not isinstance(stream, str) or not valid_name(stream):
            raise ValidationError("stream", "a name of letters, digits, '_', '.', '-'",
                                  stream)
        record = {"time": None if time is None else float(time), "wall": _time_now(),
                  "payload": _jsonable(payload)}
        line = json.dumps(record) + "\n"
        with self._lock:
            self._check_open()
            fh = self._streams.get(stream)
            if fh is None:
                (self.folder / "events").mkdir(exist_ok=True)
                fh = open(self.folder / "events" / f"{stream}.jsonl", "a", encoding="utf-8")
                self._streams[stream] = fh
            fh.write(line)
            fh.flush()

    def attach(self, bus, topics: Mapping[str, str]) -> None:
        """Log every event of ``bus`` whose topic matches a key of ``topics`` (a topic
        or pattern) to the event stream named by its value, e.g.
        ``{"bci.decision": "decisions", "menu.*": "menu"}``."""
        if not isinstance(topics, Mapping) or not topics:
            raise ValidationError("topics", "a mapping topic pattern -> stream name", topics)
        for pattern, stream in topics.items():
            if not isinstance(stream, str) or not valid_name(stream):
                raise ValidationError("topics", "stream names of letters, digits, '_'",
                                      stream)

            def handler(event, stream=stream):
                if not self.closed:
                    self.log(stream, {"topic": event.topic, "data": event.payload},
                             time=event.time)

            self._subscriptions.append(bus.subscribe(pattern, handler, policy="queue",
                                                     maxsize=100_000,
                                                     name=f"recorder.{stream}"))

    def tee(self, source) -> RecordingSource:
        """``source`` wrapped so that every chunk read is recorded first."""
        return RecordingSource(source, self)

    def tee_markers(self, markers) -> RecordingMarkerSource:
        """A marker source wrapped so that every marker read is recorded first."""
        return RecordingMarkerSource(markers, self)

    # ------------------------------------------------------------------ output
    def _writer(self) -> None:
        while not self._stop.wait(self.flush_interval):
            try:
                self.flush()
            except Exception as exc:  # keep recording in memory; retried next time
                logger.error("Recorder: flush failed: %s", exc)

    def flush(self) -> None:
        """Write every new sample, annotation and time stamp to disk now."""
        with self._io_lock:
            with self._lock:
                todo = [(seg, seg.n, len(seg.annotations), seg.data[:, :seg.n].copy(),
                         list(seg.annotations))
                        for seg in [*self._unsaved, self._current] if seg.dirty and seg.n]
                times, self._new_times = self._new_times, []
                chunks, self._new_chunks = self._new_chunks, []
            try:
                for seg, n, n_ann, data, ann in todo:
                    self._save_segment(seg.index, seg.first, data, ann)
                    seg.written, seg.written_ann = n, n_ann
                if times:  # after the segments: a failed flush appends nothing twice
                    self._times_fh.write(np.concatenate(times).astype("<f8").tobytes())
                    self._times_fh.flush()
                    if self.fsync:
                        os.fsync(self._times_fh.fileno())
                    times = []
                if chunks:  # after the time stamps: no chunk ends past the samples
                    self._chunks_fh.write(np.asarray(chunks, dtype="<i8").tobytes())
                    self._chunks_fh.flush()
                    chunks = []
                self.write_error = None
            except OSError as exc:
                self.write_error = exc
                with self._lock:  # nothing is dropped: the time stamps go next time
                    self._new_times = times + self._new_times
                    self._new_chunks = chunks + self._new_chunks
                raise
            with self._lock:
                self._unsaved = [s for s in self._unsaved if s.dirty]
            if todo:
                self._write_sidecar("closed" if self.closed else "recording")

    def _save_segment(self, index: int, first: int, data: np.ndarray, ann) -> None:
        import mne

        raw = mne.io.RawArray(data, self._info.copy(), first_samp=first, verbose=False)
        if ann:
            onsets = [s / self.sfreq for s, _, _ in ann]
            raw.set_annotations(mne.Annotations(onsets, [d for _, d, _ in ann],
                                                [t for _, _, t in ann],
                                                orig_time=self._meas_date))
        path = self.folder / segment_name(index)
        tmp = self.folder / f".eeg_{index:03d}.tmp_raw.fif"
        raw.save(tmp, fmt=self.fmt, overwrite=True, verbose=False)
        if self.fsync:
            _fsync_file(tmp)
        os.replace(tmp, path)

    def _sidecar(self, status: str) -> dict:
        import mne


        names = [segment_name(k) for k in range(self._current.index + 1)
                 if (self.folder / segment_name(k)).exists()]
        n_written = max(seg.first + max(seg.written, 0)
                        for seg in [*self._unsaved, self._current])
        if self._previous is not None:
            n_written = max(n_written, self._previous.first + max(self._previous.written, 0))
        return {
            "format": FORMAT, "status": status,
            "stream_name": self.stream_name, "sfreq": self.sfreq,
            "ch_names": self.ch_names, "ch_types": self._info.get_channel_types(),
            "units": "V", "fmt": self.fmt,
            "start_time": self._meas_date.isoformat(),
            "first_timestamp": self.first_timestamp,
            "segment_length": self.segment_length, "flush_interval": self.flush_interval,
            "segments": names, "n_samples": n_written,
            "n_markers": self.n_markers, "gaps": self.gaps,
            "marker_annotation": "str(code) at the sample nearest the marker's time stamp",
            "software": {"bcicore": __version__, "mne": mne.__version__,
                         "numpy": np.__version__, "python": platform.python_version(),
                         "platform": platform.platform()},
            "protocol": self.protocol,
            "event_streams": sorted(self._streams),
        }

    def _write_sidecar(self, status: str) -> None:
        with self._lock:
            doc = self._sidecar(status)
        _write_atomic(self.folder / SIDECAR, json.dumps(doc, indent=1), self.fsync)

    # ------------------------------------------------------------------ end
    def _check_open(self) -> None:
        if self.closed:
            raise ValidationError("recorder", "an open recorder", "closed")

    def close(self) -> None:
        """Place pending markers, write everything, mark the sidecar closed (idempotent).

        Raises the last ``OSError`` when the final write failed (the disk is full or
        gone): what was flushed before stays readable.
        """
        if self.closed:
            return
        for sub in self._subscriptions:
            try:
                sub.wait_idle(timeout=2.0)
                sub.cancel()
            except Exception as exc:  # a closed bus: nothing left to log
                logger.debug("Recorder: %s", exc)
        self._stop.set()
        self._thread.join(timeout=10.0)
        with self._lock:
            self._place_markers(final=True)
            self.closed = True
        try:
            self.flush()
            self._write_sidecar("closed")
        finally:
            for fh in (self._times_fh, self._chunks_fh, self._markers_fh,
                       *self._streams.values()):
                try:
                    fh.close()
                except OSError as exc:
                    logger.debug("Recorder: close: %s", exc)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Recorder({str(self.folder)!r}, {len(self.ch_names)} channels, "
                f"{self.sfreq:g} Hz, {self.n_samples} samples, "
                f"{'closed' if self.closed else 'recording'})")


def _time_now() -> float:
    return time.time()


class RecordingSource:
    """A :class:`~bcicore.protocols.Source` that records every chunk it hands out.

    Everything else (``sfreq``, ``ch_names``, ``clock``, ``reconnect``, ``description``,
    ...) is the wrapped source's; :meth:`close` closes the source, not the recorder.
    """

    def __init__(self, source, recorder: Recorder):
        if not isinstance(recorder, Recorder):
            raise ValidationError("recorder", "a Recorder", type(recorder).__name__)
        if len(source.ch_names) != len(recorder.ch_names) \
                or not math.isclose(float(source.sfreq), recorder.sfreq):
            raise ValidationError("source", f"{len(recorder.ch_names)} channels at "
                                  f"{recorder.sfreq:g} Hz, as the recorder",
                                  f"{len(source.ch_names)} at {source.sfreq:g} Hz")
        self.source, self.recorder = source, recorder

    @property
    def sfreq(self) -> float:
        return self.source.sfreq

    @property
    def ch_names(self) -> list[str]:
        return self.source.ch_names

    def read(self, timeout: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        chunk, stamps = self.source.read(timeout)
        if np.size(stamps):
            self.recorder.write(chunk, stamps)
        return chunk, stamps

    def __getattr__(self, name: str) -> Any:  # clock, reconnect, description, ended, ...
        if name in ("source", "recorder"):
            raise AttributeError(name)
        return getattr(self.source, name)

    def close(self) -> None:
        self.source.close()

    def __enter__(self) -> RecordingSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RecordingMarkerSource:
    """A marker source that records every marker it hands out (see :class:`Recorder`)."""

    def __init__(self, markers, recorder: Recorder):
        self.markers, self.recorder = markers, recorder

    def read(self, timeout: float | None = 0.0) -> list[Marker]:
        out = self.markers.read(timeout)
        if out:
            self.recorder.mark(out)
        return out

    def __getattr__(self, name: str) -> Any:  # reconnect, description, ...
        if name in ("markers", "recorder"):
            raise AttributeError(name)
        return getattr(self.markers, name)

    def close(self) -> None:
        self.markers.close()
