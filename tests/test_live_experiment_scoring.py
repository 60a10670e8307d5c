"""How the live experiment counts a recorded session's selections per trial: as the
in-memory Study I does, until the task was done (examples/live_experiment.py)."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

from bcicore.stream.recorder import Recorder

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "live_experiment.py"


def _example():
    spec = importlib.util.spec_from_file_location("live_experiment_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _session(folder: Path, events: list[tuple[str, dict]]) -> Path:
    """A session folder whose events were logged in this order (as the session does)."""
    with Recorder(folder / "recording", sfreq=256.0, ch_names=["Oz"]) as rec:
        for stream, payload in events:
            rec.log(stream, payload)
            time.sleep(0.002)  # wall clocks strictly in order
    return folder


def _sel(label=13.0):
    return ("selections", {"label": label})


def _cmd(name):
    return ("commands", {"topic": f"menu.{name}", "data": {"name": name, "args": {}}})


def _pose(at_goal, walking):
    return ("poses", {"x": 0.0, "y": 0.0, "at_goal": at_goal, "walking": walking})


def test_selections_after_the_task_was_done_are_not_the_tasks(tmp_path):
    low = [_sel(), _sel(), _cmd("walk"), _pose(False, True),
           _sel(), _cmd("stop"), _pose(False, False),  # stopped short: not done
           _sel(), _cmd("walk"), _pose(True, True),
           _sel(), _cmd("stop"), _pose(True, False),  # in the goal: done (5 selections)
           _sel(), _cmd("walk"), _pose(True, True),  # a misread Continue
           _sel(), _cmd("stop"), _pose(True, False),
           _sel(), _sel(), _cmd("save_demonstration"),
           ("trials", {"trial": 1, "selections": 9})]
    skill = [_sel(), _sel(), _sel(), _cmd("run_skill"), _pose(False, True),
             _cmd("skill_done"), _pose(True, False), ("trials", {"trial": 2})]
    timeout = [_sel(), _cmd("walk"), _pose(False, True), _sel(), _cmd("stop"),
               _pose(False, False), ("trials", {"trial": 3})]
    folder = _session(tmp_path / "day1", low + skill + timeout)
    assert _example().task_selections(folder) == [5, 3, 2]


def test_the_summary_compares_the_task_selections_and_keeps_all():
    ex = _example()
    trial = {"success": True, "selections": 11, "task_selections": 7}
    rows = [{"seed": 0, "day1": {"session": {"trials": [trial]}}}]
    [t] = ex._trials_of(rows[0])
    assert t["selections"] == 7 and t["all_selections"] == 11
    p300 = {"day1": {"session": {"trials": [{"success": True, "commands": 14}]}}}
    assert ex._trials_of(p300)[0]["selections"] == 14
