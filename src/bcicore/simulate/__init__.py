"""Synthetic EEG for tests, simulations and examples without recordings.

:mod:`.noise` (1/f background, alpha), :mod:`.ssvep` (flicker responses, sessions laid
out like ssvep-exo), :mod:`.p300` (flash-locked ERPs, speller sessions),
:mod:`.p300_stream` (continuous P300 streams with flash markers: synthetic, or a
recording replayed for an attended grid cell).
"""

from .noise import pink_noise
from .p300 import p300_epochs, p300_session
from .p300_stream import ReplayP300Stream, SyntheticP300Stream, snr_for_selection_accuracy
from .ssvep import ssvep_eeg, ssvep_session

__all__ = ["pink_noise", "ssvep_eeg", "ssvep_session", "p300_epochs", "p300_session",
           "SyntheticP300Stream", "ReplayP300Stream", "snr_for_selection_accuracy"]
