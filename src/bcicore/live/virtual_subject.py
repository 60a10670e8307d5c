"""The virtual subject: a person and an amplifier in one process, for CI and demos.

:class:`PageView` follows the live page as a read-only tab does: it opens the page's
WebSocket with the run's token, says hello as a *viewer* (it never becomes the
controller, whatever the order tabs connect in) and keeps the latest screen, robot state
and room the server sends. :class:`VirtualSubject` decides every chunk what the person
attends from that view (an *attention* callable) and publishes the EEG a
:class:`~bcicore.simulate.attention.SyntheticSSVEPStream` of that attention gives, on an
LSL outlet at an amplifier's rate and chunking (256 Hz, 8 samples a push, float32, time
stamps on LSL's clock, regular as an amplifier's).

Attention:

* :func:`calibration_attention` — the cued tile while it flickers; rest (None) during
  the cue, the pause and rest trials.
* in a session, the option a route-planning user would choose: the robot package's
  ``bcicore_robot.live.PlannerAttention`` (the simulated users' planner on the page's
  menu and robot), given as ``attention=``.

The attended stimulus is the frequency of the attended tile *as the page shows it*; the
response follows with the stream's visual latency (0.15 s) and rise time.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import threading
import time
import urllib.parse
from collections.abc import Callable
from typing import Any

import numpy as np

from .._validation import check_int, check_positive
from ..errors import MissingDependencyError, StreamTimeoutError, ValidationError
from ..simulate.attention import SyntheticSSVEPStream, snr_for_accuracy

__all__ = ["PageView", "VirtualSubject", "calibration_attention", "tile_attention"]

logger = logging.getLogger("bcicore.live")

Attention = Callable[["PageView"], Any]


class PageView:
    """What a read-only tab of the page sees: screen, robot, room (a background thread).

    Parameters
    ----------
    url : str
        The page's address with its token (``http://127.0.0.1:PORT/?token=...``), as the
        server prints it.
    reconnect : float
        Seconds between connection attempts while the page server is away.
    """

    def __init__(self, url: str, reconnect: float = 0.5):
        parts = urllib.parse.urlsplit(url)
        token = urllib.parse.parse_qs(parts.query).get("token", [""])[0]
        if parts.scheme not in ("http", "https") or not parts.netloc or not token:
            raise ValidationError("url", "the page's address with its token "
                                  "(http://HOST:PORT/?token=...)", url)
        scheme = "wss" if parts.scheme == "https" else "ws"
        self.ws_url = f"{scheme}://{parts.netloc}/ws?token={urllib.parse.quote(token)}"
        self.origin = f"{parts.scheme}://{parts.netloc}"
        self.reconnect = check_positive(reconnect, "reconnect")
        self.screen: dict[str, Any] | None = None
        self.plant: dict[str, Any] | None = None
        self.grid: dict[str, Any] | None = None
        self.room: dict[str, Any] | None = None
        self.connected = False
        self.n_messages = 0
        self.n_screens = 0
        self.screen_time = 0.0  # time.monotonic() the current screen arrived
        self.last_message = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> PageView:
        try:
            import aiohttp  # noqa: F401 - the app extra
        except ImportError:
            raise MissingDependencyError("the virtual subject follows the page over its "
                                         "WebSocket: pip install 'bcicore[app]'") from None
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()),
                                        name="bcicore-page-view", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def wait_screen(self, timeout: float) -> dict[str, Any]:
        """The first screen the page shows (``StreamTimeoutError`` after ``timeout`` s)."""
        end = time.monotonic() + timeout
        while self.screen is None:
            if time.monotonic() > end:
                raise StreamTimeoutError(f"no screen from the page at {self.origin} within "
                                         f"{timeout:g} s")
            time.sleep(0.02)
        return self.screen

    async def _main(self) -> None:
        import aiohttp

        hello = {"type": "hello", "tab": f"virtual-subject-{id(self):x}", "viewer": True,
                 "user_agent": "bcicore virtual-subject"}
        async with aiohttp.ClientSession() as http:
            while not self._stop.is_set():
                try:
                    async with http.ws_connect(self.ws_url, origin=self.origin,
                                               heartbeat=5.0) as ws:
                        await ws.send_str(json.dumps(hello))
                        self.connected = True
                        while not self._stop.is_set():
                            try:
                                msg = await ws.receive(timeout=0.2)
                            except TimeoutError:
                                continue
                            if msg.type != aiohttp.WSMsgType.TEXT:
                                break
                            await self._receive(ws, json.loads(msg.data))
                except (aiohttp.ClientError, OSError) as exc:
                    logger.debug("page not reachable (%s); retrying", exc)
                self.connected = False
                await asyncio.sleep(self.reconnect)

    async def _receive(self, ws: Any, m: dict[str, Any]) -> None:
        kind = m.get("type")
        self.n_messages += 1
        self.last_message = time.monotonic()
        if kind == "ping":  # a well-behaved tab answers (the server keeps few pings)
            await ws.send_str(json.dumps({"type": "pong", "id": m["id"],
                                          "page": 1000.0 * time.monotonic()}))
        with self._lock:
            if kind == "screen":
                if self.screen is None or m.get("screen") != self.screen.get("screen"):
                    self.screen_time = time.monotonic()
                self.screen = m
                self.n_screens += 1
            elif kind == "grid":  # the P300 page's state
                self.grid = m
            elif kind == "plant":
                self.plant = m
            elif kind == "room":
                self.room = m.get("room")


def tile_attention(view: PageView, index: int | None) -> float | None:
    """Frequency (Hz) of tile ``index`` of the screen shown, None for None or no such tile."""
    screen = view.screen
    if screen is None or index is None or screen.get("paused"):
        return None
    freqs = screen.get("freqs") or []
    return float(freqs[index]) if 0 <= index < len(freqs) else None


def calibration_attention(view: PageView) -> float | None:
    """The cued tile while the calibration's tiles flicker, else rest (None)."""
    screen = view.screen
    calib = None if screen is None else screen.get("calibration")
    if not calib or calib.get("phase") != "flicker":
        return None
    return tile_attention(view, calib.get("cue"))


class VirtualSubject:
    """Attention-driven synthetic EEG on an LSL outlet, following the page.

    Parameters
    ----------
    url : str or callable
        The page's address with its token, or ``url() -> str or None`` asked every
        chunk until it gives one (the subject's EEG flows before the page exists: a
        calibration connects to the stream first).
    freqs : sequence of float
        The stimulation frequencies the subject's visual cortex responds to (those of
        the page's tiles).
    snr : float, optional
        The subject's SSVEP SNR; default: the SNR of ``accuracy``
        (:func:`bcicore.simulate.attention.snr_for_accuracy`).
    accuracy : float
        The subject's 3-class detector accuracy (the Study I mean: 0.775), used when
        ``snr`` is None.
    attention : callable, optional
        ``attention(view) -> Hz or None``; default :func:`calibration_attention`.
    name : str
        LSL stream name (type ``EEG``).
    sfreq : float
        Sampling rate (Hz).
    n_channels : int
        Channels (``O1, Oz, O2, ...`` style names ``EEG00``...).
    chunk : int
        Samples per push.
    random_state : int or None
        Seeds the subject (its response phases) and its EEG.
    log : str or Path, optional
        Append every change of attention here (JSON lines: ``t``, the LSL time stamp of
        the first sample streamed with it, and ``hz``, None for rest): what the subject
        attended, to score a session's selections against.
    """

    def __init__(self, url: Any, freqs=(13.0, 17.0, 21.0), snr: float | None = None,
                 accuracy: float = 0.775, attention: Attention | None = None,
                 name: str = "bcicore-virtual", sfreq: float = 256.0, n_channels: int = 8,
                 chunk: int = 8, random_state: int | None = None, log: Any = None):
        if snr is None:
            if not (isinstance(accuracy, int | float) and 0 < accuracy < 1):
                raise ValidationError("accuracy", "a fraction in (0, 1)", accuracy)
            snr = self._snr_for(accuracy)
        self.snr = float(snr)
        self.chunk = check_int(chunk, "chunk", 1)
        self.sfreq = check_positive(sfreq, "sfreq")
        self.name = str(name)
        self.eeg = self._make_eeg(freqs, check_int(n_channels, "n_channels", 1),
                                  random_state)
        self.ch_names = list(self.eeg.ch_names)
        self._url = url
        self.view: PageView | None = None
        if not callable(url):
            self.view = PageView(url)
        self.attention = attention or calibration_attention
        self.attended: Any = None  # Hz (SSVEP), a cell label (P300), None: rest
        self.n_samples = 0
        self.n_switches = 0
        self.n_unknown = 0
        self._stop = threading.Event()
        self._outlet: Any = None
        self._log = None if log is None else open(log, "a", buffering=1)  # noqa: SIM115
        self._t0 = 0.0
        #: Seconds each sample is published after its time stamp (an amplifier's buffer).
        self.latency = 0.0

    log_key = "hz"  # what the log says was attended

    @staticmethod
    def _snr_for(accuracy: float) -> float:
        return float(np.asarray(snr_for_accuracy(accuracy)).ravel()[0])

    def _make_eeg(self, freqs: Any, n_channels: int, random_state: Any) -> Any:
        return SyntheticSSVEPStream(freqs, snr=self.snr, sfreq=self.sfreq,
                                    n_channels=n_channels, random_state=random_state)

    def _open(self) -> Any:
        try:
            from mne_lsl.lsl import StreamInfo, StreamOutlet
        except ImportError:
            raise MissingDependencyError("the virtual subject publishes on LSL: pip install "
                                         "'bcicore[lsl]'") from None
        info = StreamInfo(self.name, "EEG", len(self.ch_names), self.sfreq, "float32",
                          f"{self.name}-{id(self):x}")
        info.set_channel_names(self.ch_names)
        info.set_channel_types("eeg")
        info.set_channel_units("volts")
        return StreamOutlet(info, chunk_size=self.chunk)

    def _connect(self) -> None:
        """Follow the page once its address is known."""
        if self.view is None:
            url = self._url()
            if url:
                self.view = PageView(url).start()

    def _attend(self) -> Any:
        if self.view is None:
            return None  # no page yet: the subject rests
        screen = self.view.screen
        if screen is not None and screen.get("selected") and time.monotonic() \
                - self.view.screen_time < float(screen.get("feedback") or 0.0):
            # the controller's page shows the selection without flicker this long
            hz = None
        else:
            hz = self._attention()
        if hz != self.attended:
            self.n_switches += 1
            self.attended = hz
            if self._log is not None:
                t = self._t0 + self.n_samples / self.sfreq
                self._log.write(json.dumps({"t": t, self.log_key: hz}) + "\n")
        return hz

    def _attention(self) -> Any:
        assert self.view is not None
        try:
            what = self.attention(self.view)
        except Exception:  # an attention model's bug must not stop the amplifier
            logger.exception("attention failed; the subject rests")
            what = None
        if what is None:
            return None
        known = self._known(what)
        if known is None:
            self.n_unknown += 1  # a stimulus this subject was not built for: no response
        return known

    def _known(self, hz: Any) -> Any:
        """The stimulus ``hz`` as this subject's EEG knows it, None if it does not."""
        if not np.isclose(self.eeg.freqs, hz, atol=1e-6).any():
            return None
        return float(self.eeg.freqs[np.argmin(np.abs(self.eeg.freqs - hz))])

    def run(self, duration: float | None = None) -> None:
        """Follow the page and publish EEG for ``duration`` s (None: until :meth:`stop`)."""
        from mne_lsl.lsl import local_clock

        self._outlet = self._open()
        if self.view is not None:
            self.view.start()
        period = self.chunk / self.sfreq
        t0 = self._t0 = float(local_clock())
        end = math.inf if duration is None else t0 + float(duration)
        try:
            while not self._stop.is_set():
                now = float(local_clock())
                if now >= end:
                    break
                self._connect()
                due = int((now - self.latency - t0) * self.sfreq) - self.n_samples
                while due >= self.chunk:  # behind (a busy machine): catch up, as a buffer
                    x = self._chunk()
                    stamps = t0 + (self.n_samples + np.arange(self.chunk)) / self.sfreq
                    self._outlet.push_chunk(np.ascontiguousarray(x.T, dtype=np.float32),
                                            stamps)
                    self.n_samples += self.chunk
                    due -= self.chunk
                wait = t0 + self.latency + (self.n_samples + self.chunk) / self.sfreq \
                    - float(local_clock())
                self._stop.wait(max(0.0, min(wait, period)))
        finally:
            self._close()
            if self.view is not None:
                self.view.stop()
            if self._log is not None:
                self._log.close()
            self._outlet = None

    def _chunk(self) -> np.ndarray:
        """The next ``chunk`` samples (n_channels, chunk) of what the subject attends."""
        return self.eeg.read(self._attend(), self.chunk)

    def _close(self) -> None:
        """Release what :meth:`run` opened besides the outlet and the page view."""

    def stop(self) -> None:
        self._stop.set()
