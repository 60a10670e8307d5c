"""The page's state machines without a browser: SSVEP menu tiles, P300 grid, the robot."""

from __future__ import annotations

import numpy as np
import pytest

from bcicore.app.plant import (
    apply_menu_command,
    grid_actions,
    plant_state,
    room_geometry,
    vocabulary_of,
)
from bcicore.app.screens import P300Grid, SsvepScreens
from bcicore.errors import ValidationError
from bcicore.interface.menu import Command, HierarchicalMenu
from bcicore.p300.speller import ROBOT_COMMANDS, CommandGrid, FlashSchedule
from bcicore.protocols import Decision, Selection


def _navigation():
    """bcicore_robot's navigation plant (ours: imported plainly once its third-party
    dependency, pymunk of the robot extra, is there)."""
    pytest.importorskip("pymunk", reason="the navigation plant needs the robot extra (pymunk)")
    from bcicore_robot.plants import navigation

    return navigation


def _d(label, confident=True, n=3):
    return Decision(label, np.zeros(n), 0.0, confident)


def test_a_confident_decision_for_a_tile_frequency_selects_that_option():
    s = SsvepScreens(freqs=(12.0, 15.0, 20.0))
    s.configure(60.0)
    up = s.decision(_d(12.0))
    assert up is not None and s.menu.state == "train"
    [msg] = up.messages
    assert msg["selected"] == {"index": 0, "label": "Train"}
    assert msg["options"] == ["New", "Existing", "Back"]
    assert [t["freq"] for t in msg["tiles"]] == [12.0, 15.0, 20.0]
    up = s.decision(_d(np.float64(12.0)))  # numpy labels too
    assert [c.name for c in up.commands] == ["new_task", "start_demonstration", "walk"]
    assert s.menu.state == "navigate" and s.screen == 2


def test_rest_unconfident_and_unknown_decisions_change_nothing():
    s = SsvepScreens()
    assert s.decision(_d(None)) is None
    assert s.decision(_d(12.0, confident=False)) is None
    assert s.decision(_d(17.0)) is None  # no tile flickers at 17 Hz
    assert s.decision(_d(20.0)) is None  # top screen: only two options are on screen
    assert s.menu.state == "top" and s.n_ignored == 2
    with pytest.raises(ValidationError, match="decision"):
        s.decision("12 Hz")


def test_selections_indices_and_keys_drive_the_same_menu():
    s = SsvepScreens()
    assert s.selection(Selection(0, 0, 1.0)) is not None and s.menu.state == "train"
    assert s.selection(Selection(None, None, 1.0)) is None
    assert s.key("3") is not None and s.menu.state == "top"   # Back
    assert s.key("9") is None and s.key("0") is None and s.key("x") is None
    up = s.key(" ")
    assert s.paused and up.messages[0]["paused"] is True
    assert s.key(" ") is not None and not s.paused


def test_screen_messages_carry_sequences_only_once_the_rate_is_known():
    s = SsvepScreens()
    assert "tiles" not in s.screen_message()
    assert s.configure(60.0) == []
    assert len(s.screen_message()["tiles"]) == 2
    problems = s.configure(24.0)
    assert len(problems) == 2  # 12 Hz and 15 Hz cannot be shown at 24 Hz
    assert all("nearest renderable frequency 8 Hz" in p for p in problems)


def test_bad_configurations_are_refused():
    with pytest.raises(ValidationError, match="freqs"):
        SsvepScreens(freqs=(10.0, 20.0, 15.0))  # 20 Hz is 10 Hz's harmonic
    with pytest.raises(ValidationError, match="n_options"):
        SsvepScreens(menu=HierarchicalMenu(n_options=4), freqs=(12.0, 15.0, 20.0))
    with pytest.raises(ValidationError, match="freqs"):
        SsvepScreens(freqs=())
    with pytest.raises(ValidationError, match="method"):
        SsvepScreens(method="triangle")
    with pytest.raises(ValidationError, match="gamma"):
        SsvepScreens(gamma="linear")
    with pytest.raises(ValidationError, match="feedback"):
        SsvepScreens(feedback=-1.0)


def test_the_grid_decodes_a_cell_and_names_the_robots_action():
    g = P300Grid(random_state=0)
    g.configure(60.0)
    up = g.decision(_d("@LEFT", n=16))
    assert up.messages[0]["cell"] == [0, 0]
    assert up.messages[0]["action"] == "@LEFT"  # no robot: a cell is its label
    assert up.commands[0].args == {"label": "@LEFT", "plant": None, "action": "@LEFT"}
    nav = _navigation()
    g = P300Grid(random_state=0, actions=grid_actions(nav.HomePlant(nav.Room.study1())))
    up = g.decision(_d("@LEFT", n=16))  # the robot's own wording, as the grid robot does
    assert up.messages[0]["action"] == "side-step to the left"
    assert up.commands[0].args == {"label": "@LEFT", "plant": None,
                                   "action": "side-step to the left"}
    assert g.decision(_d("@TRNL", n=16)).commands[0].args["plant"] == "left"
    assert g.decision(_d("NOPE", n=16)) is None and g.n_ignored == 1
    assert g.decision(_d(None, n=16)) is None
    assert g.selection(5).messages[0]["label"] == "@BACK"
    assert g.selection("*WAVE").messages[0]["cell"] == [3, 0]
    assert g.selection(16) is None and g.selection("?") is None


def test_the_keyboard_moves_a_cursor_around_the_grid_and_selects():
    g = P300Grid()
    assert g.key("ArrowUp").messages[0]["cursor"] == [3, 0]  # wraps around
    g.key("ArrowRight")
    g.key("ArrowRight")
    up = g.key("Enter")
    assert up.messages[0]["label"] == ROBOT_COMMANDS[3][2] == "*SHAKE"
    assert up.messages[0]["source"] == "keyboard"
    assert g.key(" ").messages[0] == {"type": "pause", "paused": True}
    assert g.key("q") is None


def test_schedules_are_the_flash_schedules_of_the_grid():
    g = P300Grid(random_state=7)
    with pytest.raises(ValidationError, match="refresh_rate"):
        g.new_schedule()
    assert g.configure(60.0) == []
    rng = np.random.default_rng(7)
    for i in (1, 2):
        msg = g.new_schedule()
        ref = FlashSchedule(CommandGrid(), random_state=rng)
        assert msg["id"] == i and msg["codes"] == ref.codes.tolist()
        assert (msg["on_frames"], msg["off_frames"]) == (6, 6)
    assert len(g.configure(75.0)) == 2  # 7.5-frame flash and gap reported
    with pytest.raises(ValidationError, match="n_repetitions"):
        P300Grid(n_repetitions=0)
    with pytest.raises(ValidationError, match="decision_timeout"):
        P300Grid(decision_timeout=float("nan"))


def test_every_seed_command_has_the_robots_action_in_one_wording():
    nav = _navigation()
    from bcicore_robot.vocabulary import GRID_COMMANDS

    plant = nav.HomePlant(nav.Room.study1())
    actions = grid_actions(plant)
    for row in ROBOT_COMMANDS:
        for label in row:
            cmd, action = actions(label)
            assert action == GRID_COMMANDS[label].description  # the grid robot's words
            assert cmd is None or cmd in nav.COMMANDS
    assert actions("custom") == (None, "custom")
    assert grid_actions(object())("@LEFT") == (None, "@LEFT")


def test_the_navigation_plant_is_drawn_and_driven_by_menu_commands():
    nav = _navigation()
    plant = nav.HomePlant(nav.Room.study2())
    room = room_geometry(plant)
    assert room["width"] == 9.0 and len(room["obstacles"]) == 5 and set(room["lights"]) == {
        "left", "right"}
    state = plant_state(plant)
    assert state["x"] == pytest.approx(0.8) and state["walking"] is True
    assert state["lights"] == {"left": False, "right": False}
    h0 = plant.desired_heading
    assert apply_menu_command(plant, Command("turn_left")) == "left"
    assert plant.desired_heading == pytest.approx(h0 + plant.turn_angle)
    assert apply_menu_command(plant, Command("stop")) == "stop" and not plant.walking
    assert apply_menu_command(plant, Command("walk")) == "go" and plant.walking
    assert apply_menu_command(plant, Command("light", {"side": "left", "on": True})) \
        == "light_left_on"
    assert plant.lights_state["left"] is True
    assert apply_menu_command(plant, Command("save_demonstration")) is None
    plant.step(1.0)
    assert plant_state(plant)["time"] == pytest.approx(1.0)


def test_objects_without_plant_members_give_empty_views():
    assert room_geometry(object()) is None
    assert plant_state(object()) == {"time": None, "heading": None}
    assert vocabulary_of(object()) is None


class _Recorder:
    """A plant without a vocabulary: menu commands are only published, never applied."""

    time = 0.0

    def __init__(self):
        self.applied = []

    def apply(self, command):
        self.applied.append(command)

    def step(self, dt):
        self.time += dt


def test_a_plant_without_a_vocabulary_gets_no_command():
    plant = _Recorder()
    assert apply_menu_command(plant, Command("walk")) is None and plant.applied == []


def test_the_grid_robot_is_driven_by_the_page_in_its_own_words():
    """The P300 session's robot as the page's plant: a decoded cell is the grid command
    itself (``@LEFT`` side-steps, the wording of bcicore_robot.vocabulary)."""
    _navigation()
    import bcicore.plugins as plugins
    from bcicore.app.plant_factory import make_plant
    from bcicore_robot.grid_setup import task_robot

    plugins.register("plant", "grid", task_robot)  # what the entry point plant:grid names
    robot = make_plant("grid")
    g = P300Grid(random_state=0, actions=grid_actions(robot))
    up = g.decision(_d("@LEFT", n=16))
    assert up.commands[0].args == {"label": "@LEFT", "plant": "@LEFT",
                                   "action": "side-step to the left"}
    (x0, y0), h0 = robot.position.copy(), robot.heading
    robot.apply(up.commands[0].args["plant"])
    x1, y1 = robot.position
    # 0.3 m to the left of the heading, facing the same way again
    assert np.hypot(x1 - x0, y1 - y0) > 0.2 and robot.heading == pytest.approx(h0, abs=1e-6)
    assert np.cos(h0) * (y1 - y0) - np.sin(h0) * (x1 - x0) > 0.2  # to the left
    assert apply_menu_command(robot, Command("walk")) == "@FWRD"
    assert room_geometry(robot)["name"] == "fig4" and plant_state(robot)["time"] == 0.0
