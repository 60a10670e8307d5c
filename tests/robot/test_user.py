"""The simulated user's knowledge of the room (route planner) and its screen logic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.interface.menu import HierarchicalMenu
from bcicore_robot.plants.navigation import HomePlant, Room
from bcicore_robot.user import RoutePlanner, SimulatedUser, planner_for


def test_planner_distance_decreases_along_its_heading():
    room = Room.study1()
    planner = planner_for(room)
    p = np.array(room.starts["S1"][:2])
    d0 = planner.distance(p)
    assert d0 > 5.0  # around the partition, not through it (straight line is 4.6 m)
    for _ in range(60):
        h = planner.heading(p)
        p = p + 0.1 * np.array([np.cos(h), np.sin(h)])
        assert room.contains_free(p[0], p[1], 0.05)  # pure pursuit cuts corners a little
    assert planner.distance(p) < d0 - 4.0


def test_planners_are_shared_by_equal_rooms_and_the_cache_is_bounded():
    a, b = planner_for(Room.study1()), planner_for(Room.study1())
    assert a is b  # keyed on the geometry, not on the object
    assert planner_for(Room.study1(), min_run=1.0, turn_cost=1.0) is a  # defaults filled in
    assert planner_for(Room.study1(), min_run=1.25) is not a
    from bcicore_robot.user import _cached_planner

    assert _cached_planner.cache_info().maxsize == 8
    with pytest.raises(ValidationError, match="params"):
        planner_for(Room.study1(), speed=2.0)
    with pytest.raises(ValidationError, match="room"):
        RoutePlanner("study1")


@pytest.mark.parametrize("room_name", ["study1", "study2"])
def test_lattice_routes_reach_the_goal_from_every_start(room_name):
    """Following the planner's commands on its own lattice model ends in the goal.

    A kinematic check (no physics): the robot walks cell by cell, a turn lands where
    the user decided it and the next command no sooner than ``min_run`` later.
    """
    room = getattr(Room, room_name)()
    planner = planner_for(room)
    free = planner.lattice[planner.lattice_free]
    assert np.isfinite(free).all()  # no dead end: from every free state the goal is reachable
    gx, gy, gr = room.goal
    for name, (x, y, h) in room.starts.items():
        pos, heading, cooldown, turns = np.array([x, y]), h, 0.0, 0
        for _ in range(4000):
            if math.hypot(pos[0] - gx, pos[1] - gy) <= planner.goal_margin + 0.05:
                break
            turn = planner.turn(pos, heading) if cooldown <= 0 else 0
            if turn:
                heading += turn * math.pi / 4
                cooldown, turns = planner.min_run, turns + 1
            step = planner.resolution * (math.sqrt(2) if planner.heading_step(heading) % 2
                                         else 1.0)
            pos = pos + step * np.array([math.cos(heading), math.sin(heading)])
            cooldown -= step
        else:
            pytest.fail(f"{room_name} {name}: no goal after 4000 steps")
        assert turns <= 6, (name, turns)
        assert room.contains_free(pos[0], pos[1], 0.15)


def _menu_at_save(mode="new"):
    menu = HierarchicalMenu(tasks=["door"])
    if mode == "new":
        for label in ("Train", "New", "Stop"):
            menu.select(menu.options.index(label))
    else:
        for label in ("Test", "door", "Yes"):
            menu.select(menu.options.index(label))
        menu.interrupt("uncertain")
        for label in ("Guide", "Stop"):
            menu.select(menu.options.index(label))
    return menu


def test_user_continues_a_misread_stop_and_saves_at_the_goal():
    room = Room.study1()
    user = SimulatedUser("low_level", save=True)
    menu = _menu_at_save()
    away = HomePlant(room, "S1")
    away.apply("stop")
    assert menu.options[user.attend(menu, away)] == "Continue"
    gx, gy, _ = room.goal
    there = HomePlant(room, (gx, gy, 0.0))
    there.apply("stop")
    user.reset()
    assert menu.options[user.attend(menu, there)] == "Save"
    menu.select(menu.options.index("Save"))
    assert menu.state == "confirm" and menu.options[user.attend(menu, there)] == "Yes"
    # a confirmation of something the user did not mean is refused
    menu.select(menu.options.index("No"))
    menu.select(menu.options.index("Discard"))
    user.reset()
    user.last_label = "Save"
    assert menu.options[user.attend(menu, there)] == "No"
    tester = SimulatedUser("low_level", save=False)
    assert _menu_at_save().options[tester.attend(_menu_at_save(), there)] == "Discard"


def test_user_watches_while_the_skill_drives_and_asks_for_lights():
    menu = HierarchicalMenu(tasks=["door"], confirm=())
    for label in ("Test", "door"):
        menu.select(menu.options.index(label))
    plant = HomePlant(Room.study2(), "S1")
    quiet = SimulatedUser("hierarchical", task="door")
    assert quiet.attend(menu, plant) is None
    busy = SimulatedUser("hierarchical", task="door", lights={"left": True})
    assert menu.options[busy.attend(menu, plant)] == "Light left on"
    menu.select(menu.options.index("Light left on"))
    busy.selected()
    assert busy.attend(menu, plant) is None


def test_user_keeps_attending_until_the_selection_arrives():
    room = Room.study1()
    menu = HierarchicalMenu(confirm=())
    for label in ("Train", "New"):
        menu.select(menu.options.index(label))
    plant = HomePlant(room, "S1")
    user = SimulatedUser("low_level")
    first = user.attend(menu, plant)
    assert menu.options[first] == "Left"  # the way round the partition starts left
    plant.step(2.0)
    assert user.attend(menu, plant) == first  # still attending: no selection yet
    plant.step(2.0)
    plant.apply("left")  # the Left landed
    user.selected()
    assert user.attend(menu, plant) is None  # now walking at 45 degrees: watch


def test_user_learns_how_long_its_steering_commands_take():
    # the expectation is the median of the last latencies, on the session's 0.25 s grid,
    # once there are enough of them; the memory is shared across the trials of a user
    assert SimulatedUser(selection_time=4.0, latencies=[2.3, 2.2]).selection_time == 4.0
    memory = [2.3, 2.2, 2.4]
    assert SimulatedUser(selection_time=4.0, latencies=memory).selection_time == 2.5
    assert SimulatedUser(latencies=memory + [9.0] * 20,
                         max_selection_time=None).selection_time == 9.0  # the last 9
    # bounded (the default 4 s): the anticipation never outgrows the room
    assert SimulatedUser(latencies=memory + [9.0] * 20).selection_time == 4.0
    # in a closed loop with a selector that always takes 3 s, the user measures 3 s for
    # every command it began while watching, and then expects 3 s
    from bcicore.interface.selectors import SimulatedSelector
    from bcicore_robot.session import Session

    sess = Session(Room.study1(), SimulatedSelector(1.0, 3.0, random_state=0),
                   random_state=0)
    memory = []
    user = SimulatedUser("low_level", selection_time=4.0, latencies=memory)
    t = sess.run_trial(user, "S1", restart_on_discard=True)
    assert t.success and len(memory) >= 3
    assert memory == pytest.approx([3.0] * len(memory), abs=1e-9)
    assert user.selection_time == 3.0
