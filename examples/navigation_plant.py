# %% [markdown]
# # The navigation plant: rooms, avoidance and the contact guard
#
# Draws the Study-I and Study-II rooms of the hierarchical SSVEP BCI seed (Chung et al.,
# IJCAI 2011) with trajectories of `bcicore_robot.plants.navigation.HomePlant`:
#
# 1. the shortest scripted Study-I run (6 commands: left, left / right, right /
#    right, right);
# 2. 5 simulated minutes of random left/right commands in Study II with the avoidance
#    behaviour on and off (the guard alone keeps it out of the furniture, but it then
#    slides along walls).
#
# No data needed. Run: `python examples/navigation_plant.py --out docs/images/navigation_plant`.

# %%
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcicore_robot.plants.navigation import HomePlant, Room  # noqa: E402


def scripted_study1() -> HomePlant:
    """The minimum-command Study-I run (perfect user)."""
    plant = HomePlant(Room.study1(), gps_period=0.5)
    for at, cmds in ((0.0, ["left", "left"]), (9.5, ["right", "right"]),
                     (27.0, ["right", "right"])):
        plant.step(at - plant.time)
        for c in cmds:
            plant.apply(c)
    while not plant.at_goal and plant.time < 120:
        plant.step(0.1)
    return plant


SAFETY_COMMANDS = {  # name: (moves, period s, probability of a command per period)
    "left/right/stop/go": (["left", "right", "stop", "go", "go"], 0.5, 0.3),
    "left/right": (["left", "right"], 0.25, 0.15),
}


def safety_run(room: Room, commands: str, avoidance: bool, minutes: float, seed: int):
    """Random commands for ``minutes``; clearance (m) of the robot disc after every period,
    and the plant (collisions, penetration, engine steps)."""
    moves, period, p_command = SAFETY_COMMANDS[commands]
    rng = np.random.default_rng(seed)
    plant = HomePlant(room, heading_noise=0.05, random_state=seed, avoidance=avoidance)
    xy = []
    for _ in range(int(round(minutes * 60 / period))):
        if rng.random() < p_command:
            plant.apply(moves[int(rng.integers(len(moves)))])
        plant.step(period)
        xy.append(plant.position)
    return room.clearance(np.array(xy)) - plant.robot_radius, plant


def safety_study(minutes: float, seeds: int) -> list[dict]:
    """No tunnelling / avoidance table: every room x avoidance x command mix, ``seeds``
    runs of ``minutes`` each (all counted: maxima and minima over runs, shares pooled)."""
    rows = []
    for room_name, make in (("study1", Room.study1), ("study2", Room.study2)):
        for avoidance in (True, False):
            for commands in SAFETY_COMMANDS:
                clear, collisions, pen, engine, steps = [], 0, 0.0, 0, 0
                for seed in range(seeds):
                    c, plant = safety_run(make(), commands, avoidance, minutes, seed)
                    clear.append(c)
                    collisions += plant.collisions
                    pen = max(pen, plant.max_penetration)
                    engine += plant.n_engine_steps
                    steps += plant.n_steps
                clear_all = np.concatenate(clear)
                rows.append({"room": room_name, "avoidance": avoidance,
                             "commands": commands, "runs": seeds, "minutes": minutes,
                             "collisions": int(collisions), "max_penetration_m": pen,
                             "min_clearance_m": float(clear_all.min()),
                             "share_within_5cm": float(np.mean(clear_all < 0.05)),
                             "engine_step_share": engine / steps})
                print(rows[-1])
    return rows


def random_drive(room: Room, minutes: float, seed: int, avoidance: bool) -> np.ndarray:
    """Positions every 0.25 s under random left/right commands."""
    rng = np.random.default_rng(seed)
    plant = HomePlant(room, start="S3", heading_noise=0.05, random_state=seed,
                      avoidance=avoidance)
    xy = []
    for _ in range(int(minutes * 240)):
        if rng.random() < 0.15:
            plant.apply("left" if rng.random() < 0.5 else "right")
        plant.step(0.25)
        xy.append(plant.position)
    return np.array(xy)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description="Draw the Study I and II rooms with "
                                     "HomePlant trajectories: a scripted run, and random "
                                     "walks with and without avoidance.")
    parser.add_argument("--out", default="figures/navigation_plant",
                        help="folder for the PNG figures (default: %(default)s)")
    parser.add_argument("--minutes", type=float, default=5.0,
                        help="simulated minutes of random walking for the speed figure "
                             "(default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the random commands (default: %(default)s)")
    parser.add_argument("--safety-seeds", type=int, default=0, metavar="N",
                        help="also run the no-tunnelling / avoidance study: N seeded runs "
                             "of 30 simulated minutes per room, avoidance and command mix "
                             "(docs/robot_plant.md uses 5)")
    parser.add_argument("--json", default=None, metavar="PATH",
                        help="write the measured figures to this JSON file")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    plant = scripted_study1()
    log = plant.gps_log
    room2 = Room.study2()
    runs = {av: random_drive(room2, args.minutes, args.seed, av) for av in (True, False)}
    summary = {"study1_goal_time_s": plant.time}
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    plant.room.draw(axes[0])
    axes[0].plot(log[:, 1], log[:, 2], "-", color="tab:red", label="GPS (0.5 s here)")
    axes[0].set_title(f"Study I: 6 commands, goal at {plant.time:.1f} s")
    axes[0].legend(loc="upper left", fontsize=8)
    for ax, av in zip(axes[1:], (True, False)):
        room2.draw(ax, starts=False)
        xy = runs[av]
        clear = room2.clearance(xy) - plant.robot_radius
        share = float(np.mean(clear < 0.05))
        summary[f"study2_share_within_5cm_avoidance_{av}"] = share
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=0.6, color="tab:purple")
        ax.set_title(f"Study II, {args.minutes:g} min random turns, avoidance "
                     f"{'on' if av else 'off'}\n{100 * share:.1f}% of the time < 5 cm "
                     "from a surface")
    fig.tight_layout()
    fig.savefig(out / "rooms.png", dpi=120)
    plt.close(fig)
    if args.safety_seeds:
        summary["safety"] = safety_study(30.0, args.safety_seeds)
    if args.json:
        command = "python examples/navigation_plant.py " + " ".join(
            sys.argv[1:] if argv is None else argv)
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"command": command.strip(), **summary},
                                              indent=2) + "\n")
    print({k: v for k, v in summary.items() if k != "safety"})
    print(f"figures written to {out.resolve()}")
    return summary


if __name__ == "__main__":
    main()
