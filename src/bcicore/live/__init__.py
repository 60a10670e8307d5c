"""The live experiment: a cued calibration on the page, its fit, and the virtual subject.

* :mod:`bcicore.live.calibrate` — the protocol and the trial driver (recorded as it runs);
* :mod:`bcicore.live.fitting` — decoder, policy operating point (nested CV), HTML report;
* :mod:`bcicore.live.virtual_subject` — a person and an amplifier that follow the page;
* :mod:`bcicore.live.session` — ``bcicore session``: the live session and its world;
* :mod:`bcicore.live.commands` — ``bcicore calibrate``, ``session`` and ``virtual-subject``;
* :mod:`bcicore.live.processes` — those commands as child processes, for a script of a
  whole experiment.

Nothing here is imported by ``import bcicore``; each module imports its extras lazily.
"""
