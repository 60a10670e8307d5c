"""The closed loop: user -> selector -> menu -> plant -> learner -> store, and the studies.

Claims on closed-loop outcomes are statistics over enough simulated users with margins
(the loop is chaotic: one rounding that differs between CPUs can flip a trial); exact
claims are made only where nothing chaotic happens (the robot standing still, the
protocol's bookkeeping) or within one process (batch determinism).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bcicore.errors import ValidationError
from bcicore.interface.selectors import SimulatedSelector
from bcicore.protocols import Selection, Selector
from bcicore.skills import SkillStore
from bcicore_robot.plants.base import NavigationPlant
from bcicore_robot.plants.navigation import HomePlant, Room
from bcicore_robot.policies import HeadingPolicy
from bcicore_robot.session import Session
from bcicore_robot.studies import charged, mean_difference, run_batch, study1_user, study2_user
from bcicore_robot.user import SimulatedUser


class ScriptedSelector:
    """A Selector (the protocol, not a mock): the accuracy model, plus scripted events.

    ``false_at``: the first step after this time in which the user attends nothing
    yields a selection of ``false_index`` (what a stream-driven selector does when the
    rest EEG looks like a stimulus). ``idle_until``: until this time, every 2 s of
    attention completes an attempt that selects nothing.
    """

    def __init__(self, inner, false_at=None, false_index=2, idle_until=0.0):
        self.inner, self.false_at, self.false_index = inner, false_at, false_index
        self.idle_until, self.t, self.resets, self._idle = idle_until, 0.0, 0, 0.0

    def step(self, attended, n_options, dt):
        self.t += dt
        if self.t <= self.idle_until + 1e-9:
            self._idle += dt if attended is not None else 0.0
            if self._idle >= 2.0 - 1e-9:
                self._idle = 0.0
                return Selection(None, attended, 2.0)
            return None
        if attended is None and self.false_at is not None and self.t >= self.false_at:
            self.false_at = None
            return Selection(self.false_index, None, dt)
        return self.inner.step(attended, n_options, dt)

    def reset(self):
        self.resets += 1
        self.inner.reset()


def _trained(accuracy=1.0, seed=0, n=1):
    sess = Session(Room.study1(), SimulatedSelector(accuracy, 4.0, random_state=seed),
                   random_state=seed)
    task = None
    for _ in range(10 * n):
        t = sess.run_trial(SimulatedUser("low_level", task=task), "S1",
                           restart_on_discard=True)
        task = sess.menu.tasks[0] if sess.menu.tasks else None
        if task and sess.store.n_demonstrations(task) >= n:
            break
    return sess, task, t


def test_protocols_are_what_the_session_uses():
    sess = Session(Room.study1())
    assert isinstance(sess.selector, Selector) and isinstance(sess.plant, NavigationPlant)
    assert isinstance(HomePlant(Room.study2()), NavigationPlant)
    with pytest.raises(ValidationError, match="selector"):
        Session(Room.study1(), selector=object())
    with pytest.raises(ValidationError, match="plant"):
        Session(plant=object())
    with pytest.raises(ValidationError, match="room"):
        Session()
    with pytest.raises(ValidationError, match="step"):
        Session(Room.study1(), step=0.0)
    for bad in ({"handback_dwell": 0.0}, {"handback_dwell": np.nan},
                {"handback_margin": 0.0}, {"handback_margin": 1.5},
                {"handback_distance": -1.0}, {"handback_distance": np.inf}):
        (name, value), = bad.items()
        with pytest.raises(ValidationError, match=name):
            Session(Room.study1(), **bad)


def test_perfect_user_low_level_trial_trains_and_stores_a_skill():
    sess, task, trial = _trained()
    commands = []
    sess.bus.subscribe("menu.*", lambda e: commands.append(e.payload.name), policy="sync")
    assert trial.success and trial.failure is None and trial.errors == 0
    assert task == "task 1" and sess.menu.tasks == ("task 1",)
    assert sess.store.n_demonstrations(task) == 1 and len(sess.store.models(task)) == 1
    assert trial.post_selections == 2  # Save, Yes
    assert trial.low_level_selections == trial.selections - 2  # all but Train, New
    assert trial.auto_time == 0 and trial.guided_time == pytest.approx(trial.nav_time)
    assert trial.task_time > trial.nav_time > 20 and trial.watch_time > 0
    assert trial.shortest_path > 5.0 and trial.path_length > trial.shortest_path
    # the hierarchical run: Test, the task, Yes; the skill drives to the goal
    hier = sess.run_trial(SimulatedUser("hierarchical", task=task, save=False), "S1")
    assert hier.success and hier.interrupts == 0
    assert hier.auto_time == pytest.approx(hier.nav_time) and hier.guided_time == 0
    assert sess.plant.at_goal
    assert commands[-2:] == ["run_skill", "skill_done"]


def test_perfect_user_reaches_the_issue_figures_under_heading_noise():
    """100 % accuracy: low-level <= 9 selections, hierarchical <= 4, path near 1.3x.

    Heading noise (0.02 rad/sqrt(s), one seed per run) perturbs every run, so the claim
    holds for a neighbourhood of trajectories, not one float-exact path; measured 7-8
    low-level selections, 3 hierarchical, path 1.25-1.32x the shortest route.
    """
    rows = [study1_user(s, accuracy=1.0, n_train=1, plant_params={"heading_noise": 0.02})
            for s in range(6)]
    low = [r["low_level"][0] for r in rows]
    hier = [r["hierarchical"][0] for r in rows]
    assert all(t["success"] for t in low + hier)
    assert max(t["selections"] for t in low) <= 9
    assert max(t["selections"] for t in hier) <= 4
    ratio = [t["path_length"] / t["shortest_path"] for t in low]
    assert np.median(ratio) <= 1.35 and min(ratio) >= 1.0


def test_uncertainty_interrupt_guidance_is_learned():
    sess, task, _ = _trained()
    pol = sess.policies[task]
    n_rows = pol.X_.shape[0]
    # start where nothing was demonstrated: the candidate pose of highest GP std
    poses = [(0.6, 3.4, -np.pi / 2), (5.5, 3.5, np.pi), (4.0, 0.5, np.pi / 2),
             (1.6, 2.0, 0.0), (0.5, 2.0, -np.pi / 2)]
    std = pol.predict_std(np.array([p[:2] for p in poses]))
    assert std.max() > pol.std_threshold
    trial = sess.run_trial(SimulatedUser("hierarchical", task=task, save=True),
                           poses[int(np.argmax(std))])
    assert trial.success and trial.interrupts >= 1
    assert trial.low_level_selections >= 2  # Guide, ..., Stop
    assert trial.guided_time > 0 and trial.saved_demo is not None
    assert sess.policies[task].X_.shape[0] > n_rows  # the guidance was added
    assert sess.store.n_demonstrations(task) == 2
    assert sess.store.models(task)[-1].meta["mode"] == "guided"
    # the guidance starts where the robot stood when the user took over
    first = sess.store.demonstrations(task)[-1].X[0]
    assert np.hypot(*(np.asarray(first) - trial.saved_demo[0, :2])) < 1e-9


def test_a_false_stop_while_watching_stops_the_robot():
    """A selection while the user attends nothing reaches the menu and the robot."""
    sess, task, _ = _trained()
    sel = ScriptedSelector(SimulatedSelector(1.0, 4.0, random_state=0), false_at=20.0)
    sess.selector = sel
    stops = []
    sess.bus.subscribe("menu.stop_skill", lambda e: stops.append(sess.plant.time),
                       policy="sync")
    trial = sess.run_trial(SimulatedUser("hierarchical", task=task, save=False), "S1")
    assert trial.false_selections == 1 and trial.errors >= 1
    assert len(stops) == 1 and 20.0 <= stops[0] <= 20.25 + 1e-9  # auto.Stop: stop_skill
    assert trial.success  # the user starts the skill again and it finishes
    assert trial.selections >= 3 + 1 + 3  # Test, task, Yes; the false Stop; again
    assert sel.resets >= 5  # every screen change resets the selector


def test_attempts_that_select_nothing_cost_their_time():
    """The robot stands still on the first screens, so the delay is exact."""
    runs = {}
    for idle in (0.0, 10.0):
        sess = Session(Room.study1(), ScriptedSelector(
            SimulatedSelector(1.0, 4.0, random_state=0), idle_until=idle), random_state=0)
        runs[idle] = sess.run_trial(SimulatedUser("low_level", save=False), "S1")
    base, late = runs[0.0], runs[10.0]
    assert late.no_decisions == 5 and base.no_decisions == 0
    assert late.task_time == pytest.approx(base.task_time + 10.0, abs=0.26)
    assert late.selections == base.selections
    assert late.nav_time == pytest.approx(base.nav_time)


def test_a_misread_stop_in_training_is_recovered_by_continue():
    sess = Session(Room.study1(), ScriptedSelector(
        SimulatedSelector(1.0, 4.0, random_state=0), false_at=14.0), random_state=0)
    commands = []
    sess.bus.subscribe("menu.*", lambda e: commands.append(e.payload.name), policy="sync")
    t = sess.run_trial(SimulatedUser("low_level", save=True), "S1", restart_on_discard=True)
    # the Stop lands while the user watches; the save screen offers Continue
    i = commands.index("stop")
    assert commands[i + 1] == "walk" and "discard_demonstration" not in commands
    assert t.success and t.saved_demo is not None and t.mistaken_saves == 0
    assert t.false_selections == 1


def test_study1_statistics_over_24_users():
    """Over 24 users at 77.5 % (the seed's accuracy), 4 s selections.

    Margins from 400 random 24-user subsets of a 150-user run: the medians below hold in
    every subset (hierarchical median 5 selections against 16; success 0.99 and 1.0).
    """
    res = run_batch(study1_user, range(24), n_jobs=1, progress=False)
    low = [r["low_level"][0] for r in res]
    hier = [r["hierarchical"][0] for r in res]
    assert len(low) == len(hier) == 24  # every user counted, failures included
    for key in ("selections", "task_time", "nav_time"):
        a = np.array([charged(t, key, 600.0) for t in low])
        b = np.array([charged(t, key, 600.0) for t in hier])
        assert np.median(b) < np.median(a), key
    sel_low = np.array([t["selections"] for t in low])
    sel_hier = np.array([t["selections"] for t in hier])
    assert np.median(sel_hier) <= 6 and np.median(sel_low) >= 9
    assert np.mean([t["success"] for t in hier]) >= 0.9
    assert mean_difference(sel_low, sel_hier, paired=True)["difference"] > 0


def test_study2_structure_grnn_never_asks_and_lights_while_driving():
    """One perfect user per learner: what holds by construction, not outcome comparisons."""
    gp, grnn = study2_user(0, "gp", accuracy=1.0), study2_user(0, "grnn", accuracy=1.0)
    for res in (gp, grnn):
        assert res["task"] is not None
        assert [t["start"] for t in res["day2"]] == ["S1", "S2", "S3", "S4", "S5", "S6"]
        assert [t["start"] for t in res["day1"] if t["phase"] == "test"] == ["S2", "S4", "S6"]
        for t in res["day1"] + res["day2"]:
            if t["phase"] == "test" and t["auto_time"] > 15:
                assert t["lights_autonomous"] >= 1  # the lights were switched
    assert all(t["interrupts"] == 0 for d in ("day1", "day2") for t in grnn[d])
    # the GP has seen nothing near S2 after one demonstration from S1: it asks
    assert [t for t in gp["day1"] if t["phase"] == "test"][0]["interrupts"] >= 1


def test_batch_is_the_same_in_parallel_and_in_order():
    serial = run_batch(study1_user, [3, 4], n_jobs=1, progress=False, n_train=1)
    parallel = run_batch(study1_user, [3, 4], n_jobs=2, progress=False, n_train=1)
    assert json.dumps(serial) == json.dumps(parallel)
    assert [r["seed"] for r in parallel] == [3, 4]


def test_batch_runs_unchanged_on_a_dask_cluster():
    distributed = pytest.importorskip("dask.distributed")
    import joblib

    serial = run_batch(study1_user, [5], n_jobs=1, progress=False, n_train=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster, timeout=60):
        with joblib.parallel_backend("dask"):
            remote = run_batch(study1_user, [5], n_jobs=-1, progress=False, n_train=1)
    assert json.dumps(remote) == json.dumps(serial)


def test_a_user_without_a_skill_is_a_hierarchical_failure():
    # a selector that never selects: no demonstration is ever stored
    res = study1_user(0, n_train=1, make_selector=lambda seed, day=1: SimulatedSelector(
        1.0, 1e6, random_state=seed), max_trial_time=30.0)
    assert res["task"] is None
    (hier,) = res["hierarchical"]
    assert not hier["success"] and hier["failure"] == "no_skill"
    assert charged(hier, "task_time", 30.0) == 30.0 == charged(hier, "nav_time", 30.0)
    assert all(t["failure"] == "timeout" for t in res["train"] + res["low_level"])


def test_bad_input():
    with pytest.raises(ValidationError, match="goal"):
        SimulatedUser("fly")
    with pytest.raises(ValidationError, match="learner"):
        study2_user(0, "svm")
    store = SkillStore(":memory:")
    sess = Session(Room.study1(), store=store)
    with pytest.raises(ValidationError, match="finite"):
        sess.learn("door", np.array([[0.5, 0.5, 0.0], [np.nan, 0.6, 0.0]]))
    assert "door" not in store.skills(with_model=True)
    with pytest.raises(ValidationError, match="0 demonstrations"):
        from bcicore_robot.policies import policy_from_store

        policy_from_store(store, "door")
    with pytest.raises(ValidationError, match="at least one demonstration"):
        HeadingPolicy().fit([])


def test_the_robot_offers_to_take_over_where_its_skill_knows_the_way_again():
    """Hand-back: guidance stops where the skill is confident again, not at the goal."""
    runs = {}
    for dwell in (2.0, None):
        sess, task, _ = _trained()
        sess.handback_dwell = dwell
        pol = sess.policies[task]
        start = (0.8, 2.5, 0.0)  # beside the demonstrated route: std over threshold
        assert pol.predict_std(np.array([start[:2]]))[0] > pol.std_threshold
        events = []
        sess.bus.subscribe("menu.*", lambda e, s=sess, out=events: out.append(
            (e.payload.name, s.plant.at_goal, s.menu.notice)), policy="sync")
        runs[dwell] = (sess.run_trial(SimulatedUser("hierarchical", task=task, save=True),
                                      start), events, sess, task)
    (offer, ev, sess, task), (seed_protocol, ev0, _, _) = runs[2.0], runs[None]
    assert offer.success and seed_protocol.success
    i = ev.index(("stop", False, "certain"))  # the offer stops the robot off the goal
    names = [n for n, _, _ in ev[i:]]
    assert names[1:3] == ["save_demonstration", "resume_skill"] and names[-1] == "skill_done"
    assert not ev[i + 2][1]  # the skill resumed away from the goal
    assert all(n != "stop" or notice is None for n, _, notice in ev0)  # never offered
    assert offer.guided_time < seed_protocol.guided_time
    assert offer.auto_time > seed_protocol.auto_time
    # the stored guidance ends where the skill knew the way (before the offer's dwell)
    demo = sess.store.demonstrations(task)[-1]
    assert len(demo.X) >= 2 and offer.nav_time <= offer.task_time + 1e-9


def test_a_misread_new_in_training_is_discarded_not_saved_into_another_task():
    """The user wanted its existing task; a misread New would split the skill's data."""
    sess, task, _ = _trained()
    sess.menu.reset()
    sess.selector = SimulatedSelector(1.0, 4.0, random_state=0)
    commands = []
    sess.bus.subscribe("menu.*", lambda e: commands.append(e.payload), policy="sync")
    user = SimulatedUser("low_level", task=task, save=True)
    sess.menu.select(sess.menu.options.index("Train"))
    sess.menu.select(sess.menu.options.index("New"))  # the misread: a new task's screen
    assert sess.menu.task != task and user._want(sess.menu, sess.plant) == "Stop"
    sess.menu.select(sess.menu.options.index("Stop"))
    assert user._want(sess.menu, sess.plant) == "Discard"
    sess.menu.reset()  # on its own task the same user steers
    sess.plant.reset("S1")
    for label in ("Train", "Existing", task):
        sess.menu.select(sess.menu.options.index(label))
    assert sess.menu.task == task and user._want(sess.menu, sess.plant) != "Stop"
