"""The planning user that follows the page (:class:`bcicore_robot.live.PlannerAttention`)
on the real session screens and the real robot: what it attends and what it learns of
its BCI's latency."""

from __future__ import annotations

import pytest

pytest.importorskip("pymunk")

from bcicore.app.plant import plant_state  # noqa: E402
from bcicore.app.session_screens import SessionScreens  # noqa: E402
from bcicore_robot.live import LiveNavigation, PlannerAttention  # noqa: E402

FREQS = (13.0, 17.0, 21.0)


class _PageState:
    """What a read-only tab holds (the fields of PageView the attention reads)."""

    def __init__(self, screens: SessionScreens, nav: LiveNavigation):
        self.screens, self.nav = screens, nav
        self.room = nav.plant.room.to_dict()
        self.refresh()

    def refresh(self) -> None:
        self.screen = self.screens.screen_message()
        self.plant = plant_state(self.nav.plant)


def _run(latency: float, pause: float, seconds: float, dt: float = 0.05,
         goal: str = "auto", until=None):
    """Drive the session as the live loop does: an option attended ``latency`` s is
    selected, the next screen stays paused ``pause`` s (the gaze-shift pause), then
    flickers, for ``seconds`` or until ``until(attention, commands)``. Returns the
    attention (its user) and the commands carried out."""
    nav = LiveNavigation(store=":memory:", random_state=0)
    screens = SessionScreens(menu=nav.menu, freqs=FREQS, feedback=0.5)
    screens.configure(60.0)
    page = _PageState(screens, nav)
    att = PlannerAttention(goal=goal, selection_time=4.0)
    attended, since, paused_until, commands = None, 0.0, None, []
    t = 0.0
    try:
        while t < seconds and not (until is not None and until(att, commands)):
            page.refresh()
            hz = att(page)
            if paused_until is not None and t >= paused_until:
                screens.unblank()
                paused_until = None
            elif hz is None or hz != attended:
                attended, since = hz, t
            elif t - since >= latency - 1e-9:
                update = screens.select(FREQS.index(hz))
                assert update is not None
                for command in update.commands:
                    nav.execute(command)
                    commands.append(command.name)
                attended, paused_until = None, t + pause
            nav.advance(dt)
            t += dt
    finally:
        nav.close()
    return att, commands


def test_the_user_learns_the_selection_latency_without_the_pause_after_it():
    # the pause after a selection is no part of a command's latency: a user that counts
    # it in expects its commands 1.5 s late and starts every Stop and turn too early
    # (the route is a chaotic loop: run until the user has steered enough, not a time)
    att, commands = _run(latency=3.0, pause=1.5, seconds=900.0, goal="low_level",
                         until=lambda a, _: a.user is not None and len(a.user.latencies) >= 3)
    assert "walk" in commands and {"turn_left", "turn_right"} & set(commands)
    user = att.user
    assert user is not None
    assert len(user.latencies) >= 3, commands
    for lat in user.latencies:  # selected on the first step at >= 3 s attended
        assert 3.0 - 1e-6 <= lat <= 3.0 + 0.11, user.latencies
    assert user.selection_time == pytest.approx(3.25)  # the median, up to the 0.25-s step


def test_the_user_keeps_what_it_learned_when_it_runs_the_skill_it_trained():
    att, commands = _run(latency=3.0, pause=1.5, seconds=900.0, until=lambda a, c: (
        "save_demonstration" in c and a.user is not None and a.user.goal == "hierarchical"))
    assert "save_demonstration" in commands  # the route is trained: the skill user now
    user = att.user
    assert user is not None and user.goal == "hierarchical"
    assert len(user.latencies) >= 2 and max(user.latencies) < 3.2, user.latencies


def test_a_paused_screen_is_not_attended():
    nav = LiveNavigation(store=":memory:", random_state=0)
    try:
        screens = SessionScreens(menu=nav.menu, freqs=FREQS)
        screens.configure(60.0)
        page = _PageState(screens, nav)
        att = PlannerAttention()
        assert att(page) == 13.0  # Train
        screens.select(0)
        page.refresh()
        assert page.screen["paused"] and att(page) is None
        screens.unblank()
        page.refresh()
        assert att(page) == 13.0  # New
    finally:
        nav.close()


def test_the_commands_of_one_selection_belong_to_one_trial():
    # the robot stands in the goal: Train, New, Stop, Save, Yes; the session's Yes is
    # save_demonstration and (as after a hand-back offer) resume_skill, one by one
    from bcicore.interface.menu import Command

    nav = LiveNavigation(store=":memory:", random_state=0)
    try:
        gx, gy, _ = nav.plant.room.goal
        for label in ("Train", "New"):
            for command in nav.menu.select(nav.menu.options.index(label)):
                nav.execute(command)
        nav.plant.reset((gx - 0.6, gy, 0.0))
        nav.plant.apply("go")
        for _ in range(400):  # 20 s at most for its 0.6 m
            if nav.plant.at_goal and abs(nav.plant.position[0] - gx) <= 0.05:
                break
            nav.advance(0.05)
        assert nav.plant.at_goal
        for label in ("Stop", "Save", "Yes"):
            for command in nav.menu.select(nav.menu.options.index(label)):
                nav.execute(command)
        task = nav.store.skills()[0]
        nav.execute(Command("resume_skill", {"task": task}))
        assert nav.trials == []  # ended on the next step, with all of its commands
        nav.advance(0.05)
        assert len(nav.trials) == 1 and nav.trials[0]["success"]
        assert not nav.session.executing and nav.menu.state == "top"
        for _ in range(200):  # 10 s: no skill runs from the top screen
            nav.advance(0.05)
        assert nav.menu.state == "top" and not nav.plant.walking
    finally:
        nav.close()
