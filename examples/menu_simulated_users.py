# %% [markdown]
# # Hierarchical menu with simulated users
#
# What do confirmation screens cost and buy? A simulated user (`SimulatedSelector`) with a
# given BCI accuracy wants one outcome from the hierarchical menu (run the task "door"
# among three learned tasks; save a demonstration); every selection is right with
# probability `accuracy`, wrong ones are uniform. The user knows the menu and always picks
# the option on the shortest path to the goal, so mistakes are undone by Back / No.
# We count selections until the goal and how often an unwanted irreversible outcome
# happened on the way (the wrong task started, a demonstration discarded or saved by
# mistake), with the default confirmations and with none.
#
# Then a `ReplaySelector` user makes the same selections with **real EEG trials**
# (ssvep-exo, `../shared/data/ssvep-exo`, Kalunga et al. 2016; public repository
# `sylvchev/dataset-ssvep-exoskeleton`) streamed through a streaming SSVEP detector; without
# the data folder a synthetic session (`bcicore.simulate.ssvep_session`) is used.
#
# Run: `python examples/menu_simulated_users.py --out docs/images/menu_simulated_users`

# %%
from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcicore.interface.menu import HierarchicalMenu  # noqa: E402
from bcicore.interface.selectors import ReplaySelector, SimulatedSelector  # noqa: E402
from bcicore.interface.stimuli import FlickerStimuli  # noqa: E402
from bcicore.simulate import ssvep_session

GOALS = {
    # goal command, the unwanted irreversible commands, and the path's start
    "run 'door'": (("run_skill", "door"), {"run_skill", "discard_demonstration",
                                          "save_demonstration"}),
    "save a demo": (("save_demonstration", None), {"run_skill", "discard_demonstration"}),
}
TASKS = ("kitchen", "door", "window")


def reached(commands, goal) -> bool:
    name, task = goal
    return any(c.name == name and (task is None or c.args.get("task") == task)
               for c in commands)


class Planner:
    """Shortest selection path to a goal command, by breadth-first search on menu copies."""

    def __init__(self, goal, depth=6):
        self.goal, self.depth, self.cache = goal, depth, {}

    def key(self, m):
        pending = None if m._pending is None else (m._pending[0], m._pending[2].label,
                                                   m._pending[3])
        return m.state, m.page, m.options, pending, m.running, m.task

    def first_step(self, menu) -> int:
        k = self.key(menu)
        if k not in self.cache:
            frontier = [(menu, None)]
            for _ in range(self.depth):
                nxt = []
                for m, first in frontier:
                    for i in range(len(m.options)):
                        c = m.copy()
                        cmds = c.select(i)
                        f = i if first is None else first
                        if reached(cmds, self.goal):
                            self.cache[k] = f
                            return f
                        if not any(x.name in ("run_skill", "discard_demonstration",
                                              "save_demonstration") for x in cmds):
                            nxt.append((c, f))
                frontier = nxt
                if k in self.cache:
                    break
            self.cache.setdefault(k, 0)
        return self.cache[k]


def start_menu(goal_name, confirm):
    menu = HierarchicalMenu(n_options=3, tasks=TASKS, confirm=confirm)
    if goal_name == "save a demo":  # the user has just stopped a demonstration
        for label in ("Train", "New", "Stop"):
            menu.select(menu.options.index(label))
    return menu


def simulate(goal_name, accuracy, confirm, n_runs, rng):
    goal, unwanted = GOALS[goal_name]
    planner = Planner(goal)
    selections, bad = [], 0
    for _ in range(n_runs):
        user = SimulatedSelector(accuracy, 4.0, random_state=rng)
        menu = start_menu(goal_name, confirm)
        hit_bad = False
        for _step in range(200):
            intended = planner.first_step(menu)
            cmds = menu.select(user.select(intended, len(menu.options)).index)
            if reached(cmds, goal):
                break
            if any(c.name in unwanted for c in cmds):
                hit_bad = True  # a wrong task started (the planner then stops it) ...
                if goal_name == "save a demo":  # ... or the demonstration is lost:
                    menu = start_menu(goal_name, confirm)  # demonstrate again,
                    user.n_selections += 3  # counting Train, New, Stop once more
        selections.append(user.n_selections)
        bad += hit_bad
    return float(np.mean(selections)), bad / n_runs


# %%
def replay_users(out: Path):
    """Menu selections made of real (or synthetic) trials through a streaming detector."""
    freqs = (13.0, 17.0, 21.0)
    FlickerStimuli(freqs, refresh_rate=60.0)  # the check: distinguishable on a 60 Hz screen
    from bcicore import ssvep

    rows = []
    try:
        from bcicore.io.datasets import load_ssvep_exo

        subjects = [(s, load_ssvep_exo(s)) for s in (1, 3, 4)]
        source = "ssvep-exo, train session 1, replay session 2"
    except Exception as exc:  # data folder absent
        print(f"ssvep-exo not found ({exc}); using synthetic sessions")
        subjects = [(s, [ssvep_session(freqs, 8, snr=0.4, random_state=s, session=k)
                         for k in (1, 2)]) for s in (1, 2, 3)]
        source = "synthetic ssvep_session (snr 0.4)"
    for subject, sessions in subjects:
        Xtr, ytr = sessions[0].epochs(0.0, 5.0)
        det = ssvep.TDCCASSVEP(sfreq=256.0, freqs=freqs).fit(Xtr, ytr)
        user = ReplaySelector.from_session(det, sessions[1], freqs, random_state=0)
        planner = Planner(("run_skill", "door"))
        n_sel, n_none, n_goals = 0, 0, 10
        for _ in range(n_goals):  # ten times: from the top screen to "door" running
            menu = HierarchicalMenu(n_options=3, tasks=TASKS)
            for _step in range(60):
                sel = user.select(planner.first_step(menu), len(menu.options))
                n_sel += 1
                if sel.index is None:  # rest decision: nothing happens, look again
                    n_none += 1
                    continue
                if reached(menu.select(sel.index), ("run_skill", "door")):
                    break
        false = [d for d in user.watch(30.0) if d.label is not None and d.confident]
        rows.append({"subject": subject, "selections_per_goal": n_sel / n_goals,
                     "no_selection": n_none / n_sel,
                     "accuracy": 1 - user.n_errors / user.n_selections,
                     "false_activations_per_min": len(false) / 0.5, "source": source})
        print(rows[-1])
    (out / "replay.json").write_text(json.dumps(rows, indent=1))
    return rows


# %%
def main(argv=None):
    parser = argparse.ArgumentParser(
        description="What confirmation screens of the hierarchical menu cost and buy, for "
                    "simulated users of a given accuracy and for replayed EEG trials.")
    parser.add_argument("--out", default="figures/menu_simulated_users",
                        help="folder of the figure and the per-run JSON")
    parser.add_argument("--runs", type=int, default=400, help="simulated runs per cell")
    parser.add_argument("--json", default=None, help="write the results here (JSON)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    accuracies = [0.6, 0.7, 0.8, 0.9, 1.0]
    results = {}
    for goal_name in GOALS:
        for label, confirm in (("default confirmations", None), ("no confirmations", ())):
            results[(goal_name, label)] = [simulate(goal_name, a, confirm, args.runs, rng)
                                           for a in accuracies]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for col, goal_name in enumerate(GOALS):
        for label in ("default confirmations", "no confirmations"):
            sel, bad = zip(*results[(goal_name, label)], strict=True)
            axes[0, col].plot(accuracies, sel, "o-", label=label)
            axes[1, col].plot(accuracies, 100 * np.asarray(bad), "o-", label=label)
        axes[0, col].set_title(f"goal: {goal_name}")
        axes[0, col].set_ylabel("selections to the goal (mean)")
        axes[1, col].set_ylabel("runs with an unwanted outcome (%)")
        axes[1, col].set_xlabel("BCI accuracy (3 options)")
        axes[0, col].legend()
    fig.tight_layout()
    fig.savefig(out / "confirmations.png", dpi=120)
    table = {f"{g} | {lab}": dict(zip(map(str, accuracies), v, strict=True))
             for (g, lab), v in results.items()}
    (out / "confirmations.json").write_text(json.dumps(table, indent=1))
    for k, v in table.items():
        print(k, {a: (round(s, 2), round(b, 3)) for a, (s, b) in v.items()})
    rows = replay_users(out)
    print(f"figures written to {out.resolve()}")
    if args.json:
        command = "python examples/menu_simulated_users.py " + " ".join(
            argv if argv is not None else __import__("sys").argv[1:])
        Path(args.json).write_text(json.dumps(
            {"command": command, "runs": args.runs, "accuracies": accuracies,
             "confirmations": table, "replay": rows}, indent=1))


if __name__ == "__main__":
    main()
