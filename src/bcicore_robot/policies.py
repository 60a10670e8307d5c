"""Learned navigation skills: position -> heading from GPS demonstrations, gated by doubt.

A skill is what the hierarchical SSVEP seed (Chung et al., IJCAI 2011) calls a learned
task: the robot's position, logged by a simulated GPS at 0.5 Hz while the user steers it
through the low-level menu, is mapped to the heading it had there. Any
:class:`bcicore.protocols.Regressor` fits that map; headings are learned as the unit
vector ``(cos h, sin h)`` so that angles do not wrap (-pi and pi are one heading).

With a :class:`bcicore.learners.GaussianProcess` the policy knows where it does not know:
when the posterior std at the robot's position exceeds ``std_threshold`` the robot stops
and the application raises the menu's ``"uncertain"`` interrupt (the seed's Guide | Exit
screen). GP variance only measures how much data is near, not whether the demonstrations
agree there (field notes: routes looping around a room give low variance everywhere), so
a second gate checks the local agreement of the demonstrated headings, the circular
spread of a kernel-weighted mean resultant (Mardia & Jupp, *Directional Statistics*,
2000, sec. 2.3.1)::

    R(x) = |sum_i w_i u_i| / sum_i w_i,   w_i = exp(-|x - x_i|^2 / (2 r^2)),
    disagreement(x) = 1 - R(x)  (0 = all agree, 1 = no common direction).

**Gating between control steps.** The robot moves between two queries. For the SE kernel
the latent posterior std is Lipschitz in feature space: with ``phi`` the kernel's feature
map, ``sigma(x) = |A phi(x)|`` for an operator ``A`` of norm <= 1 (noise included), so::

    |sigma(x) - sigma(y)| <= |phi(x) - phi(y)| = s sqrt(2 (1 - exp(-d^2 / (2 l^2)))),

``d = |x - y|``. :meth:`HeadingPolicy.safe_distance` inverts this: the robot may travel
that far before the std can reach the threshold, and :class:`SkillExecution` never
schedules a control step longer than that. So no physics step of autonomous motion starts
where the std is above the threshold (property-tested in ``tests/robot``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, clone

from bcicore import plugins
from bcicore._validation import as_array, check_fraction, check_number
from bcicore.errors import NotFittedError, ValidationError
from bcicore.learners import GaussianProcess

__all__ = [
    "PolicyOutput",
    "HeadingPolicy",
    "SkillExecution",
    "demonstration_from_gps",
    "erase_loops",
    "policy_from_store",
]

_FORMAT = "bcicore_robot.HeadingPolicy"
#: robot displacement per second may exceed the nominal speed a little (contacts,
#: avoidance turns); the safe-distance budget is divided by this factor
_SPEED_MARGIN = 1.25


@dataclass(frozen=True)
class PolicyOutput:
    """What the policy says at one position.

    Attributes
    ----------
    heading : float
        Commanded heading in radians (``atan2`` of the predicted unit vector).
    std : float
        Latent posterior std of the regressor (NaN when it gives none).
    disagreement : float
        ``1 - R`` of the nearby demonstrated headings (NaN when there are none near).
    uncertain : bool
        True when a gate says stop and ask the user.
    reason : str or None
        ``"std"`` or ``"disagreement"`` when uncertain.
    """

    heading: float
    std: float
    disagreement: float
    uncertain: bool
    reason: str | None = None


def _check_demo(demo: Any, name: str) -> np.ndarray:
    """One demonstration as a float (n, 3) array ``[x, y, heading]``."""
    arr = np.asarray(demo)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise ValidationError(name, "a numeric array of GPS rows", f"dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        raise ValidationError(name, "GPS rows of shape (n, 4) [t, x, y, heading] or "
                              "(n, 3) [x, y, heading]", arr.shape)
    if arr.shape[0] < 1:
        raise ValidationError(name, "at least one GPS row", arr.shape)
    if arr.shape[1] == 4:
        arr = arr[:, 1:]
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise ValidationError(name, "finite positions and headings (no NaN/inf)",
                              f"{rows.size} bad row(s), first row {int(rows[0])}: "
                              f"{arr[rows[0]].tolist()}")
    return arr


def demonstration_from_gps(gps_log: Any, t_start: float = -np.inf,
                           t_stop: float = np.inf, min_step: float = 0.0,
                           heading: str = "course", start: Any = None) -> np.ndarray:
    """Rows ``[x, y, heading]`` of a GPS log ``(n, 4) [t, x, y, heading]`` in a time span.

    Parameters
    ----------
    gps_log : array (n, 4)
    t_start, t_stop : float
        Keep samples with ``t_start <= t <= t_stop`` (s).
    min_step : float
        Drop samples after which the robot moved less than this (m) before the next
        sample (it stood still: its heading there says nothing about the way). The last
        sample is kept when the robot reached it moving.
    heading : {"course", "measured"}
        ``"course"``: the direction from each fix to the next (course over ground, what
        a GPS itself measures; the last fix keeps its measured heading), so a turn made
        between two fixes is learned at the fix before it and the skill turns where the
        user did instead of overshooting the corner. ``"measured"``: the robot's
        heading at the fix.
    start : (x, y, heading) or None
        The pose where the demonstration began (the first GPS fix may come up to a GPS
        period later, and a fix taken just before the robot got going is dropped as
        "standing"): kept as the first row, its course towards the first fix at least
        ``min_step`` away, so the skill knows the way from the very start.
    """
    if heading not in ("course", "measured"):
        raise ValidationError("heading", "'course' or 'measured'", heading)
    log = np.asarray(gps_log, dtype=np.float64)
    if log.ndim != 2 or log.shape[1] != 4:
        raise ValidationError("gps_log", "an array of shape (n, 4) [t, x, y, heading]",
                              log.shape)
    rows = log[(log[:, 0] >= t_start) & (log[:, 0] <= t_stop), 1:].copy()
    if min_step > 0 and rows.shape[0] > 1:
        step = np.hypot(*np.diff(rows[:, :2], axis=0).T)
        keep = np.r_[step >= min_step, step[-1] >= min_step]
        rows = rows[keep]
    if heading == "course" and rows.shape[0] > 1:
        d = np.diff(rows[:, :2], axis=0)
        moved = np.hypot(d[:, 0], d[:, 1]) > 1e-9
        rows[:-1, 2] = np.where(moved, np.arctan2(d[:, 1], d[:, 0]), rows[:-1, 2])
    if start is not None:
        first = np.asarray(start, dtype=np.float64).reshape(-1)[:3].copy()
        if rows.shape[0] and np.hypot(*(rows[0, :2] - first[:2])) < 1e-9:
            rows = rows[1:]  # the fix at the start itself
        away = np.flatnonzero(np.hypot(rows[:, 0] - first[0], rows[:, 1] - first[1])
                              >= max(min_step, 1e-9))
        if heading == "course" and away.size:
            tx, ty = rows[away[0], :2]
            first[2] = np.arctan2(ty - first[1], tx - first[0])
        rows = np.vstack([first[None, :], rows])
    return rows


def erase_loops(demo: np.ndarray, radius: float) -> np.ndarray:
    """Chronological loop erasure of one demonstration (rows ``[x, y, heading]``).

    A user who misses a turn often drives a loop and comes back; the loop's headings
    form a consistent vortex that neither the GP variance nor the agreement gate can
    see, and a policy learned from it circles for ever. When the path comes back within
    ``radius`` of an earlier sample ``i`` after travelling more than ``4 * radius`` from
    it, the samples from ``i`` up to the return are removed (Lawler's loop erasure on
    the GPS path), so the route keeps its last, successful pass.
    """
    out: list[np.ndarray] = []
    arc: list[float] = []
    r2 = radius * radius
    for row in demo:
        s = arc[-1] + float(np.hypot(*(row[:2] - out[-1][:2]))) if out else 0.0
        if out:
            pts = np.asarray(out)[:, :2]
            far_along = s - np.asarray(arc) > 4.0 * radius
            close = np.flatnonzero(far_along & (((pts - row[:2]) ** 2).sum(axis=1) < r2))
            if close.size:
                k = int(close[0])
                del out[k:]
                del arc[k:]
                s = arc[-1] + float(np.hypot(*(row[:2] - out[-1][:2]))) if out else 0.0
        out.append(row)
        arc.append(s)
    return np.asarray(out).reshape(-1, demo.shape[1])


class HeadingPolicy(BaseEstimator):
    """A navigation skill: position -> heading, learned from demonstrations.

    A scikit-learn estimator: parameters only in ``__init__``, so ``get_params``,
    ``set_params`` and ``sklearn.base.clone`` give the unfitted template of a new skill
    (the session clones its template for every task). Registered as plugin
    ``skill:heading``.

    Parameters
    ----------
    regressor : estimator or None
        Any regressor with ``fit(X, y)`` / ``predict(X, return_std=...)``; cloned at
        :meth:`fit`. None = ``GaussianProcess(length_scale=0.75, noise_std=0.1)`` (the
        seed's isotropic SE kernel and noise sd 0.1; length in metres: GPS fixes at
        0.5 Hz of a robot walking 0.25 m/s lie 0.5 m apart).
    std_threshold : float or None
        Stop and ask when the latent posterior std exceeds this (units of the unit
        heading vector, prior std ``signal_std``). Only used when the regressor returns a
        posterior std (a :class:`~bcicore.learners.GaussianProcess`); None disables it.
    max_disagreement : float or None
        Stop and ask when ``1 - R`` of the nearby demonstrated headings exceeds this
        (two equally weighted directions theta apart give ``1 - cos(theta / 2)``: 0.7
        is about 145 degrees, demonstrations going opposite ways); None disables it.
    disagreement_radius : float or None
        Bandwidth ``r`` of the agreement weights in metres; None = the GP length scale
        (or 0.5 m).
    min_weight : float
        The agreement gate only speaks where ``sum_i w_i >= min_weight`` (enough
        demonstrated points near); elsewhere the std gate is the one that knows.
    loop_radius : float or None
        Erase loops from each demonstration before learning (:func:`erase_loops`): a
        sample coming back within this distance (m) of an earlier one cuts the detour
        out. None keeps the demonstrations as recorded.
    ask_when_stuck : bool
        When a run of the skill makes no progress or comes back where it was (see
        :class:`SkillExecution`), stop and ask the user (status ``"uncertain"``) instead
        of failing (``"stuck"``): the third doubt gate of an uncertainty-aware skill.

    Attributes
    ----------
    regressor_ : estimator
        The fitted regressor (targets ``(cos h, sin h)``).
    X_ : ndarray (n, 2)
        Demonstrated positions.
    U_ : ndarray (n, 2)
        Demonstrated heading unit vectors.
    n_demonstrations_ : int
    """

    def __init__(self, regressor: Any = None, std_threshold: float | None = 0.45,
                 max_disagreement: float | None = 0.7,
                 disagreement_radius: float | None = None, min_weight: float = 1.0,
                 loop_radius: float | None = 0.4, ask_when_stuck: bool = True):
        self.regressor = regressor
        self.std_threshold = std_threshold
        self.max_disagreement = max_disagreement
        self.disagreement_radius = disagreement_radius
        self.min_weight = min_weight
        self.loop_radius = loop_radius
        self.ask_when_stuck = ask_when_stuck

    # ------------------------------------------------------------------ fitting
    def _check_params(self) -> None:
        for name in ("std_threshold", "max_disagreement", "disagreement_radius",
                     "loop_radius"):
            v = getattr(self, name)  # validation: 1e100 m is beyond any room's scale
            check_number(v, name, 0.0, 1e100, low_open=True, allow_none=True)
        if isinstance(self.min_weight, bool) or not isinstance(self.min_weight, int | float) \
                or not 0 <= self.min_weight < np.inf:
            raise ValidationError("min_weight", "a finite non-negative number", self.min_weight)
        if not isinstance(self.ask_when_stuck, bool | np.bool_):
            raise ValidationError("ask_when_stuck", "True or False", self.ask_when_stuck)
        if self.regressor is not None and not (callable(getattr(self.regressor, "fit", None))
                                               and hasattr(self.regressor, "get_params")):
            raise ValidationError("regressor", "None or a scikit-learn style regressor",
                                  type(self.regressor).__name__)

    def _stack(self, demonstrations: Any, argument: str = "demonstrations") -> np.ndarray:
        if isinstance(demonstrations, np.ndarray) and demonstrations.ndim == 2:
            demonstrations = [demonstrations]
        try:
            demos = list(demonstrations)
        except TypeError:
            raise ValidationError(argument, "a sequence of GPS arrays",
                                  type(demonstrations).__name__) from None
        if not demos:
            raise ValidationError(argument, "at least one demonstration (a skill with "
                                  "no demonstrations cannot be learned)", "none")
        rows = [_check_demo(d, f"{argument}[{i}]") for i, d in enumerate(demos)]
        if self.loop_radius is not None:
            rows = [erase_loops(r, float(self.loop_radius)) for r in rows]
        return np.concatenate(rows)

    def fit(self, demonstrations: Sequence[Any]) -> HeadingPolicy:
        """Learn from GPS demonstrations (each ``(n, 4)`` or ``(n, 3)``, see module doc).

        Raises
        ------
        ValidationError
            No demonstrations, a malformed one, NaN/inf positions or headings, or fewer
            than 2 rows in total (a regressor needs 2 points).
        """
        self._check_params()
        rows = self._stack(demonstrations)
        if rows.shape[0] < 2:
            raise ValidationError("demonstrations", "at least 2 GPS rows in total",
                                  rows.shape[0])
        base = self.regressor if self.regressor is not None else GaussianProcess(
            length_scale=0.75, noise_std=0.1)
        self.regressor_ = clone(base)
        self.X_ = rows[:, :2].copy()
        self.U_ = np.column_stack([np.cos(rows[:, 2]), np.sin(rows[:, 2])])
        self.regressor_.fit(self.X_, self.U_)
        self.n_demonstrations_ = len(list(demonstrations)) if not isinstance(
            demonstrations, np.ndarray) else 1
        self._prepare()
        return self

    def partial_fit(self, demonstrations: Sequence[Any]) -> HeadingPolicy:
        """Add demonstrations (e.g. the user's guidance after an uncertainty stop).

        Uses the regressor's ``partial_fit`` when it has one (the GP extends its
        factorisation, no refit), else refits on everything.
        """
        if not hasattr(self, "regressor_"):
            return self.fit(demonstrations)
        rows = self._stack(demonstrations)
        X, U = rows[:, :2], np.column_stack([np.cos(rows[:, 2]), np.sin(rows[:, 2])])
        if callable(getattr(self.regressor_, "partial_fit", None)):
            self.regressor_.partial_fit(X, U)
        else:
            self.regressor_.fit(np.vstack([self.X_, X]), np.vstack([self.U_, U]))
        self.X_ = np.vstack([self.X_, X])
        self.U_ = np.vstack([self.U_, U])
        self.n_demonstrations_ += 1 if isinstance(demonstrations, np.ndarray) else len(
            list(demonstrations))
        self._prepare()
        return self

    def _prepare(self) -> None:
        reg = self.regressor_
        self._is_gp = isinstance(reg, GaussianProcess)
        if self._is_gp:
            self._l, self._s = float(reg.length_scale_), float(reg.signal_std_)
        r = self.disagreement_radius
        if r is None:
            r = self._l if self._is_gp else 0.5
        self._inv2r2 = 0.5 / float(r) ** 2
        self._gated_std = self._is_gp and self.std_threshold is not None

    def _check_fitted(self) -> None:
        if not hasattr(self, "regressor_"):
            raise NotFittedError("HeadingPolicy is not fitted yet: call fit(demonstrations)")

    # --------------------------------------------------------------- prediction
    def disagreement(self, position: Any) -> tuple[float, float]:
        """``(1 - R, sum of weights)`` of the demonstrated headings around ``position``."""
        d = self.X_ - as_array(position, "position", np.float64).reshape(-1)[:2]
        w = np.exp(-(d[:, 0] ** 2 + d[:, 1] ** 2) * self._inv2r2)
        total = float(w.sum())
        if total <= 0.0:
            return float("nan"), 0.0
        res = w @ self.U_
        return 1.0 - float(np.hypot(res[0], res[1])) / total, total

    def query(self, position: Any) -> PolicyOutput:
        """Heading, std, disagreement and the gate decision at ``position`` (x, y)."""
        return self._evaluate(position)[0]

    def _evaluate(self, position: Any) -> tuple[PolicyOutput, float]:
        """:meth:`query` and the agreement weight near ``position``."""
        self._check_fitted()
        x = as_array(position, "position", np.float64).reshape(-1)[:2]  # validation
        if x.shape != (2,) or not np.isfinite(x).all():
            raise ValidationError("position", "a finite (x, y)", np.asarray(position).tolist())
        if self._is_gp:
            mean, std_arr = self.regressor_.predict(np.ascontiguousarray(x), return_std=True)
            std = float(std_arr[0])
        else:
            mean, std = self.regressor_.predict(x[None, :]), float("nan")
        m = np.asarray(mean, dtype=np.float64).reshape(-1)
        heading = float(np.arctan2(m[1], m[0]))
        dis, weight = self.disagreement(x)
        if self._gated_std and self.std_threshold is not None and std > self.std_threshold:
            return PolicyOutput(heading, std, dis, True, "std"), weight
        if (self.max_disagreement is not None and weight >= self.min_weight
                and dis > self.max_disagreement):
            return PolicyOutput(heading, std, dis, True, "disagreement"), weight
        return PolicyOutput(heading, std, dis, False), weight

    def confident(self, position: Any, margin: float = 0.5) -> bool:
        """Whether the skill knows the way at ``position`` with room to spare.

        Every gate that can ask must be at most ``margin`` times its threshold there
        (std and disagreement), and enough demonstrated points must be near to judge
        agreement. The session offers to take control back from a guiding user only
        where this holds, so the resumed skill does not ask again at once.
        """
        margin = check_fraction(margin, "margin")
        out, weight = self._evaluate(position)
        if out.uncertain:
            return False
        if self._gated_std and self.std_threshold is not None and (
                not out.std <= margin * self.std_threshold):
            return False
        return self.max_disagreement is None or (
            weight >= self.min_weight and out.disagreement <= margin * self.max_disagreement)

    def predict(self, X: Any) -> np.ndarray:
        """Headings (radians) at positions ``X`` (n, 2), batch."""
        self._check_fitted()
        m = np.asarray(self.regressor_.predict(as_array(X, "X", np.float64)))
        return np.arctan2(m[:, 1], m[:, 0])

    def predict_std(self, X: Any) -> np.ndarray:
        """Latent posterior std at positions ``X`` (n, 2); NaN without a GP."""
        self._check_fitted()
        X = as_array(X, "X", np.float64)
        if not self._is_gp:
            return np.full(X.shape[0], np.nan)
        return self.regressor_.predict(X, return_std=True)[1]

    def safe_distance(self, std: float) -> float:
        """How far (m) the robot may move from a point of latent std ``std``.

        Inverts the Lipschitz bound of the module docstring:
        ``s sqrt(2 (1 - exp(-d^2 / (2 l^2)))) <= threshold - std``. Infinite when the
        std gate is off; 0 when ``std`` already reaches the threshold.
        """
        if not self._gated_std:
            return float("inf")
        assert self.std_threshold is not None
        gap = self.std_threshold - std
        if gap <= 0:
            return 0.0
        c = 1.0 - (gap / self._s) ** 2 / 2.0
        if c <= 0:
            return float("inf")
        return self._l * float(np.sqrt(-2.0 * np.log(c)))

    # ------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: gates, the regressor (``to_dict`` + plugin name) and the data."""
        self._check_fitted()
        reg = self.regressor_
        if not callable(getattr(reg, "to_dict", None)):
            raise ValidationError("regressor", "a learner with to_dict()/from_dict()",
                                  type(reg).__name__)
        plugin = next((n for n in plugins.available("regressor")
                       if plugins.get_factory("regressor", n) is type(reg)), None)
        if plugin is None:
            raise ValidationError("regressor", "a class registered in bcicore.plugins "
                                  "(kind 'regressor')", type(reg).__name__)
        params = {k: v for k, v in self.get_params(deep=False).items() if k != "regressor"}
        params["ask_when_stuck"] = bool(params["ask_when_stuck"])
        return {"format": _FORMAT, "version": 1, "params": params,
                "regressor_plugin": plugin, "regressor": reg.to_dict(),
                "X": self.X_.tolist(), "U": self.U_.tolist(),
                "n_demonstrations": int(self.n_demonstrations_)}

    @classmethod
    def load_nbytes(cls, data: dict[str, Any]) -> int:
        """Memory :meth:`from_dict` will allocate: its regressor's (if it declares it)
        plus the demonstrated points, from the declared sizes (a skill store's cap)."""
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ValidationError("data", f"a dict with format {_FORMAT!r}", type(data))
        factory = plugins.get_factory("regressor", data["regressor_plugin"])
        need = getattr(factory, "load_nbytes", None)
        inner = int(need(data["regressor"])) if callable(need) else 0
        return inner + 64 * len(data["X"])

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HeadingPolicy:
        """Rebuild from :meth:`to_dict` (no pickle)."""
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ValidationError("data", f"a dict with format {_FORMAT!r}",
                                  data.get("format") if isinstance(data, dict) else data)
        factory = plugins.get_factory("regressor", data["regressor_plugin"])
        pol = cls(**data["params"])
        pol.regressor_ = factory.from_dict(data["regressor"])  # type: ignore[attr-defined]
        pol.regressor = clone(pol.regressor_)
        pol.X_ = np.asarray(data["X"], dtype=np.float64).reshape(-1, 2)
        pol.U_ = np.asarray(data["U"], dtype=np.float64).reshape(-1, 2)
        pol.n_demonstrations_ = int(data["n_demonstrations"])
        pol._prepare()
        return pol

    def __repr__(self) -> str:
        fitted = f", n={self.X_.shape[0]}" if hasattr(self, "X_") else ""
        reg = type(self.regressor_ if hasattr(self, "regressor_") else self.regressor)
        return (f"HeadingPolicy({reg.__name__}, std_threshold={self.std_threshold}, "
                f"max_disagreement={self.max_disagreement}{fitted})")


def policy_from_store(store: Any, skill: str, template: HeadingPolicy | None = None
                      ) -> HeadingPolicy:
    """Fit a policy on every stored demonstration of ``skill`` (X positions, Y headings).

    Raises
    ------
    ValidationError
        The skill has no demonstrations.
    """
    demos = store.demonstrations(skill) if skill in store else []
    if not demos:
        raise ValidationError("skill", "a skill with at least one stored demonstration",
                              f"{skill!r} with 0 demonstrations")
    rows = [np.column_stack([np.asarray(d.X, float).reshape(-1, 2),
                             np.asarray(d.Y, float).reshape(-1)]) for d in demos]
    pol = HeadingPolicy() if template is None else clone(template)
    return pol.fit(rows)


class SkillExecution:
    """Run a learned skill on a plant until the goal, a doubt, or a failure.

    Parameters
    ----------
    policy : HeadingPolicy
        Fitted skill.
    plant : HomePlant-like
        Needs ``position``, ``heading``, ``speed``, ``at_goal``, ``collisions``,
        ``steer(heading)``, ``apply("go"/"stop")`` and ``step(dt)``.
    control_period : float
        Seconds between policy queries (shortened near the std threshold, see
        :meth:`HeadingPolicy.safe_distance`).
    max_time : float
        Autonomous seconds before the run counts as failed (``"timeout"``).
    fail_on_collision : bool
        A new contact with a wall or furniture ends the run (``"collision"``).
    trace : bool
        Record the position after every physics step in :attr:`trace` (for tests; slower).
    stuck_time, min_progress, revisit_radius : float
        The robot is stuck when it moved less than ``min_progress`` metres (net) in the
        last ``stuck_time`` seconds, or came back within ``revisit_radius`` of where it
        was more than ``stuck_time`` seconds ago: a confident policy can still lead into
        a limit cycle (e.g. the mean of two demonstrated ways round a sofa points into
        the sofa and the avoidance turns the robot away, again and again). The run then
        ends as ``"uncertain"`` if the policy's ``ask_when_stuck`` is set (the user is
        asked, :attr:`reason` = ``"stuck"``), else fails as ``"stuck"``.
        ``stuck_time=None`` disables the check (then only ``max_time`` ends such a run).

    Attributes
    ----------
    status : str
        ``"running"``, ``"goal"``, ``"uncertain"``, ``"collision"``, ``"stuck"`` or
        ``"timeout"``.
    elapsed : float
        Autonomous seconds so far.
    last : PolicyOutput or None
        The last policy output.
    """

    PHYSICS_DT = 1.0 / 60.0

    def __init__(self, policy: HeadingPolicy, plant: Any, control_period: float = 0.5,
                 max_time: float = 300.0, fail_on_collision: bool = True,
                 trace: bool = False, stuck_time: float | None = 30.0,
                 min_progress: float = 0.75, revisit_radius: float = 0.3):
        policy._check_fitted()
        if not control_period > 0:
            raise ValidationError("control_period", "positive seconds", control_period)
        self.policy = policy
        self.plant = plant
        self.control_period = float(control_period)
        self.max_time = float(max_time)
        self.fail_on_collision = fail_on_collision
        self.status = "running"
        self.elapsed = 0.0
        self.last: PolicyOutput | None = None
        self.trace: list[np.ndarray] | None = [] if trace else None
        self.stuck_time = stuck_time
        self.min_progress = float(min_progress)
        self.revisit_radius = float(revisit_radius)
        self.reason: str | None = None
        self._all_t: list[float] = [0.0]
        self._all_p: list[np.ndarray] = [np.array(plant.position, dtype=float)]
        self._history: deque[tuple[float, np.ndarray]] = deque(
            [(0.0, np.array(plant.position, dtype=float))])
        self._collisions0 = int(plant.collisions)
        self._speed = float(getattr(plant, "speed", 0.25)) * _SPEED_MARGIN
        self._segment = 0  # physics steps left in the current control segment
        plant.apply("go")

    def _finish(self, status: str) -> str:
        self.status = status
        self._segment = 0
        self.plant.apply("stop")
        return status

    def _query(self) -> int:
        """Query the policy and steer; physics steps the new control segment may last."""
        plant = self.plant
        if plant.at_goal:
            self._finish("goal")
            return 0
        if self.elapsed >= self.max_time:
            self._finish("timeout")
            return 0
        out = self.policy.query(plant.position)
        self.last = out
        if out.uncertain:
            self.reason = out.reason
            self._finish("uncertain")
            return 0
        n = int(round(min(self.control_period, self.max_time - self.elapsed)
                      / self.PHYSICS_DT))
        n_safe = self.policy.safe_distance(out.std) / self._speed / self.PHYSICS_DT
        n = min(n, int(n_safe)) if np.isfinite(n_safe) else n
        if n < 1:
            # the std could reach the threshold within one physics step: stop and ask now
            self._finish("uncertain")
            return 0
        plant.steer(out.heading)
        return n

    def step(self, max_dt: float) -> float:
        """Advance at most ``max_dt`` seconds; returns the seconds used.

        A control segment (one policy query, then up to ``control_period`` seconds, less
        where the std bound says so) may span several calls: a call with a shorter
        ``max_dt`` continues the current segment, so the query rate does not depend on
        how the caller chunks time. Check :attr:`status` afterwards; it leaves
        ``"running"`` at the goal, on a doubt (the plant is stopped: raise the menu's
        ``"uncertain"`` interrupt), on a new collision, when stuck, or when ``max_time``
        is spent. Returns 0 only when the run ended (or ``max_dt`` is below one physics
        step).
        """
        if self.status != "running":
            return 0.0
        if self._segment == 0:
            self._segment = self._query()
            if self._segment == 0:
                return 0.0
        n = min(self._segment, int(round(max_dt / self.PHYSICS_DT)))
        if n < 1:
            return 0.0
        self._segment -= n
        plant = self.plant
        if self.trace is None:
            plant.step(n * self.PHYSICS_DT)
        else:
            for _ in range(n):
                plant.step(self.PHYSICS_DT)
                self.trace.append(np.array(plant.position, dtype=float))
        dt = n * self.PHYSICS_DT
        self.elapsed += dt
        if self.fail_on_collision and int(plant.collisions) > self._collisions0:
            self._finish("collision")
        elif plant.at_goal:
            self._finish("goal")
        elif self.stuck_time is not None and self._stuck(np.array(plant.position)):
            self.reason = "stuck"
            self._finish("uncertain" if getattr(self.policy, "ask_when_stuck", False)
                         else "stuck")
        return dt

    def _stuck(self, pos: np.ndarray) -> bool:
        hist = self._history
        hist.append((self.elapsed, pos))
        assert self.stuck_time is not None
        while len(hist) > 2 and self.elapsed - hist[1][0] >= self.stuck_time:
            hist.popleft()
        t_old, p_old = hist[0]
        if (self.elapsed - t_old >= self.stuck_time
                and float(np.hypot(*(pos - p_old))) < self.min_progress):
            return True
        # a loop: back where it was long ago
        old = np.searchsorted(self._all_t, self.elapsed - self.stuck_time, side="right")
        self._all_t.append(self.elapsed)
        self._all_p.append(pos)
        if old == 0:
            return False
        past = np.asarray(self._all_p[:old])
        return bool((((past - pos) ** 2).sum(axis=1) < self.revisit_radius ** 2).any())

    def run(self) -> str:
        """Step until the status leaves ``"running"``; returns it."""
        while self.status == "running":
            self.step(self.control_period)
        return self.status
