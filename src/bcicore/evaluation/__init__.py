"""Offline evaluation protocols: detectors and policies scored on recorded sessions.

:mod:`bcicore.evaluation.trials` scores cued trials (accuracy at a time after the cue);
:mod:`bcicore.evaluation.selfpaced` scores a self-paced BCI on whole recordings (success
and false selections per minute of rest). The runtime they evaluate is :mod:`bcicore.stream`.
"""
