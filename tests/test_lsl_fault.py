"""The player is killed mid-stream and restarted: the runner reports the gap, makes no
decision from a window spanning it, reconnects and decides again within 5 s."""

from __future__ import annotations

import time
import uuid

import numpy as np
import pytest

pytest.importorskip("mne_lsl")
# mne-lsl's player warns when a recording's length is a multiple of its chunk size
pytestmark = pytest.mark.filterwarnings("ignore:.*End of file reached with an empty chunk")

from mne_lsl.lsl import local_clock  # noqa: E402

from bcicore import plugins  # noqa: E402
from bcicore.replay import Replay, load_recording  # noqa: E402
from bcicore.stream.runner import OnlineRunner  # noqa: E402
from bcicore.stream.sources import LSLSource  # noqa: E402

FREQS = (13.0, 17.0, 21.0)


def test_killed_player_gap_no_spanning_window_and_recovery_within_5_s():
    rec = load_recording("synthetic").crop(0.0, 50.0)
    name = f"bcicore-test-fault-{uuid.uuid4().hex[:10]}"
    det = plugins.create("detector", "ssvep-tdcca", sfreq=rec.sfreq, freqs=FREQS)
    live, seen = [], []
    replay = Replay(rec, name=name).start()
    try:
        with LSLSource(name, stall_timeout=1.0) as eeg, \
                OnlineRunner(eeg, det, live.append) as runner:
            for topic in ("bci.gap", "bci.stalled", "bci.reconnected"):
                runner.bus.subscribe(topic, lambda e: seen.append((e.topic, local_clock())),
                                     policy="sync")
            runner.start(duration=18.0)
            time.sleep(7.5)
            replay.stop()  # the sender dies: its outlet disappears
            time.sleep(3.0)
            replay.start()  # and comes back, from the first sample of the recording
            back = local_clock()
            stats = runner.join(timeout=40.0)
    finally:
        replay.stop()
    topics = [t for t, _ in seen]
    assert topics[:3] == ["bci.stalled", "bci.reconnected", "bci.gap"]
    assert stats.n_gaps == 1 and stats.n_reconnects == 1 and stats.n_resets == 1
    gap = stats.gaps[0]
    assert gap.n_missing > 2 * rec.sfreq  # the 3 s the player was away, at least 2 s
    before = [d for d in live if d.segment == 0]
    after = [d for d in live if d.segment == 1]
    assert len(before) >= 8 and len(after) >= 8
    # ssvep-tdcca's longest default window: the least a reset costs
    window_n = int(round(max(np.atleast_1d(det.window)) * rec.sfreq))
    half = 0.5 / rec.sfreq  # LSL's time correction moves stamps by microseconds
    for d in live:  # no window holds samples from both sides of the gap
        start = d.timestamp - (window_n - 1) / rec.sfreq
        assert d.timestamp <= gap.start + half or start >= gap.end - half
    for d in after:  # counted in samples since the reset at the gap
        assert round(d.decision.time * rec.sfreq) - (window_n - 1) >= 0
    first = after[0]
    delivered = first.origin + first.latency  # on LSL's local clock, like `back`
    assert delivered - back < 5.0, f"first decision {delivered - back:.2f} s after return"
    assert np.all(np.isfinite([d.latency for d in live]))
