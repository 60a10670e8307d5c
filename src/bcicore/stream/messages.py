"""What the online runner publishes and counts: :class:`LiveDecision` (``"bci.decision"``),
:class:`Gap` (``"bci.gap"``), :class:`RateCheck` (``"bci.rate"``) and :class:`RunStats`.

See :mod:`bcicore.stream.runner` for when each is published.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..protocols import Decision

__all__ = ["LiveDecision", "Gap", "RateCheck", "RunStats"]


@dataclass(frozen=True)
class LiveDecision(Decision):
    """A detector decision as the application receives it: a :class:`Decision` (so any
    subscriber of ``"bci.decision"`` that expects one takes it) with its live context.

    Attributes
    ----------
    label, scores, time, confident
        As the detector returned them (``time`` counts from the last reset).
    timestamp : float
        Source-clock time stamp of the newest sample the decision used (NaN if unknown).
    origin : float
        Latency reference on the runner's latency clock (see the module docstring).
    segment : int
        Resets (gaps, bad spans) before this decision: decisions of one segment come
        from one uninterrupted stretch of stream.
    latency : float
        Seconds from ``origin`` to delivery (NaN until delivered to ``on_decision``).
    arrival : float
        When the chunk that completed the decision was read, on the latency clock. A
        detector that waits for samples after the one its ``time`` names (the P300
        epoch's quality lookahead) decided on that chunk's newest sample: delivery minus
        ``arrival`` is then the processing latency, delivery minus ``origin`` includes the
        wait and the sender's own delay.
    """

    timestamp: float = math.nan
    origin: float = math.nan
    segment: int = 0
    latency: float = math.nan
    arrival: float = math.nan

    @property
    def decision(self) -> Decision:
        """The plain :class:`Decision` the detector returned."""
        return Decision(self.label, self.scores, self.time, self.confident)


@dataclass(frozen=True)
class Gap:
    """A discontinuity in the stream's time stamps.

    Attributes
    ----------
    start, end : float
        Time stamps of the last sample before and the first sample after the gap.
    n_missing : int
        Samples missing at the nominal rate (negative for a backward jump).
    """

    start: float
    end: float
    n_missing: int


@dataclass(frozen=True)
class RateCheck:
    """The stream's effective sampling rate against the declared one (``"bci.rate"``).

    Attributes
    ----------
    measured : float
        Effective rate in Hz from the time stamps (NaN while too few are measured).
    declared : float
        The source's ``sfreq`` in Hz.
    off : float
        ``measured / declared - 1`` (NaN while unknown).
    ok : bool
        True when ``abs(off) <= rate_tolerance``: decisions are delivered.
    time : float
        Time stamp of the newest sample measured.
    """

    measured: float
    declared: float
    off: float
    ok: bool
    time: float


@dataclass
class RunStats:
    """What a run did; counters keep growing over successive :meth:`OnlineRunner.run`."""

    n_samples: int = 0
    n_chunks: int = 0
    n_decisions: int = 0
    n_confident: int = 0
    n_delivered: int = 0
    n_gaps: int = 0
    n_bad_samples: int = 0
    n_bad_spans: int = 0
    n_resets: int = 0
    n_stalls: int = 0
    n_reconnects: int = 0
    n_markers: int = 0
    n_late_markers: int = 0
    n_withheld: int = 0
    n_rate_flags: int = 0
    n_bad_stamps: int = 0
    rate: float = math.nan
    wall_time: float = 0.0
    interrupted: bool = False
    gaps: deque = field(default_factory=lambda: deque(maxlen=1000), repr=False)
    _latency: np.ndarray = field(default_factory=lambda: np.full(100_000, np.nan),
                                 repr=False)
    _n_latency: int = field(default=0, repr=False)

    def record_latency(self, seconds: float) -> None:
        """Count one delivery that took ``seconds`` (sample arrival to the callback)."""
        self._latency[self._n_latency % self._latency.size] = seconds
        self._n_latency += 1

    @property
    def latencies(self) -> np.ndarray:
        """Delivery latencies in seconds (the most recent 100,000), oldest first."""
        n, cap = self._n_latency, self._latency.size
        if n <= cap:
            return self._latency[:n].copy()
        i = n % cap
        return np.concatenate([self._latency[i:], self._latency[:i]])

    def latency_ms(self) -> dict[str, float]:
        """``{"p50": ms, "p99": ms, "max": ms}`` of the delivery latencies (NaN if none)."""
        lat = self.latencies
        lat = lat[np.isfinite(lat)]
        if lat.size == 0:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        p50, p99 = np.percentile(lat, [50, 99]) * 1e3
        return {"p50": float(p50), "p99": float(p99), "max": float(lat.max() * 1e3)}

    def to_dict(self) -> dict[str, Any]:
        """Counters and latency percentiles as JSON-ready values."""
        out = {k: v for k, v in asdict(self).items() if not k.startswith("_")
               and k != "gaps"}
        out["latency_ms"] = self.latency_ms()
        return out
