# %% [markdown]
# # NAO gestures by demonstration: DTW + GMM + GMR, then inverse kinematics
#
# The P300 seed's NAO plays *WAVE, *CLAP, *SHAKE, *KNOCK and #HELLO with its right arm.
# This script teaches each gesture from human-like demonstrations (joint keyframes with
# each demonstrator's posture, amplitude and timing, minimum-jerk motion, 8-12 Hz
# tremor), stores them in a SQLite skill store, learns a GMM on the DTW-aligned
# demonstrations, reproduces the hand pose by GMR (mean and covariance over time) and
# turns it into a joint trajectory by damped least-squares IK warm-started along the
# gesture. It then retrains one gesture with wider demonstrations while the "session"
# library keeps running, and shows that the next call plays the new model.
#
# Figures (in `--out`): per gesture, the demonstrations and the GMR mean with its
# 2-sigma band for each pose coordinate; the arm along the gesture as a 3-D stick
# figure; the joint trajectory against the joint limits. `--json PATH` writes the
# figures' numbers (IK success per gesture, errors, timings).
#
# Run: `python examples/nao_gestures.py --out docs/images/nao_gestures \
#      --json figures/nao_gestures/results.json` (the docs' figures: `--seeds 0`)

# %%
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcicore.skills import SkillStore  # noqa: E402
from bcicore_robot.gestures import (  # noqa: E402
    GESTURES,
    REST_POSTURE,
    DemonstrationGenerator,
    GestureLibrary,
    GestureReproduction,
)
from bcicore_robot.plants.ik import DampedLeastSquaresIK  # noqa: E402

COORDINATES = ("x (m)", "y (m)", "z (m)", "qx", "qy", "qz", "qw")


# %%
def plot_demonstrations(path: Path, demos: list[np.ndarray], play: GestureReproduction,
                        title: str) -> None:
    """Each pose coordinate over time: demonstrations, GMR mean and 2-sigma band."""
    fig, axes = plt.subplots(7, 1, figsize=(8, 12), sharex=True)
    std = np.sqrt(np.maximum(np.diagonal(play.covariance, axis1=1, axis2=2), 0.0))
    for k, ax in enumerate(axes):
        for demo in demos:
            # every demonstration is drawn on the model's time axis (phase x duration)
            ax.plot(demo[:, 0] / demo[-1, 0] * play.duration, demo[:, 1 + k], color="0.6",
                    lw=0.7)
        ax.fill_between(play.times, play.mean[:, k] - 2 * std[:, k],
                        play.mean[:, k] + 2 * std[:, k], color="tab:blue", alpha=0.25,
                        lw=0)
        ax.plot(play.times, play.mean[:, k], color="tab:blue", lw=1.6)
        ax.set_ylabel(COORDINATES[k])
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{title}: demonstrations (grey), GMR mean and 2-sigma band (blue)")
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def plot_stick_figure(path: Path, library: GestureLibrary, play: GestureReproduction,
                      title: str, n_frames: int = 14) -> None:
    """The arm (torso, shoulder, elbow, wrist, hand) at evenly spaced times, and the path."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    colours = plt.cm.viridis(np.linspace(0, 1, n_frames))
    for colour, k in zip(colours, np.linspace(0, play.times.size - 1, n_frames).astype(int)):
        points = library.arm.joint_positions(play.joints[k])
        ax.plot(points[:, 0], points[:, 1], points[:, 2], "-o", color=colour, ms=2.5, lw=1.4)
    hand = library.arm.hand_poses(play.joints)[:, :3]
    ax.plot(hand[:, 0], hand[:, 1], hand[:, 2], color="tab:red", lw=0.8, label="hand path")
    ax.plot(play.mean[:, 0], play.mean[:, 1], play.mean[:, 2], ":", color="k", lw=0.8,
            label="GMR mean")
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("y left (m)")
    ax.set_zlabel("z up (m)")
    ax.set_box_aspect((1, 1, 1))
    lim = 0.3
    ax.set_xlim(-0.1, lim)
    ax.set_ylim(-lim, 0.1)
    ax.set_zlim(-0.2, 0.3)
    ax.view_init(elev=15, azim=-140)
    ax.legend(loc="upper left")
    ax.set_title(f"{title}: NAO right arm, early (purple) to late (yellow)")
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def plot_joints(path: Path, library: GestureLibrary, play: GestureReproduction,
                title: str) -> None:
    """Joint angles over time with their limits (dashed)."""
    arm = library.arm
    fig, axes = plt.subplots(arm.nq, 1, figsize=(8, 9), sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(play.times, play.joints[:, k], color="tab:green")
        for bound in (arm.lower[k], arm.upper[k]):
            ax.axhline(bound, color="k", ls="--", lw=0.7)
        ax.set_ylabel(f"{arm.joint_names[k]}\n(rad)", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{title}: IK joint trajectory and joint limits")
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


# %%
def learn_and_play(library: GestureLibrary, gesture: str, n_demos: int, seed: int,
                   seconds_per_component: float | None) -> dict:
    """Demonstrate, store, learn and reproduce one gesture; the figures' numbers."""
    t0 = time.perf_counter()
    library.add_generated(gesture, n=n_demos, random_state=seed)
    t1 = time.perf_counter()
    components = None
    if seconds_per_component:
        duration = np.median([d[-1, 0] for d in library.demonstrations(gesture)])
        components = max(1, int(round(duration / seconds_per_component)))
    version = library.learn(gesture, n_components=components)
    t2 = time.perf_counter()
    play = library.reproduce(gesture)
    t3 = time.perf_counter()
    ik = play.ik
    return {
        "version": version, "n_components": library.model(gesture).n_components,
        "n_points": int(play.times.size),
        "duration_s": play.duration, "ik_success": ik.success_rate,
        "max_position_error_m": float(ik.position_errors.max()),
        "median_position_error_m": float(np.median(ik.position_errors)),
        "max_orientation_error_rad": float(ik.orientation_errors.max()),
        "max_limit_violation_rad": library.arm.limit_violation(play.joints),
        "mean_ik_iterations": float(ik.iterations.mean()),
        "seconds": {"generate": t1 - t0, "learn": t2 - t1, "reproduce": t3 - t2},
    }


def orientation_weight_study(library: GestureLibrary, gesture: str,
                             weights: list[float]) -> dict:
    """IK of the same GMR mean with different orientation weights (position tol 1 mm)."""
    mean = library.reproduce(gesture).mean
    out = {}
    for w in weights:
        ik = DampedLeastSquaresIK(library.arm, orientation_weight=w, position_tol=1e-3,
                                  orientation_tol=0.05, random_state=0)
        traj = ik.solve_trajectory(mean, q_init=REST_POSTURE)
        out[f"{w:g}"] = {"ik_success": traj.success_rate,
                         "median_position_error_m": float(np.median(traj.position_errors)),
                         "max_position_error_m": float(traj.position_errors.max()),
                         "max_orientation_error_rad": float(traj.orientation_errors.max())}
    return out


def retrain_while_running(store_path: Path, seed: int) -> dict:
    """A session library plays *WAVE; another connection retrains it with wider waves."""
    session = GestureLibrary(SkillStore(store_path))
    trainer = GestureLibrary(SkillStore(store_path))
    before = session.reproduce("*WAVE")
    wide = DemonstrationGenerator(trainer.arm, amplitude_range=(1.3, 1.4))
    trainer.add_generated("*WAVE", n=6, random_state=seed + 100, generator=wide)
    trainer.learn("*WAVE")
    after = session.reproduce("*WAVE")  # the next call: new version, no restart
    return {"version_before": before.version, "version_after": after.version,
            "wave_width_before_m": float(np.ptp(before.mean[:, 1])),
            "wave_width_after_m": float(np.ptp(after.mean[:, 1])),
            "ik_success_after": after.ik.success_rate}


# %%
def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description="Teach the NAO's right-arm gestures by demonstration (DTW + GMM + GMR), "
                    "play them through inverse kinematics, and plot demonstrations, GMR "
                    "and the arm.")
    parser.add_argument("--out", default="figures/nao_gestures",
                        help="folder for the PNG figures (created if absent)")
    parser.add_argument("--json", metavar="PATH", default=None,
                        help="also write the measured figures to this JSON file")
    parser.add_argument("--gestures", nargs="+", default=list(GESTURES),
                        choices=list(GESTURES), help="gestures to teach and play")
    parser.add_argument("--demos", type=int, default=6,
                        help="demonstrations per gesture (independent demonstrators)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0],
                        help="seeds of the demonstration generator: one independent run "
                             "(own store) per seed; figures are drawn for the first")
    parser.add_argument("--store", default=None, metavar="PATH",
                        help="SQLite skill store of the first seed's run (default: a "
                             "temporary file)")
    parser.add_argument("--seconds-per-component", type=float, default=None, metavar="S",
                        help="one GMM component per S seconds of demonstration "
                             "(default: the library's choice, 0.1 s)")
    parser.add_argument("--weight-study", type=float, nargs="+", default=[], metavar="W",
                        help="also solve the first seed's GMR means with these orientation "
                             "weights and report the errors (e.g. 1 1e-2 1e-3 1e-4)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python examples/nao_gestures.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    results: dict = {"command": command.strip(), "seeds": args.seeds, "runs": {}}
    print(f"{'seed':>4s} {'gesture':8s} {'points':>6s} {'IK ok':>6s} {'max pos mm':>10s} "
          f"{'max ori deg':>11s} {'violation':>9s} {'learn s':>7s} {'play ms':>7s}")
    for k, seed in enumerate(args.seeds):
        with tempfile.TemporaryDirectory() as tmp:
            store_path = (Path(args.store) if args.store and k == 0
                          else Path(tmp) / "skills.sqlite")
            run = one_run(args, seed, store_path, out if k == 0 else None)
        results["runs"][str(seed)] = run
        if k == 0 and "weight_study" in run:
            results["weight_study"] = run.pop("weight_study")
    results["summary"] = summarise(results["runs"], args.gestures)
    print("over all seeds:")
    for gesture, row in results["summary"].items():
        print(f"  {gesture:8s} {row['ik_successes']}/{row['n_points']} points solved, "
              f"max position {row['max_position_error_m'] * 1e3:.3f} mm, max orientation "
              f"{row['max_orientation_error_rad']:.3f} rad, max violation "
              f"{row['max_limit_violation_rad']:.1g}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=2))
    print(f"figures in {out}")
    return results


def one_run(args: argparse.Namespace, seed: int, store_path: Path,
            figures: Path | None) -> dict:
    """Teach, play (and plot, if ``figures``) every gesture with one seed."""
    library = GestureLibrary(SkillStore(store_path))
    run: dict = {"gestures": {}}
    for gesture in args.gestures:
        row = learn_and_play(library, gesture, args.demos, seed,
                             args.seconds_per_component)
        run["gestures"][gesture] = row
        if figures is not None:
            play = library.reproduce(gesture)
            stem = gesture.strip("*#").lower()
            plot_demonstrations(figures / f"{stem}_demonstrations.png",
                                library.demonstrations(gesture), play, gesture)
            plot_stick_figure(figures / f"{stem}_arm.png", library, play, gesture)
            plot_joints(figures / f"{stem}_joints.png", library, play, gesture)
        print(f"{seed:4d} {gesture:8s} {row['n_points']:6d} {row['ik_success']:6.3f} "
              f"{row['max_position_error_m'] * 1e3:10.3f} "
              f"{np.degrees(row['max_orientation_error_rad']):11.2f} "
              f"{row['max_limit_violation_rad']:9.1g} {row['seconds']['learn']:7.2f} "
              f"{row['seconds']['reproduce'] * 1e3:7.1f}")
    if args.weight_study and figures is not None:
        run["weight_study"] = {g: orientation_weight_study(library, g, args.weight_study)
                               for g in args.gestures}
        print("orientation weight: gesture (IK ok, median / max position mm, "
              "max orientation deg)")
        for w in args.weight_study:
            cells = [f"{g} ({r['ik_success']:.3f}, "
                     f"{r['median_position_error_m'] * 1e3:.3f} / "
                     f"{r['max_position_error_m'] * 1e3:.2f}, "
                     f"{np.degrees(r['max_orientation_error_rad']):.2f})"
                     for g, r in ((g, run["weight_study"][g][f"{w:g}"])
                                  for g in args.gestures)]
            print(f"  w_o = {w:g}: " + "; ".join(cells))
    if "*WAVE" in args.gestures:
        run["retraining"] = retrain_while_running(store_path, seed)
        print(f"retraining *WAVE while the session runs: {run['retraining']}")
    library.store.close()
    return run


def summarise(runs: dict, gestures: list[str]) -> dict:
    """Per gesture over all runs: points, successes, worst errors and violation."""
    out = {}
    for gesture in gestures:
        rows = [run["gestures"][gesture] for run in runs.values()]
        n = sum(r["n_points"] for r in rows)
        solved = sum(round(r["ik_success"] * r["n_points"]) for r in rows)
        out[gesture] = {
            "n_points": n, "ik_successes": solved, "ik_success": solved / n,
            "min_run_ik_success": min(r["ik_success"] for r in rows),
            "median_position_error_m": float(np.median(
                [r["median_position_error_m"] for r in rows])),
            "max_position_error_m": max(r["max_position_error_m"] for r in rows),
            "max_orientation_error_rad": max(r["max_orientation_error_rad"] for r in rows),
            "max_limit_violation_rad": max(r["max_limit_violation_rad"] for r in rows),
            "n_components": sorted({r["n_components"] for r in rows}),
        }
    return out


if __name__ == "__main__":
    main()
