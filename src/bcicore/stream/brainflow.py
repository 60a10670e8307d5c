"""BrainFlow boards as an EEG :class:`~bcicore.protocols.Source` (no LSL in between).

`BrainFlow <https://brainflow.org>`_ (``pip install 'bcicore[brainflow]'``) drives
OpenBCI (Cyton, Ganglion, Daisy), Muse, Neurosity, g.tec Unicorn, ... through one C++
library. :class:`BrainFlowSource` opens one board and serves its EEG rows with the same
contract as :class:`~bcicore.stream.sources.LSLSource`::

    with BrainFlowSource("cyton", serial_port="/dev/ttyUSB0") as source:
        chunk, stamps = source.read(timeout=0.1)   # (n_eeg, n) volts, (n,) seconds

* only the board's EEG rows (BrainFlow's ``eeg_channels``), named by the board's
  ``eeg_names`` (``EEG1``... when the board has none), converted from BrainFlow's
  microvolts to volts;
* every sample exactly once and in order (``get_board_data`` drains BrainFlow's ring
  buffer), with BrainFlow's own acquisition time stamps (Unix seconds, on
  :func:`time.time`), or, with ``clock="lsl"``, the same instants on LSL's
  :func:`~mne_lsl.lsl.local_clock` so that LSL markers (the page's onsets) land on the
  right samples;
* ``read`` returns an empty chunk when nothing arrived within ``timeout`` and raises
  :class:`~bcicore.errors.StreamTimeoutError` once the board sent nothing for
  ``stall_timeout`` seconds (an unplugged or switched-off amplifier); the online runner
  then calls :meth:`BrainFlowSource.reconnect` until the board is back.

A board that cannot be prepared (wrong serial port, board off, no permission) raises
:class:`~bcicore.errors.StreamTimeoutError` naming the board, its parameters and
BrainFlow's error; a missing ``brainflow`` package raises
:class:`~bcicore.errors.MissingDependencyError` naming the extra.

BrainFlow's synthetic board (``"synthetic"``) and playback board (``"playback"``, a file
written by BrainFlow's ``DataFilter.write_file`` for a ``master_board``) need no hardware:
they run the real library code paths and are what the tests use.
"""

from __future__ import annotations

import importlib.resources
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._validation import check_positive
from ..errors import MissingDependencyError, StreamTimeoutError, ValidationError
from .sources import lsl_module

__all__ = ["BrainFlowSource", "board_id", "UV_TO_V"]

logger = logging.getLogger(__name__)

#: BrainFlow delivers EEG in microvolts; bcicore streams volts.
UV_TO_V = 1e-6

_CLOCKS = ("unix", "lsl")
# BrainFlowInputParams fields a user may set (strings, ints); everything else is refused
_PARAMS = {"serial_port": str, "mac_address": str, "ip_address": str,
           "ip_address_aux": str, "ip_address_anc": str, "ip_port": int,
           "ip_port_aux": int, "ip_port_anc": int, "ip_protocol": int,
           "other_info": str, "timeout": int, "serial_number": str, "file": str,
           "file_aux": str, "file_anc": str}


def _fix_resource_lookup(module: Any) -> None:
    """Let BrainFlow find its shared library on Python 3.11 without ``pkg_resources``.

    BrainFlow (5.2x) locates its ``.so`` with ``importlib.resources.files(__name__)``,
    which accepts a module (not only a package) from Python 3.12 on, and otherwise falls
    back to ``pkg_resources``, which setuptools >= 81 no longer ships. On 3.11 the module
    name is mapped to its package, which is what 3.12's ``files`` does.
    """
    if sys.version_info >= (3, 12) or getattr(module, "_bcicore_files", False):
        return
    try:
        module.files(module.__name__)
        return  # works as it is
    except (TypeError, AttributeError):
        pass

    def files(anchor):
        name = anchor if isinstance(anchor, str) else anchor.__name__
        mod = sys.modules.get(name)
        if mod is not None and not hasattr(mod, "__path__"):
            name = name.rpartition(".")[0]
        return importlib.resources.files(name)

    module.files = files
    module._bcicore_files = True


def _brainflow():
    """``brainflow.board_shim``, or a MissingDependencyError naming the extra."""
    try:
        import brainflow.board_shim as board_shim
        import brainflow.data_filter as data_filter
    except ImportError as exc:
        raise MissingDependencyError(
            "BrainFlow boards need the brainflow package: pip install 'bcicore[brainflow]'"
            f" ({exc})") from exc
    for module in (board_shim, data_filter):
        _fix_resource_lookup(module)
    return board_shim


def board_id(board: int | str) -> int:
    """BrainFlow's numeric board id of ``board``: an id, or a name of ``BoardIds``
    (case-insensitive, with or without ``_BOARD``: ``"synthetic"``, ``"cyton"``,
    ``"muse_2"``, ``"playback"`` = ``PLAYBACK_FILE_BOARD``)."""
    bs = _brainflow()
    ids = {m.name: int(m.value) for m in bs.BoardIds}
    if isinstance(board, int | np.integer) and not isinstance(board, bool):
        if int(board) not in ids.values():
            raise ValidationError("board", "a BrainFlow board id (BoardIds)", board)
        return int(board)
    if not isinstance(board, str) or not board.strip():
        raise ValidationError("board", "a BrainFlow board id or name (e.g. 'cyton')", board)
    key = board.strip().upper().replace("-", "_").replace(" ", "_")
    for name in (key, f"{key}_BOARD", f"{key}_FILE_BOARD"):
        if name in ids:
            return ids[name]
    known = sorted(n.removesuffix("_BOARD").lower() for n in ids)
    raise ValidationError("board", f"a BrainFlow board name among {known}", board)


class BrainFlowSource:
    """A BrainFlow board's EEG as a live :class:`~bcicore.protocols.Source`.

    Parameters
    ----------
    board : int or str
        BrainFlow board id or name (see :func:`board_id`): ``"cyton"``, ``"ganglion"``,
        ``"muse_2"``, ``"unicorn"``, ``"synthetic"``, ``"playback"``, ...
    master_board : int or str, optional
        For the playback and streaming boards: the board whose data they carry (its
        rows, rate and channel names are used).
    ch_names : sequence of str, optional
        Names of the EEG channels (default: the board's ``eeg_names``, else ``EEG1``...);
        set them to the electrode positions of your cap for a board without names.
    clock : {"unix", "lsl"}
        Time stamps on BrainFlow's clock (Unix seconds, :func:`time.time`), or mapped
        onto LSL's :func:`~mne_lsl.lsl.local_clock` (the ``lsl`` extra) so that LSL
        markers can be placed on the samples.
    stall_timeout : float
        Seconds without a new sample after which :meth:`read` raises
        :class:`~bcicore.errors.StreamTimeoutError` (call :meth:`reconnect`).
    bufsize : float
        Seconds BrainFlow's ring buffer holds; a consumer slower than that loses samples.
    poll : float
        Seconds between polls of the board buffer in :meth:`read`.
    config : sequence of str, optional
        Commands sent with ``config_board`` after preparing the session and before
        streaming (board specific, e.g. ``"loopback_false"`` for the playback board).
    **params
        Fields of ``BrainFlowInputParams`` (``serial_port``, ``mac_address``,
        ``ip_address``, ``ip_port``, ``serial_number``, ``timeout``, ``file``, ...).

    Attributes
    ----------
    sfreq : float
    ch_names : list of str
    board_id : int
        The board opened (the playback board's id for playback).
    data_board_id : int
        The board whose rows are read (``master_board`` for playback/streaming).
    n_reconnects : int
    rails : None
        Floating-point board data has no converter rails to flag.
    """

    rails = None

    def __init__(self, board: int | str = "synthetic", *, master_board: int | str | None = None,
                 ch_names: Sequence[str] | None = None, clock: str = "unix",
                 stall_timeout: float = 2.0, bufsize: float = 60.0, poll: float = 0.002,
                 config: Sequence[str] | None = None, **params: Any):
        self._board: Any = None
        bs = _brainflow()
        self.board_id = board_id(board)
        special = {int(bs.BoardIds.PLAYBACK_FILE_BOARD), int(bs.BoardIds.STREAMING_BOARD)}
        if self.board_id in special:
            if master_board is None:
                raise ValidationError("master_board", "the board whose data the playback "
                                      "or streaming board carries (e.g. 'synthetic')", None)
            self.data_board_id = board_id(master_board)
        elif master_board is not None:
            raise ValidationError("master_board", "None (only for the playback and "
                                  "streaming boards)", master_board)
        else:
            self.data_board_id = self.board_id
        if clock not in _CLOCKS:
            raise ValidationError("clock", f"one of {_CLOCKS}", clock)
        self.clock_name = clock
        self.stall_timeout = check_positive(stall_timeout, "stall_timeout")
        self.bufsize = check_positive(bufsize, "bufsize")
        self.poll = check_positive(poll, "poll")
        if config is None or isinstance(config, str):
            config = [] if config is None else [config]
        self.config = [str(c) for c in config]
        for key, value in params.items():
            kind = _PARAMS.get(key)
            if kind is None:
                raise ValidationError(key, f"a BrainFlowInputParams field among "
                                      f"{sorted(_PARAMS)}", value)
            if not isinstance(value, kind) or isinstance(value, bool):
                raise ValidationError(key, f"a {kind.__name__}", value)
        self.params = dict(params)
        try:
            descr = bs.BoardShim.get_board_descr(self.data_board_id)
        except bs.BrainFlowError as exc:
            raise ValidationError("board", "a board with a description in BrainFlow",
                                  f"{board!r}: {exc}") from None
        eeg = list(descr.get("eeg_channels", []))
        if not eeg:
            raise ValidationError("board", "a board with EEG channels",
                                  f"{descr.get('name', board)!r} has none")
        self._eeg_rows = np.asarray(eeg, dtype=np.intp)
        self._ts_row = int(descr["timestamp_channel"])
        self.sfreq = float(descr["sampling_rate"])
        self.board_name = str(descr.get("name", board))
        if self.board_id != self.data_board_id:  # say what is opened: the playback board
            kind = bs.BoardIds(self.board_id).name.lower().removesuffix("_board")
            self.board_name = f"{kind} of {self.board_name}"
        names = [n.strip() for n in str(descr.get("eeg_names", "")).split(",") if n.strip()]
        if ch_names is not None:
            if isinstance(ch_names, str) or len(ch_names) != len(eeg) \
                    or not all(isinstance(n, str) and n for n in ch_names):
                raise ValidationError("ch_names", f"{len(eeg)} non-empty names (one per EEG "
                                      f"channel of {self.board_name})", ch_names)
            names = list(ch_names)
        elif len(names) != len(eeg):
            names = [f"EEG{i + 1}" for i in range(len(eeg))]
        if len(set(names)) != len(names):
            raise ValidationError("ch_names", "distinct channel names", names)
        self.ch_names: list[str] = names
        if clock == "lsl":

            self._lsl_clock: Callable[[], float] | None = lsl_module().local_clock
        else:
            self._lsl_clock = None
        self.n_reconnects = 0
        bs.BoardShim.disable_board_logger()  # errors reach the user as exceptions
        self.connect()

    # ------------------------------------------------------------------ clock
    @property
    def clock(self) -> Callable[[], float]:
        """``now`` on the clock of the time stamps (for the runner's latency)."""
        return self._lsl_clock if self._lsl_clock is not None else time.time

    @property
    def description(self) -> str:
        extra = ", ".join(f"{k}={v!r}" for k, v in sorted(self.params.items()))
        return f"BrainFlow board {self.board_name!r} (id {self.board_id}" + \
            (f", {extra})" if extra else ")")

    @property
    def connected(self) -> bool:
        board = self._board
        try:
            return board is not None and bool(board.is_prepared())
        except Exception:  # a board object in a broken state is not connected
            return False

    # ------------------------------------------------------------------ session
    def connect(self) -> BrainFlowSource:
        """Prepare the board session and start streaming (again after :meth:`close`)."""
        bs = _brainflow()
        inputs = bs.BrainFlowInputParams()
        for key, value in self.params.items():
            setattr(inputs, key, value)
        if self.data_board_id != self.board_id:
            inputs.master_board = self.data_board_id
        board = bs.BoardShim(self.board_id, inputs)
        try:
            board.prepare_session()
            for command in self.config:
                board.config_board(command)
            board.start_stream(max(1024, int(math.ceil(self.bufsize * self.sfreq))))
        except bs.BrainFlowError as exc:
            try:
                if board.is_prepared():
                    board.release_session()
            except bs.BrainFlowError:
                pass
            code = getattr(exc, "exit_code", None)
            try:
                reason = bs.BrainFlowExitCodes(code).name
            except ValueError:
                reason = str(code)
            raise StreamTimeoutError(f"{self.description} could not be prepared "
                                     f"({reason}: {exc})") from None
        self._board = board
        self._last_data = time.monotonic()
        self._last_ts: float | None = None
        return self

    def read(self, timeout: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """New EEG samples (volts) since the last read, in order, with their time stamps.

        Returns an empty chunk ``(n_channels, 0)`` after ``timeout`` seconds without
        samples; raises :class:`~bcicore.errors.StreamTimeoutError` once nothing arrived
        for ``stall_timeout`` seconds or the session is gone.
        """
        board = self._board
        if board is None:
            raise StreamTimeoutError(f"{self.description} is not connected")
        bs = _brainflow()
        start = time.monotonic()
        while True:
            try:
                n = board.get_board_data_count()
                data = board.get_board_data(n) if n else None
            except bs.BrainFlowError as exc:
                raise StreamTimeoutError(f"{self.description} was lost ({exc})") from None
            if data is not None and data.shape[1]:
                self._last_data = time.monotonic()
                return self._convert(data)
            now = time.monotonic()
            if now - self._last_data > self.stall_timeout:
                raise StreamTimeoutError(
                    f"{self.description} sent nothing for {now - self._last_data:.1f} s "
                    f"(stall_timeout={self.stall_timeout:g} s)")
            if timeout is not None and now - start >= timeout:
                return np.zeros((len(self.ch_names), 0)), np.zeros(0)
            time.sleep(self.poll)

    def _convert(self, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        chunk = np.ascontiguousarray(data[self._eeg_rows], dtype=np.float64) * UV_TO_V
        stamps = np.asarray(data[self._ts_row], dtype=np.float64)
        if self._lsl_clock is not None:
            # the two clocks read back to back: the offset is good to microseconds and
            # follows a stepped wall clock, as BrainFlow's stamps do
            stamps = stamps + (self._lsl_clock() - time.time())
        self._last_ts = float(stamps[-1])
        return chunk, stamps

    def reconnect(self, timeout: float = 0.5) -> bool:
        """Release the session and prepare it again; False while the board is not back.

        ``timeout`` is accepted for the runner's reconnect signature; how long preparing
        may block is the board's own (``timeout`` in the BrainFlow parameters).
        """
        self._release()
        try:
            self.connect()
        except StreamTimeoutError as exc:
            logger.debug("BrainFlowSource: %s", exc)
            time.sleep(min(max(0.0, timeout), 0.5))
            return False
        self.n_reconnects += 1
        return True

    def _release(self) -> None:
        board, self._board = getattr(self, "_board", None), None
        if board is None:
            return
        for step in ("stop_stream", "release_session"):
            try:
                getattr(board, step)()
            except Exception as exc:  # a half-dead board must not stop the release
                logger.debug("BrainFlowSource: %s of %s failed: %s", step,
                             self.description, exc)

    def close(self) -> None:
        """Stop streaming and release the board (idempotent)."""
        self._release()

    def __enter__(self) -> BrainFlowSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # BrainFlow keeps a board locked until it is released
        try:
            self._release()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __repr__(self) -> str:
        state = "connected" if self.connected else "closed"
        return (f"BrainFlowSource({self.board_name!r}, {len(self.ch_names)} EEG channels, "
                f"{self.sfreq:g} Hz, {state})")
