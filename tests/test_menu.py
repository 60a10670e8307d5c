"""Tests of the hierarchical menu: the seed's flow, paging, confirmations, properties."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from bcicore.errors import MenuError, ValidationError
from bcicore.interface.menu import CONFIRMABLE, STATES, Command, HierarchicalMenu


def press(menu: HierarchicalMenu, *labels: str) -> list[Command]:
    """Select options by label; returns all commands emitted."""
    out: list[Command] = []
    for label in labels:
        assert label in menu.options, (label, menu.state, menu.options)
        out += menu.select(menu.options.index(label))
    return out


def names(commands):
    return [c.name for c in commands]


# ------------------------------------------------------------------------- the seed flow
def test_train_new_task_flow_emits_commands_and_returns_to_top():
    menu = HierarchicalMenu(n_options=3, confirm=())
    assert menu.state == "top" and menu.options == ("Train", "Test")
    assert press(menu, "Train") == []
    cmds = press(menu, "New")
    assert cmds == [
        Command("new_task", {"task": "task 1"}),
        Command("start_demonstration", {"task": "task 1", "mode": "new"}),
        Command("walk"),
    ]
    assert menu.state == "navigate" and menu.options == ("Left", "Right", "Stop")
    assert names(press(menu, "Left", "Right", "Left")) == ["turn_left", "turn_right", "turn_left"]
    assert names(press(menu, "Stop")) == ["stop"]
    assert menu.state == "save" and menu.options == ("Save", "Continue", "Discard")
    # a Stop is a pause: Continue walks on with the same demonstration
    assert press(menu, "Continue") == [Command("walk")]
    assert menu.state == "navigate" and menu.mode == "new" and menu.task == "task 1"
    press(menu, "Stop")
    assert press(menu, "Save") == [
        Command("save_demonstration", {"task": "task 1", "mode": "new"})
    ]
    assert menu.state == "top" and menu.task is None
    # not in the Test menu until the application says it is learned
    press(menu, "Test")
    assert menu.options == ("Back",)
    press(menu, "Back")
    menu.learned("task 1")
    press(menu, "Test")
    assert menu.options == ("task 1", "Back")


def test_existing_task_and_second_new_task_names():
    menu = HierarchicalMenu(tasks=["task 1"], confirm=())
    press(menu, "Train", "Existing")
    assert menu.options == ("task 1", "Back")
    cmds = press(menu, "task 1")
    assert cmds[0] == Command("start_demonstration", {"task": "task 1", "mode": "existing"})
    assert names(press(menu, "Stop", "Discard")) == ["stop", "discard_demonstration"]
    assert menu.state == "top"
    cmds = press(menu, "Train", "New")
    assert cmds[0] == Command("new_task", {"task": "task 2"})  # "task 1" is taken


def test_test_flow_lights_uncertainty_guide_and_exit():
    menu = HierarchicalMenu(tasks=["door"], confirm=())
    cmds = press(menu, "Test", "door")
    assert cmds == [Command("run_skill", {"task": "door"})]
    assert menu.state == "auto" and menu.running
    assert menu.options == ("Light left on", "Light right on", "Stop")
    assert press(menu, "Light left on") == [Command("light", {"side": "left", "on": True})]
    assert menu.options == ("Light left off", "Light right on", "Stop")
    assert press(menu, "Light left off") == [Command("light", {"side": "left", "on": False})]
    # uncertainty interrupt -> Guide: navigation in training mode for the running task
    assert menu.interrupt("uncertain") == [
        Command("pause_skill", {"task": "door", "reason": "uncertain"})
    ]
    assert menu.state == "uncertain" and menu.options == ("Guide", "Exit")
    assert not menu.running
    cmds = press(menu, "Guide")
    assert cmds == [Command("start_demonstration", {"task": "door", "mode": "guided"}),
                    Command("walk")]
    assert menu.state == "navigate"
    # Save of a guidance stores it and hands control back to the skill
    assert press(menu, "Stop", "Save")[-2:] == [
        Command("save_demonstration", {"task": "door", "mode": "guided"}),
        Command("resume_skill", {"task": "door"})]
    assert menu.state == "auto" and menu.running and menu.mode is None
    assert menu.interrupt("done") == [Command("skill_done", {"task": "door"})]
    assert menu.state == "top"
    # Exit returns to the top screen and stops the skill
    press(menu, "Test", "door")
    menu.interrupt("uncertain")
    assert press(menu, "Exit") == [Command("stop_skill", {"task": "door"})]
    assert menu.state == "top"
    # a finished skill
    press(menu, "Test", "door")
    assert menu.interrupt("done") == [Command("skill_done", {"task": "door"})]
    assert menu.state == "top" and not menu.running


def test_confirmation_undo_and_accept():
    menu = HierarchicalMenu(tasks=["door"])  # default confirmations
    assert menu.pending is None
    press(menu, "Test", "door")
    assert menu.state == "confirm" and menu.options == ("Yes", "No")
    assert "door" in menu.title and menu.pending == "door"
    assert press(menu, "No") == []  # a wrong classification is undone
    assert menu.state == "test_tasks"
    assert press(menu, "door", "Yes") == [Command("run_skill", {"task": "door"})]
    assert menu.state == "auto" and menu.pending is None
    # saving and discarding a demonstration are confirmed by default, continuing is not
    demo = HierarchicalMenu()
    press(demo, "Train", "New", "Stop", "Save")
    assert demo.state == "confirm" and demo.pending == "Save"
    assert press(demo, "No") == [] and demo.state == "save"
    assert press(demo, "Continue") == [Command("walk")] and demo.state == "navigate"
    press(demo, "Stop", "Discard")
    assert demo.pending == "Discard"
    assert names(press(demo, "Yes")) == ["discard_demonstration"] and demo.state == "top"
    # an interrupt while a confirmation for Stop is pending cancels the confirmation
    menu2 = HierarchicalMenu(tasks=["door"], confirm={"auto.Stop"})
    press(menu2, "Test", "door", "Stop")
    assert menu2.state == "confirm" and menu2.running
    menu2.interrupt("uncertain")
    assert menu2.state == "uncertain"


def test_paging_shows_at_most_n_options_and_every_task():
    tasks = [f"t{k}" for k in range(7)]
    for n_options, per_page in [(3, 1), (4, 2), (16, 7)]:
        menu = HierarchicalMenu(n_options=n_options, tasks=tasks, confirm=())
        press(menu, "Test")
        seen = []
        for _ in range(10):
            opts = menu.options
            assert len(opts) <= n_options and opts[-1] == "Back"
            seen += [o for o in opts if o.startswith("t")]
            if "More" not in opts:
                break
            press(menu, "More")
        assert sorted(set(seen)) == tasks
        if per_page < len(tasks):
            assert len([o for o in opts if o.startswith("t")]) <= per_page
    # a full page of 16 fits 15 tasks + Back without paging
    menu = HierarchicalMenu(n_options=16, tasks=[f"t{k}" for k in range(15)])
    press(menu, "Test")
    assert len(menu.options) == 16 and "More" not in menu.options


# ------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", [-1, 3, 100, 1.0, "0", True, None])
def test_select_outside_options_raises_and_leaves_state(bad):
    menu = HierarchicalMenu()
    press(menu, "Train")
    with pytest.raises(MenuError, match="i: expected an option index in 0..2"):
        menu.select(bad)
    assert menu.state == "train" and menu.options == ("New", "Existing", "Back")
    import numpy as np

    menu.select(np.int64(2))  # numpy integers are indices too
    assert menu.state == "top"


def test_interrupt_without_running_skill_raises_and_leaves_state():
    menu = HierarchicalMenu(tasks=["door"])
    for path in [(), ("Train",), ("Train", "New"), ("Test",)]:
        menu.reset()
        press(menu, *path)
        state, options = menu.state, menu.options
        with pytest.raises(MenuError, match="expected a running skill"):
            menu.interrupt("uncertain")
        assert (menu.state, menu.options) == (state, options)
    press(menu, "door", "Yes")
    with pytest.raises(MenuError, match="reason: expected one of"):
        menu.interrupt("bored")
    assert menu.state == "auto"


@pytest.mark.parametrize("task", ["", "   ", None, 3])
def test_bad_task_names(task):
    menu = HierarchicalMenu(tasks=["door"])
    with pytest.raises(ValidationError, match="task"):
        menu.learned(task)
    assert menu.tasks == ("door",)


def test_unknown_task_and_bad_config():
    menu = HierarchicalMenu(tasks=["door"])
    with pytest.raises(MenuError, match="task: expected one of"):
        menu.forget("kitchen")
    menu.forget("door")
    assert menu.tasks == ()
    with pytest.raises(ValidationError, match="n_options"):
        HierarchicalMenu(n_options=2)
    with pytest.raises(ValidationError, match="confirm"):
        HierarchicalMenu(confirm={"navigate.Jump"})
    with pytest.raises(ValidationError, match="tasks"):
        HierarchicalMenu(tasks="door")
    # confirmations that push the top more than 3 selections away are refused
    with pytest.raises(MenuError, match="at most 3 selections"):
        HierarchicalMenu(confirm={"navigate.Stop", "save.Discard", "save.Save"})


# ------------------------------------------------------------------------- diagrams
def test_diagrams_hold_every_state_and_edge():
    menu = HierarchicalMenu()
    mermaid, dot = menu.to_mermaid(), menu.to_dot()
    assert mermaid.startswith("stateDiagram-v2")
    for name in STATES:
        assert f"{name} -->" in mermaid and f"{name} ->" in dot
    for s, label, t in menu.transitions():
        assert f"{s} -> {t} [label=\"{label}\"" in dot
    assert "auto --> uncertain: interrupt(uncertain)" in mermaid
    assert dot.count("{") == dot.count("}")


def test_docs_hold_the_current_diagram():
    from pathlib import Path

    doc = Path(__file__).resolve().parents[1] / "docs" / "menu.md"
    if not doc.exists():
        pytest.skip("docs/menu.md not in this checkout")
    assert "```mermaid\n" + HierarchicalMenu().to_mermaid() + "```" in doc.read_text()


# ------------------------------------------------------------------------- properties
def escape_selections(menu: HierarchicalMenu, depth: int = 3) -> int | None:
    """Fewest selections that reach the top screen, by breadth-first search on copies."""
    frontier = [menu]
    for d in range(depth + 1):
        nxt = []
        for m in frontier:
            if m.state == "top":
                return d
            for i in range(len(m.options)):
                c = m.copy()
                c.select(i)
                nxt.append(c)
        frontier = nxt
    return None


def all_configs():
    keys = sorted(CONFIRMABLE)
    for r in (0, 1, 2):
        for combo in itertools.combinations(keys, r):
            try:
                yield HierarchicalMenu(confirm=set(combo), tasks=["a", "b", "c"])
            except MenuError:
                continue


def test_escape_bound_holds_for_every_accepted_configuration():
    n = 0
    for menu in all_configs():
        assert max(menu.escape_distances().values()) <= 3
        n += 1
    assert n > 50


def test_every_state_is_reachable():
    """Breadth-first search over live menus (selections, interrupts) reaches every state."""
    menu = HierarchicalMenu(tasks=["a", "b", "c"], confirm={"auto.Stop", "save.Discard"})
    seen, frontier = {menu.state}, [menu]
    for _ in range(8):
        nxt = []
        for m in frontier:
            moves = [lambda c, i=i: c.select(i) for i in range(len(m.options))]
            if m.running:
                moves += [lambda c: c.interrupt("uncertain"), lambda c: c.interrupt("done")]
            for move in moves:
                c = m.copy()
                move(c)
                if (c.state, c.page, c.running) not in {(x.state, x.page, x.running)
                                                        for x in nxt}:
                    nxt.append(c)
                seen.add(c.state)
        frontier = nxt
    assert seen == set(STATES) | {"confirm"}


# One byte per action keeps generation cheap enough for 10,000 examples: 0-199 select
# option (byte % 20), 200-239 interrupt, 240-255 a task is learned.
actions = st.binary(max_size=40)
REASONS, TASKS = ("uncertain", "done"), ("a", "b", "c", "d", "e")


@settings(max_examples=10_000, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
@given(
    n_options=st.sampled_from([3, 4, 16]),
    confirm=st.sets(st.sampled_from(["save.Save", "save.Discard", "test_tasks.<task>",
                                     "uncertain.Exit", "auto.Stop", "train.New"]), max_size=2),
    seq=actions,
)
def test_ten_thousand_random_sequences_never_raise(n_options, confirm, seq):
    """10,000 random selection sequences: valid moves never raise, invalid ones raise
    MenuError and change nothing (the escape bound is checked by the stateful test)."""
    menu = HierarchicalMenu(n_options=n_options, confirm=confirm)
    for byte in seq:
        before = (menu.state, menu.options, menu.page)
        if byte < 200:
            arg = byte % 20
            if arg < len(menu.options):
                for c in menu.select(arg):
                    assert isinstance(c, Command)
            else:
                with pytest.raises(MenuError):
                    menu.select(arg)
                assert (menu.state, menu.options, menu.page) == before
        elif byte < 240:
            reason = REASONS[byte % 2]
            if menu.running:
                menu.interrupt(reason)
            else:
                with pytest.raises(MenuError):
                    menu.interrupt(reason)
                assert (menu.state, menu.options, menu.page) == before
        else:
            menu.learned(TASKS[byte % 5])
        assert 1 <= len(menu.options) <= n_options


class MenuMachine(RuleBasedStateMachine):
    """Stateful hypothesis model: the menu against a few facts it must keep."""

    def __init__(self):
        super().__init__()
        self.menu = HierarchicalMenu(n_options=3)
        self.learned_tasks: list[str] = []

    @rule(data=st.data())
    def select(self, data):
        i = data.draw(st.integers(0, len(self.menu.options) - 1))
        was_running = self.menu.running
        commands = self.menu.select(i)
        if "run_skill" in names(commands):
            assert self.menu.running and self.menu.state == "auto"
        if "stop_skill" in names(commands):
            assert was_running or self.menu.state == "top"

    @precondition(lambda self: self.menu.running)
    @rule(reason=st.sampled_from(["uncertain", "done"]))
    def interrupt(self, reason):
        self.menu.interrupt(reason)
        assert self.menu.state == ("uncertain" if reason == "uncertain" else "top")

    @rule(task=st.sampled_from(["a", "b", "c", "d"]))
    def learn(self, task):
        self.menu.learned(task)
        if task not in self.learned_tasks:
            self.learned_tasks.append(task)

    @invariant()
    def options_fit_and_top_is_near(self):
        assert 1 <= len(self.menu.options) <= 3
        assert self.menu.tasks == tuple(self.learned_tasks)
        assert escape_selections(self.menu) is not None


TestMenuMachine = MenuMachine.TestCase
TestMenuMachine.settings = settings(max_examples=100, stateful_step_count=30, deadline=None)


def test_certain_interrupt_offers_the_skill_back_only_while_guiding():
    menu = HierarchicalMenu(tasks=["door"])
    for path in [(), ("Train", "New"), ("Test", "door", "Yes")]:
        menu.reset()
        press(menu, *path)
        state, options = menu.state, menu.options
        with pytest.raises(MenuError, match="expected guided navigation"):
            menu.interrupt("certain")
        assert (menu.state, menu.options, menu.notice) == (state, options, None)
    menu.interrupt("uncertain")
    press(menu, "Guide")
    assert (menu.state, menu.mode) == ("navigate", "guided")
    assert menu.interrupt("certain") == [Command("stop")]
    assert menu.state == "save" and menu.notice == "certain" and "knows the way" in menu.title
    press(menu, "Save")  # confirmation keeps the offer; No comes back to it
    assert menu.notice == "certain"
    press(menu, "No")
    assert menu.state == "save" and menu.notice == "certain"
    assert press(menu, "Save", "Yes") == [
        Command("save_demonstration", {"task": "door", "mode": "guided"}),
        Command("resume_skill", {"task": "door"})]
    assert menu.state == "auto" and menu.running and menu.notice is None
    menu.interrupt("uncertain")
    press(menu, "Guide")
    menu.interrupt("certain")
    press(menu, "Continue")  # declined: guiding again, the plain screens
    assert menu.state == "navigate" and menu.notice is None
    assert "navigate --> save: interrupt(certain)" in menu.to_mermaid()
