"""The SSVEP calibration on the page: cued trials (cue, flicker, pause) as screens.

:class:`CalibrationScreens` is an :class:`~bcicore.app.screens.SsvepScreens` whose tiles
never change: one tile per stimulation frequency, all flickering together during a
trial's stimulation (as the LEDs of the ssvep-exo protocol), each trial announced by a
cue that says which tile to look at, or "rest": look at the fixation cross. Every screen
message carries a ``calibration`` object (``trial``, ``n_trials``, ``phase`` in ``cue`` /
``flicker`` / ``pause`` / ``done``, ``cue``: the tile index or None for rest), which the
page draws and which a read-only tab (the virtual subject) follows. The page publishes
the onset of each flicker (``ssvep_start``, with the trial's screen number) and its end
(``ssvep_stop``) as LSL markers; the driver (:mod:`bcicore.live.calibrate`) publishes the
cue itself.

:class:`P300CalibrationGrid` is the P300 copy-spelling calibration: the 4x4
:class:`~bcicore.app.screens.P300Grid` with one cued cell per sequence. The grid stays
paused but for one flash schedule a sequence (:meth:`P300CalibrationGrid.flash`: the
server's flash loop plays exactly one schedule and the grid pauses again); its ``grid``
messages carry ``calibration`` (``trial``, ``n_trials``, ``phase``, ``cue``: the cued
label, ``cell``: its row and column) and the page frames the cued cell. The page publishes
every flash's frame-exact onset (``{"kind": "flash", "id", "index", "code"}``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..errors import ValidationError
from .screens import P300Grid, SsvepScreens, Update

__all__ = ["CalibrationScreens", "P300CalibrationGrid", "PHASES"]

PHASES = ("cue", "flicker", "pause", "done")


class _CueMenu:
    """The fixed "menu" of a calibration: the tiles, no transitions."""

    def __init__(self, options: tuple[str, ...]):
        self.options = options
        self.state = "calibration"
        self.title = "Calibration"


class _DriverPaced:
    """What the calibration screens share: the driver paces them, so decisions,
    selections and keys change nothing (inputs to select are counted as ignored)."""

    n_ignored: int

    def select(self, index: Any) -> Update | None:
        self.n_ignored += 1  # nothing to select in a calibration
        return None

    def decision(self, decision: Any) -> Update | None:
        return self.select(decision)

    def selection(self, selection: Any) -> Update | None:
        return self.select(selection)

    def key(self, key: str) -> Update | None:
        return None  # the driver paces the trials; keys change nothing


class CalibrationScreens(_DriverPaced, SsvepScreens):
    """Cued SSVEP trials: every tile flickers, the cue says which one to look at.

    Parameters
    ----------
    freqs : sequence of float
        One stimulation frequency (Hz) per tile.
    labels : sequence of str, optional
        Tile labels (default: the frequencies, e.g. ``"13 Hz"``).
    method, phases, gamma :
        As :class:`~bcicore.app.screens.SsvepScreens`.
    """

    def __init__(self, freqs: Sequence[float] = (13.0, 17.0, 21.0),
                 labels: Sequence[str] | None = None, method: str = "auto",
                 phases: Sequence[float] | None = None, gamma: str | float = "srgb"):
        super().__init__(freqs=freqs, method=method, phases=phases, gamma=gamma,
                         feedback=0.0)
        labels = tuple(f"{f:g} Hz" for f in self.freqs) if labels is None else tuple(labels)
        if len(labels) != len(self.freqs) or not all(isinstance(x, str) for x in labels):
            raise ValidationError("labels", f"{len(self.freqs)} strings, one per tile",
                                  labels)
        self.menu = _CueMenu(labels)  # type: ignore[assignment]
        self.paused = True
        self.trial = 0
        self.n_trials = 0
        self.phase = "cue"
        self.cue_index: int | None = None

    def screen_message(self, selected: tuple[int, str] | None = None) -> dict[str, Any]:
        msg = super().screen_message(selected)
        cue = self.cue_index
        if self.phase == "done":
            msg["title"] = "Calibration done: thank you"
        elif cue is None:
            msg["title"] = "Rest: look at the cross, not at the tiles"
        else:
            msg["title"] = f"Look at the tile {self.menu.options[cue]}"
        msg["calibration"] = {"trial": self.trial, "n_trials": self.n_trials,
                              "phase": self.phase, "cue": self.cue_index}
        return msg

    def _phase(self, phase: str) -> Update:
        self.phase = phase
        self.paused = phase != "flicker"
        return Update([self.screen_message()])

    def cue(self, trial: int, n_trials: int, index: int | None) -> Update:
        """Trial ``trial`` (1-based) of ``n_trials`` is announced: tile ``index`` or rest."""
        if index is not None and not (isinstance(index, int) and 0 <= index < len(self.freqs)):
            raise ValidationError("index", f"a tile index in [0, {len(self.freqs)}) or None "
                                  "(rest)", index)
        self.trial, self.n_trials, self.cue_index = int(trial), int(n_trials), index
        self.screen = self.trial  # the flicker onset marker names its trial
        return self._phase("cue")

    def flicker(self) -> Update:
        """Every tile flickers (the page publishes the onset)."""
        return self._phase("flicker")

    def pause(self) -> Update:
        """The flicker stops (the page publishes its end)."""
        return self._phase("pause")

    def done(self) -> Update:
        self.cue_index = None
        return self._phase("done")



class P300CalibrationGrid(_DriverPaced, P300Grid):
    """Cued P300 sequences: the cue names a cell, then one schedule of flashes plays.

    Parameters
    ----------
    grid, n_repetitions, flash_duration, isi, min_gap, random_state :
        As :class:`~bcicore.app.screens.P300Grid` (one sequence's schedule).
    """

    def __init__(self, grid: Any = None, n_repetitions: int = 3,
                 flash_duration: float = 0.1, isi: float = 0.1, min_gap: float = 0.6,
                 random_state: Any = None):
        super().__init__(grid, n_repetitions, flash_duration, isi, min_gap, random_state,
                         feedback=0.0, decision_timeout=0.0)
        self.paused = True
        self.trial = 0
        self.n_trials = 0
        self.phase = "cue"
        self.cue_label: str | None = None

    def grid_message(self) -> dict[str, Any]:
        msg = super().grid_message()
        label = self.cue_label
        msg["title"] = ("Calibration done: thank you" if self.phase == "done" else
                        f"Look at {label} and count its flashes" if label else
                        "Calibration")
        msg["calibration"] = {"trial": self.trial, "n_trials": self.n_trials,
                              "phase": self.phase, "cue": label,
                              "cell": None if label is None
                              else list(self.grid.position(label))}
        return msg

    def _phase(self, phase: str) -> Update:
        self.phase = phase
        return Update([self.grid_message()])

    def cue(self, trial: int, n_trials: int, label: str) -> Update:
        """Sequence ``trial`` (1-based) of ``n_trials`` is announced: cell ``label``."""
        self.grid.position(label)  # raises ValidationError for a label not in the grid
        self.trial, self.n_trials, self.cue_label = int(trial), int(n_trials), label
        self.paused = True
        return self._phase("cue")

    def flash(self) -> Update:
        """Play one schedule (the server's flash loop draws it: :meth:`new_schedule`)."""
        self.paused = False
        return self._phase("flash")

    def new_schedule(self) -> dict[str, Any]:
        msg = super().new_schedule()
        self.paused = True  # one schedule a sequence: the loop waits for the next flash()
        return msg

    def pause(self) -> Update:
        return self._phase("pause")

    def done(self) -> Update:
        self.cue_label = None
        self.paused = True
        return self._phase("done")
