"""The live P300 session: the page's flashes + EEG -> runner -> saved P300 decoder -> grid
cell -> robot command, recorded.

:class:`LiveP300Session` is the live counterpart of the simulated grid session
(:class:`bcicore_robot.grid_session.GridSession`): the page shows the 4x4 grid of the
robot's commands (:class:`~bcicore.app.session_screens.P300SessionGrid`, the plant's
grid actions) and the robot's top view; the page server plays one flash schedule per
selection (``n_repetitions`` of the saved detector); the page's frame-exact flash onsets
(the ``<marker_name>-events`` LSL stream, each flash tagged with its schedule) and the
live EEG go through the :class:`~bcicore.stream.runner.OnlineRunner` into the saved
:class:`~bcicore.p300.online.P300StreamDetector`. Each confident decision selects the
cell at its row and column; the world carries the cell's command out in wall-clock time.
A decision that stopped early (dynamic stopping) ends its schedule's evidence: the rest
of the schedule's flashes are dropped, never counted for the next selection.

The *world* is built by name (``bcicore_robot.live_grid:LiveGrid`` by default; bcicore
never imports the robot package) with ``layout`` (rows of cell labels, the grid's shape
the detector's), ``plant`` (drawn; its vocabulary gives the cells' actions), ``bus``
(its ``grid.command`` events are recorded as ``commands``, ``grid.cancel`` as
``cancels``: a safety stop's cancelled command), ``execute(command)``,
``advance(dt) -> bool``, ``halt()``, ``resume(walking)``, ``walking``, ``pose()``,
``status()`` (shown on the page), ``trials`` and ``close()``. The robot side keeps the
seed's no-stacking rule: a cell decided while the robot is busy is dropped and counted.

Safety, threads and recording are those of the SSVEP session
(:class:`~bcicore.live.session_base.SessionBase`): the robot stops and the page says why
when no EEG sample arrived for ``stall`` s (a P300 detector decides only once a
selection: the samples, not the decisions, say the EEG is alive), the samples were
non-finite for ``quality`` s, the controlling tab closed or lost the focus, or on
Escape; the flashes go on and a selection resumes. Recorded: the EEG, the page's
markers, and the event streams ``decisions``, ``selections``, ``commands``, ``poses``,
``safety`` and ``trials``; :func:`replay_p300_session` re-runs the recording (EEG and
recorded flashes) through the saved decoder and compares the decisions and the
selections with the live ones.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..app.markers import clock
from ..app.plant import grid_actions
from ..app.screens import Update
from ..app.server import AppServer
from ..app.session_screens import P300SessionGrid
from ..errors import ValidationError
from ..p300.online import P300StreamDetector
from ..p300.speller import CommandGrid
from ..persistence import load_decoder
from ..stream.recording import read_events, read_markers
from ..stream.sources import Marker
from .calibrate import marker_code
from .session_base import (
    Heartbeat,
    RecordedMarkers,
    SessionBase,
    SessionPlant,
    replay_decisions,
)

__all__ = ["LiveP300Session", "replay_p300_session", "DEFAULT_GRID_WORLD", "FlashEvents",
           "flash_markers", "check_p300_detector", "check_decoder_paradigm",
           "WORLD_MEMBERS"]

logger = logging.getLogger("bcicore.live")

#: The world of a P300 grid session ("module:attribute", like an entry point).
DEFAULT_GRID_WORLD = "bcicore_robot.live_grid:LiveGrid"

#: What a grid session's world must have.
WORLD_MEMBERS = ("layout", "plant", "bus", "execute", "advance", "halt", "resume",
                 "walking", "pose", "status", "trials", "close")


def check_p300_detector(detector: Any, argument: str = "decoder") -> P300StreamDetector:
    """``detector`` if it is a P300 one, else a ValidationError naming what it is."""
    if not isinstance(detector, P300StreamDetector):
        raise ValidationError(argument, "a P300 decoder (a P300StreamDetector: bcicore "
                              "calibrate --paradigm p300)",
                              f"{type(detector).__name__} (an SSVEP decoder: bcicore "
                              "session --paradigm ssvep)" if getattr(detector, "freqs", None)
                              else type(detector).__name__)
    return detector


def check_decoder_paradigm(path: Any, paradigm: str) -> None:
    """Refuse a saved decoder of the other paradigm before anything is built."""
    detector = load_decoder(path).detector
    is_p300 = isinstance(detector, P300StreamDetector)
    if paradigm == "p300":
        check_p300_detector(detector, "--decoder")
    elif is_p300:
        raise ValidationError("--decoder", "an SSVEP decoder (bcicore calibrate "
                              "--paradigm ssvep) for --paradigm ssvep",
                              f"a P300 decoder ({path}: use bcicore session --paradigm "
                              "p300)")


def _check_world(world: Any, detector: P300StreamDetector) -> CommandGrid:
    missing = [m for m in WORLD_MEMBERS if not hasattr(world, m)]
    if missing:
        raise ValidationError("world", "a grid session's world (" + ", ".join(WORLD_MEMBERS)
                              + "), e.g. " + DEFAULT_GRID_WORLD,
                              f"{type(world).__name__} without {', '.join(missing)}")
    grid = CommandGrid(world.layout)
    if (grid.n_rows, grid.n_cols) != (detector.grid.n_rows, detector.grid.n_cols):
        raise ValidationError("world", f"a {detector.grid.n_rows}x{detector.grid.n_cols} "
                              "grid, the decoder's", f"{grid.n_rows}x{grid.n_cols}")
    return grid


def flash_markers(markers: Iterable[Any], seen: set | None = None) -> list[Marker]:
    """The page's flashes among ``markers`` (its ``-events`` stream: JSON objects) as
    ``Marker(timestamp, (schedule, code))``, one a flash (``seen``: the keys met so far)."""
    seen = set() if seen is None else seen
    out = []
    for m in markers:
        ts, code = (m["timestamp"], m["code"]) if isinstance(m, dict) else (m[0], m[1])
        event = marker_code({"code": code})
        if event is None or event.get("kind") != "flash":
            continue
        sid, index, c = event.get("id"), event.get("index"), event.get("code")
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (sid, index, c)):
            continue
        if (sid, index) in seen:  # one onset a flash
            continue
        seen.add((sid, index))
        out.append(Marker(float(ts), (sid, c)))
    return out


class FlashEvents:
    """The page's ``-events`` marker source as the detector's flashes (see
    :func:`flash_markers`); everything else of it is only recorded."""

    def __init__(self, markers: Any):
        self.markers = markers
        self._seen: set = set()

    def read(self, timeout: float | None = 0.0) -> list[Marker]:
        return flash_markers(self.markers.read(timeout=timeout), self._seen)

    def reconnect(self, timeout: float = 0.5) -> bool:
        reconnect = getattr(self.markers, "reconnect", None)
        return bool(reconnect(timeout=timeout)) if callable(reconnect) else True

    def close(self) -> None:
        self.markers.close()


class LiveP300Session(SessionBase):
    """A live P300 grid session (see the module).

    Parameters
    ----------
    source : Source
        The live EEG (its rate and montage were checked against the decoder).
    detector : P300StreamDetector
        The saved decoder's detector.
    world : object
        The robot side (see the module).
    recorder : Recorder, optional
        Everything is recorded through it.
    markers : marker source, optional
        The page's ``<marker_name>-events`` stream: recorded, and its flashes given to
        the detector.
    stall, quality : float
        Seconds of silence / of bad windows before the robot stops.
    flash_duration, isi, min_gap : float
        The flash schedule (as calibrated: the seed's 0.1, 0.1, 0.6 s); its repetitions
        are the detector's ``n_repetitions``.
    feedback, decision_timeout : float
        Seconds the decoded cell is shown, and seconds after a schedule's last flash to
        wait for a decision before flashing again (:class:`~bcicore.app.screens.P300Grid`).
    random_state : int, optional
        Seeds the flash orders.
    host, port, marker_name, plant_rate :
        Of the page server (:class:`~bcicore.app.server.AppServer`).
    """

    def __init__(self, source: Any, detector: Any, world: Any, *, recorder: Any = None,
                 markers: Any = None, stall: float = 2.0, quality: float = 2.0,
                 flash_duration: float = 0.1, isi: float = 0.1, min_gap: float = 0.6,
                 feedback: float = 1.0, decision_timeout: float = 2.0,
                 random_state: int | None = None, host: str = "127.0.0.1", port: int = 0,
                 marker_name: str = "bcicore-app", plant_rate: float = 30.0):
        self.detector = check_p300_detector(detector, "detector")
        self.page_grid = _check_world(world, self.detector)
        self._init_base(source, recorder, markers, stall, quality)
        self.world = world
        self.screens = P300SessionGrid(self.page_grid, self.detector.n_repetitions,
                                       flash_duration, isi, min_gap,
                                       random_state=random_state, feedback=feedback,
                                       decision_timeout=decision_timeout,
                                       actions=grid_actions(world.plant),
                                       status=world.status)
        self.server = AppServer(self.screens, plant=SessionPlant(self), host=host, port=port,
                                on_command=self._on_command, marker_name=marker_name,
                                plant_rate=plant_rate)
        if recorder is not None:
            recorder.attach(world.bus, {"grid.command": "commands",
                                         "grid.cancel": "cancels"})
        self.n_unconfident = 0
        self.epoch_to_command: list[float] = []  # s: epoch's last sample -> command

    #: A P300 detector decides once a selection: the EEG is alive while samples come.
    stall_what = "EEG samples"

    def _runner_source(self, source: Any) -> Any:
        return Heartbeat(source, self._on_chunk)

    def _runner_markers(self, markers: Any) -> Any:
        return None if markers is None else FlashEvents(markers)

    def _on_chunk(self, x: Any) -> None:
        """EEG arrived (the stall rule); non-finite samples start the quality clock."""
        now = time.monotonic()
        self._last_eeg = now
        if np.isfinite(x).all():
            self._bad_since = None
        elif self._bad_since is None:
            self._bad_since = now

    # ------------------------------------------------------------------ runner thread
    def _on_decision(self, live: Any) -> None:
        self._note_decision(live)
        if live.label is None or not live.confident:
            self.n_unconfident += 1  # the page flashes again after its decision timeout
            return
        r, c = self.detector.grid.position(live.label)
        label = self.page_grid.label(r, c)  # the world's command at the decoded cell
        now = clock()
        # the decision used the samples up to the chunk that let the quality lookahead
        # past the epoch: from that chunk's arrival to the command is bcicore's latency;
        # from the epoch's last sample adds the lookahead (125 ms) and the amplifier's
        # own delay (the virtual subject's 0.3 s buffer)
        epoch = now - live.timestamp if math.isfinite(live.timestamp) else math.nan
        latency = now - live.arrival if math.isfinite(live.arrival) else epoch
        self.sample_to_command.append(latency)
        self.epoch_to_command.append(epoch)
        row = {"time": live.time, "decoded": live.label, "label": label, "cell": [r, c],
               "posterior": float(max(live.scores)), "sample_to_command_ms": 1e3 * latency,
               "epoch_to_command_ms": 1e3 * epoch,
               "decision_latency_ms": 1e3 * float(live.latency)}
        self.selections.append(row)
        self._log("selections", row, live.timestamp)
        self.server.on_selection(label)

    # ------------------------------------------------------------------ server thread
    def _on_command(self, command: Any) -> None:
        self.n_selections += 1
        self._resume_on_selection(command.args.get("label"))
        self.world.execute(command)
        self._note_trials()
        self.server.push(Update([self.screens.grid_message()]))

    def _tick(self, dt: float) -> None:
        if self._check_safety():
            return  # the world stands still until a selection
        changed = self.world.advance(dt)
        if self._note_trials() or changed:
            self.server.push(Update([self.screens.grid_message()]))
        self._log_pose()

    # ------------------------------------------------------------------ running
    def close(self) -> dict[str, Any]:
        """Stop everything; returns the session's figures."""
        out = self._close_runner()
        status = self.world.status()
        out.update(unconfident=self.n_unconfident, robot=status,
                   commands=int(getattr(self.world, "n_commands", self.n_selections)),
                   executed=int(status.get("executed", 0)),
                   dropped=int(status.get("dropped", 0)),
                   cancelled=int(status.get("cancelled", 0)),
                   dropped_flashes=int(self.detector.n_dropped_flashes),
                   epoch_to_command_ms=[1e3 * v for v in self.epoch_to_command
                                        if math.isfinite(v)])
        return out


def replay_p300_session(folder, decoder, chunk: int | None = None) -> dict[str, Any]:
    """Run a P300 session's recording through ``decoder`` and compare with its live run.

    The recorded EEG and the page's recorded flashes (with their schedules) go through
    an :class:`~bcicore.stream.runner.OnlineRunner` as live
    (:func:`~bcicore.live.session_base.replay_decisions`).

    Returns
    -------
    dict
        ``replay_decisions``' figures, and ``selections_live``, ``selections_replay``
        (the cells of the confident decisions), ``selections_match``; ``matches`` is
        both the decisions' and the selections' match.
    """
    markers = RecordedMarkers(flash_markers(read_markers(folder)))
    out = replay_decisions(folder, decoder, chunk, markers=markers)
    live = [e["payload"]["decoded"] for e in read_events(folder, "selections")]
    replayed = [d["label"] for d in out.pop("replayed") if d["confident"]
                and d["label"] is not None]
    same = live == replayed[:len(live)] and len(replayed) >= len(live)
    out.update(selections_live=len(live), selections_replay=len(replayed),
               selections_match=bool(same), matches=bool(out["matches"] and same))
    return out
