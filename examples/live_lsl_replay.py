# %% [markdown]
# # A recording replayed live over LSL, decoded online, driving the robot
#
# The whole online path on loopback, with the real libraries: `bcicore replay` serves an
# ssvep-exo session (subject 1, session 2; a synthetic session when the recordings are
# absent) through `mne_lsl`'s player in **another process**, as an amplifier would, with
# its cues on a marker stream. This script connects to both streams (`LSLSource`,
# `LSLMarkerSource`), runs `ssvep-cca-lr` calibrated on the *other* session (leave one
# session out) in the `OnlineRunner` for `--duration` seconds, passes every decision
# through the `EventBus` to the hierarchical menu (4 identical confident decisions in a
# row = one selection) and the menu's commands to the navigation plant of
# `bcicore_robot` when it is installed.
#
# Measured: decisions, end-to-end latency (LSL time stamp of the newest sample a
# decision used -> decision delivered to the application), gaps, and whether the live
# decisions equal the offline decisions of the very samples received (same detector,
# fed the recorded samples in one call; alignment 0 hops).
#
# Run: `python examples/live_lsl_replay.py --duration 120 --json docs/results/live_lsl_replay.json`
# (the docs' figures: the same run with `--out docs/images/live_lsl_replay`)

# %%
from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import time
import uuid
import warnings
from collections import deque
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import bcicore.plugins as plugins  # noqa: E402
from bcicore.errors import DataNotFoundError  # noqa: E402
from bcicore.interface.events import EventBus  # noqa: E402
from bcicore.interface.menu import HierarchicalMenu  # noqa: E402
from bcicore.io.datasets import EXO_FREQS, dataset_path  # noqa: E402
from bcicore.replay import load_recording  # noqa: E402
from bcicore.stream.runner import OnlineRunner  # noqa: E402
from bcicore.stream.sources import LSLMarkerSource, LSLSource  # noqa: E402

# %%
parser = argparse.ArgumentParser(
    description="Replay an ssvep-exo session over LSL and run the online runner live on it, "
    "driving the menu and the navigation plant; reports decisions and latency.")
parser.add_argument("--duration", type=float, default=60.0,
                    help="seconds to run live (default: %(default)s)")
parser.add_argument("--json", type=Path, default=None,
                    help="write {decisions, latency_ms: {p50, p99}, gaps, matches_offline} "
                    "(and the command that wrote it) here")
parser.add_argument("--out", type=Path, default=Path("figures/live_lsl_replay"),
                    help="folder of the PNG figures (default: %(default)s)")
parser.add_argument("--chunk-size", type=int, default=8,
                    help="samples per LSL push of the player (default: %(default)s)")
args, _ = parser.parse_known_args()
args.out.mkdir(parents=True, exist_ok=True)
os.environ.setdefault("OMP_NUM_THREADS", "1")

# %% [markdown]
# ## The recordings: calibrate on session 1, replay session 2

# %%
try:
    folder = dataset_path("ssvep-exo") / "subject01"
    train_path, live_path = folder / "session1_raw.fif", folder / "session2_raw.fif"
    if not (train_path.is_file() and live_path.is_file()):
        raise DataNotFoundError(str(folder))
    train, replayed = load_recording(train_path), str(live_path)
    print("ssvep-exo subject 1: calibrate on session 1, replay session 2")
except DataNotFoundError:
    train, replayed = load_recording("synthetic", random_state=1), "synthetic"
    print("ssvep-exo not found: synthetic sessions (calibration seed 1, replay seed 0)")

from bcicore.cli import calibration_epochs  # noqa: E402

X, y = calibration_epochs(train, "ssvep")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    detector = plugins.create("detector", "ssvep-cca-lr", sfreq=train.sfreq,
                              freqs=EXO_FREQS).fit(X, y)
offline_detector = copy.deepcopy(detector)  # fed the received samples afterwards

# %% [markdown]
# ## The sender: `bcicore replay` in its own process

# %%
name = f"bcicore-example-{uuid.uuid4().hex[:8]}"
player = subprocess.Popen([sys.executable, "-m", "bcicore.cli", "replay", replayed,
                           "--name", name, "--chunk-size", str(args.chunk_size)],
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
print(player.stdout.readline().strip())  # "serving ... as LSL stream ..."

# %% [markdown]
# ## The application: menu + plant behind the event bus

# %%
try:
    from bcicore_robot.plants import HomePlant, Room

    plant = HomePlant(Room.study1(), random_state=0)
except ImportError:  # the optional robot package (pymunk) is not installed
    plant = None
menu = HierarchicalMenu(n_options=3)
commands: deque = deque()
dwell = {"label": None, "run": 0, "selections": 0}
PLANT_COMMANDS = {"walk": "go", "turn_left": "left", "turn_right": "right", "stop": "stop"}


def on_selection(event) -> None:
    """4 identical confident decisions in a row select that option (label Hz -> index)."""
    d = event.payload.decision
    if not (d.confident and d.label is not None):
        dwell["run"] = 0
        return
    dwell["run"] = dwell["run"] + 1 if d.label == dwell["label"] else 1
    dwell["label"] = d.label
    if dwell["run"] == 4:
        dwell["run"] = 0
        option = EXO_FREQS.index(d.label)
        if option < len(menu.options):
            dwell["selections"] += 1
            commands.extend(c.name for c in menu.select(option))


class Recorder:
    """Keeps every chunk the source hands out, to decode the same samples offline."""

    def __init__(self, source):
        self.source, self.chunks = source, []

    def __getattr__(self, attr):
        return getattr(self.source, attr)

    def read(self, timeout=None):
        chunk, ts = self.source.read(timeout)
        if ts.size:
            self.chunks.append(chunk)
        return chunk, ts


# %% [markdown]
# ## Live

# %%
live, cues = [], []
try:
    markers = LSLMarkerSource(f"{name}-annotations", timeout=10.0)
    eeg = Recorder(LSLSource(name, timeout=10.0))
    with EventBus() as bus:
        bus.subscribe("bci.decision", on_selection, policy="queue", maxsize=256)
        bus.subscribe("bci.marker", lambda e: cues.append(e.time), policy="sync")
        runner = OnlineRunner(eeg, detector, live.append, markers=markers, bus=bus)
        runner.start(duration=args.duration)
        t_last, shown = time.monotonic(), 0
        while runner.running:
            time.sleep(0.05)
            now = time.monotonic()
            if plant is not None:
                while commands:
                    name_ = commands.popleft()
                    if name_ in PLANT_COMMANDS:
                        plant.apply(PLANT_COMMANDS[name_])
                plant.step(now - t_last)
            t_last = now
            for d in live[shown:]:  # what `bcicore run` prints, one line a second
                if round(d.decision.time * 4) % 4 == 0:
                    print(f"  t={d.decision.time:7.2f} s  label={d.decision.label!s:>5}  "
                          f"confident={d.decision.confident!s:<5}  "
                          f"latency={d.latency * 1e3:5.1f} ms", flush=True)
            shown = len(live)
        stats = runner.join()
        runner.close()
    eeg.close()
    markers.close()
finally:
    player.terminate()
    player.wait(timeout=10)

# %% [markdown]
# ## Offline on the same samples

# %%
received = np.concatenate(eeg.chunks, axis=1)
offline = offline_detector.update(received)  # one call: no chunking, no runner
matches = len(offline) == len(live) and all(
    a.decision.label == b.label and a.decision.time == b.time
    and np.allclose(a.decision.scores, b.scores, rtol=1e-12, atol=0)
    for a, b in zip(live, offline))
lat = stats.latency_ms()
result = {"decisions": int(stats.n_decisions),
          "latency_ms": {"p50": round(lat["p50"], 3), "p99": round(lat["p99"], 3)},
          "gaps": int(stats.n_gaps), "matches_offline": bool(matches)}
# the command that measured it, as every file in docs/results names it (docs/render.py)
command = "python examples/live_lsl_replay.py " + " ".join(sys.argv[1:])
print(json.dumps(result))
print(f"{stats.n_confident} confident, {dwell['selections']} selections, "
      f"{len(cues)} cues, {stats.n_samples / train.sfreq:.1f} s of stream, menu at "
      f"{menu.state!r}" + (f", robot walked {plant.time:.1f} s" if plant else ""))
if args.json:
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({**result, "command": command}, indent=1) + "\n")

# %% [markdown]
# ## Figures: latency, decisions over time, the robot's path

# %%
lat_ms = np.array([d.latency for d in live]) * 1e3
fig, ax = plt.subplots(figsize=(6, 3.2))
ax.hist(lat_ms, bins=50, color="0.4")
for q, style in ((lat["p50"], "--"), (lat["p99"], ":")):
    ax.axvline(q, color="C3", ls=style)
ax.set(xlabel="end-to-end latency (ms)", ylabel="decisions",
       title=f"p50 {lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms over {len(live)} decisions")
fig.tight_layout()
fig.savefig(args.out / "latency.png", dpi=120)

fig, ax = plt.subplots(figsize=(8, 3))
t0 = live[0].timestamp - live[0].decision.time if live else 0.0  # first sample's stamp
tt = np.array([d.timestamp - t0 for d in live])
labels = np.array([0.0 if d.decision.label is None else d.decision.label for d in live])
conf = np.array([d.decision.confident for d in live])
ax.scatter(tt[conf], labels[conf], s=6, label="confident")
ax.scatter(tt[~conf], labels[~conf], s=6, color="0.7", label="not confident")
for cue_time in cues:
    ax.axvline(cue_time - t0, color="C2", lw=0.6, alpha=0.6)
ax.set(xlabel="stream time (s)", ylabel="decision", yticks=(0.0, *EXO_FREQS),
       yticklabels=["rest", *(f"{f:g} Hz" for f in EXO_FREQS)],
       title="live decisions (green: cues)")
ax.legend(loc="upper right", fontsize=7)
fig.tight_layout()
fig.savefig(args.out / "decisions.png", dpi=120)

if plant is not None:
    path = np.asarray(plant.gps_log)
    fig, ax = plt.subplots(figsize=(5, 4))
    plant.room.draw(ax)
    if path.size:
        ax.plot(path[:, 1], path[:, 2], ".-", color="C3")
    ax.set(aspect="equal", title="robot path (GPS log)", xlabel="x (m)", ylabel="y (m)")
    fig.tight_layout()
    fig.savefig(args.out / "robot_path.png", dpi=120)
plt.close("all")
print(f"figures written to {args.out.resolve()}")
sys.exit(0)
