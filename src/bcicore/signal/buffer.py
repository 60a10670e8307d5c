"""Ring buffer for streamed multichannel samples.

Detectors receive chunks of any length; they need the last ``n`` samples as one array
and need to know which of them were bad (NaN/inf marked with ``on_bad="skip"``). The
buffer keeps a fixed capacity so memory does not grow with session length.
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError

__all__ = ["RingBuffer"]


class RingBuffer:
    """Fixed-capacity FIFO of ``(n_channels, capacity)`` float64 samples.

    Parameters
    ----------
    n_channels : int
        Number of channels (rows).
    capacity : int
        Number of most recent samples kept.

    Attributes
    ----------
    n_written : int
        Samples written since construction or :meth:`clear` (not capped by capacity).
    """

    def __init__(self, n_channels: int, capacity: int):
        if int(n_channels) < 1:
            raise ValidationError("n_channels", "an integer >= 1", n_channels)
        if int(capacity) < 1:
            raise ValidationError("capacity", "an integer >= 1", capacity)
        self.n_channels = int(n_channels)
        self.capacity = int(capacity)
        self.data = np.zeros((self.n_channels, self.capacity))
        self.bad = np.zeros(self.capacity, dtype=np.bool_)
        self.n_written = 0
        self._last_bad = -1  # absolute index of the newest bad sample, -1 if none

    @property
    def head(self) -> int:
        """Index in :attr:`data` where the next sample goes."""
        return self.n_written % self.capacity

    def clear(self) -> None:
        """Forget all samples."""
        self.data[:] = 0.0
        self.bad[:] = False
        self.n_written = 0
        self._last_bad = -1

    def write(self, chunk: np.ndarray, bad: np.ndarray | None = None) -> None:
        """Append ``chunk`` of shape ``(n_channels, n)``; ``bad`` marks bad samples."""
        n = chunk.shape[1]
        if n >= self.capacity:  # only the newest ``capacity`` samples survive
            skip = n - self.capacity
            self.n_written += skip
            chunk = chunk[:, skip:]
            bad = None if bad is None else bad[skip:]
            n = self.capacity
        start = self.head
        first = min(n, self.capacity - start)
        if first == n:  # no wrap: one copy (a hop's write is on the hot path)
            self.data[:, start : start + n] = chunk
        else:
            self.data[:, start : start + first] = chunk[:, :first]
            self.data[:, : n - first] = chunk[:, first:]
        if bad is None or not bad.any():
            if self._last_bad >= self.n_written - self.capacity:  # old flags still held
                self.bad[start : start + first] = False
                self.bad[: n - first] = False
        else:
            self._last_bad = self.n_written + int(np.flatnonzero(bad)[-1])
            self.bad[start : start + first] = bad[:first]
            self.bad[: n - first] = bad[first:]
        self.n_written += n

    def _span(self, n: int, end: int | None) -> tuple[int, int]:
        """Ring positions ``(start, stop)`` of the ``n`` samples before ``end``."""
        end = self.n_written if end is None else int(end)
        if n > self.capacity:
            raise ValidationError("n", f"at most the buffer capacity {self.capacity}", n)
        if end > self.n_written or end - n < max(0, self.n_written - self.capacity):
            raise ValidationError(
                "end",
                f"a window inside the buffered samples "
                f"[{max(0, self.n_written - self.capacity)}, {self.n_written}]",
                (end - n, end),
            )
        start = (end - n) % self.capacity
        return start, start + n

    def _take(self, array: np.ndarray, n: int, end: int | None) -> np.ndarray:
        start, stop = self._span(n, end)
        if stop <= self.capacity:
            return array[..., start:stop]
        return np.concatenate([array[..., start:], array[..., : stop - self.capacity]], axis=-1)

    def latest(self, n: int, end: int | None = None) -> np.ndarray:
        """The ``n`` samples before absolute sample index ``end`` (default: now).

        A view into the buffer when they are contiguous, a copy otherwise: read it
        before the next :meth:`write`.
        """
        return self._take(self.data, n, end)

    def newest_start(self, n: int) -> int:
        """Ring position of the first of the newest ``n`` samples, which must have been
        written (``0 < n <= min(capacity, n_written)``; unchecked: the per-hop path of a
        detector that has checked it once)."""
        return (self.n_written - n) % self.capacity

    def newest_bad(self, n: int) -> bool:
        """Whether any of the newest ``n`` samples was marked bad (``n`` as in
        :meth:`newest_start`)."""
        return self._last_bad >= self.n_written - n

    def latest_bad(self, n: int, end: int | None = None) -> bool:
        """Whether any of those ``n`` samples was marked bad."""
        if end is None or end == self.n_written:
            self._span(n, end)  # validates the window
            return self.newest_bad(n)
        return bool(self._take(self.bad, n, end).any())
