"""Bindings of bcicore to other frameworks; each imports its framework only where needed.

* :mod:`bcicore.integrations.moabb` — bcicore's SSVEP decoders as scikit-learn
  classifiers on epochs, usable as MOABB pipelines (the ``moabb`` extra).
"""
