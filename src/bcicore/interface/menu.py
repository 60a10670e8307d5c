"""Hierarchical adaptive menu: the seed's Fig. 2 as an explicit, drawable state machine.

The menu is pure logic. It holds which screen is shown, turns a selected option index
(from any detector: SSVEP target, P300 cell, or a simulated user) into the next screen and
a list of :class:`Command` for the application, and never performs I/O. The states, their
options and the transitions are data (:data:`STATES`, :data:`INTERRUPTS`), so the same
tables drive the menu, its checks and its diagrams (:meth:`HierarchicalMenu.to_mermaid`,
:meth:`HierarchicalMenu.to_dot`).

Flow (Chung et al., "A hierarchical architecture for adaptive brain-computer
interfacing", IJCAI 2011, Fig. 2)::

    top: Train | Test
    Train -> New | Existing (pick a learned task) -> navigation: Left | Right | Stop
             (no selection = keep walking forward)
             -> Stop pauses: Save | Continue | Discard
                (Save / Discard -> top; Continue -> walk on with the same demonstration)
    Test  -> pick a learned task -> auto-navigation: Light left | Light right | Stop
    auto  --interrupt("uncertain")--> Guide | Exit
             Guide -> navigation in training mode for the running task; Exit -> top
             (after guiding, Stop then Save stores the guidance and hands control back
             to the skill: auto again)
    navigate (guided) --interrupt("certain")--> the robot stops on the Save screen:
             the skill knows the way from here again, Save hands control back

The ``"certain"`` interrupt is the mirror of ``"uncertain"``: the robot asked for help
where its skill did not know the way and offers to take over again once it does, so a
user guides it through the unknown stretch only, not to the goal.

Selections listed in ``confirm`` go through a Yes | No confirmation screen first, so a
misclassified selection can be undone; list screens (learned tasks) are paged to at most
``n_options`` items with a "More" option.
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import MenuError, ValidationError

__all__ = [
    "Command",
    "Option",
    "State",
    "STATES",
    "INTERRUPTS",
    "CONFIRMABLE",
    "DEFAULT_CONFIRM",
    "GUIDED_SAVE",
    "TASK",
    "HierarchicalMenu",
]

#: Placeholder target label of a list screen's per-task option.
TASK = "<task>"


@dataclass(frozen=True)
class Command:
    """One instruction from the menu to the application (robot, recorder, learner).

    Attributes
    ----------
    name : str
        What to do, e.g. ``"turn_left"``, ``"save_demonstration"``, ``"run_skill"``.
    args : dict
        Its arguments, e.g. ``{"task": "task 1"}``. Not part of the hash (dicts are not
        hashable) but part of equality.
    """

    name: str
    args: dict[str, Any] = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class Option:
    """One selectable item of a state: its label, the next state and the commands emitted.

    ``label == TASK`` marks the per-task item of a list screen (one per learned task).
    """

    label: str
    target: str
    commands: tuple[str, ...] = ()


@dataclass(frozen=True)
class State:
    """A screen of the menu.

    Attributes
    ----------
    name : str
        Identifier used in :attr:`HierarchicalMenu.state` and in the diagrams.
    title : str
        Prompt shown above the options.
    options : tuple of Option
        Fixed options, in display order (after the task items of a list screen).
    tasks : Option or None
        For list screens, the template of the item shown for each learned task.
    """

    name: str
    title: str
    options: tuple[Option, ...]
    tasks: Option | None = None


# The seed's Fig. 2. Command names are expanded into Command objects by
# HierarchicalMenu._command (which adds the task and other context).
STATES: dict[str, State] = {
    s.name: s
    for s in (
        State("top", "Train or test?", (Option("Train", "train"), Option("Test", "test_tasks"))),
        State(
            "train",
            "New task or improve an existing one?",
            (
                Option("New", "navigate", ("new_task", "start_demonstration", "walk")),
                Option("Existing", "train_tasks"),
                Option("Back", "top"),
            ),
        ),
        State(
            "train_tasks",
            "Which task do you want to demonstrate?",
            (Option("Back", "train"),),
            tasks=Option(TASK, "navigate", ("start_demonstration", "walk")),
        ),
        State(
            "navigate",
            "Steer the robot (it walks forward until you stop it)",
            (
                Option("Left", "navigate", ("turn_left",)),
                Option("Right", "navigate", ("turn_right",)),
                Option("Stop", "save", ("stop",)),
            ),
        ),
        State(
            "save",
            "The robot is stopped: save, continue or discard the demonstration?",
            (
                Option("Save", "top", ("save_demonstration",)),
                Option("Continue", "navigate", ("walk",)),
                Option("Discard", "top", ("discard_demonstration",)),
            ),
        ),
        State(
            "test_tasks",
            "Which task should the robot do?",
            (Option("Back", "top"),),
            tasks=Option(TASK, "auto", ("run_skill",)),
        ),
        State(
            "auto",
            "The robot is doing the task",
            (
                Option("Light left", "auto", ("light_left",)),
                Option("Light right", "auto", ("light_right",)),
                Option("Stop", "top", ("stop_skill",)),
            ),
        ),
        State(
            "uncertain",
            "The robot is not sure what to do here",
            (
                Option("Guide", "navigate", ("start_guidance", "walk")),
                Option("Exit", "top", ("stop_skill",)),
            ),
        ),
    )
}

#: The Save of a guided demonstration: store the guidance and hand control back to the
#: skill (it resumes from where the user stopped the robot).
GUIDED_SAVE = Option("Save", "auto", ("save_demonstration", "resume_skill"))

#: (state, reason) -> (next state, command names) for :meth:`HierarchicalMenu.interrupt`.
#: ``("navigate", "certain")`` applies to guided navigation only.
INTERRUPTS: dict[tuple[str, str], tuple[str, tuple[str, ...]]] = {
    ("auto", "uncertain"): ("uncertain", ("pause_skill",)),
    ("auto", "done"): ("top", ("skill_done",)),
    ("navigate", "certain"): ("save", ("stop",)),
}

#: Title of the Save screen the ``"certain"`` interrupt opens.
HANDBACK_TITLE = "The robot knows the way from here: Save hands control back to it"

#: Every selection that can be configured to need confirmation, as ``"state.Label"``
#: (``"state.<task>"`` for the task items of a list screen).
CONFIRMABLE: tuple[str, ...] = tuple(
    f"{s.name}.{o.label}"
    for s in STATES.values()
    for o in ((s.tasks,) if s.tasks else ()) + s.options
    if o.label not in ("Back",)
)

#: Default confirmations: the choices whose mistakes cost a demonstration or a task run.
#: (Continue needs none: a wrong one is undone by the next Stop.) With these, the top
#: screen stays at most 3 selections away from every screen.
DEFAULT_CONFIRM: frozenset[str] = frozenset(
    {"save.Save", "save.Discard", "test_tasks.<task>", "uncertain.Exit"}
)

_CONFIRM = "confirm"
_CONFIRM_STATE = State(_CONFIRM, "Are you sure?", (Option("Yes", "?"), Option("No", "?")))


_Item = tuple[str, Option, "str | None"]  # (label, option, task) of one item on screen


def _confirm_node(key: str) -> str:
    return "confirm_" + key.replace(".", "_").replace("<", "").replace(">", "")


def _check_task_name(task: Any, argument: str = "task") -> str:
    if not isinstance(task, str) or not task.strip():
        raise ValidationError(argument, "a non-empty task name (str)", task)
    return task


class HierarchicalMenu:
    """The hierarchical adaptive menu of the seed (Fig. 2) as a state machine.

    Parameters
    ----------
    n_options : int
        Most items shown at once: 3 for the three-target SSVEP BCI, 16 for the 4x4 P300
        grid. Must be >= 3 (the largest fixed screen has 3 options).
    tasks : iterable of str
        Tasks already learned (e.g. read back from a :class:`bcicore.skills.SkillStore`).
    confirm : collection of str or None
        Selections that go through a Yes | No confirmation screen, as ``"state.Label"``
        keys from :data:`CONFIRMABLE`; None uses :data:`DEFAULT_CONFIRM`.
    max_escape : int
        Refuse a configuration in which some screen is more than this many selections away
        from the top screen (the user must always be able to get out quickly).
    task_name : callable or None
        ``task_name(k) -> str`` names the k-th new task (k = 1, 2, ...); by default
        ``"task k"``. Names already used are skipped.

    Attributes
    ----------
    state : str
        Name of the current screen (a key of :data:`STATES`, or ``"confirm"``).
    page : int
        Page of a list screen (0 elsewhere).
    task : str or None
        Task being demonstrated or run.
    tasks : tuple of str
        Learned tasks, in the order they were learned.
    lights : dict
        ``{"left": bool, "right": bool}``, the multitasking switches as last commanded.

    Notes
    -----
    Not thread-safe: drive it from one thread (e.g. a ``"sync"`` subscriber of
    :class:`bcicore.interface.events.EventBus`, or the detector loop).

    Examples
    --------
    >>> menu = HierarchicalMenu(n_options=3)
    >>> menu.options
    ('Train', 'Test')
    >>> [c.name for c in menu.select(0)], menu.options
    ([], ('New', 'Existing', 'Back'))
    >>> [c.name for c in menu.select(0)]
    ['new_task', 'start_demonstration', 'walk']
    """

    def __init__(
        self,
        n_options: int = 3,
        tasks: Iterable[str] = (),
        confirm: Collection[str] | None = None,
        max_escape: int = 3,
        task_name: Callable[[int], str] | None = None,
    ):
        if isinstance(n_options, bool) or not isinstance(n_options, int | np.integer):
            raise ValidationError("n_options", "an integer >= 3", n_options)
        if n_options < 3:
            raise ValidationError("n_options", "an integer >= 3", n_options)
        self.n_options = int(n_options)
        if isinstance(tasks, str):
            raise ValidationError("tasks", "an iterable of task names", tasks)
        self._tasks: list[str] = []
        for t in tasks:
            self.learned(t)
        confirm = DEFAULT_CONFIRM if confirm is None else confirm
        if isinstance(confirm, str):
            raise ValidationError("confirm", "a collection of 'state.Label' keys", confirm)
        unknown = sorted(set(confirm) - set(CONFIRMABLE))
        if unknown:
            raise ValidationError("confirm", f"keys from {list(CONFIRMABLE)}", unknown)
        self.confirm = frozenset(confirm)
        self.max_escape = int(max_escape)
        self._task_name = task_name or (lambda k: f"task {k}")
        self._n_new = 0
        distances = self.escape_distances()
        worst = max(distances, key=distances.__getitem__)
        if distances[worst] > self.max_escape:
            raise MenuError(
                f"confirm: expected a configuration with every screen at most "
                f"{self.max_escape} selections from the top, got {distances[worst]} from "
                f"{worst!r} with confirmations {sorted(self.confirm)}"
            )
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the top screen; forget the current task, lights off, skill stopped."""
        self.state = "top"
        self.page = 0
        self.task: str | None = None
        self.mode: str | None = None  # "new", "existing" or "guided" while demonstrating
        self.running = False
        self.lights = {"left": False, "right": False}
        self.notice: str | None = None  # the interrupt that opened this screen, if any
        self._pending: tuple[str, int, Option, str | None] | None = None

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self._tasks)

    @property
    def pending(self) -> str | None:
        """On the confirmation screen: the option (or task) awaiting Yes | No; else None."""
        if self.state != _CONFIRM or self._pending is None:
            return None
        _, _, option, task = self._pending
        return option.label if task is None else task

    @property
    def title(self) -> str:
        """Prompt of the current screen."""
        if self.state == _CONFIRM:
            assert self._pending is not None
            _, _, option, task = self._pending
            return f"{_CONFIRM_STATE.title} ({option.label if task is None else task})"
        if self.notice == "certain":
            return HANDBACK_TITLE
        return STATES[self.state].title

    def _items(self) -> list[_Item]:
        """(label, option, task) of every item on the current page."""
        if self.state == _CONFIRM:
            yes, no = _CONFIRM_STATE.options
            return [("Yes", yes, None), ("No", no, None)]
        st = STATES[self.state]
        fixed: list[_Item] = [(self._label(o), o, None) for o in st.options]
        if self.state == "save" and self.mode == "guided":
            fixed = [(label, GUIDED_SAVE if label == "Save" else o, t)
                     for label, o, t in fixed]
        if st.tasks is None:
            return fixed
        room = self.n_options - len(fixed)
        if len(self._tasks) <= room:
            shown, more = self._tasks, False
        else:
            per_page = room - 1
            n_pages = -(-len(self._tasks) // per_page)
            page = self.page % n_pages
            shown, more = self._tasks[page * per_page : (page + 1) * per_page], True
        items: list[_Item] = [(t, st.tasks, t) for t in shown]
        if more:
            items.append(("More", Option("More", st.name), None))
        return items + fixed

    def _label(self, option: Option) -> str:
        if option.label.startswith("Light "):
            side = option.label.split()[1]
            return f"{option.label} {'off' if self.lights[side] else 'on'}"
        return option.label

    @property
    def options(self) -> tuple[str, ...]:
        """Labels of the options on screen, in display (and index) order."""
        # a closed loop asks every step: rebuild only when something shown has changed
        key = (self.state, self.page, tuple(self._tasks), self.lights["left"],
               self.lights["right"], self.mode)
        cached = getattr(self, "_options_cache", None)
        if cached is None or cached[0] != key:
            cached = (key, tuple(label for label, _, _ in self._items()))
            self._options_cache = cached
        return cached[1]

    # ------------------------------------------------------------------ actions
    def select(self, i: int) -> list[Command]:
        """Select option ``i`` of :attr:`options`; returns the commands to carry out.

        Raises
        ------
        MenuError
            If ``i`` is not an index of :attr:`options` (the state is left unchanged).
        """
        items = self._items()
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < len(items):
            raise MenuError(
                f"i: expected an option index in 0..{len(items) - 1} of {self.options} "
                f"(state {self.state!r}), got {i!r}"
            )
        label, option, task = items[int(i)]
        commands = self._select(label, option, task)
        if self.state not in ("save", _CONFIRM):
            self.notice = None  # the offer holds until the user leaves its Save screen
        return commands

    def _select(self, label: str, option: Option, task: str | None) -> list[Command]:
        if self.state == _CONFIRM:
            assert self._pending is not None
            origin, page, pending, pending_task = self._pending
            self._pending = None
            if label == "No":  # undo: back where the selection was made
                self.state, self.page = origin, page
                return []
            self.state, self.page = origin, page
            return self._apply(pending, pending_task)
        if label == "More":
            self.page += 1
            return []
        key = f"{self.state}.{TASK if task is not None else option.label}"
        if key in self.confirm:
            self._pending = (self.state, self.page, option, task)
            self.state, self.page = _CONFIRM, 0
            return []
        return self._apply(option, task)

    def _apply(self, option: Option, task: str | None) -> list[Command]:
        source = self.state
        if option.label == "New":
            task = self._new_task_name()
            self.mode = "new"
        elif source == "train_tasks":
            self.mode = "existing"
        elif source == "uncertain" and option.label == "Guide":
            self.mode = "guided"
        if task is not None:
            self.task = task
        commands = [self._command(name) for name in option.commands]
        self.state, self.page = option.target, 0
        if option.target == "auto":
            self.running, self.mode = True, None
        if option.target == "top":
            self.running, self.task, self.mode = False, None, None
        if option.target in ("uncertain", "navigate") or source == "uncertain":
            self.running = False
        return commands

    def interrupt(self, reason: str = "uncertain") -> list[Command]:
        """An event from the application while a skill runs.

        Parameters
        ----------
        reason : {"uncertain", "done", "certain"}
            ``"uncertain"``: the learned skill is unsure here (e.g. GP std above its
            threshold); shows Guide | Exit. ``"done"``: the skill reached its goal; back
            to the top screen. ``"certain"`` (while the user guides the robot): the skill
            knows the way again; the robot stops on the Save screen, whose Save stores the
            guidance and hands control back (:attr:`notice` is ``"certain"`` there).

        Raises
        ------
        MenuError
            If the reason is unknown, or no skill is running (``"uncertain"``,
            ``"done"``), or the user is not guiding (``"certain"``); the state is then
            unchanged.
        """
        reasons = sorted({r for _, r in INTERRUPTS})
        if reason not in reasons:
            raise MenuError(f"reason: expected one of {reasons}, got {reason!r}")
        if reason == "certain":
            if self.state != "navigate" or self.mode != "guided":
                raise MenuError(
                    f"interrupt: expected guided navigation (state 'navigate', mode "
                    f"'guided'), got state {self.state!r} with mode {self.mode!r}"
                )
            source = "navigate"
        elif not self.running:
            raise MenuError(
                f"interrupt: expected a running skill (state 'auto'), got state "
                f"{self.state!r} with no running skill"
            )
        else:
            source = "auto"
        target, names = INTERRUPTS[(source, reason)]
        commands = [self._command(n, reason=reason) for n in names]
        self._pending = None  # an interrupt cancels a pending confirmation
        self.state, self.page = target, 0
        self.running = False
        self.notice = reason if reason == "certain" else None
        if target == "top":
            self.task, self.mode = None, None
        return commands

    def learned(self, task: str) -> None:
        """Tell the menu that ``task`` has a fitted model: it appears in the Test menu."""
        task = _check_task_name(task)
        if task not in self._tasks:
            self._tasks.append(task)

    def forget(self, task: str) -> None:
        """Remove a learned task from the lists (e.g. after ``SkillStore.delete``)."""
        if task not in self._tasks:
            raise MenuError(f"task: expected one of {self._tasks}, got {task!r}")
        if self.task == task and self.state != "top":
            raise MenuError(f"task: {task!r} is in use (state {self.state!r})")
        self._tasks.remove(task)

    def copy(self) -> HierarchicalMenu:
        """An independent copy (for look-ahead, e.g. computing an escape path)."""
        return copy.deepcopy(self)

    # ------------------------------------------------------------------ helpers
    def _new_task_name(self) -> str:
        while True:
            self._n_new += 1
            name = _check_task_name(self._task_name(self._n_new), "task_name(k)")
            if name not in self._tasks:
                return name

    def _command(self, name: str, reason: str | None = None) -> Command:
        task = self.task
        if name in ("light_left", "light_right"):
            side = name.split("_")[1]
            self.lights[side] = not self.lights[side]
            return Command("light", {"side": side, "on": self.lights[side]})
        if name in ("walk", "stop", "turn_left", "turn_right"):
            return Command(name)
        if name == "start_guidance":
            return Command("start_demonstration", {"task": task, "mode": "guided"})
        if name == "start_demonstration":
            return Command(name, {"task": task, "mode": self.mode})
        if name == "pause_skill":
            return Command(name, {"task": task, "reason": reason})
        if name in ("save_demonstration", "discard_demonstration"):
            return Command(name, {"task": task, "mode": self.mode})
        return Command(name, {"task": task})

    # ------------------------------------------------------------------ the graph as data
    def transitions(self) -> list[tuple[str, str, str]]:
        """Every edge ``(source, label, target)`` of the machine with this configuration.

        Task items appear once with label :data:`TASK`; list screens have a ``More``
        self-loop (shown when a list does not fit); confirmations appear as their own
        ``confirm_*`` nodes; interrupts have labels ``"interrupt(reason)"``.
        """
        edges: list[tuple[str, str, str]] = []
        for st in STATES.values():
            options = ((st.tasks,) if st.tasks else ()) + st.options
            for o in options:
                key = f"{st.name}.{o.label}"
                if key in self.confirm:
                    node = _confirm_node(key)
                    edges += [(st.name, o.label, node), (node, "Yes", o.target),
                              (node, "No", st.name)]
                else:
                    edges.append((st.name, o.label, o.target))
            if st.tasks:
                edges.append((st.name, "More", st.name))
        if "save.Save" in self.confirm:
            edges.append((_confirm_node("save.Save"), "Yes (guided)", GUIDED_SAVE.target))
        else:
            edges.append(("save", "Save (guided)", GUIDED_SAVE.target))
        for (source, reason), (target, _) in INTERRUPTS.items():
            edges.append((source, f"interrupt({reason})", target))
        return edges

    def escape_distances(self) -> dict[str, int]:
        """Fewest selections from each node of :meth:`transitions` to the top screen."""
        edges = [e for e in self.transitions() if not e[1].startswith("interrupt")]
        reverse: dict[str, list[str]] = {}
        nodes = set()
        for s, _, t in edges:
            reverse.setdefault(t, []).append(s)
            nodes |= {s, t}
        dist = {"top": 0}
        queue = deque(["top"])
        while queue:
            node = queue.popleft()
            for s in reverse.get(node, ()):
                if s not in dist:
                    dist[s] = dist[node] + 1
                    queue.append(s)
        return {n: dist.get(n, 10**9) for n in sorted(nodes)}

    def to_mermaid(self) -> str:
        """The state diagram as a mermaid ``stateDiagram-v2`` block (without fences)."""
        lines = ["stateDiagram-v2", "    [*] --> top"]
        for s, label, t in self.transitions():
            lines.append(f"    {s} --> {t}: {label.replace('<task>', 'task name')}")
        return "\n".join(lines) + "\n"

    def to_dot(self) -> str:
        """The state diagram in Graphviz DOT."""
        lines = ["digraph menu {", "    rankdir=TB;", "    node [shape=box];"]
        for name in sorted({n for e in self.transitions() for n in (e[0], e[2])}):
            style = ' style="dashed"' if name.startswith("confirm_") else ""
            lines.append(f'    {name} [label="{name}"{style}];')
        for s, label, t in self.transitions():
            style = ' style="dotted"' if label.startswith("interrupt") else ""
            lines.append(f'    {s} -> {t} [label="{label}"{style}];')
        return "\n".join(lines) + "\n}\n"

    def __repr__(self) -> str:
        return (
            f"HierarchicalMenu(state={self.state!r}, options={self.options}, "
            f"task={self.task!r}, tasks={self.tasks})"
        )
