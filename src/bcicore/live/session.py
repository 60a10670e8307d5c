"""The live session: EEG -> runner -> saved decoder -> policy -> menu -> robot, recorded.

:class:`LiveSession` runs what a simulated session runs with three parts swapped: the
user is a person (or the virtual subject), the decisions come from a live source
through the :class:`~bcicore.stream.runner.OnlineRunner` and a saved decoder, the clock
is the wall. The *world* — the robot, its room, demonstrations and skills — is an object
built by name (``bcicore_robot.live:LiveNavigation`` by default; bcicore never imports
the robot package) with ``menu``, ``plant``, ``bus``, ``execute(command)``,
``advance(dt) -> bool``, ``halt()``, ``resume(walking)``, ``walking``, ``pose()``,
``trials``, ``cut_trial(reason) -> bool`` (record the running trial as unfinished when
the session ends before what it was asked for is done) and ``close()``. ``bcicore
session`` builds the robot first, through the plugin registry (``--plant NAME
--plant-param KEY=VALUE``, as ``bcicore app``), and gives it to the world as ``plant=``:
the room is the plant's parameter, not the core's.

Threads: the runner's thread delivers decisions (policy, selection posted to the page
server); the page server's thread carries out selections and commands and steps the
world at ``plant_rate`` Hz in wall-clock time (the page draws it), so the world is only
ever touched from one thread.

Safety (checked every world step, before the world moves): the robot stops, the page
says why, and the world stands still while

* no decision arrived for ``stall`` s (the EEG stalled: amplifier off, stream gone),
* the decisions' windows were bad (non-finite scores, the runner's quality hold) for
  more than ``quality`` s,
* no controlling tab is connected, or it lost the keyboard focus or was hidden,
* the emergency key (Escape) was pressed;

it resumes only on a selection (the robot walks again if it walked before).

After every selection the stimuli pause until the detector's first rest decision (at
most ``max_blank`` s), the policy is not fed meanwhile and starts afresh after it: the
simulated sessions' ``blank="rest"`` (:class:`~bcicore.stream.selector.StreamSelector`),
so a user can select the option at the same position twice in a row.

Recorded (:class:`~bcicore.stream.recorder.Recorder`, one folder): the EEG, the page's
markers, and the event streams ``decisions``, ``selections``, ``screens``, ``commands``,
``poses`` (2 Hz), ``safety`` and ``trials``; :func:`replay_session` runs the recording
through the saved decoder and compares its decisions with the live ones.
"""

from __future__ import annotations

import importlib
import logging
import math
from typing import Any

from ..app.markers import clock
from ..app.screens import Update
from ..app.server import AppServer
from ..app.session_screens import SessionScreens
from ..errors import ValidationError
from .session_base import SessionBase, SessionPlant, percentiles, replay_decisions
from .session_p300 import check_decoder_paradigm

__all__ = ["LiveSession", "replay_session", "load_world", "DEFAULT_WORLD", "percentiles",
           "check_decoder_paradigm"]

logger = logging.getLogger("bcicore.live")

#: The world of a navigation session ("module:attribute", like an entry point).
DEFAULT_WORLD = "bcicore_robot.live:LiveNavigation"


def load_world(target: str, **params: Any) -> Any:
    """Build the world ``"module:attribute"`` with ``params`` (the robot package's by
    default: its name is configuration, as an entry point's, not an import of bcicore)."""
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ValidationError("world", "'module:attribute'", target)
    try:
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ValidationError("world", "an importable 'module:attribute' (the robot "
                              "extra: pip install 'bcicore[robot]')",
                              f"{target} ({exc})") from None
    return obj(**params)


class LiveSession(SessionBase):
    """A live hierarchical session (see the module).

    Parameters
    ----------
    source : Source
        The live EEG (its rate and montage were checked against the decoder).
    detector : StreamDetector
        The saved decoder's detector.
    policy : selection policy
        Fitted (its operating point from the calibration).
    world : object
        The robot side (see the module).
    recorder : Recorder, optional
        Everything is recorded through it.
    markers : marker source, optional
        The page's marker stream (recorded).
    stall, quality : float
        Seconds of silence / of bad windows before the robot stops.
    host, port, marker_name, plant_rate, feedback :
        Of the page server (:class:`~bcicore.app.server.AppServer`).
    """

    def __init__(self, source: Any, detector: Any, policy: Any, world: Any, *,
                 recorder: Any = None, markers: Any = None, stall: float = 1.0,
                 quality: float = 1.0, host: str = "127.0.0.1", port: int = 0,
                 marker_name: str = "bcicore-app", plant_rate: float = 30.0,
                 feedback: float = 0.5, max_blank: float = 3.0):
        freqs = [float(f) for f in getattr(detector, "freqs", ())]
        if not freqs:
            raise ValidationError("detector", "an SSVEP detector with target freqs",
                                  type(detector).__name__)
        self._init_base(source, recorder, markers, stall, quality)
        self.detector, self.policy, self.world = detector, policy, world
        self.max_blank = float(max_blank)
        self._blank_since: float | None = None
        self.screens = SessionScreens(menu=world.menu, freqs=freqs, feedback=feedback,
                                      speed=float(getattr(world.plant, "speed", 0.25)))
        self.screens.on_select = self._on_select
        self.server = AppServer(self.screens, plant=SessionPlant(self), host=host, port=port,
                                on_command=self._on_command, marker_name=marker_name,
                                plant_rate=plant_rate)
        if recorder is not None:
            recorder.attach(world.bus, {"menu.*": "commands"})
        self._seen_screen = self.screens.screen
        self._logged_screen = -1
        self._n_trials = len(world.trials)

    # ------------------------------------------------------------------ runner thread
    def _on_decision(self, live: Any) -> None:
        now = self._note_decision(live)
        if self._blank_since is not None:  # the pause after a selection
            if live.label is None or now - self._blank_since > self.max_blank:
                self._blank_since = None
                self.policy.reset()  # afresh from rest, as every calibration trial
                self._seen_screen = self.screens.screen
                self.server.push(Update([self.screens.screen_message()])
                                 if not self.screens.blank else self.screens.unblank())
            return
        if self.screens.screen != self._seen_screen:  # the options changed: void
            self._seen_screen = self.screens.screen
            self.policy.void()
        for choice in self.policy.update([live.decision]):
            index = self.screens.index_of(choice.label)
            if index is None or index >= len(self.screens.menu.options):
                continue
            latency = clock() - live.timestamp if math.isfinite(live.timestamp) else math.nan
            self.sample_to_command.append(latency)
            row = {"time": live.time, "label": choice.label, "index": index,
                   "screen": self.screens.screen, "state": self.screens.menu.state,
                   "sample_to_command_ms": 1e3 * latency,
                   "decision_latency_ms": 1e3 * float(live.latency)}
            self.selections.append(row)
            self._log("selections", row, live.timestamp)
            if self.screens.blank:
                self._blank_since = now
            self.server.on_selection(index)
            break  # the pause begins: later choices of this decision are void

    # ------------------------------------------------------------------ server thread
    def _screen_row(self) -> dict[str, Any]:
        msg = self.screens.screen_message()
        return {k: v for k, v in msg.items() if k not in ("tiles",)}

    def _on_select(self, index: int, label: str) -> None:
        self.n_selections += 1
        self._resume_on_selection(label)

    def _on_command(self, command: Any) -> None:
        self.world.execute(command)

    def _after_change(self) -> None:
        if self.screens.screen != self._logged_screen:
            self._logged_screen = self.screens.screen
            self._log("screens", self._screen_row())

    def _tick(self, dt: float) -> None:
        if self._check_safety():
            return  # the world stands still until a selection
        changed = self.world.advance(dt)
        if self._note_trials():  # a trial ended (here or by a command)
            changed = True
        if changed:
            self.screens.screen += 1  # a new screen (interrupt, next trial): the page
            # redraws it, the policy voids its evidence
            self.server.push(Update([self.screens.screen_message()]))
        self._after_change()
        self._log_pose()

    # ------------------------------------------------------------------ running
    def close(self) -> dict[str, Any]:
        """Stop everything; returns the session's figures."""
        return self._close_runner()


def replay_session(folder, decoder, chunk: int | None = None) -> dict[str, Any]:
    """Run a session's recording through ``decoder`` and compare with its live decisions.

    The recorded samples go through an :class:`~bcicore.stream.runner.OnlineRunner`
    (its quality hold and gap handling included) with their recorded time stamps.

    Returns
    -------
    dict
        ``n_live``, ``n_replay``, ``matches`` (same number, and every decision with the
        same time, segment, label and confidence), ``first_mismatch`` (index or None).
    """
    return replay_decisions(folder, decoder, chunk)
