"""Heading policies: learning, the two doubt gates, the safe-step bound, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sklearn.base import clone

from bcicore import plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.learners import GRNN, GaussianProcess
from bcicore.skills import SkillStore
from bcicore_robot.plants.navigation import HomePlant, Room
from bcicore_robot.plants.scripted import run_commands
from bcicore_robot.policies import (
    HeadingPolicy,
    SkillExecution,
    demonstration_from_gps,
    erase_loops,
    policy_from_store,
)


def _line(x0, x1, y, heading, n=20):
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.full(n, heading)])


def _route_demo(commands, seed=0):
    plant = HomePlant(Room.study1(), "S1", random_state=seed)
    log = run_commands(plant, commands, period=2.0, until_goal=True)
    return demonstration_from_gps(log, min_step=0.1)


def test_fit_predicts_demonstrated_heading_and_gps_rows():
    t = np.arange(20) * 2.0
    gps = np.column_stack([t, 0.5 + 0.25 * t, np.full(20, 1.0), np.full(20, 0.3)])
    pol = HeadingPolicy().fit([gps])  # (n, 4) GPS rows [t, x, y, heading]
    out = pol.query((3.0, 1.0))
    assert abs(out.heading - 0.3) < 0.02 and not out.uncertain
    assert out.std < 0.2 and out.disagreement < 1e-6
    far = pol.query((3.0, 3.5))
    assert far.uncertain and far.reason == "std" and far.std > 0.9


def test_disagreement_gate_catches_opposite_demos_where_std_is_low():
    # two demonstrations along the same corridor in opposite directions: the GP has
    # plenty of data (low std) but the demonstrated headings cancel
    pol = HeadingPolicy().fit([_line(0, 4, 1.0, 0.0), _line(4, 0, 1.05, np.pi)])
    out = pol.query((2.0, 1.0))
    assert out.std < 0.2
    assert out.uncertain and out.reason == "disagreement" and out.disagreement > 0.9
    ungated = HeadingPolicy(max_disagreement=None).fit(
        [_line(0, 4, 1.0, 0.0), _line(4, 0, 1.05, np.pi)])
    assert not ungated.query((2.0, 1.0)).uncertain


def test_confident_needs_room_below_every_gate():
    pol = HeadingPolicy().fit([_line(0, 4, 1.0, 0.0)])
    assert pol.confident((2.0, 1.0)) and not pol.query((2.0, 1.0)).uncertain
    # near the edge of the data: not yet asking, but without the margin's room
    edge = next(x for x in np.arange(4.0, 8.0, 0.05) if pol.query((x, 1.0)).std > 0.3)
    assert not pol.query((edge, 1.0)).uncertain and not pol.confident((edge, 1.0))
    assert pol.confident((edge, 1.0), margin=1.0)
    for bad in (0.0, -0.5, 1.5, np.nan, True, "0.5"):
        with pytest.raises(ValidationError, match="margin"):
            pol.confident((2.0, 1.0), margin=bad)
    # opposite demonstrations: the std is low but they disagree
    both = HeadingPolicy().fit([_line(0, 4, 1.0, 0.0), _line(4, 0, 1.05, np.pi)])
    assert both.query((2.0, 1.0)).std < 0.2 and not both.confident((2.0, 1.0))


def test_grnn_policy_never_asks():
    pol = HeadingPolicy(GRNN(spread=0.5), std_threshold=None, max_disagreement=None)
    pol.fit([_line(0, 4, 1.0, 0.0)])
    out = pol.query((3.0, 3.9))
    assert not out.uncertain and np.isnan(out.std) and abs(out.heading) < 1e-6
    assert pol.safe_distance(0.3) == np.inf


def test_partial_fit_matches_refit_and_lowers_std():
    a, b = _line(0, 4, 1.0, 0.0), _line(2, 2.001, 3.0, np.pi / 2, n=10)
    inc = HeadingPolicy().fit([a])
    before = inc.query((2.0, 3.0)).std
    inc.partial_fit([b])
    full = HeadingPolicy().fit([a, b])
    q = np.array([[1.0, 1.0], [2.0, 2.5], [3.5, 1.2]])
    np.testing.assert_allclose(inc.predict(q), full.predict(q), atol=1e-8)
    np.testing.assert_allclose(inc.predict_std(q), full.predict_std(q), atol=1e-8)
    assert inc.query((2.0, 3.0)).std < before / 2
    assert inc.n_demonstrations_ == 2


def test_roundtrip_through_the_skill_store(tmp_path):
    demo = _route_demo(["left", None, "right", None, "right"] + [None] * 10)
    pol = HeadingPolicy().fit([demo])
    with SkillStore(tmp_path / "skills.db") as store:
        store.add_demonstration("door", demo[:, :2], demo[:, 2])
        store.save_model("door", pol)
    with SkillStore(tmp_path / "skills.db") as store:
        back = store.load_model("door")
        refit = policy_from_store(store, "door")
    q = demo[:, :2] + 0.05
    np.testing.assert_allclose(back.predict(q), pol.predict(q), atol=1e-10)
    np.testing.assert_allclose(back.predict_std(q), pol.predict_std(q), atol=1e-10)
    np.testing.assert_allclose(refit.predict(q), pol.predict(q), atol=1e-8)
    assert json.loads(json.dumps(pol.to_dict()))["regressor_plugin"] == "gp"


# ------------------------------------------------------------------ bad input
def test_nan_positions_in_demonstrations_are_refused():
    demo = _line(0, 4, 1.0, 0.0)
    demo[5, 0] = np.nan
    with pytest.raises(ValidationError, match=r"demonstrations\[1\].*finite.*first row 5"):
        HeadingPolicy().fit([_line(0, 4, 2.0, 0.0), demo])
    good = HeadingPolicy().fit([_line(0, 4, 2.0, 0.0)])
    with pytest.raises(ValidationError, match="finite"):
        good.partial_fit([demo])
    assert good.X_.shape == (20, 2)  # nothing was added


def test_a_skill_with_no_demonstrations_is_refused():
    with pytest.raises(ValidationError, match="at least one demonstration"):
        HeadingPolicy().fit([])
    store = SkillStore(":memory:")
    with pytest.raises(ValidationError, match="'door' with 0 demonstrations"):
        policy_from_store(store, "door")
    with pytest.raises(ValidationError, match="at least 2 GPS rows"):
        HeadingPolicy().fit([_line(0, 1, 1, 0, n=1)])
    with pytest.raises(ValidationError, match=r"shape \(n, 4\)"):
        HeadingPolicy().fit([np.zeros((5, 2))])
    with pytest.raises(NotFittedError):
        HeadingPolicy().query((0, 0))
    with pytest.raises(ValidationError, match="position"):
        HeadingPolicy().fit([_line(0, 4, 1.0, 0.0)]).query((np.nan, 1.0))
    with pytest.raises(ValidationError, match="std_threshold"):
        HeadingPolicy(std_threshold=-1).fit([_line(0, 4, 1.0, 0.0)])


# ------------------------------------------------------------------ the std gate
@settings(max_examples=40, deadline=None)
@given(st.floats(0.2, 3.0), st.floats(0.05, 1.5), st.floats(-3, 3), st.floats(-3, 3),
       st.floats(0.0, 1.5), st.floats(0.0, 1.5))
def test_safe_distance_bounds_the_std_change(l_, s, x, y, dx, dy):
    """|sigma(x) - sigma(y)| <= s sqrt(2 (1 - exp(-d^2 / 2 l^2))): the bound the gate uses."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, (15, 2))
    gp = GaussianProcess(length_scale=l_, signal_std=s, noise_std=0.1).fit(X, rng.normal(
        size=(15, 2)))
    p, q = np.array([[x, y]]), np.array([[x + dx, y + dy]])
    sp, sq = gp.predict(p, return_std=True)[1][0], gp.predict(q, return_std=True)[1][0]
    d = np.hypot(dx, dy)
    bound = s * np.sqrt(2 * (1 - np.exp(-d * d / (2 * l_ * l_))))
    assert abs(sp - sq) <= bound + 1e-9


_COMMANDS = st.lists(st.sampled_from(["left", "right", None, None]), min_size=4,
                     max_size=14)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_COMMANDS, st.floats(0.2, 0.6), st.floats(0.4, 1.0), st.integers(0, 5))
def test_no_autonomous_step_where_the_gp_std_is_above_threshold(commands, threshold,
                                                                 length, start_shift):
    """Every physics step of autonomous motion starts and ends where std <= threshold."""
    demo = _route_demo(commands)
    if demo.shape[0] < 2:
        return
    pol = HeadingPolicy(GaussianProcess(length_scale=length, noise_std=0.1),
                        std_threshold=threshold, max_disagreement=None,
                        loop_radius=None).fit([demo])
    start = (0.7 + 0.1 * start_shift, 0.7, 0.0)
    plant = HomePlant(Room.study1(), start)
    ex = SkillExecution(pol, plant, control_period=0.5, max_time=40.0, trace=True)
    assert ex.run() in ("goal", "uncertain", "timeout", "collision", "stuck")
    positions = np.array([np.asarray(start[:2])] + ex.trace)
    if len(positions) > 1:
        # the last recorded position may be where the next query says stop, but the
        # robot only moved from positions below the threshold, and never beyond it
        std = pol.predict_std(positions)
        assert std.max() <= threshold + 1e-9, (std.max(), threshold)
    assert not plant.walking


def test_execution_reaches_the_goal_on_a_perfect_users_route():
    from bcicore.interface.selectors import SimulatedSelector
    from bcicore_robot.session import Session
    from bcicore_robot.user import SimulatedUser

    room = Room.study1()
    sess = Session(room, SimulatedSelector(1.0, 4.0, random_state=0))
    trial = sess.run_trial(SimulatedUser("low_level"), "S1")
    assert trial.success and trial.saved_demo is not None
    pol = HeadingPolicy().fit([trial.saved_demo])
    plant = HomePlant(room, "S1")
    ex = SkillExecution(pol, plant, max_time=120)
    assert ex.run() == "goal" and plant.at_goal and not plant.walking
    assert ex.elapsed < trial.nav_time  # no 4 s command lag: shorter than the demo
    with pytest.raises(ValidationError, match="control_period"):
        SkillExecution(pol, plant, control_period=0)


def test_loops_in_a_demonstration_are_erased():
    # east, then a full loop of radius 0.6 m, then on east: the loop is cut out
    a = np.column_stack([np.linspace(0, 2, 5), np.zeros(5), np.zeros(5)])
    t = np.linspace(0, 2 * np.pi, 16)[1:-1]
    loop = np.column_stack([2 + 0.6 * np.sin(t), 0.6 - 0.6 * np.cos(t), t])
    b = np.column_stack([np.linspace(2.05, 4, 5), np.zeros(5), np.zeros(5)])
    demo = np.vstack([a, loop, b])
    out = erase_loops(demo, 0.4)
    assert np.all(np.diff(out[:, 0]) > 0) and np.abs(out[:, 1]).max() < 0.25  # last pass
    assert out.shape[0] < demo.shape[0] - 10
    np.testing.assert_array_equal(erase_loops(a, 0.4), a)  # a straight route is kept
    pol = HeadingPolicy().fit([demo])
    assert pol.X_.shape[0] == out.shape[0]
    assert HeadingPolicy(loop_radius=None).fit([demo]).X_.shape[0] == demo.shape[0]


@pytest.mark.parametrize("ask", [True, False])
def test_a_vortex_policy_is_caught_as_stuck(ask):
    # a demonstrated circle (loop erasure off): low std, full agreement, no goal
    t = np.linspace(0, 4 * np.pi, 50)
    demo = np.column_stack([1.5 + 0.7 * np.cos(t), 2.5 + 0.7 * np.sin(t), t + np.pi / 2])
    pol = HeadingPolicy(loop_radius=None, ask_when_stuck=ask).fit([demo])
    assert not pol.query((2.2, 2.5)).uncertain
    plant = HomePlant(Room.study1(), (2.2, 2.5, np.pi / 2))
    ex = SkillExecution(pol, plant, max_time=200)
    assert ex.run() == ("uncertain" if ask else "stuck")
    assert ex.reason == "stuck" and ex.elapsed < 60 and not plant.walking


def test_parameters_are_sklearn_params_clone_and_plugin():
    pol = HeadingPolicy(GRNN(spread=0.4), std_threshold=None, loop_radius=0.3)
    params = pol.get_params(deep=False)
    assert set(params) == {"regressor", "std_threshold", "max_disagreement",
                           "disagreement_radius", "min_weight", "loop_radius",
                           "ask_when_stuck"}
    pol.fit([_line(0, 4, 1.0, 0.0)])
    twin = clone(pol)
    assert not hasattr(twin, "regressor_") and twin.get_params()["regressor__spread"] == 0.4
    assert twin.set_params(min_weight=2.0) is twin and twin.min_weight == 2.0
    assert pol.min_weight == 1.0  # the clone is independent
    made = plugins.create("skill", "heading", std_threshold=0.3)
    assert isinstance(made, HeadingPolicy) and made.std_threshold == 0.3
    back = HeadingPolicy.from_dict(json.loads(json.dumps(HeadingPolicy().fit(
        [_line(0, 4, 1.0, 0.0)]).to_dict())))
    assert back.get_params(deep=False)["loop_radius"] == 0.4


def test_course_headings_turn_where_the_user_turned():
    # east along y = 1, then north: the fix before the corner points at the next fix
    gps = np.array([[0, 0.0, 1.0, 0.0], [2, 0.5, 1.0, 0.0], [4, 1.0, 1.0, 0.0],
                    [6, 1.0, 1.5, np.pi / 2], [8, 1.0, 2.0, np.pi / 2]])
    course = demonstration_from_gps(gps)
    measured = demonstration_from_gps(gps, heading="measured")
    np.testing.assert_allclose(measured[:, 2], gps[:, 3])
    np.testing.assert_allclose(course[:, 2], [0.0, 0.0, np.pi / 2, np.pi / 2, np.pi / 2])
    np.testing.assert_array_equal(course[:, :2], gps[:, 1:3])
    with pytest.raises(ValidationError, match="heading"):
        demonstration_from_gps(gps, heading="compass")


def test_execution_does_not_depend_on_how_time_is_chunked():
    """A control segment spans calls: the same queries, the same path bit for bit."""
    demo = _route_demo(["left", None, "right", None, "right"] + [None] * 10)
    pol = HeadingPolicy().fit([demo])
    paths = []
    for chunk in (0.5, 0.25, 1 / 60 * 7):
        plant = HomePlant(Room.study1(), "S1")
        ex = SkillExecution(pol, plant, control_period=0.5, max_time=60.0)
        while ex.status == "running":
            ex.step(chunk)
        paths.append((ex.status, plant.gps_log, plant.n_steps))
    # the same path; the goal is noticed at the end of a call (up to one chunk later)
    assert {p[0] for p in paths} == {"goal"}
    n = min(len(p[1]) for p in paths)
    assert paths[0][1][:n].tobytes() == paths[1][1][:n].tobytes() == paths[2][1][:n].tobytes()
    assert max(p[2] for p in paths) - min(p[2] for p in paths) < 30


def test_a_demonstration_starts_where_the_robot_stood():
    # the robot stood at (1, 1) until t = 3.5 s: the first fix of the demonstration
    # (t = 4) is already 12.5 cm up the way
    gps = np.array([[0, 1.0, 1.0, 0.0], [2, 1.0, 1.0, 0.0], [4, 1.0, 1.125, 1.57],
                    [6, 1.0, 1.625, 1.57], [8, 1.0, 2.125, 1.57]])
    plain = demonstration_from_gps(gps, 3.5, np.inf, min_step=0.125)
    assert plain[0, 1] > 1.1  # the start itself is missing
    demo = demonstration_from_gps(gps, 3.5, np.inf, min_step=0.125, start=(1.0, 1.0, 0.0))
    np.testing.assert_allclose(demo[0], [1.0, 1.0, np.pi / 2])  # course to the next fix
    np.testing.assert_array_equal(demo[1:], plain)
