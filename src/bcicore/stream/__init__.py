"""The runtime: sources, the base of every windowed online detector, the online runner,
channel-quality flags and selection policies (offline evaluation: :mod:`bcicore.evaluation`).

LSL sources import ``mne_lsl`` (the ``lsl`` extra) only when they connect.
"""

from .base import StreamingDetector, check_chunk
from .quality import QualityMonitor
from .runner import OnlineRunner, run
from .sources import ArrayMarkerSource, ArraySource, LSLMarkerSource, LSLSource, Marker

__all__ = ["StreamingDetector", "check_chunk", "QualityMonitor", "OnlineRunner", "run",
           "ArraySource", "ArrayMarkerSource", "LSLSource", "LSLMarkerSource", "Marker"]
