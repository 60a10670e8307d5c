"""A session that ends inside a trial counts that trial: the worlds' ``cut_trial`` (the
live session's close is tested in test_live.py): every trial the user took part in is in
the records."""

from __future__ import annotations

import pytest

from bcicore.interface.menu import Command
from bcicore.live.session import load_world


def test_the_navigation_world_records_a_begun_trial_cut_short_as_unfinished():
    pytest.importorskip("pymunk", reason="the navigation world needs the robot extra")
    nav = load_world("bcicore_robot.live:LiveNavigation", store=":memory:", random_state=0)
    try:
        assert not nav.cut_trial("session ended")  # nothing begun: nothing to count
        assert nav.trials == []
        nav.menu.select(0)  # Train: a screen, no command yet
        commands = nav.menu.select(0)  # New: a new task, its demonstration, walk
        for command in commands:
            nav.execute(command)
        nav.advance(0.05)
        assert nav.cut_trial("session ended")
        (trial,) = nav.trials
        assert trial["success"] is False and trial["failure"] == "session ended"
        assert trial["commands"] == len(commands) == 3 and trial["trial"] == 1
        assert not nav.cut_trial("session ended")  # the next one has not begun
    finally:
        nav.close()


def test_the_navigation_world_records_a_trial_without_commands_after_a_second():
    pytest.importorskip("pymunk", reason="the navigation world needs the robot extra")
    nav = load_world("bcicore_robot.live:LiveNavigation", store=":memory:", random_state=0)
    try:
        for _ in range(10):
            nav.advance(0.05)
        assert not nav.cut_trial("session ended")  # half a second: not yet a trial
        for _ in range(12):
            nav.advance(0.05)
        assert nav.cut_trial("session ended")  # a user who never got a selection
        assert nav.trials[0]["commands"] == 0 and nav.trials[0]["task_time"] >= 1.0
    finally:
        nav.close()


def test_the_grid_world_records_a_begun_run_cut_short_as_unfinished(tmp_path):
    pytest.importorskip("pymunk", reason="the grid robot needs the robot extra")
    world = load_world("bcicore_robot.live_grid:LiveGrid", store=str(tmp_path / "g.db"))
    try:
        assert not world.cut_trial("session ended")
        world.execute(Command("robot", {"label": "@FWRD"}))
        assert world.cut_trial("session ended")
        (trial,) = world.trials
        assert trial["success"] is False and trial["failure"] == "session ended"
        assert trial["commands"] == 1 and trial["steps"] > trial["steps_done"]
    finally:
        world.close()
