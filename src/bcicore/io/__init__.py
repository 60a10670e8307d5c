"""Reading recordings: dataset loaders, the BCI2000 ``.dat`` reader, epoching helpers."""

from .bci2000 import read_bci2000
from .datasets import (
    P300Session,
    SSVEPSession,
    data_root,
    dataset_path,
    load_bci2000,
    load_p300_unicorn,
    load_ssvep_exo,
    load_ssvep_exo_subjects,
)
from .epochs import character_groups, epochs_from_events, flash_onsets

__all__ = ["read_bci2000", "P300Session", "SSVEPSession", "data_root", "dataset_path",
           "load_bci2000", "load_p300_unicorn", "load_ssvep_exo", "load_ssvep_exo_subjects",
           "character_groups",
           "epochs_from_events", "flash_onsets"]
