"""The closed loop of the hierarchical BCI: user -> selector -> menu -> plant -> learner.

A :class:`Session` runs trials in simulated time, in fixed steps of ``step`` seconds
(0.25 s): at every step the user model (:class:`bcicore_robot.user.SimulatedUser`) says
which option it attends, or None while it watches the robot; the selector
(:class:`bcicore.protocols.Selector`: an accuracy model, a replayed recording, or a
stream-driven detector) advances by the step and returns a selection when one completes;
the plant (:class:`bcicore_robot.plants.base.NavigationPlant`) advances by the same step,
driven by the user's last commands or by a learned skill. A completed selection goes to
the :class:`bcicore.interface.menu.HierarchicalMenu`, whose commands are published on a
:class:`bcicore.interface.events.EventBus` and carried out on the plant; saved
demonstrations go to a :class:`bcicore.skills.SkillStore` and train a
:class:`bcicore_robot.policies.HeadingPolicy`, which drives the plant when the user runs
the skill and raises the menu's ``"uncertain"`` interrupt where it doubts (Chung et al.,
IJCAI 2011, Studies I and II).

Time is never assumed: a selection takes as long as the selector needs, attempts that
yield nothing cost their time, and a selection while the user attends nothing (a false
selection of a stream-driven selector) reaches the menu like any other (a false Stop
stops the robot). An interrupt (the skill reached the goal or stopped to ask) changes
the screen: the selection in progress is lost, and the session calls
``selector.reset()``, as it does after every screen change.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from sklearn.base import clone

from bcicore._validation import check_fraction, check_nonnegative, check_positive
from bcicore.errors import ValidationError
from bcicore.interface.events import EventBus
from bcicore.interface.menu import Command, HierarchicalMenu
from bcicore.interface.selectors import SimulatedSelector
from bcicore.protocols import Selector
from bcicore.skills import SkillStore

from .plants._rooms import Room
from .plants.base import NavigationPlant
from .policies import HeadingPolicy, SkillExecution, demonstration_from_gps, erase_loops
from .user import RoutePlanner, SimulatedUser, planner_for
from .vocabulary import menu_action

__all__ = ["TrialResult", "Session"]


@dataclass
class TrialResult:
    """Outcome of one trial (the seed's Table 1 and Figs. 5-6 metrics).

    Attributes
    ----------
    mode : {"low_level", "hierarchical"}
    start : str
        Start name (``"custom"`` for an explicit pose).
    success : bool
        The task ended in the goal (robot stopped there by Stop, or the skill's done).
    failure : str or None
        ``"timeout"``, ``"stuck"``, ``"collision"`` or ``"discarded"``.
    selections : int
        Selections delivered to the menu until the task's end (false ones included).
    low_level_selections : int
        Those made while steering or guiding (navigate, save, uncertain screens).
    post_selections : int
        Selections after the task's end (the save dialog).
    no_decisions : int
        Completed attempts that selected nothing (e.g. a rest decision).
    errors : int
        Selections other than the attended option (false selections included).
    false_selections : int
        Selections while the user attended nothing (watching the robot).
    task_time : float
        Seconds from the trial's start to the task's end (the trial's end if it failed).
    nav_time, auto_time, guided_time : float
        Seconds the robot walked before the task's end; while the skill drove; while the
        user steered.
    watch_time : float
        Seconds the user attended no option (watching the robot) before the task's end.
    interrupts : int
        ``"uncertain"`` interrupts.
    lights_autonomous : int
        Light switches while the skill drove (multitasking).
    collisions : int
        Contacts with walls or furniture.
    path_length, shortest_path : float
        Metres the robot walked until the task's end; the shortest free route from the
        start (:meth:`RoutePlanner.distance`).
    mistaken_saves : int
        Demonstrations saved by a selection the user did not make (a misread Save
        confirmed by a misread Yes, or a false selection).
    trajectory, saved_demo : ndarray
        GPS log of the trial; the demonstration saved in it (rows ``[x, y, heading]``).
    """

    mode: str
    start: str
    success: bool
    failure: str | None
    selections: int
    low_level_selections: int
    post_selections: int
    no_decisions: int
    errors: int
    false_selections: int
    task_time: float
    nav_time: float
    auto_time: float
    guided_time: float
    watch_time: float
    interrupts: int
    lights_autonomous: int
    collisions: int
    path_length: float
    shortest_path: float
    mistaken_saves: int
    trajectory: np.ndarray = field(repr=False)
    saved_demo: np.ndarray | None = field(default=None, repr=False)

    def metrics(self) -> dict[str, Any]:
        """The scalar metrics as a JSON-ready dict."""
        d = asdict(self)
        d.pop("trajectory")
        d.pop("saved_demo")
        return d


def _screen(menu: HierarchicalMenu) -> tuple[Any, ...]:
    return (menu.state, menu.page, menu.options)


class Session:
    """A user, a BCI and a robot in one simulated closed loop.

    Parameters
    ----------
    room : Room or None
        The room (None = ``plant.room``).
    selector : Selector or None
        Anything with ``step(attended, n_options, dt) -> Selection | None`` and
        ``reset()`` (:class:`bcicore.protocols.Selector`); None = a
        ``SimulatedSelector(0.775, 4.0)`` (the seed's mean 3-class accuracy, 4 s).
    store : SkillStore or None
        Where demonstrations and models go (None = a new ``":memory:"`` store).
    policy : HeadingPolicy or None
        Template of the learned skills (cloned for each task); None = GP defaults.
    menu : HierarchicalMenu or None
        None = ``HierarchicalMenu(n_options=3)`` with the tasks of ``store``.
    plant : NavigationPlant or None
        The robot; None = a :class:`~bcicore_robot.plants.navigation.HomePlant` in
        ``room`` with ``plant_params``.
    plant_params : dict
        Extra keyword arguments of the default plant (speed, heading_noise, ...).
    control_period : float
        Seconds between policy queries while the skill drives.
    step : float
        The loop's period (s): the user looks, the selector and the plant advance.
    max_trial_time : float
        A trial not finished after this many seconds fails (``"timeout"``).
    max_auto_time : float
        A skill execution longer than this fails (``"timeout"``).
    random_state : int or None
        Seed of the plant noise (and of the default selector).
    handback_dwell : float or None
        While the user guides the robot after an ``"uncertain"`` stop, the session offers
        to hand control back to the skill (the menu's ``"certain"`` interrupt: the robot
        stops on the Save screen, whose Save stores the guidance and resumes the skill)
        once the skill has been :meth:`~bcicore_robot.policies.HeadingPolicy.confident`
        at the robot's position for this many seconds of walking, and at once when the
        guided robot walks into the goal (where the skill itself would stop). None:
        never offer (the user guides to the goal and stops there, as in the seed's
        protocol).
    handback_margin : float
        ``margin`` of that confidence test (fraction of each gate's threshold).
    handback_distance : float
        Metres the robot must have walked from where it asked (or from a declined
        offer) before the next offer.

    Attributes
    ----------
    bus : EventBus
        Every menu command is published on topic ``"menu.<name>"`` (synchronous
        subscriber: the plant side), so other subscribers can log or display them.
    policies : dict
        Fitted policy per task.
    planner : RoutePlanner
        The user's knowledge of the room (shared by sessions on an equal room).
    """

    def __init__(self, room: Room | None = None, selector: Selector | None = None,
                 store: SkillStore | None = None, policy: HeadingPolicy | None = None,
                 menu: HierarchicalMenu | None = None, plant: NavigationPlant | None = None,
                 plant_params: Mapping[str, Any] | None = None, control_period: float = 0.5,
                 step: float = 0.25, max_trial_time: float = 600.0,
                 max_auto_time: float = 240.0, random_state: int | None = None,
                 handback_dwell: float | None = 2.0, handback_margin: float = 0.5,
                 handback_distance: float = 1.0):
        if plant is None:
            if room is None:
                raise ValidationError("room", "a Room (or a plant)", None)
            from .plants.navigation import HomePlant

            plant = HomePlant(room, next(iter(room.starts)), random_state=random_state,
                              **dict(plant_params or {}))
        elif not isinstance(plant, NavigationPlant):
            raise ValidationError("plant", "a NavigationPlant (bcicore_robot.plants.base)",
                                  type(plant).__name__)
        self.plant: NavigationPlant = plant
        self.room = plant.room if room is None else room
        sel = selector if selector is not None else SimulatedSelector(
            0.775, 4.0, random_state=random_state)
        if not (callable(getattr(sel, "step", None)) and callable(getattr(sel, "reset", None))):
            raise ValidationError("selector", "a Selector with step(attended, n_options, dt) "
                                  "and reset()", type(sel).__name__)
        self.selector = sel
        self.store = store if store is not None else SkillStore(":memory:")
        self.policy = policy if policy is not None else HeadingPolicy()
        self.menu = menu if menu is not None else HierarchicalMenu(
            n_options=3, tasks=self.store.skills(with_model=True))
        self.planner: RoutePlanner = planner_for(self.room)
        self.control_period = check_positive(control_period, "control_period")
        self.step = check_positive(step, "step")
        self.max_trial_time = float(max_trial_time)
        self.max_auto_time = float(max_auto_time)
        self.handback_dwell = (None if handback_dwell is None
                               else check_positive(handback_dwell, "handback_dwell"))
        self.handback_margin = check_fraction(handback_margin, "handback_margin")
        self.handback_distance = check_nonnegative(handback_distance, "handback_distance")
        self._confident_for = 0.0
        self._handback_from: np.ndarray | None = None
        self._handback_cut: float | None = None  # end of guidance an offer would keep
        self.policies: dict[str, HeadingPolicy] = {}
        self.bus = EventBus(clock=lambda: self.plant.time)
        self.bus.subscribe("menu.*", self._on_command, policy="sync", name="plant")
        self._execution: SkillExecution | None = None
        self._r: dict[str, Any] = {}
        self._r_end: float | None = None
        self._meta: dict[str, Any] = {}
        self._demo: tuple[str, str, float, tuple[float, float, float, float]] | None = None
        self._trace: list | None = None
        self._restart_on_discard = False
        self._erroneous = False  # the selection being carried out was not the attended one

    # ------------------------------------------------------------------ skills
    def policy_for(self, task: str) -> HeadingPolicy:
        """The task's policy: in memory, else the newest model in the store."""
        if task not in self.policies:
            self.policies[task] = self.store.load_model(task)
        return self.policies[task]

    def learn(self, task: str, demo: np.ndarray, **meta: Any) -> HeadingPolicy:
        """Store a demonstration ``(n, 3) [x, y, heading]``, update and store the model."""
        self.store.add_demonstration(task, demo[:, :2], demo[:, 2], **meta)
        pol = self.policies.get(task)
        if pol is None and task in self.store.skills(with_model=True):
            pol = self.policy_for(task)
        if pol is None:
            pol = clone(self.policy).fit([demo])
        else:
            pol.partial_fit([demo])
        self.policies[task] = pol
        self.store.save_model(task, pol, **meta)
        self.menu.learned(task)
        return pol

    # ------------------------------------------------------------------ commands
    def _on_command(self, event: Any) -> None:
        self._execute(event.payload)

    def _execute(self, c: Command) -> None:
        plant, r = self.plant, self._r
        name = c.name
        action = menu_action(name, c.args, plant.lights_state)  # the robot's vocabulary
        if action is not None:
            plant.apply(action)
        if name == "walk":
            self._handback_cut = None  # a declined offer: the guidance goes on
        elif name == "stop":
            if plant.at_goal and self._r_end is None:
                self._r_end = plant.time
        elif name == "start_demonstration":
            x, y = plant.position
            self._handback_cut = None  # an offer belongs to its own demonstration
            if c.args["mode"] == "guided":  # where the skill asked: no offer before
                self._handback_from, self._confident_for = plant.position.copy(), 0.0
            self._demo = (c.args["task"], c.args["mode"], plant.time,
                          (plant.time, float(x), float(y), plant.heading))
        elif name == "save_demonstration" and self._demo is not None:
            self._save_demonstration()
        elif name == "discard_demonstration":
            self._demo = None
            if self._restart_on_discard and self._r_end is None:
                r["failure"] = "discarded"  # the experimenter puts the robot back
        elif name in ("run_skill", "resume_skill"):
            self._execution = SkillExecution(
                self.policy_for(c.args["task"]), plant, self.control_period,
                self.max_auto_time, trace=self._trace is not None)
        elif name == "stop_skill":
            self.end_execution()
        elif name == "light":
            if self._execution is not None:
                r["lights_autonomous"] += 1
        elif name == "skill_done" and self._r_end is None:
            self._r_end = plant.time

    def _save_demonstration(self) -> None:
        plant, r = self.plant, self._r
        assert self._demo is not None
        task, mode, t0, first = self._demo
        # the demonstration starts where the robot stood when it began; guidance handed
        # back ends where the skill knew the way again (the rest adds nothing it lacks,
        # and an overshoot there would contradict what it knows)
        end = plant.time if self._handback_cut is None else self._handback_cut
        self._handback_cut = None
        demo = demonstration_from_gps(plant.gps_log, t0, end,
                                      min_step=0.25 * plant.speed * plant.gps_period,
                                      start=first[1:])
        lr = self.policy.loop_radius
        n_eff = erase_loops(demo, lr).shape[0] if lr is not None and demo.size else len(demo)
        if n_eff >= 1 and (n_eff >= 2 or task in self.policies
                           or task in self.store.skills(with_model=True)):
            self.learn(task, demo, mode=mode, start=r["start"], **self._meta)
            r["saved_demo"] = demo
            r["mistaken_saves"] += self._erroneous  # saved by a misread selection
        self._demo = None

    def end_execution(self) -> None:
        """The running skill (if any) stops driving; its trace is kept."""
        ex = self._execution
        if ex is not None and self._trace is not None and ex.trace is not None:
            self._trace.extend(ex.trace)
        self._execution = None

    def _publish(self, commands: Iterable[Command]) -> None:
        for c in commands:
            self.bus.publish(f"menu.{c.name}", c, time=self.plant.time)

    # ------------------------------------------------------------------ the loop
    def _advance(self, duration: float) -> bool:
        """Step the world ``duration`` s; True if an interrupt changed the screen."""
        plant, r = self.plant, self._r
        remaining = duration
        while remaining > 1e-9:
            ex = self._execution
            # navigation time is the task's, as task_time and path: until the robot
            # stood in the goal (walking after a misread Continue there is not counted)
            counting = self._r_end is None
            if ex is None:
                if plant.walking and counting:
                    r["guided_time"] += remaining
                plant.step(remaining)
                return self._offer_handback(remaining)
            walking = plant.walking
            dt = ex.step(remaining)
            if walking and counting:
                r["auto_time"] += dt
            remaining -= dt
            if ex.status != "running":
                if ex.status == "goal":
                    self.end_execution()
                    self._publish(self.menu.interrupt("done"))
                elif ex.status == "uncertain":
                    r["interrupts"] += 1
                    self.end_execution()
                    self._publish(self.menu.interrupt("uncertain"))
                else:
                    r["failure"] = ex.status
                    self.end_execution()
                plant.step(max(remaining, 0.0))  # the rest of the step, robot stopped
                return True
            if dt == 0.0:  # less than one physics step left
                plant.step(remaining)
                break
        return False

    def _offer_handback(self, dt: float) -> bool:
        """While the user guides: offer the skill back where it knows the way again."""
        menu, plant = self.menu, self.plant
        pol = self.policies.get(menu.task) if menu.task is not None else None
        if (self.handback_dwell is None or pol is None or menu.state != "navigate"
                or menu.mode != "guided" or not plant.walking or self._r_end is not None):
            self._confident_for = 0.0
            return False
        if plant.at_goal:
            # the skill ends here whatever its doubt (SkillExecution stops in the goal):
            # the robot stops inside the goal instead of walking through it
            self._handback_cut, self._confident_for = None, 0.0
            self._publish(menu.interrupt("certain"))
            return True
        pos = plant.position
        far = self._handback_from is None or math.hypot(
            pos[0] - self._handback_from[0], pos[1] - self._handback_from[1]
        ) >= self.handback_distance
        if not (far and pol.confident(pos, self.handback_margin)):
            self._confident_for = 0.0
            return False
        self._confident_for += dt
        if self._confident_for + 1e-9 < self.handback_dwell:
            return False
        self._handback_cut = plant.time - self._confident_for
        self._confident_for, self._handback_from = 0.0, pos.copy()
        self._publish(menu.interrupt("certain"))
        return True

    # ------------------------------------------------------- a trial, step by step
    def begin_trial(self, start: str | Sequence[float] | None = None,
                    trace: list | None = None, restart_on_discard: bool = False,
                    **meta: Any) -> None:
        """Put the robot at ``start`` (default the room's first), standing, the menu on
        its top screen and the trial's record empty: what :meth:`run_trial` does first,
        and what a live session (:class:`bcicore_robot.live.LiveWorld`) does per trial
        before it drives the session with :meth:`publish` and :meth:`advance`."""
        self.end_execution()
        start = next(iter(self.room.starts)) if start is None else start
        pose = start if isinstance(start, str) else (
            float(start[0]), float(start[1]), float(start[2]))
        self.plant.reset(pose)
        self.plant.apply("stop")  # the robot waits for the first command
        self.menu.reset()
        self._trace, self._restart_on_discard = trace, restart_on_discard
        self._execution, self._demo, self._meta, self._r_end = None, None, meta, None
        self._confident_for, self._handback_from, self._handback_cut = 0.0, None, None
        self._r = {
            "start": start if isinstance(start, str) else "custom", "guided_time": 0.0,
            "auto_time": 0.0, "interrupts": 0, "lights_autonomous": 0, "failure": None,
            "saved_demo": None, "mistaken_saves": 0}

    def trial_record(self) -> dict[str, Any]:
        """The current trial so far: ``failure`` (None or why), ``task_end`` (plant time
        the goal was reached, or None), ``demo_pending`` (a demonstration the user has
        not saved or discarded yet), ``interrupts``, ``guided_time``, ``auto_time``, ..."""
        return {**self._r, "task_end": self._r_end, "demo_pending": self._demo is not None}

    @property
    def executing(self) -> bool:
        """Whether a learned skill drives the robot now."""
        return self._execution is not None

    def publish(self, commands: Iterable[Command]) -> None:
        """Carry out menu commands: each goes on the bus (``menu.NAME``), where the
        plant, the demonstrations and the skills subscribe."""
        self._publish(commands)

    def advance(self, duration: float) -> bool:
        """Move the world ``duration`` s; True when the session changed the screen
        itself (the skill asks for help, is done, or offers to take over again)."""
        return self._advance(duration)

    def run_trial(self, user: SimulatedUser, start: str | Sequence[float] | None = None,
                  trace: list | None = None, restart_on_discard: bool = False,
                  **meta: Any) -> TrialResult:
        """One trial from the top screen until the user's goal, a failure or the timeout.

        Parameters
        ----------
        user : SimulatedUser
            Anything with ``attend(menu, plant) -> int | None``, ``selected(time)``,
            ``reset()``, ``goal`` and ``save``.
        start : str or (x, y, heading)
            Start of the robot (default the room's first start).
        trace : list or None
            If a list, every physics-step position of autonomous motion is appended
            (for the property tests).
        restart_on_discard : bool
            A demonstration discarded before the goal ends the trial as failed
            (``"discarded"``), so a training protocol can put the robot back at the
            start and repeat it.
        **meta
            Stored with the demonstrations (e.g. ``day=1``).
        """
        plant, menu, sel, dt = self.plant, self.menu, self.selector, self.step
        self.begin_trial(start, trace=trace, restart_on_discard=restart_on_discard, **meta)
        sel.reset()
        user.reset()
        r = self._r
        n_sel = low = post = none = errors = false = 0
        watch = path = 0.0
        t0 = plant.time
        p_prev = plant.position
        shortest = self.planner.distance(p_prev)
        task_end: float | None = None
        screen = _screen(menu)
        while True:
            if r["failure"] is not None:
                break
            if task_end is None and self._r_end is not None:
                task_end = self._r_end
            if task_end is not None and (not user.save or (
                    self._demo is None and menu.state not in ("save", "confirm"))):
                break  # a saving user goes on until its demonstration is saved
            if plant.time - t0 >= self.max_trial_time - 1e-9:
                r["failure"] = "timeout"
                break
            attended = user.attend(menu, plant)
            state_before, mode_before = menu.state, menu.mode
            if hasattr(sel, "autonomous"):
                # the stretch the system knows the user watches: a stream selector holds
                # its choices for confirmation (StreamSelector.hold)
                sel.autonomous = self._execution is not None
            s = sel.step(attended, len(menu.options), dt)
            interrupted = self._advance(dt)
            if task_end is None:
                watch += dt if attended is None else 0.0
                p = plant.position
                path += math.hypot(p[0] - p_prev[0], p[1] - p_prev[1])
                p_prev = p
            if not interrupted and s is not None:
                if s.index is None:
                    none += 1
                else:
                    if task_end is None and self._r_end is None:
                        n_sel += 1
                        errors += s.index != attended
                        false += attended is None
                        if mode_before is not None or state_before == "uncertain":
                            low += 1
                    else:
                        post += 1
                    self._erroneous = s.index != attended
                    self._publish(menu.select(int(s.index)))
                    self._erroneous = False
                    user.selected(plant.time)
            now = _screen(menu)
            if now != screen:
                sel.reset()
                screen = now
        end = task_end if task_end is not None else plant.time
        self.end_execution()
        success = r["failure"] is None and task_end is not None
        return TrialResult(
            mode=user.goal, start=r["start"], success=success, failure=r["failure"],
            selections=n_sel, low_level_selections=low, post_selections=post,
            no_decisions=none, errors=errors, false_selections=false,
            task_time=end - t0, nav_time=r["auto_time"] + r["guided_time"],
            auto_time=r["auto_time"], guided_time=r["guided_time"], watch_time=watch,
            interrupts=r["interrupts"], lights_autonomous=r["lights_autonomous"],
            collisions=plant.collisions, path_length=path, shortest_path=shortest,
            mistaken_saves=r["mistaken_saves"], trajectory=plant.gps_log,
            saved_demo=r["saved_demo"])
