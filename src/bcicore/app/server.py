"""The live page's server: aiohttp (HTTP + WebSocket) on its own thread and event loop.

One process serves the page (``static/``), pushes the menu/grid and the robot's state over
a WebSocket, receives the page's stimulus onsets (published as LSL markers, see
:mod:`.markers`) and takes decisions from anything that runs elsewhere: an online runner
calls :meth:`AppServer.on_decision` (or publishes on an
:class:`~bcicore.interface.events.EventBus` the server is attached to) from its own
thread; the call only hands the decision to the server's loop.

Who may connect (:mod:`.security`): every HTTP request and the WebSocket handshake carry
the run's random token (:attr:`AppServer.token`, in the address :meth:`AppServer.start`
returns) and a Host/Origin of this server; at most ``max_clients`` sockets are open.
Every message a page sends is checked (:mod:`bcicore.app.messages`: size, depth, schema) before it
changes anything; a bad one is answered with an ``error`` message.

Roles: the first tab that says hello is the *controller*: its refresh rate sets the
stimuli, its frames are the stimuli whose onsets are published and its keys drive the
menu. Every other tab is a read-only *viewer* (no flicker, keys ignored by the server).
The controller gets a secret *resume key* in its welcome; while it is connected nobody
else becomes controller, whatever it sends. A controller whose socket closes keeps its
role for ``controller_grace`` seconds for the tab that presents that key (the page
reconnects by itself and keeps the key in ``sessionStorage``); after that the oldest
viewer is promoted. ``/status`` names no tab and no key.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import threading
import uuid
from collections import Counter, deque
from typing import Any

from .._validation import check_int, check_positive
from ..errors import BcicoreError, ValidationError
from ..interface.events import EventBus, Subscription
from ..interface.menu import Command
from ..protocols import Decision
from .errors import AppError
from .markers import Markers, clock
from .messages import MAX_BYTES, MessageError, parse_message
from .plant import apply_menu_command, plant_state, room_geometry
from .roles import Client, Roles
from .screens import P300Grid, SsvepScreens, Update
from .security import Guard
from .stimulus import nominal_refresh_rate

try:
    from aiohttp import WSCloseCode, WSMsgType, web
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("bcicore.app needs aiohttp>=3.14.1: pip install 'bcicore[app]'"
                      ) from exc

from .pages import http_app, security_headers  # noqa: E402 - needs aiohttp, checked above

__all__ = ["AppServer", "AppError"]

logger = logging.getLogger("bcicore.app")

_PING_PERIOD = 1.0
_GOOD_RTT = 0.002  # s: a round trip that gives the offset to within 1 ms


class AppServer:
    """Serve the live page for one paradigm and drive it from decisions.

    Parameters
    ----------
    screens : SsvepScreens or P300Grid
        What the page shows.
    plant : object, optional
        A plant to draw (top view) and to step in real time; menu commands are applied to
        it (:func:`.apply_menu_command`) unless ``on_command`` is given.
    on_command : callable, optional
        ``on_command(command)`` for every menu/robot command instead of the default
        mapping (e.g. a session's executor). Runs on the server's thread.
    bus : EventBus, optional
        Commands are also published on it as ``"menu.command"``.
    host, port : str, int
        Where to listen (port 0: any free port).
    refresh_rate : float, optional
        Use this rate (Hz) instead of the one the controlling page measures.
    markers : bool
        Publish onsets as LSL markers (needs ``mne-lsl``).
    marker_name : str
        Prefix of the marker stream names.
    plant_rate : float
        Hz at which the plant is stepped and its state pushed.
    controller_grace : float
        Seconds a disconnected controller keeps its role.
    max_clients : int
        Open WebSockets at most (tabs, and sockets that have not said hello yet); one
        more is refused with HTTP 503.
    max_message_bytes : int
        Largest message a page may send; a bigger one closes that socket (code 1009,
        before it is buffered).
    hello_timeout : float
        Seconds a socket may stay open without a valid hello.
    allowed_hosts : sequence of str
        Host names the page may be reached by besides ``localhost``, ``127.0.0.1``,
        ``[::1]`` and ``host`` (e.g. a LAN name when listening on ``0.0.0.0``).

    Attributes
    ----------
    token : str
        This run's random token; every request must carry it (see :mod:`.security`).
    latencies : deque of dict
        For every injected decision/selection that changed the page: ``seq``, ``source``,
        ``server_ms`` (call -> message sent) and ``applied_ms``/``painted_ms``, the delay
        from the call to the page's DOM update and to the first frame that shows it
        (server clock, via the clock sync).
    frame_stats : dict
        Latest frame statistics reported by the controller (frames, dropped, doubled).
    warnings : list of str
        Problems reported to the page and the log (unrenderable frequencies...).
    refused : collections.Counter
        Requests and messages refused, by kind: ``host``, ``origin``, ``token`` (HTTP
        403), ``busy`` (503, too many sockets), ``message`` (a message that failed its
        check, answered with an error), ``oversized`` (a message over
        ``max_message_bytes``: that socket closed with 1009), ``hello`` (no valid hello
        in time), ``binary``.
    """

    def __init__(self, screens: SsvepScreens | P300Grid, plant: Any = None,
                 on_command: Any = None, bus: EventBus | None = None,
                 host: str = "127.0.0.1", port: int = 0, refresh_rate: float | None = None,
                 markers: bool = True, marker_name: str = "bcicore-app",
                 plant_rate: float = 30.0, controller_grace: float = 5.0,
                 max_clients: int = 8, max_message_bytes: int = MAX_BYTES,
                 hello_timeout: float = 10.0, allowed_hosts: tuple[str, ...] = ()):
        if not isinstance(screens, SsvepScreens | P300Grid):
            raise ValidationError("screens", "an SsvepScreens or a P300Grid",
                                  type(screens).__name__)
        if refresh_rate is not None:
            nominal_refresh_rate(refresh_rate)
        if not (isinstance(plant_rate, int | float) and math.isfinite(plant_rate)
                and plant_rate > 0):
            raise ValidationError("plant_rate", "a positive rate in Hz", plant_rate)
        if on_command is not None and not callable(on_command):
            raise ValidationError("on_command", "a callable taking a Command", on_command)
        check_int(max_clients, "max_clients", 1)
        check_int(max_message_bytes, "max_message_bytes", 1024)
        check_int(port, "port", 0, 65535)
        check_positive(controller_grace, "controller_grace")
        check_positive(hello_timeout, "hello_timeout")
        self.guard = Guard(host, port, allowed_hosts)
        self.screens = screens
        self.plant = plant
        self.on_command = on_command
        self.bus = bus
        self.host, self.port = host, int(port)
        self.refresh_override = refresh_rate
        self.markers = Markers(marker_name, enabled=markers)
        self.plant_rate = float(plant_rate)
        self.controller_grace = float(controller_grace)
        self.max_clients = int(max_clients)
        self.max_message_bytes = int(max_message_bytes)
        self.hello_timeout = float(hello_timeout)
        self.refused: Counter[str] = Counter()
        self.latencies: deque[dict[str, Any]] = deque(maxlen=100_000)
        self.frame_stats: dict[str, Any] = {}
        self.warnings: list[str] = []
        self.roles = Roles(controller_grace)  # the tabs that said hello, the lease
        self._sockets: set[Client] = set()   # every open WebSocket
        self._seq = 0
        self._pending: dict[int, tuple[float, str, float]] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._stopping: asyncio.Event | None = None
        self._start_error: BaseException | None = None
        self._subs: list[Subscription] = []
        self._decided: asyncio.Event | None = None
        self._flashes_done: dict[int, float] = {}
        self._tasks: list[asyncio.Task] = []
        self._ping_id = 0
        self._bursts: set[asyncio.Future] = set()

    # ------------------------------------------------------------------ lifecycle
    @property
    def token(self) -> str:
        """This run's token (in :attr:`url`; required on every request)."""
        return self.guard.token

    @property
    def base_url(self) -> str:
        """Address of the page without the token."""
        host = self.host
        if host in ("", "0.0.0.0"):
            host = "127.0.0.1"
        elif host in ("::", "[::]"):
            host = "[::1]"
        elif ":" in host and not host.startswith("["):
            host = f"[{host}]"
        return f"http://{host}:{self.port}/"

    @property
    def url(self) -> str:
        """Address of the page with its token, as the command prints it (after start)."""
        return f"{self.base_url}?token={self.token}"

    @property
    def ws_url(self) -> str:
        """The page's WebSocket address, token included."""
        return f"ws{self.base_url[4:]}ws?token={self.token}"

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, timeout: float = 10.0) -> str:
        """Serve in a background thread; returns the page's address."""
        if self.running:
            return self.url
        self._started.clear()
        self._thread = threading.Thread(target=self._serve, name="bcicore-app", daemon=True)
        self._thread.start()
        if not self._started.wait(timeout):
            raise AppError(f"the page server did not start within {timeout} s")
        if self._start_error is not None:
            raise AppError(f"the page server could not listen on {self.host}:{self.port}: "
                           f"{self._start_error}") from self._start_error
        return self.url

    def stop(self, timeout: float = 5.0) -> None:
        """Close every page connection and stop serving (idempotent)."""
        for sub in self._subs:
            try:
                sub.cancel()
            except BcicoreError:
                pass
        self._subs.clear()
        if self._loop is not None and self._stopping is not None and self.running:
            self._loop.call_soon_threadsafe(self._stopping.set)
        if self._thread is not None:
            self._thread.join(timeout)
        self.markers.close()

    def __enter__(self) -> AppServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._main())
        except BaseException as exc:  # surfaced by start()
            self._start_error = exc
            self._started.set()
        finally:
            loop.close()

    async def _main(self) -> None:
        self._stopping = asyncio.Event()
        self._decided = asyncio.Event()
        app = http_app(self, self._websocket)
        runner = web.AppRunner(app, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        await site.start()
        sockets = site._server.sockets if site._server is not None else []  # type: ignore
        if sockets:
            self.port = int(sockets[0].getsockname()[1])
        self.guard.port = self.port  # the Host/Origin a page must name
        logger.info("bcicore page at %s (token in the address start() returns)",
                    self.base_url)
        self._tasks = [asyncio.create_task(self._pinger())]
        if self.plant is not None:
            self._tasks.append(asyncio.create_task(self._plant_loop()))
        if isinstance(self.screens, P300Grid):
            self._tasks.append(asyncio.create_task(self._flash_loop()))
        self._started.set()
        try:
            await self._stopping.wait()
        finally:
            for task in [*self._tasks, *self._bursts]:
                task.cancel()
            for c in list(self._sockets):
                await c.ws.close()
            await runner.cleanup()

    # ------------------------------------------------------------------ WebSocket
    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if len(self._sockets) >= self.max_clients:
            self.refused["busy"] += 1
            logger.warning("refused a WebSocket from %s: %d open already (max_clients)",
                           request.remote, len(self._sockets))
            return web.Response(status=503, text="bcicore: too many connections\n",
                                headers=security_headers())
        ws = web.WebSocketResponse(heartbeat=5.0, max_msg_size=self.max_message_bytes)
        await ws.prepare(request)
        client = Client(ws)
        self._sockets.add(client)
        loop = asyncio.get_running_loop()
        hello_by = loop.time() + self.hello_timeout
        try:
            while True:
                # until its hello is accepted a socket has hello_timeout s; closing from
                # this task (not a timer's) keeps the close handshake whole (1008 arrives)
                wait = None if client.role is not None else max(0.0, hello_by - loop.time())
                try:
                    msg = await ws.receive(timeout=wait)
                except TimeoutError:
                    self.refused["hello"] += 1
                    await ws.close(code=WSCloseCode.POLICY_VIOLATION,
                                   message=b"no valid hello")
                    break
                if msg.type == WSMsgType.TEXT:
                    await self._message(client, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    self.refused["binary"] += 1
                    await self._error(client, "message: binary frames are not accepted")
                elif msg.type == WSMsgType.ERROR:  # too big (1009) or broken: closing
                    exc = ws.exception()
                    big = getattr(exc, "code", None) == WSCloseCode.MESSAGE_TOO_BIG
                    self.refused["oversized" if big else "message"] += 1
                    logger.warning("a page's socket failed: %s", exc)
                    break
                elif msg.type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED):
                    break
        finally:
            self._sockets.discard(client)
            self._leave(client)
        return ws

    async def _error(self, client: Client, reason: str) -> None:
        await self._send(client, {"type": "error", "error": reason})

    async def _message(self, client: Client, text: str) -> None:
        """One text frame: checked completely, then acted on (or answered with an error)."""
        try:
            data = parse_message(text)
            if (client.role is None) != (data["type"] == "hello"):
                raise MessageError("message: say hello first" if client.role is None
                                   else "hello: this socket has said hello already")
        except MessageError as exc:
            self.refused["message"] += 1
            logger.warning("refused a page message: %s", exc)
            await self._error(client, str(exc))
            return
        try:
            if client.role is None:
                await self._hello(client, data)
            else:
                await self._receive(client, data)
        except Exception:  # one failing message must not close the page's socket
            logger.exception("page message %.120r failed", data)
            await self._error(client, f"{data['type']}: failed on the server (see its log)")

    async def _hello(self, client: Client, data: dict[str, Any]) -> None:
        measured = data.get("refresh_measured")
        client.tab = data.get("tab") or uuid.uuid4().hex
        client.refresh_measured = None if measured is None else float(measured)
        client.resume = data.get("resume")
        if not data.get("viewer") and self.roles.may_control(client.resume):
            await self._promote(client)  # configures first: a failure leaves no controller
        else:
            self.roles.admit(client)
            await self._welcome(client)
        task = asyncio.ensure_future(self._ping_burst(client))
        self._bursts.add(task)
        task.add_done_callback(self._bursts.discard)

    async def _ping_burst(self, client: Client, n: int = 5) -> None:
        """A few round trips right away, so onsets get a good clock offset quickly."""
        for _ in range(n):
            await self._ping(client)
            await asyncio.sleep(0.02)

    async def _welcome(self, client: Client) -> None:
        welcome = {"type": "welcome", "role": client.role, "paradigm": self.screens.paradigm,
                   "tab": client.tab, "markers": list(self.markers.stream_names)}
        if client.role == "controller":
            welcome["resume"] = self.roles.key  # only the controller ever sees it
        await self._send(client, welcome)
        room = room_geometry(self.plant) if self.plant is not None else None
        if room is not None:
            await self._send(client, {"type": "room", "room": room})
        for w in self.warnings:
            await self._send(client, {"type": "warning", "message": w})
        for m in self.screens.snapshot():
            await self._send(client, m)

    async def _promote(self, client: Client) -> None:
        """Make ``client`` the controller: stimuli for its rate, a new resume key.

        Nothing changes if it raises (its hello is answered with an error), and a tab
        that closed or lost its turn while this was scheduled is not crowned.
        """
        if client.ws.closed or self.roles.controller not in (None, client) or (
                client.role is not None and client not in self.roles.tabs):
            return
        rate = self.refresh_override or client.refresh_measured
        if rate is not None:
            nominal = nominal_refresh_rate(rate)
            if nominal != self.screens.refresh_rate:
                before = self.screens.refresh_rate
                try:
                    problems = self.screens.configure(nominal)
                except Exception:
                    self.screens.refresh_rate = before  # as it was: no half-made controller
                    raise
                self.warnings = list(problems)
                for p in problems:
                    logger.warning("refresh rate %g Hz (measured %s): %s", nominal,
                                   client.refresh_measured, p)
                logger.info("stimuli for %g Hz (page measured %s Hz)", nominal,
                            client.refresh_measured)
        self.roles.crown(client)
        await self._welcome(client)
        for other in self.roles.tabs:  # viewers hear about the new rate/warnings too
            if other is not client:
                for m in self.screens.snapshot():
                    await self._send(other, m)

    def _leave(self, client: Client) -> None:
        was_controller = client.role == "controller"
        heir = self.roles.leave(client)
        if heir is not None:  # the controller's own tab, already reconnected
            asyncio.ensure_future(self._promote(heir))
        elif was_controller and self._loop is not None:
            self._loop.call_later(self.controller_grace + 0.05, self._hand_over)

    def _hand_over(self) -> None:
        """Grace over: the oldest viewer becomes the controller."""
        oldest = self.roles.successor()
        if oldest is not None:
            asyncio.ensure_future(self._promote(oldest))

    async def _send(self, client: Client, message: dict[str, Any]) -> None:
        if client.ws.closed:
            return
        if client.role != "controller" and "tiles" in message:
            # viewers draw no stimuli: labels and frequencies only
            message = {**message, "tiles": [{k: v for k, v in t.items()
                                             if k not in ("luminance", "levels")}
                                            for t in message["tiles"]]}
        try:
            await client.ws.send_str(json.dumps(message, separators=(",", ":")))
        except (ConnectionError, RuntimeError):
            pass  # the socket is closing: the page reconnects and gets a snapshot

    async def _broadcast(self, message: dict[str, Any]) -> None:
        for c in list(self.roles.tabs):
            await self._send(c, message)

    async def _receive(self, client: Client, data: dict[str, Any]) -> None:
        """A checked message (:data:`.messages.SCHEMAS`) of a tab that said hello."""
        kind = data["type"]
        if kind == "pong":
            t_send = client.pings.pop(data["id"], None)
            if t_send is not None:
                client.sync.add(t_send, float(data["page"]), clock())
                if not client.sync.good:
                    return
                early, client.early_onsets = client.early_onsets, []
                for onset in early:  # onsets that came before the first round trip
                    self._onset(client, onset)
            return
        if client.role != "controller":
            return  # viewers are read-only: keys, onsets and acks are the controller's
        if kind == "key":
            update = self.screens.key(data["key"])
            if update is not None:
                await self._apply(update, "keyboard", None)
        elif kind == "onset":
            self._onset(client, data)
        elif kind == "ack":
            self._ack(client, data)
        elif kind == "stats":
            before = self.frame_stats.get("dropped", 0) or 0
            self.frame_stats = data["stats"]
            dropped = self.frame_stats["dropped"]
            if dropped > before:
                logger.warning("the page dropped %d frame(s) in the last second (%d of %s "
                               "so far)", dropped - before, dropped,
                               self.frame_stats.get("frames"))
        elif kind == "focus":
            client.focused = bool(data["focused"] and data["visible"])
        elif kind == "flashes_done" and isinstance(self.screens, P300Grid) \
                and data["id"] == self.screens.schedule_id:  # only the schedule playing
            self._flashes_done[data["id"]] = clock()
            self.screens.played = data["id"]

    def _onset(self, client: Client, data: dict[str, Any]) -> None:
        page_ms = data["t"]
        if not client.sync.good:  # published once the clock offset is known well
            client.early_onsets.append(data)
            del client.early_onsets[:-1000]
            return
        event = {k: v for k, v in data.items() if k not in ("type", "t")}
        # the offset's error is at most half the round trip it comes from
        event["clock_error_ms"] = round(500.0 * client.sync.rtt, 3)
        self.markers.push(event, client.sync.to_server(float(page_ms)))

    def _ack(self, client: Client, data: dict[str, Any]) -> None:
        seq = data.get("seq")
        pending = self._pending.pop(seq, None) if isinstance(seq, int) else None
        if pending is None or not client.sync.ready:
            return
        t_inject, source, t_sent = pending
        row: dict[str, Any] = {"seq": seq, "source": source,
                               "server_ms": 1000.0 * (t_sent - t_inject)}
        for key in ("applied", "painted"):
            if isinstance(data.get(key), int | float):
                row[f"{key}_ms"] = 1000.0 * (client.sync.to_server(float(data[key]))
                                             - t_inject)
        self.latencies.append(row)

    async def _ping(self, client: Client) -> None:
        self._ping_id += 1
        ping_id = self._ping_id
        client.pings[ping_id] = client.last_ping = clock()
        if len(client.pings) > 50:  # unanswered pings of a stalled page
            client.pings.pop(next(iter(client.pings)))
        await self._send(client, {"type": "ping", "id": ping_id})

    async def _pinger(self) -> None:
        # once a second; four times a second while a tab's best round trip is still slow
        # (a busy machine): the offset, and the error each marker states, improve sooner
        while True:
            await asyncio.sleep(_PING_PERIOD / 4)
            now = clock()
            for c in list(self.roles.tabs):
                fast = c.sync.good and c.sync.rtt < _GOOD_RTT
                if now - c.last_ping >= (_PING_PERIOD if fast else _PING_PERIOD / 4):
                    await self._ping(c)

    # ------------------------------------------------------------------ driving
    def _post(self, kind: str, payload: Any) -> None:
        loop = self._loop
        if loop is None or not self.running:
            raise AppError("the page server is not running: call start() first")
        t = clock()
        loop.call_soon_threadsafe(lambda: asyncio.ensure_future(
            self._injected(kind, payload, t)))

    def on_decision(self, decision: Decision) -> None:
        """Hand a detector's decision to the page (any thread; returns at once).

        A confident decision whose label is on screen selects it (SSVEP: the frequency's
        tile; P300: the cell); rest (``label is None``) and unconfident decisions are
        ignored. Put a selection policy (dwell, accumulation) in front and call
        :meth:`on_selection` with its output to decide otherwise.
        """
        if not isinstance(decision, Decision):
            raise ValidationError("decision", "a bcicore.protocols.Decision",
                                  type(decision).__name__)
        self._post("decision", decision)

    def on_selection(self, selection: Any) -> None:
        """Select an option: a :class:`~bcicore.protocols.Selection`, an index or a label."""
        self._post("selection", selection)

    def push(self, update: Update) -> None:
        """Show ``update`` (messages broadcast, commands carried out) from any thread: a
        program that drives the page itself (a calibration's cues, a session's
        interrupts)."""
        if not isinstance(update, Update):
            raise ValidationError("update", "a bcicore.app.screens.Update",
                                  type(update).__name__)
        self._post("update", update)

    def controller_state(self) -> dict[str, Any]:
        """Whether a controlling tab is connected, and whether it is visible and focused
        (as its last ``focus`` message said; a tab that never said counts as focused)."""
        c = self.roles.controller
        return {"connected": c is not None,
                "focused": c is not None and c.focused,
                "synced": c is not None and c.sync.good}

    def attach(self, bus: EventBus, decisions: str = "bci.decision",
               selections: str | None = "bci.selection") -> list[Subscription]:
        """Take decisions (and selections) published on ``bus`` under these topics.

        The handlers only hand the payload to the server's loop, so they are subscribed
        ``"sync"``: no queue, no dropped events, no extra thread hop.
        """
        if not isinstance(bus, EventBus):
            raise ValidationError("bus", "an EventBus", type(bus).__name__)
        subs = [bus.subscribe(decisions, lambda e: self.on_decision(e.payload),
                              policy="sync", name="bcicore-app-decisions")]
        if selections is not None:
            subs.append(bus.subscribe(selections, lambda e: self.on_selection(e.payload),
                                      policy="sync", name="bcicore-app-selections"))
        self._subs.extend(subs)
        if self.bus is None:
            self.bus = bus
        return subs

    async def _injected(self, kind: str, payload: Any, t_inject: float) -> None:
        try:
            update = (payload if kind == "update" else self.screens.decision(payload)
                      if kind == "decision" else self.screens.selection(payload))
        except BcicoreError:
            logger.exception("%s %r rejected", kind, payload)
            return
        if update is not None:
            await self._apply(update, kind, t_inject)

    async def _apply(self, update: Update, source: str, t_inject: float | None) -> None:
        for i, message in enumerate(update.messages):
            if i == 0:
                self._seq += 1
                message = {**message, "seq": self._seq}
                if t_inject is not None:
                    self._pending[self._seq] = (t_inject, source, clock())
                    if len(self._pending) > 1000:  # acks of a vanished page
                        self._pending.pop(next(iter(self._pending)))
            await self._broadcast(message)
        for command in update.commands:
            self._command(command)
        if isinstance(self.screens, P300Grid) and update.commands and self._decided:
            self._decided.set()

    def _command(self, command: Command) -> None:
        if self.bus is not None and not self.bus.closed:
            self.bus.publish("menu.command", command)
        try:
            if self.on_command is not None:
                self.on_command(command)
            elif self.plant is not None:
                if command.name == "robot":
                    if command.args.get("plant"):
                        self.plant.apply(command.args["plant"])
                else:
                    apply_menu_command(self.plant, command)
        except Exception:  # a failing command must not stop the page
            logger.exception("command %r failed", command)

    # ------------------------------------------------------------------ loops
    async def _plant_loop(self) -> None:
        period = 1.0 / self.plant_rate
        last = clock()
        while True:
            await asyncio.sleep(period)
            now = clock()
            try:
                self.plant.step(min(0.25, now - last))
            except Exception:
                logger.exception("plant.step failed; the top view stops updating")
                return
            last = now
            await self._broadcast({"type": "plant", **plant_state(self.plant)})

    async def _flash_loop(self) -> None:
        grid = self.screens
        assert isinstance(grid, P300Grid) and self._decided is not None
        while True:
            controller = self.roles.controller
            if controller is None or grid.refresh_rate is None or grid.paused \
                    or not controller.sync.good:
                await asyncio.sleep(0.05)
                continue
            self._decided.clear()
            msg = grid.new_schedule()
            n_frames = len(msg["codes"]) * (msg["on_frames"] + msg["off_frames"])
            await self._broadcast(msg)
            deadline = clock() + n_frames / grid.refresh_rate + 2.0
            while msg["id"] not in self._flashes_done and clock() < deadline \
                    and not self._decided.is_set() \
                    and not self._stopping.is_set():  # type: ignore[union-attr]
                await asyncio.sleep(0.01)
            if self._flashes_done.pop(msg["id"], None) is None and self._decided.is_set():
                # decided early (dynamic stopping): the rest of the schedule would only
                # keep the user waiting, its flashes dropped from the evidence
                await self._broadcast({"type": "flashes_stop", "id": msg["id"]})
            try:
                await asyncio.wait_for(self._decided.wait(), grid.decision_timeout)
            except TimeoutError:
                logger.info("no decision within %g s of flash schedule %d",
                            grid.decision_timeout, msg["id"])
                continue
            await asyncio.sleep(grid.feedback)

    # ------------------------------------------------------------------ tests, tools
    def drop_connections(self) -> None:
        """Close every page's socket (the pages reconnect by themselves)."""
        if self._loop is None:
            raise AppError("the page server is not running")

        async def _close() -> None:
            for c in list(self._sockets):
                await c.ws.close()

        asyncio.run_coroutine_threadsafe(_close(), self._loop).result(5.0)

    def clients(self) -> list[dict[str, Any]]:
        """Connected tabs: their id, role and measured refresh rate."""
        return [{"tab": c.tab, "role": c.role, "refresh_measured": c.refresh_measured,
                 "rtt_ms": 1000 * c.sync.rtt} for c in list(self.roles.tabs)]
