"""A safety stop cancels the grid robot's command under way, as a real robot's controller
would: the robot stands where it was drawn, the arm holds its posture, the command is not
carried out (the task and the page's follower want it again), and the selection that
resumes is carried out, not dropped as if the robot were still busy.

Real components: the pymunk home plant, the grid robot, the live grid world with its
learned gestures (SQLite store), the Fig. 4 follower."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pymunk", reason="the grid robot needs the robot extra")

from bcicore.errors import ValidationError  # noqa: E402
from bcicore.interface.menu import Command  # noqa: E402
from bcicore_robot.grid_robot import GridRobot  # noqa: E402
from bcicore_robot.grid_setup import task_robot  # noqa: E402
from bcicore_robot.grid_user import FIG4_TASK  # noqa: E402
from bcicore_robot.live_grid import GridTaskAttention, LiveGrid  # noqa: E402
from bcicore_robot.plants.base import PlantError  # noqa: E402


def _cmd(label):
    return Command("robot", {"label": label})


@pytest.fixture
def world(tmp_path):
    w = LiveGrid(store=str(tmp_path / "gestures.db"))
    yield w
    w.close()


def test_cancel_stands_the_robot_where_its_walk_had_reached():
    robot = task_robot(FIG4_TASK)
    x0, y0 = robot.plant.position
    h0 = robot.plant.heading
    entry = robot.execute("@FWRD", 10.0)  # 0.6 m at 0.15 m/s: 4 s
    assert robot.plant.position[0] - x0 == pytest.approx(0.6 * math.cos(h0), abs=0.02)
    cut = robot.cancel(12.0)
    assert cut is not None and cut.cancelled and cut.carried_out
    assert cut.duration == pytest.approx(2.0) and "cancelled by a safety stop" in cut.note
    assert robot.log[-1] is cut and entry.duration > 3.5
    x, y, h = robot.pose_at(12.0)
    assert np.hypot(x - x0, y - y0) == pytest.approx(0.3, abs=0.02)  # half-way
    np.testing.assert_allclose(robot.plant.position, [x, y])
    assert robot.plant.heading == pytest.approx(h)
    assert robot.path[-1] == (12.0, x, y, h)  # the path ends at the cut
    assert robot.pose_at(30.0) == (x, y, h)  # and the robot stands there
    assert robot.cancel(12.5) is None  # nothing under way any more
    robot.execute("@FWRD", 20.0)  # the next walk starts from the cut pose
    assert np.hypot(*(robot.plant.position - [x, y])) == pytest.approx(0.6, abs=0.02)
    assert robot.pose_at(20.0)[:2] == pytest.approx((x, y))


def test_cancel_of_a_turn_keeps_the_heading_it_had_reached():
    robot = task_robot(FIG4_TASK)
    h0 = robot.plant.heading
    robot.execute("@TRNL", 0.0)  # pi/4 at pi/2 rad/s: 0.5 s
    robot.cancel(0.25)
    turned = math.remainder(robot.plant.heading - h0, math.tau)
    assert 0.1 < turned < math.pi / 4 - 0.1
    assert robot.plant.desired_heading == pytest.approx(robot.plant.heading)
    robot.execute("@TRNL", 5.0)  # the next turn is relative to where it faces
    assert math.remainder(robot.plant.heading - h0, math.tau) \
        == pytest.approx(turned + math.pi / 4, abs=1e-6)


def test_cancel_leaves_a_pause_and_commands_that_ended_alone():
    robot = task_robot(FIG4_TASK)
    robot.execute("PAUSE", 0.0)
    assert robot.cancel(0.1) is None and robot.paused  # a pause takes effect at once
    robot.execute("RESUM", 1.0)
    robot.execute("@TRHT", 2.0)
    assert robot.cancel(9.0) is None  # the turn had ended
    assert robot.cancel(1.5) is None  # before the command under way began
    assert not any(e.cancelled for e in robot.log)
    for bad in (math.nan, "1", True, None):
        with pytest.raises(ValidationError, match="time"):
            robot.cancel(bad)


def test_place_refuses_a_pose_in_a_wall_or_not_finite():
    plant = task_robot(FIG4_TASK).plant
    t, n_gps = plant.time, len(plant.gps_log)
    for bad in ((math.nan, 1.0, 0.0), (-5.0, -5.0, 0.0), (1.0, 1.0, math.inf),
                (True, 1.0, 0.0), ("1", 1.0, 0.0)):
        with pytest.raises(PlantError, match="pose"):
            plant.place(*bad)
    x, y = plant.position
    plant.place(float(x), float(y), 1.0)
    assert plant.time == t and len(plant.gps_log) == n_gps and not plant.walking
    assert plant.heading == pytest.approx(1.0) == plant.desired_heading


def test_a_safety_stop_cancels_the_worlds_walk_and_the_resuming_selection_runs(world):
    events = []
    world.bus.subscribe("grid.cancel", lambda e: events.append(e.payload), policy="sync")
    x0, y0, _ = world.drawn_pose()
    world.execute(_cmd("@FWRD"))  # the task's first command: busy 4 s
    world.advance(1.0)
    stopped = world.drawn_pose()
    world.halt()  # the page's safety stop
    assert not world.busy and not world.walking
    assert world.drawn_pose() == pytest.approx(stopped)
    assert 0.1 < np.hypot(stopped[0] - x0, stopped[1] - y0) < 0.2
    world.halt()  # a second reason while stopped: nothing more
    assert world.n_cancelled == 1
    status = world.status()
    assert status["done"] == [] and status["executed"] == 0 and status["cancelled"] == 1
    assert status["recent"] == [] and status["next"] == "@FWRD" and status["progress"] == 0
    world.resume(walking=True)
    world.execute(_cmd("@FWRD"))  # the selection that resumes: carried out, not dropped
    assert world.n_dropped == 0 and world.busy and world.status()["done"] == ["@FWRD"]
    world.advance(5.0)
    x, y, _ = world.drawn_pose()
    assert np.hypot(x - stopped[0], y - stopped[1]) == pytest.approx(0.6, abs=0.02)
    assert len(events) == 1 and events[0]["label"] == "@FWRD" == events[0]["next"]
    assert events[0]["ran"] == pytest.approx(1.0)


def test_a_cancelled_correction_is_asked_for_again_and_counted_in_the_trial(world):
    world.execute(_cmd("@TRNL"))  # wrong: the task wants @FWRD, the user undoes it first
    world.advance(1.0)
    world.execute(_cmd("@TRHT"))  # the correction ...
    world.advance(0.2)
    world.halt()  # ... cut
    assert world.status()["done"] == ["@TRNL"] and world.user.intended == "@TRHT"
    world.resume(walking=False)
    world.cut_trial("session ended")
    trial = world.trials[-1]
    assert (trial["commands"], trial["executed"], trial["cancelled"]) == (2, 1, 1)


def test_a_safety_stop_holds_the_arm_in_the_posture_of_its_gesture(world):
    world.execute(_cmd("*WAVE"))
    play = world.robot.gesture_plays[-1]
    duration = float(play.times[-1] - play.times[0])
    world.advance(duration / 3)
    front = world.plant.arm_drawing["front"]
    world.halt()
    world.advance(duration)  # (the session does not advance a stopped world; the
    state = world.plant.arm_drawing  # arm must hold even if something did)
    assert state["front"] == front and state["gesture"] is None
    assert world.status()["done"] == [] and world.n_cancelled == 1


def test_the_follower_wants_a_cancelled_command_again_and_ignores_a_garbled_status(world):
    user = GridTaskAttention()

    class View:
        grid = None

    view = View()
    view.grid = {"robot": world.status()}
    assert user(view) == "@FWRD"
    world.execute(_cmd("@FWRD"))
    view.grid = {"robot": world.status()}
    assert user(view) == FIG4_TASK.commands[1]
    world.advance(0.5)
    world.halt()
    view.grid = {"robot": world.status()}
    assert user(view) == "@FWRD"  # cut: wanted again
    for garbled in (["@FWRD", 3], ["no such cell"], "@FWRD", None):
        view.grid = {"robot": dict(world.status(), done=garbled)}
        assert user(view) == "@FWRD"


def test_the_grid_robot_module_is_the_one_the_session_uses():
    from bcicore_robot import grid_session

    assert grid_session.GridRobot is GridRobot
