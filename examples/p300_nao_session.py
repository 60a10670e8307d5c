# %% [markdown]
# # The P300 seed's Fig. 4 session: a 4x4 grid drives a walking, speaking, gesturing NAO
#
# A simulated user attends, one after the other, the commands of the seed's Fig. 4 task
# (forward, right, forward, left, hello + wave, left and forward to the box, "how are
# you?", knock the trash, left and forward, goodbye + handshake) on the P300 grid. The
# grid's rows and columns flash; a P300 stream detector turns the EEG and the flash
# markers into selections (dynamic stopping); selections go through the event bus to
# the robot, which drops those that arrive while it is busy (the seed's no-stacking
# rule). The robot walks on the navigation plant, speaks (a WAV through espeak-ng when it
# is installed and `--wav-dir` is given) and plays gestures learned by demonstration
# (DTW + GMM + GMR, then IK on the NAO arm). The user corrects wrong commands (a wrong
# walk by its opposite, a wrong utterance by the right one).
#
# EEG: `--eeg synthetic` (default) simulates ERPs at the per-user SNR whose measured
# selection accuracy is `--accuracy`; `--eeg real --subject N` replays the p300-unicorn
# recording `S{N}.mat` from `--data DIR` (or BCICORE_DATA), its flashes re-labelled as
# rows/columns that hold or do not hold the attended cell.
#
# Run: `python examples/p300_nao_session.py --seed 0 --accuracy 0.78 --json out.json`
# (the docs' figures: `--out docs/images/p300_nao_session`);
# the measured figures of docs/grid_session.md: `--study --json docs/results/grid_session.json`.

# %%
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bcicore.io.datasets import load_p300_unicorn  # noqa: E402
from bcicore.simulate.p300_stream import CALIBRATION_SETTINGS, SNR_ACCURACY_TABLE  # noqa: E402
from bcicore.skills import SkillStore  # noqa: E402
from bcicore_robot.gestures import GestureLibrary  # noqa: E402
from bcicore_robot.grid_setup import GESTURE_COMMANDS, build_session, learn_gestures  # noqa: E402
from bcicore_robot.grid_user import FIG4_TASK, SESSION_GRID  # noqa: E402
from bcicore_robot.plants.navigation import Room  # noqa: E402
from bcicore_robot.speech import Speaker, espeak_available  # noqa: E402

COORDINATES = ("x (m)", "y (m)", "z (m)", "qx", "qy", "qz", "qw")
REPORTED = ("completed", "selections", "repetitions_mean", "itr_bits_per_min",
            "dropped_events", "time_s")


# %%
def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def run_one(args: argparse.Namespace, library: GestureLibrary, seed: int, eeg: str,
            subject: int | None = None, train_characters: int | None = 1,
            speaker: Speaker | None = None, retrain_at: float | None = None,
            store_path: Path | None = None):
    """One session; returns (session, result, info)."""
    recording = None
    if eeg == "real":
        recording = load_p300_unicorn(int(subject), path=args.data_folder)
    session, info = build_session(FIG4_TASK, eeg=eeg, accuracy=args.accuracy,
                                  recording=recording, gestures=library, random_state=seed,
                                  speaker=speaker, train_characters=train_characters)
    if retrain_at is not None and store_path is not None:
        session.schedule(retrain_at, lambda s: retrain_wave(store_path, seed))
    return session, session.run(), info


def retrain_wave(store_path: Path, seed: int) -> None:
    """A trainer on a second store connection teaches wider waves (version 2)."""
    trainer = GestureLibrary(SkillStore(store_path), random_state=seed)
    trainer.add_generated("*WAVE", n=3, random_state=1000 + seed)
    trainer.learn("*WAVE", note="retrained during the session")
    trainer.store.close()


def gesture_figures(library: GestureLibrary) -> dict:
    """IK success rate and max joint-limit violation (rad) of every learned gesture."""
    out = {}
    for name in library.gestures():
        play = library.reproduce(name)
        out[name] = {"ik_success_rate": float(play.ik.success_rate),
                     "max_limit_violation": float(library.arm.limit_violation(play.joints)),
                     "points": int(play.times.size), "duration_s": float(play.duration),
                     "version": int(play.version)}
    return out


# %%
def plot_demonstrations(path: Path, library: GestureLibrary, name: str) -> None:
    """Seed Fig. 3: each pose coordinate, demonstrations, GMR mean and 2-sigma band."""
    play = library.reproduce(name)
    demos = library.demonstrations(name)
    std = np.sqrt(np.maximum(np.diagonal(play.covariance, axis1=1, axis2=2), 0.0))
    fig, axes = plt.subplots(7, 1, figsize=(7, 11), sharex=True)
    for k, ax in enumerate(axes):
        for d in demos:
            ax.plot(d[:, 0] / d[-1, 0] * play.duration, d[:, 1 + k], color="0.6", lw=0.7)
        ax.fill_between(play.times, play.mean[:, k] - 2 * std[:, k],
                        play.mean[:, k] + 2 * std[:, k], color="tab:blue", alpha=0.3)
        ax.plot(play.times, play.mean[:, k], color="tab:blue", lw=1.5)
        ax.set_ylabel(COORDINATES[k])
    axes[0].set_title(f"{name}: demonstrations (grey), GMR mean and 2-sigma band "
                      f"(v{play.version})")
    axes[-1].set_xlabel("time (s)")
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


def plot_arm(path: Path, library: GestureLibrary, name: str, n_frames: int = 12) -> None:
    """The NAO right arm (stick figure) along a reproduced gesture."""
    play = library.reproduce(name)
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    colours = plt.cm.viridis(np.linspace(0, 1, n_frames))
    for colour, k in zip(colours, np.linspace(0, play.times.size - 1, n_frames).astype(int),
                         strict=True):
        pts = library.arm.joint_positions(play.joints[k])
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color=colour, ms=2.5, lw=1.3)
    hand = library.arm.hand_poses(play.joints)[:, :3]
    ax.plot(hand[:, 0], hand[:, 1], hand[:, 2], color="tab:red", lw=0.8, label="hand")
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("y left (m)")
    ax.set_zlabel("z up (m)")
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlim(-0.1, 0.3)
    ax.set_ylim(-0.3, 0.1)
    ax.set_zlim(-0.2, 0.3)
    ax.view_init(elev=15, azim=-140)
    ax.legend(loc="upper left")
    ax.set_title(f"{name} on the NAO right arm, early (purple) to late (yellow)")
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


def plot_path(path: Path, session, result) -> None:
    """Top view: room, landmarks, the walked path, where each command ran."""
    fig, ax = plt.subplots(figsize=(7, 6))
    Room.from_dict(FIG4_TASK.room).draw(ax)
    for name, (x, y) in FIG4_TASK.landmarks.items():
        ax.plot(x, y, "s", color="tab:purple", ms=7)
        ax.annotate(name, (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8)
    ref = np.array(session.reference)
    ax.plot(ref[:, 0], ref[:, 1], "--", color="0.5", lw=1, label="error-free path")
    p = result.path
    sc = ax.scatter(p[:, 1], p[:, 2], c=p[:, 0], s=4, cmap="viridis", label="walked path")
    fig.colorbar(sc, ax=ax, label="session time (s)")
    for e in result.robot_log:
        if e.command[0] in "#*":
            ax.annotate(e.command, (e.x, e.y), xytext=(4, -12), textcoords="offset points",
                        fontsize=7, color="tab:red")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"Fig. 4 task, {'completed' if result.completed else 'NOT completed'} in "
                 f"{result.time_s:.0f} s, {result.selections} selections")
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


# %%
def print_log(session, result, info: dict) -> None:
    print(f"EEG {info['eeg']}" + (f", SNR {info['snr']:.3f}" if "snr" in info else ""))
    robot = {round(e.time, 6): e for e in result.robot_log}
    for s in result.selection_log:
        mark = "ok " if s.correct else "ERR"
        what = "dropped (robot busy)" if not s.accepted else (
            robot[round(s.time, 6)].note or "done" if round(s.time, 6) in robot else "")
        print(f"{s.time:7.1f} s  {mark} selected {s.label:7s} (wanted {s.intended or '-':7s}) "
              f"{s.repetitions:.2f} rep  {what}")
    print(f"completed: {result.completed}, time {result.time_s:.1f} s, {result.selections} "
          f"selections ({result.dropped_events} dropped), accuracy {result.accuracy:.3f}, "
          f"{result.repetitions_mean:.2f} repetitions, ITR {result.itr_bits_per_min:.1f} "
          "bits/min")


def summary(results: list) -> dict:
    n = len(results)
    k = sum(r.completed for r in results)
    lo, hi = wilson(k, n)
    sel = sum(r.selections for r in results)
    correct = sum(round(r.accuracy * r.selections) for r in results)
    return {"runs": n, "completed": k, "completion_rate": k / n if n else 0.0,
            "completion_ci95": [lo, hi], "selection_accuracy_pooled": correct / sel if sel
            else 0.0,
            # each simulated user's accuracy counts once (users who err more select more)
            "selection_accuracy_mean": float(np.mean([r.accuracy for r in results])),
            "selections_median": float(np.median([r.selections for r in results])),
            "time_s_median": float(np.median([r.time_s for r in results])),
            "repetitions_mean": float(np.mean([r.repetitions_mean for r in results])),
            "itr_bits_per_min_median": float(np.median([r.itr_bits_per_min for r in results])),
            "dropped_events_mean": float(np.mean([r.dropped_events for r in results]))}


def study(args: argparse.Namespace, library: GestureLibrary) -> dict:
    """Completion over many synthetic seeds, and p300-unicorn S1-S3 replayed."""
    out: dict = {"synthetic": {"accuracy_target": args.accuracy, "seeds": args.seeds}}
    runs = []
    for seed in args.seeds:
        session, res, info = run_one(args, library, seed, "synthetic")
        runs.append(res)
        out["synthetic"]["snr"] = info["snr"]
        print(f"synthetic seed {seed}: completed {res.completed}, {res.selections} "
              f"selections, accuracy {res.accuracy:.3f}, {res.time_s:.0f} s", flush=True)
    out["synthetic"]["summary"] = summary(runs)
    out["synthetic"]["runs"] = [{"seed": s, **{k: v for k, v in r.to_dict().items()
                                               if k != "position_errors_m"}}
                                for s, r in zip(args.seeds, runs, strict=True)]
    out["real"] = {}
    for protocol, tc in (("crossfit", None), ("split1", 1)):
        rows = {}
        for subject in args.subjects:
            try:
                session, res, info = run_one(args, library, args.seed, "real", subject, tc)
            except Exception as exc:  # noqa: BLE001 - a missing file is reported, not fatal
                rows[f"S{subject}"] = {"error": str(exc)}
                continue
            rows[f"S{subject}"] = {**{k: v for k, v in res.to_dict().items()
                                      if k != "position_errors_m"},
                                   "replay_s": info["replay_s"]}
            print(f"real {protocol} S{subject}: completed {res.completed}, "
                  f"{res.selections} selections, {res.repetitions_mean:.2f} rep, ITR "
                  f"{res.itr_bits_per_min:.1f} bits/min", flush=True)
        out["real"][protocol] = rows
    return out


# %%
def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=(
        "The P300 seed's Fig. 4 session: a simulated user drives a walking, speaking, "
        "gesturing NAO from the 4x4 P300 grid (synthetic ERPs or p300-unicorn replayed)."))
    parser.add_argument("--seed", type=int, default=0, help="seed of the main run")
    parser.add_argument("--accuracy", type=float, default=0.78,
                        help="synthetic: wanted selection accuracy (sets the per-user SNR)")
    parser.add_argument("--eeg", choices=("synthetic", "real"), default="synthetic",
                        help="synthetic ERPs or the p300-unicorn recording replayed")
    parser.add_argument("--subject", type=int, default=1, help="real: replay S{N}.mat")
    parser.add_argument("--data", type=Path, default=None,
                        help="folder holding p300-unicorn/ (default: BCICORE_DATA or "
                        "../shared/data)")
    parser.add_argument("--replay", choices=("crossfit", "split"), default="crossfit",
                        help="real: classifier per recorded character trained on the others "
                        "(crossfit), or trained on character 1 and characters 2-5 replayed "
                        "(split)")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--out", type=Path, default=Path("figures/p300_nao_session"),
                        help="folder for the PNG figures")
    parser.add_argument("--wav-dir", type=Path, default=None,
                        help="write the robot's utterances as WAV files here (espeak-ng)")
    parser.add_argument("--study", action="store_true",
                        help="also run --seeds (synthetic) and --subjects (real, both "
                        "protocols) and add their statistics to the JSON")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(40)),
                        help="--study: synthetic seeds")
    parser.add_argument("--subjects", type=int, nargs="+", default=[1, 2, 3],
                        help="--study: p300-unicorn subjects")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = parser.parse_args(argv)
    args.data_folder = None if args.data is None else args.data / "p300-unicorn"

    with tempfile.TemporaryDirectory() as tmp:
        store_path = Path(tmp) / "skills.sqlite"
        library = learn_gestures(store_path, GESTURE_COMMANDS, random_state=args.seed)
        gestures = gesture_figures(library)
        main_store = Path(tmp) / "session.sqlite"  # the main run retrains *WAVE in a copy
        library.store.close()
        shutil.copy(store_path, main_store)
        library = GestureLibrary(SkillStore(store_path), random_state=args.seed)
        session_library = GestureLibrary(SkillStore(main_store), random_state=args.seed)
        speaker = Speaker(wav_dir=args.wav_dir)
        session, result, info = run_one(args, session_library, args.seed, args.eeg,
                                        args.subject, None if args.replay == "crossfit" else 1,
                                        speaker=speaker, retrain_at=60.0,
                                        store_path=main_store)
        print_log(session, result, info)
        out = {k: getattr(result, k) for k in REPORTED}
        out.update(gestures=gestures, command=" ".join(["python", "examples/p300_nao_session.py"]
                                                       + list(argv if argv is not None
                                                              else sys.argv[1:])),
                   settings={**info, **CALIBRATION_SETTINGS, "pause_s": session.pause,
                             "grid": [list(r) for r in SESSION_GRID],
                             "task": list(FIG4_TASK.commands)},
                   accuracy=result.accuracy, executed=result.executed,
                   user_errors=result.user_errors, aborted_trials=result.aborted_trials,
                   position_errors_m=result.position_errors_m,
                   espeak=espeak_available() is not None,
                   wave_versions=sorted({e.note for e in result.robot_log
                                         if e.command == "*WAVE"}),
                   snr_accuracy_table=[list(r) for r in SNR_ACCURACY_TABLE])
        if not args.no_figures:
            args.out.mkdir(parents=True, exist_ok=True)
            plot_path(args.out / "path.png", session, result)
            for name in ("*WAVE", "*KNOCK", "*SHAKE", "#HELLO"):
                stem = name.strip("*#").lower()
                plot_demonstrations(args.out / f"{stem}_demonstrations.png", library, name)
            plot_arm(args.out / "wave_arm.png", library, "*WAVE")
            plot_arm(args.out / "knock_arm.png", library, "*KNOCK")
            print(f"figures written to {args.out.resolve()}")
        if args.study:
            out["study"] = study(args, library)
        library.store.close()
        session_library.store.close()
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
