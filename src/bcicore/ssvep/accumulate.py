"""Evidence accumulated since the onset of the current attention, reset on a change.

A decision made from one window forgets what the windows before it showed: on a long
look at one target the decision at cue + 4 s can be worse than the one at cue + 2 s,
because a window that happens to hesitate overrides seconds of consistent evidence.
:class:`OnsetAccumulator` sums the per-hop log posteriors since the user started
attending the current class, and detects the start of a new attention by Page's
cumulative-sum test (CUSUM) on the per-hop log-likelihood ratios of every other class
against the current one:

.. math:: g_k(t) = \\max\\bigl(0,\\ g_k(t-1) + \\log p_k(t) - \\log p_c(t)\\bigr),

a change to :math:`k` when :math:`g_k` exceeds ``threshold`` (nats); a change from a
target to rest may be made to need ``rest_factor`` times that (below). The new run then
starts at the hop after :math:`g_k` last was zero (the first hop of the evidence for
:math:`k`, not the hop the test fired), so the evidence that triggered the change is not
lost. The accumulated evidence of the run is reported as the mean log posterior over its
hops (a normalised geometric mean: bounded however long the user looks); its argmax is
that of the sum.

Why rest may need more: an SSVEP is evidence *for* its target, rest is only the absence
of any. A response that weakens on a long look (adaptation, a blink, an eye that drifts
off the LED) is evidence against the target that favours rest, not another target, so a
run on a target is ended by rest more easily than by a competitor. ``rest_factor > 1``
asks rest for more evidence; a change from rest to a target, or between targets, keeps
``threshold``.

Page, "Continuous inspection schemes", Biometrika 41(1/2), 1954.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_int, check_number

__all__ = ["OnsetAccumulator", "HandoverAccumulator"]


class OnsetAccumulator:
    """Per-hop log posteriors summed since the detected onset of the current class.

    Parameters
    ----------
    n_classes : int
        Classes per posterior.
    threshold : float
        CUSUM threshold in nats: how much summed log-likelihood ratio against the current
        class another class needs before a new run starts (lower: follows a gaze shift
        sooner, but a hesitant hop may cut a run short).
    rest : int, optional
        Index of the rest class (None: no class is rest).
    rest_factor : float
        A change from another class to ``rest`` needs ``rest_factor * threshold`` nats.
    """

    def __init__(self, n_classes: int, threshold: float = 1.0, rest: int | None = None,
                 rest_factor: float = 1.0):
        self.n_classes = check_int(n_classes, "n_classes", 2, 10_000)
        self.threshold = check_number(threshold, "change_threshold", 0.0, low_open=True)
        self.rest = None if rest is None else check_int(rest, "rest", 0, self.n_classes - 1)
        self.rest_factor = check_number(rest_factor, "rest_factor", 0.0, low_open=True)
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next hop starts a run."""
        k = self.n_classes
        self.current: int | None = None  # the class the run is attributed to
        self._g = np.zeros(k)  # CUSUM statistics against the current class
        self._since = np.zeros((k, k))  # log posteriors summed since each g_k was zero
        self._count = np.zeros(k)  # hops since each g_k was zero
        self.total = np.zeros(k)  # log posteriors summed over the run
        self.n_hops = 0  # hops in the run

    def update(self, log_proba) -> np.ndarray:
        """Add one hop's log posteriors ``(n_classes,)``; returns the run's mean log
        posterior (its argmax is the accumulated decision)."""
        lp = np.asarray(log_proba, dtype=np.float64)
        if self.current is None:
            self.current = int(np.argmax(lp))
        c = self.current
        g = self._g + lp - lp[c]
        self._since += lp[None, :]
        self._count += 1.0
        zero = g <= 0.0
        zero[c] = True
        g[zero] = 0.0
        self._since[zero] = 0.0
        self._count[zero] = 0.0
        self.total = self.total + lp
        self.n_hops += 1
        excess = g - self.threshold
        if self.rest is not None and c != self.rest:
            excess[self.rest] = g[self.rest] - self.threshold * self.rest_factor
        k = int(np.argmax(excess))
        if excess[k] > 0.0:
            # a new run: it starts with the hops that carried the evidence for k
            self.current = k
            self.total = self._since[k].copy()
            self.n_hops = int(self._count[k])
            g[:] = 0.0
            self._since[:] = 0.0
            self._count[:] = 0.0
        self._g = g
        return self.total / self.n_hops


class HandoverAccumulator:
    """A fast accumulation that decides until the slow one's run has lasted long enough.

    The slow run (:class:`OnsetAccumulator` with ``threshold``, over the dynamic window's
    posteriors) is the surer on a long look but sees a gaze shift late; the fast run (a
    CUSUM with the lower ``fast_threshold`` over the posteriors of the short windows only)
    sees the onset sooner. While the slow run is younger than ``handover`` hops, the
    decision is the fast run's: the mean, over its hops, of the log posteriors of the
    windows no longer than the fast run plus ``slack`` hops, a window that grows with the
    time the user has been looking. Then the slow run decides.

    Parameters
    ----------
    n_classes : int
        Classes per posterior.
    threshold, fast_threshold : float
        CUSUM thresholds (nats) of the slow and the fast run.
    handover : float
        Hops the slow run must last before it decides.
    slack : float
        Hops by which a pooled window may be longer than the fast run.
    rest, rest_factor
        As in :class:`OnsetAccumulator`, for both runs.
    """

    def __init__(self, n_classes: int, threshold: float, fast_threshold: float,
                 handover: float, slack: float, rest: int | None = None,
                 rest_factor: float = 1.0):
        self.slow = OnsetAccumulator(n_classes, threshold, rest, rest_factor)
        self.fast = OnsetAccumulator(n_classes, check_number(
            fast_threshold, "fast_threshold", 0.0, low_open=True), rest, rest_factor)
        self.handover = check_number(handover, "handover", 0.0)
        self.slack = check_number(slack, "slack", 0.0)
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next hop starts both runs."""
        self.slow.reset()
        self.fast.reset()
        self._sum = np.zeros(self.slow.n_classes)
        self._n = 0

    def onset(self, log_fast) -> float:
        """Add one hop's log posteriors of the short windows to the fast run; returns
        the longest window (in hops) the fast decision pools at this hop."""
        before = self.fast.current
        self.fast.update(log_fast)
        if self.fast.current != before:  # a new fast run: its own average starts over
            self._sum[:] = 0.0
            self._n = 0
        return self.fast.n_hops + self.slack

    def update(self, log_dynamic, log_grown) -> np.ndarray:
        """Add the hop's log posteriors of the dynamic window (slow run) and of the
        windows :meth:`onset` allowed (fast run); returns the deciding run's mean log
        posterior."""
        slow = self.slow.update(log_dynamic)
        self._sum = self._sum + np.asarray(log_grown, dtype=np.float64)
        self._n += 1
        if self.slow.n_hops >= self.handover:
            return slow
        return self._sum / self._n
