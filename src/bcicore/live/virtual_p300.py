"""The P300 virtual subject: a person looking at the cued cell of the page's grid, and an
amplifier.

:class:`P300VirtualSubject` is the :class:`~bcicore.live.virtual_subject.VirtualSubject`
(same outlet, rate, chunking and page view: a read-only tab) with the EEG of
:class:`~bcicore.simulate.p300_stream.SyntheticP300Stream`: every flash the page shows
evokes the visual P1/N1, every flash of the attended cell's row or column adds the N2/P3.
The flashes are the page's own: the frame-exact onsets it publishes on the
``<markers>-flashes`` LSL stream (stimulus codes on the LSL clock), given to the stream
with :meth:`~bcicore.simulate.p300_stream.SyntheticP300Stream.flash` at their sample. So
that a marker is in before its response, every sample is published ``latency`` s after
its time stamp (an amplifier's buffer; the stamps stay the acquisition times); a marker
later than that still adds the part of its ERP to come.

Attention (:func:`p300_calibration_attention`): the cued cell of the calibration grid
from its cue to the end of its pause, no cell otherwise. In a session
(:func:`session_attention`): a user model built by name (``"module:attribute"``; the
robot package's Fig. 4 user, ``bcicore_robot.live_grid:GridTaskAttention``, by default
of ``bcicore virtual-subject --paradigm p300 --task session``) that follows the page's
grid messages and names the cell it attends.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from typing import Any

import numpy as np

from .._validation import check_positive
from ..errors import BcicoreError, ValidationError
from ..p300.speller import CommandGrid
from ..simulate.p300_stream import SyntheticP300Stream, snr_for_selection_accuracy
from ..stream.sources import LSLMarkerSource
from .session import load_world
from .virtual_subject import PageView, VirtualSubject

__all__ = ["P300VirtualSubject", "p300_calibration_attention", "session_attention"]

logger = logging.getLogger("bcicore.live")


def p300_calibration_attention(view: PageView) -> str | None:
    """The cued cell of the P300 calibration grid (cue, flashes, pause), else None."""
    grid = view.grid
    calib = None if grid is None else grid.get("calibration")
    if not calib or calib.get("phase") not in ("cue", "flash", "pause"):
        return None
    cue = calib.get("cue")
    return cue if isinstance(cue, str) else None


def session_attention(target: str, **params: Any) -> Any:
    """The session's user model ``"module:attribute"`` built with ``params``: a callable
    ``attention(view) -> cell label or None`` (ValidationError naming a bad target)."""
    attention = load_world(target, **params)
    if not callable(attention):
        raise ValidationError("--attention", "a callable of the page view (a user model)",
                              type(attention).__name__)
    return attention


class P300VirtualSubject(VirtualSubject):
    """Synthetic EEG with P300s time-locked to the page's flashes, on an LSL outlet.

    Parameters
    ----------
    url : str or callable
        As :class:`~bcicore.live.virtual_subject.VirtualSubject`.
    snr : float, optional
        The subject's P300 SNR (P3 peak over the background's standard deviation);
        default: the SNR of ``accuracy``
        (:func:`~bcicore.simulate.p300_stream.snr_for_selection_accuracy`).
    accuracy : float
        The subject's selection accuracy at the seed's detector settings, used when
        ``snr`` is None.
    markers : str
        Prefix of the page's marker streams (``bcicore calibrate --marker-name``): the
        flashes are read from ``<markers>-flashes``.
    latency : float
        Seconds each sample is published after its time stamp.
    attention : callable, optional
        ``attention(view) -> cell label or None``; default
        :func:`p300_calibration_attention`.
    name, sfreq, n_channels, chunk, random_state, log :
        As :class:`~bcicore.live.virtual_subject.VirtualSubject` (the log says ``cell``).

    Attributes
    ----------
    n_flashes : int
        Flash markers received and given to the EEG.
    """

    log_key = "cell"

    def __init__(self, url: Any, snr: float | None = None, accuracy: float = 0.775,
                 markers: str = "bcicore-app", latency: float = 0.3,
                 attention: Any = None, name: str = "bcicore-virtual",
                 sfreq: float = 256.0, n_channels: int = 8, chunk: int = 8,
                 random_state: int | None = None, log: Any = None):
        super().__init__(url, freqs=(), snr=snr, accuracy=accuracy,
                         attention=attention or p300_calibration_attention, name=name,
                         sfreq=sfreq, n_channels=n_channels, chunk=chunk,
                         random_state=random_state, log=log)
        self.latency = check_positive(latency, "latency")
        self.markers = f"{markers}-flashes"
        self.n_flashes = 0
        self._cells = {lab for row in self.eeg.grid.labels for lab in row}
        self._layout: Any = None  # the page's labels once seen
        self._flashes: deque[tuple[float, int]] = deque()
        self._reader: threading.Thread | None = None

    @staticmethod
    def _snr_for(accuracy: float) -> float:
        return snr_for_selection_accuracy(accuracy)

    def _make_eeg(self, freqs: Any, n_channels: int, random_state: Any) -> Any:
        return SyntheticP300Stream(snr=self.snr, sfreq=self.sfreq, n_channels=n_channels,
                                   random_state=random_state)

    def _read_markers(self) -> None:
        """Background: keep an inlet on the page's flash stream (the page comes and goes)
        and queue every flash it sends."""
        source: LSLMarkerSource | None = None
        since = 0.0
        while not self._stop.is_set():
            try:
                if source is None:
                    source = LSLMarkerSource(self.markers, timeout=1.0)
                    logger.info("virtual subject: reading flashes from %r", self.markers)
                elif since > 2.0:
                    since = 0.0
                    source.reconnect(timeout=0.2)  # a new page's outlet: a new inlet
                for m in source.read(timeout=0.05):
                    if isinstance(m.code, int):
                        self._flashes.append((float(m.timestamp), int(m.code)))
                since += 0.05
            except BcicoreError:  # no page (yet): look again
                self._stop.wait(0.2)
        if source is not None:
            source.close()

    def _chunk(self) -> np.ndarray:
        if self._reader is None:
            self._reader = threading.Thread(target=self._read_markers, daemon=True,
                                            name="bcicore-virtual-flashes")
            self._reader.start()
        while self._flashes:
            ts, code = self._flashes.popleft()
            sample = int(round((ts - self._t0) * self.sfreq))
            if sample < 0 or not 1 <= code <= self.eeg.grid.n_codes:
                continue  # before this subject's first sample, or not a grid code
            self.eeg.flash(sample, code)
            self.n_flashes += 1
        self.eeg.attend(self._attend())
        return self.eeg.read(self.chunk)[0]

    def _known(self, label: Any) -> Any:
        self._follow_layout()
        return label if label in self._cells else None

    def _follow_layout(self) -> None:
        """Take the page's grid layout: a flash code lights cells by position, so the
        subject's EEG must know the page's labels (the session's grid has ``*KNOCK``
        where the seed's calibration grid has ``CPOSE``)."""
        grid = None if self.view is None else self.view.grid
        labels = grid.get("labels") if isinstance(grid, dict) else None
        if not isinstance(labels, list) or labels == self._layout:
            return
        try:
            layout = CommandGrid(labels)
        except (BcicoreError, TypeError, ValueError):
            return  # not a grid: keep the one we have
        if (layout.n_rows, layout.n_cols) != (self.eeg.grid.n_rows, self.eeg.grid.n_cols):
            return
        self.eeg.grid = layout
        self._layout = labels
        self._cells = {lab for row in layout.labels for lab in row}

    def _close(self) -> None:
        self._stop.set()
        if self._reader is not None:
            self._reader.join(3.0)

