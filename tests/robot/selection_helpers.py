"""Helpers shared by the closed-loop tests of tests/robot (imported as a plain module:
tests/robot has no package)."""

from __future__ import annotations


def select_within(sel, attended, timeout=15.0, dt=0.25):
    """Step the selector ``sel`` (3 options, ``attended`` looked at) in steps of ``dt`` s
    until it selects or ``timeout`` s of stream have passed: ``(selection or None, s)``."""
    t = 0.0
    while t < timeout:
        s = sel.step(attended, 3, dt)
        t += dt
        if s is not None:
            return s, t
    return None, t
