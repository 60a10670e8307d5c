"""What the page shows, as state machines without I/O: the SSVEP menu and the P300 grid.

Each paradigm turns inputs (a detector's :class:`~bcicore.protocols.Decision`, a
selection, a key of the controlling tab) into :class:`Update` objects: the JSON messages
the server broadcasts to the page, and the menu commands the application carries out.
The server (:mod:`bcicore.app.server`) only moves these messages; everything decided here
is testable without a browser.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ValidationError
from ..interface.menu import Command, HierarchicalMenu
from ..interface.stimuli import METHODS, check_frequencies
from ..p300.speller import CommandGrid, FlashSchedule
from ..protocols import Decision, Selection
from .plant import GridActions, grid_actions
from .stimulus import encode_levels, plan_flashes, plan_tiles

__all__ = ["Update", "SsvepScreens", "P300Grid", "PARADIGMS"]

logger = logging.getLogger("bcicore.app")

PARADIGMS = ("ssvep", "p300")


@dataclass
class Update:
    """The outcome of one input: messages for the page, commands for the application.

    Attributes
    ----------
    messages : list of dict
        JSON messages, broadcast in order.
    commands : list of Command
        Menu commands (SSVEP) or robot commands (P300, ``Command("robot", {...})``).
    """

    messages: list[dict[str, Any]] = field(default_factory=list)
    commands: list[Command] = field(default_factory=list)


def _label_of(decision: Any) -> Any:
    if not isinstance(decision, Decision):
        raise ValidationError("decision", "a bcicore.protocols.Decision",
                              type(decision).__name__)
    if decision.label is None or not decision.confident:
        return None  # rest, bad window or not sure: the page keeps going
    return decision.label


class SsvepScreens:
    """The hierarchical menu as flickering tiles: option ``i`` flickers at ``freqs[i]``.

    Parameters
    ----------
    menu : HierarchicalMenu, optional
        Default: a new ``HierarchicalMenu(n_options=len(freqs))``.
    freqs : sequence of float
        One stimulation frequency (Hz) per tile position (the seed: 12, 15, 20 Hz; the
        ssvep-exo recordings: 13, 21, 17 Hz).
    method : {"auto", "square", "sine"}
        How each flicker is drawn (:func:`bcicore.interface.stimuli.flicker`).
    phases : sequence of float, optional
        Phase of each tile position (rad).
    gamma : "srgb" or float
        Display transfer function for the grey levels (:func:`.encode_levels`).
    feedback : float
        Seconds the selected tile stays highlighted before the next screen flickers.
    """

    paradigm = "ssvep"

    def __init__(self, menu: HierarchicalMenu | None = None,
                 freqs: Sequence[float] = (12.0, 15.0, 20.0), method: str = "auto",
                 phases: Sequence[float] | None = None, gamma: str | float = "srgb",
                 feedback: float = 0.5):
        freqs = tuple(float(f) for f in np.atleast_1d(np.asarray(freqs, dtype=float)))
        if not freqs or not all(math.isfinite(f) and f > 0 for f in freqs):
            raise ValidationError("freqs", "positive frequencies in Hz", freqs)
        # distinguishable whatever the display: checked at a rate that renders them all
        check_frequencies(freqs, refresh_rate=2 * max(freqs) + 1)
        if method not in METHODS:
            raise ValidationError("method", f"one of {METHODS}", method)
        menu = HierarchicalMenu(n_options=max(3, len(freqs))) if menu is None else menu
        if not isinstance(menu, HierarchicalMenu):
            raise ValidationError("menu", "a HierarchicalMenu", type(menu).__name__)
        if menu.n_options > len(freqs):
            raise ValidationError("freqs", f"at least menu.n_options = {menu.n_options} "
                                  "frequencies (one per option)", len(freqs))
        if not (math.isfinite(feedback) and feedback >= 0):
            raise ValidationError("feedback", "non-negative seconds", feedback)
        encode_levels(np.zeros(1), gamma)  # validates gamma
        self.menu = menu
        self.freqs = freqs
        self.method = method
        self.phases = None if phases is None else tuple(float(p) for p in phases)
        self.gamma = gamma
        self.feedback = float(feedback)
        self.refresh_rate: float | None = None
        self._plans: dict[tuple[Any, float], list[dict[str, Any]]] = {}
        self.screen = 0
        self.paused = False
        self.n_ignored = 0

    # ------------------------------------------------------------------ display
    def configure(self, refresh_rate: float) -> list[str]:
        """Use ``refresh_rate`` (nominal Hz); returns the problems found (for the log)."""
        self.refresh_rate = float(refresh_rate)
        return [t["message"] for t in self._tiles() if t["message"]]

    def _tiles(self) -> list[dict[str, Any]]:
        assert self.refresh_rate is not None
        key = (self.menu.options, self.refresh_rate)
        tiles = self._plans.get(key)
        if tiles is None:  # screens repeat (steering): plan each one once
            tiles = [t.to_json() for t in plan_tiles(
                self.menu.options, self.freqs, self.refresh_rate, self.method, self.phases,
                self.gamma)]
            if len(self._plans) > 256:
                self._plans.clear()
            self._plans[key] = tiles
        return tiles

    def screen_message(self, selected: tuple[int, str] | None = None) -> dict[str, Any]:
        """The current screen: title, options and, once the rate is known, the sequences."""
        msg: dict[str, Any] = {
            "type": "screen", "paradigm": self.paradigm, "screen": self.screen,
            "state": self.menu.state, "title": self.menu.title,
            "options": list(self.menu.options), "freqs": list(self.freqs[:len(
                self.menu.options)]), "feedback": self.feedback, "paused": self.paused,
            "selected": None if selected is None else {"index": selected[0],
                                                       "label": selected[1]},
            "refresh_rate": self.refresh_rate,
        }
        if self.refresh_rate is not None:
            msg["tiles"] = self._tiles()
        return msg

    def snapshot(self) -> list[dict[str, Any]]:
        """Messages that bring a newly connected page up to date."""
        return [self.screen_message()]

    # ------------------------------------------------------------------ inputs
    def select(self, index: int) -> Update | None:
        """Select option ``index`` of the screen (a selection policy's output)."""
        options = self.menu.options
        if isinstance(index, bool) or not isinstance(index, int | np.integer) \
                or not 0 <= index < len(options):
            self.n_ignored += 1
            logger.info("selection %r ignored: screen %r has options %s", index,
                        self.menu.state, options)
            return None
        label = options[int(index)]
        commands = self.menu.select(int(index))
        self.screen += 1
        return Update([self.screen_message(selected=(int(index), label))], commands)

    def index_of(self, label: Any) -> int | None:
        """Tile position of a decision label (a frequency in Hz), or None."""
        try:
            f = float(label)
        except (TypeError, ValueError):
            return None
        for i, g in enumerate(self.freqs):
            if abs(f - g) <= 1e-6 * max(1.0, g):
                return i
        return None

    def decision(self, decision: Decision) -> Update | None:
        """A confident decision for a frequency on screen selects that tile."""
        label = _label_of(decision)
        if label is None:
            return None
        index = self.index_of(label)
        if index is None:
            self.n_ignored += 1
            logger.warning("decision label %r is none of the tile frequencies %s", label,
                           self.freqs)
            return None
        return self.select(index)

    def selection(self, selection: Selection | int) -> Update | None:
        """A :class:`~bcicore.protocols.Selection` (or a bare option index)."""
        index = selection.index if isinstance(selection, Selection) else selection
        return None if index is None else self.select(index)

    def key(self, key: str) -> Update | None:
        """Keyboard: ``1``..``9`` select that option; space pauses the flicker."""
        if key == " ":
            self.paused = not self.paused
            return Update([self.screen_message()])
        if len(key) == 1 and key.isdigit() and key != "0":
            return self.select(int(key) - 1)
        return None


class P300Grid:
    """The 4x4 command grid with row/column flashes; a decision picks a cell.

    Parameters
    ----------
    grid : CommandGrid, optional
        Default: the seed's robot commands.
    n_repetitions, flash_duration, isi, min_gap :
        Of each selection's :class:`~bcicore.p300.speller.FlashSchedule` (seed: 3,
        0.1 s, 0.1 s, 0.6 s).
    random_state : int, Generator or None
        Draws every schedule's flash order.
    feedback : float
        Seconds the decoded cell is shown before the next schedule starts.
    decision_timeout : float
        Seconds after the last flash to wait for a decision before flashing again.
    actions : callable, optional
        ``actions(label) -> (plant command or None, what the robot does)``: the plant's
        vocabulary (:func:`bcicore.app.plant.grid_actions`); default: no robot, a cell
        is named by its label.
    """

    paradigm = "p300"

    def __init__(self, grid: CommandGrid | None = None, n_repetitions: int = 3,
                 flash_duration: float = 0.1, isi: float = 0.1, min_gap: float = 0.6,
                 random_state: Any = None, feedback: float = 1.0,
                 decision_timeout: float = 2.0, actions: GridActions | None = None):
        self.grid = CommandGrid() if grid is None else grid
        self.actions = grid_actions(None) if actions is None else actions
        self._schedule_args: dict[str, Any] = dict(
            n_repetitions=n_repetitions, flash_duration=flash_duration, isi=isi,
            min_gap=min_gap)
        FlashSchedule(self.grid, random_state=0, **self._schedule_args)  # validates
        for name, v in (("feedback", feedback), ("decision_timeout", decision_timeout)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValidationError(name, "non-negative seconds", v)
        self.feedback = float(feedback)
        self.decision_timeout = float(decision_timeout)
        self._rng = np.random.default_rng(random_state)
        self.refresh_rate: float | None = None
        self.schedule: FlashSchedule | None = None
        self.schedule_id = 0
        self.played = 0  # the last schedule the controlling page played to its end
        self.cursor = (0, 0)
        self.paused = False
        self.last: dict[str, Any] | None = None
        self.n_ignored = 0

    def configure(self, refresh_rate: float) -> list[str]:
        self.refresh_rate = float(refresh_rate)
        sched = FlashSchedule(self.grid, random_state=0, **self._schedule_args)
        return list(plan_flashes(sched, self.refresh_rate).messages)

    def grid_message(self) -> dict[str, Any]:
        return {"type": "grid", "paradigm": self.paradigm,
                "labels": [list(r) for r in self.grid.labels],
                "cells": {str(c): [list(rc) for rc in self.grid.cells_of_code(c)]
                          for c in range(1, self.grid.n_codes + 1)},
                "cursor": list(self.cursor), "paused": self.paused,
                "refresh_rate": self.refresh_rate, "last": self.last,
                "feedback": self.feedback}

    def snapshot(self) -> list[dict[str, Any]]:
        return [self.grid_message()]

    def new_schedule(self) -> dict[str, Any]:
        """Draw the next selection's flashes; the message the page plays frame by frame."""
        if self.refresh_rate is None:
            raise ValidationError("refresh_rate", "a measured refresh rate (configure first)",
                                  None)
        self.schedule = FlashSchedule(self.grid, random_state=self._rng,
                                      **self._schedule_args)
        self.schedule_id += 1
        plan = plan_flashes(self.schedule, self.refresh_rate)
        return {"type": "flashes", "id": self.schedule_id, **plan.to_json()}

    def _choose(self, label: str, source: str) -> Update:
        r, c = self.grid.position(label)
        plant_cmd, action = self.actions(label)
        self.last = {"label": label, "cell": [r, c], "action": action, "source": source}
        msg = {"type": "decision", **self.last}
        return Update([msg], [Command("robot", {"label": label, "plant": plant_cmd,
                                                "action": action})])

    def decision(self, decision: Decision) -> Update | None:
        label = _label_of(decision)
        if label is None:
            return None
        if not isinstance(label, str) or label not in self.grid._index:
            self.n_ignored += 1
            logger.warning("decision label %r is not a cell of the grid", label)
            return None
        return self._choose(label, "decision")

    def selection(self, selection: Selection | int | str) -> Update | None:
        """A label, a row-major cell index, or a Selection holding one."""
        target = selection.index if isinstance(selection, Selection) else selection
        if target is None:
            return None
        if isinstance(target, str):
            if target not in self.grid._index:
                self.n_ignored += 1
                return None
            return self._choose(target, "selection")
        n = self.grid.n_rows * self.grid.n_cols
        if isinstance(target, bool) or not isinstance(target, int | np.integer) \
                or not 0 <= target < n:
            self.n_ignored += 1
            return None
        return self._choose(self.grid.label(int(target) // self.grid.n_cols,
                                            int(target) % self.grid.n_cols), "selection")

    def key(self, key: str) -> Update | None:
        """Keyboard: arrows move the cursor, Enter selects its cell, space pauses."""
        moves = {"ArrowUp": (-1, 0), "ArrowDown": (1, 0), "ArrowLeft": (0, -1),
                 "ArrowRight": (0, 1)}
        if key in moves:
            dr, dc = moves[key]
            r, c = self.cursor
            self.cursor = ((r + dr) % self.grid.n_rows, (c + dc) % self.grid.n_cols)
            return Update([{"type": "cursor", "cursor": list(self.cursor)}])
        if key == "Enter":
            return self._choose(self.grid.label(*self.cursor), "keyboard")
        if key == " ":
            self.paused = not self.paused
            return Update([{"type": "pause", "paused": self.paused}])
        return None
