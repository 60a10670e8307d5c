"""Studies I and II of the hierarchical SSVEP seed as batchable functions, and statistics.

:func:`study1_user` and :func:`study2_user` run one simulated user through a study
(Chung et al., IJCAI 2011, Sec. 5) with any selector: ``make_selector(seed, day=1)``
builds user ``seed``'s selector for a day's session (default:
:class:`bcicore.interface.selectors.SimulatedSelector`, the accuracy model; the
stream-driven users of :class:`bcicore.simulate.stream_users.StreamUsers` plug in the same
way). A selector that says how long its selections take (``expected_selection_time``,
e.g. a stream selector's calibration latency) sets the time the simulated user
anticipates when it steers; otherwise ``selection_time`` does. :func:`run_batch` runs
many users through joblib (any backend, e.g. dask.distributed).

Statistics count every trial: a failed trial is charged the trial timeout on both time
metrics (it did not arrive within the time allowed) and its selections as counted when
it ended; a user who never stored a demonstration has a hierarchical trial that fails
(``"no_skill"``) at the timeout. :func:`summarize` reports mean, median, std and a
bootstrap 95 % confidence interval of each metric (:func:`bootstrap_ci`, percentile
method, Efron & Tibshirani 1993, ch. 13; resampling users, so trials of one user stay
together), :func:`mean_difference` the CI of a difference between two modes or learners.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from bcicore.errors import ValidationError
from bcicore.interface.selectors import SimulatedSelector
from bcicore.skills import SkillStore

from .plants._rooms import Room
from .policies import HeadingPolicy
from .session import Session, TrialResult
from .user import SimulatedUser

__all__ = [
    "bootstrap_ci",
    "mean_difference",
    "charged",
    "summarize",
    "study1_user",
    "study2_user",
    "study_policy",
    "run_batch",
    "selector_stats",
    "TIME_METRICS",
]

#: Metrics charged at the timeout when a trial failed.
TIME_METRICS = ("task_time", "nav_time")


# ---------------------------------------------------------------------------------------
# Statistics


def bootstrap_ci(values: Any, statistic: Callable[[np.ndarray], float] = np.mean,
                 n_boot: int = 2000, confidence: float = 0.95,
                 random_state: int | np.random.Generator | None = 0,
                 groups: Any = None) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of ``statistic(values)``.

    Parameters
    ----------
    values : array (n,)
        One value per trial.
    statistic : callable
        Applied to a resample (default the mean).
    n_boot : int
        Resamples.
    confidence : float
        Coverage of the interval (0.95: the 2.5 and 97.5 percentiles).
    random_state : int, Generator or None
        Seed of the resampling (seeded by default: the same data give the same CI).
    groups : array (n,) or None
        Cluster labels (e.g. the user of each trial): whole clusters are resampled, so
        correlated trials of one user count once (cluster bootstrap).

    Returns
    -------
    (low, high) : floats
        NaN for empty input.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 0:
        return float("nan"), float("nan")
    if not 0.0 < confidence < 1.0:
        raise ValidationError("confidence", "a probability in (0, 1)", confidence)
    rng = np.random.default_rng(random_state)
    if groups is None and statistic is np.mean:
        stats = v[rng.integers(0, v.size, (int(n_boot), v.size))].mean(axis=1)
    elif groups is None:
        stats = np.array([statistic(v[rng.integers(0, v.size, v.size)])
                          for _ in range(int(n_boot))])
    else:
        g = np.asarray(groups).reshape(-1)
        if g.shape != v.shape:
            raise ValidationError("groups", f"one label per value ({v.size})", g.shape)
        members = [np.flatnonzero(g == u) for u in np.unique(g)]
        stats = np.empty(int(n_boot))
        for b in range(int(n_boot)):
            pick = rng.integers(0, len(members), len(members))
            stats[b] = statistic(v[np.concatenate([members[i] for i in pick])])
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(stats, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def mean_difference(a: Any, b: Any, paired: bool = False, n_boot: int = 2000,
                    random_state: int | None = 0) -> dict[str, Any]:
    """``mean(a) - mean(b)`` with its bootstrap 95 % CI.

    ``paired=True``: ``a[i]`` and ``b[i]`` belong to one user (resample users, keep
    pairs); else the two samples are resampled independently.
    """
    a = np.asarray(a, dtype=float).reshape(-1)
    b = np.asarray(b, dtype=float).reshape(-1)
    rng = np.random.default_rng(random_state)
    if paired:
        if a.shape != b.shape:
            raise ValidationError("b", f"as many values as a ({a.size}) for a paired "
                                  "difference", b.size)
        lo, hi = bootstrap_ci(a - b, n_boot=n_boot, random_state=rng)
    else:
        diffs = (a[rng.integers(0, a.size, (int(n_boot), a.size))].mean(axis=1)
                 - b[rng.integers(0, b.size, (int(n_boot), b.size))].mean(axis=1))
        lo, hi = (float(q) for q in np.quantile(diffs, [0.025, 0.975]))
    diff = float(a.mean() - b.mean())
    return {"difference": diff, "ci95": [lo, hi], "excludes_zero": bool(lo > 0 or hi < 0),
            "paired": paired}


def _get(t: Any, k: str) -> Any:
    return t[k] if isinstance(t, Mapping) else getattr(t, k)


def charged(trial: Any, key: str, timeout: float) -> float:
    """The value of metric ``key`` of a trial, a failed one charged at the timeout."""
    if key in TIME_METRICS and not _get(trial, "success"):
        return float(timeout)
    return float(_get(trial, key))


def summarize(results: Sequence[Any], keys: Sequence[str] = (
        "selections", "task_time", "nav_time"), timeout: float = 600.0,
        groups: Sequence[Any] | None = None, n_boot: int = 2000) -> dict[str, Any]:
    """Statistics of every trial (failures included, see the module docstring).

    ``results`` are :class:`TrialResult` objects or their metrics dicts. Returns
    ``{key: {"mean", "median", "std", "min", "max", "ci95"}, "success_rate",
    "success_ci95", "n", "failures", "false_selections_per_min_watching",
    "mistaken_saves"}``; std with ddof = 1, ``ci95`` the bootstrap CI of the mean
    (clusters = ``groups`` when given, e.g. the user of each trial).
    """
    out: dict[str, Any] = {"n": len(results)}
    for k in keys:
        v = np.array([charged(t, k, timeout) for t in results], dtype=float)
        if v.size == 0:
            out[k] = {s: float("nan") for s in ("mean", "median", "std", "min", "max")}
            out[k]["ci95"] = [float("nan"), float("nan")]
            continue
        out[k] = {"mean": float(v.mean()), "median": float(np.median(v)),
                  "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                  "min": float(v.min()), "max": float(v.max()),
                  "ci95": list(bootstrap_ci(v, groups=groups, n_boot=n_boot))}
    ok = np.array([bool(_get(t, "success")) for t in results], dtype=float)
    out["success_rate"] = float(ok.mean()) if ok.size else float("nan")
    out["success_ci95"] = list(bootstrap_ci(ok, groups=groups, n_boot=n_boot))
    fails: dict[str, int] = {}
    for t in results:
        f = _get(t, "failure")
        if f is not None:
            fails[str(f)] = fails.get(str(f), 0) + 1
    out["failures"] = fails
    watch = sum(float(_get(t, "watch_time")) for t in results)
    false = sum(int(_get(t, "false_selections")) for t in results)
    out["false_selections"] = false
    out["false_selections_per_min_watching"] = false / (watch / 60.0) if watch > 0 else 0.0
    out["mistaken_saves"] = sum(int(_get(t, "mistaken_saves")) for t in results)
    return out


# ---------------------------------------------------------------------------------------
# The two studies, one user per call


def _selector(accuracy: float, selection_time: float, seed: int,
              make_selector: Callable[..., Any] | None, day: int = 1) -> tuple[Any, float]:
    """User ``seed``'s selector on ``day`` and the selection time the user anticipates."""
    if make_selector is not None:
        sel = make_selector(seed, day=day)
    else:  # the accuracy model: a new random stream per day
        sel = SimulatedSelector(accuracy, selection_time,
                                random_state=seed + 10_000 * (day - 1))
    expected = getattr(sel, "expected_selection_time", None)
    return sel, float(expected) if expected is not None else float(selection_time)


def selector_stats(selector: Any) -> dict[str, Any]:
    """What a stream-driven selector measured over a session (empty for other selectors).

    ``time`` and ``blank_time`` (s of EEG streamed; of it, stimuli paused after
    selections), ``selections``, ``errors`` (another option than the attended one),
    ``false`` (while nothing was attended), ``offscreen`` (dropped), and the ``user``
    description of :class:`bcicore.simulate.stream_users.StreamUsers`.
    """
    if not hasattr(selector, "n_selections") or not hasattr(selector, "time"):
        return {}
    out = {"time": float(selector.time), "blank_time": float(getattr(selector, "blank_time", 0.0)),
           "selections": int(selector.n_selections), "errors": int(selector.n_errors),
           "false": int(selector.n_false), "offscreen": int(getattr(selector, "n_offscreen", 0)),
           "timeouts": int(getattr(selector, "n_timeouts", 0)),
           "held_back": int(getattr(selector, "n_held_back", 0))}
    if getattr(selector, "expected_selection_time", None) is not None:
        out["expected_selection_time"] = float(selector.expected_selection_time)
    user = getattr(selector, "user", None)
    if user is not None:
        out["user"] = user
    return out


def _no_skill_trial(mode: str, start: str, timeout: float) -> dict[str, Any]:
    """A hierarchical trial of a user without a skill: a failure at the timeout."""
    keys = ("selections", "low_level_selections", "post_selections", "no_decisions",
            "errors", "false_selections", "interrupts", "lights_autonomous", "collisions",
            "mistaken_saves")
    out: dict[str, Any] = {"mode": mode, "start": start, "success": False,
                           "failure": "no_skill", **{k: 0 for k in keys}}
    out.update({"task_time": timeout, "nav_time": 0.0, "auto_time": 0.0,
                "guided_time": 0.0, "watch_time": 0.0, "path_length": 0.0,
                "shortest_path": float("nan")})
    return out


def study_policy(learner: str = "gp") -> HeadingPolicy:
    """The skill template of a learner: ``"gp"`` (uncertainty-aware) or ``"grnn"``.

    GP: isotropic SE kernel, noise sd 0.1, the default gates. GRNN (Matlab ``newgrnn``,
    the seed's "RBF network"): no uncertainty, so it never asks.
    """
    from bcicore.learners import GRNN, GaussianProcess

    if learner == "gp":
        return HeadingPolicy(GaussianProcess(length_scale=0.6, noise_std=0.1))
    if learner == "grnn":
        return HeadingPolicy(GRNN(spread=0.6), std_threshold=None, max_disagreement=None,
                             ask_when_stuck=False)
    raise ValidationError("learner", "'gp' or 'grnn'", learner)


def _train(sess: Session, start: str, task: str | None, selection_time: float,
           attempts: int, user_params: Mapping[str, Any],
           **meta: Any) -> tuple[list[TrialResult], str | None]:
    """Low-level demonstrations from ``start`` until one is stored (at most ``attempts``)."""
    trials: list[TrialResult] = []
    for _ in range(attempts):
        t = sess.run_trial(SimulatedUser("low_level", task=task, save=True,
                                         selection_time=selection_time,
                                         **user_params),
                           start,
                           restart_on_discard=True, **meta)
        trials.append(t)
        if task is None and sess.menu.tasks:
            task = sess.menu.tasks[0]
        if t.saved_demo is not None and t.success:
            break
    return trials, task


def study1_user(seed: int, n_train: int = 3, n_test: int = 1, accuracy: float = 0.775,
                selection_time: float = 4.0, make_selector: Callable[[int], Any] | None = None,
                policy: HeadingPolicy | None = None, keep_trajectories: bool = False,
                plant_params: Mapping[str, Any] | None = None,
                max_trial_time: float = 600.0,
                user_params: Mapping[str, Any] | None = None,
                session_params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Study I for one simulated user: train by demonstration, then test both modes.

    ``n_train`` low-level demonstrations from S1 (a run that did not end in the goal is
    repeated from S1, at most ``5 * n_train`` runs in all), then ``n_test`` low-level
    trials (not saved) and ``n_test`` hierarchical trials (the learned skill; the user
    guides when asked, guidance saved). ``user_params`` go to every
    :class:`SimulatedUser` (e.g. ``{"stop_margin": 0.2}``); every trial of the user shares
    one memory of its steering latencies (``latencies``), so the user learns its BCI's
    timing over the study; ``session_params`` go to the :class:`Session` (e.g.
    ``{"handback_dwell": None}``: the seed's guidance to the goal). Returns per-trial
    metrics (and the trajectories if asked).
    """
    # one memory of its own steering latencies per user, carried across its trials
    up = {"latencies": [], **dict(user_params or {})}
    room = Room.study1()
    selector, selection_time = _selector(accuracy, selection_time, seed, make_selector)
    sess = Session(room, selector, policy=policy, plant_params=plant_params,
                   random_state=seed, max_trial_time=max_trial_time,
                   **dict(session_params or {}))
    train: list[TrialResult] = []
    task = None
    budget = 5 * n_train
    while budget > 0 and (task is None or sess.store.n_demonstrations(task) < n_train):
        got, task = _train(sess, "S1", task, selection_time, budget, up, phase="train")
        train += got
        budget -= len(got)
    low = [sess.run_trial(SimulatedUser("low_level", save=False,
                                        selection_time=selection_time, **up), "S1")
           for _ in range(n_test)]
    hier: list[TrialResult] = []
    hier_metrics: list[dict[str, Any]] = []
    for _ in range(n_test):
        if task is None:
            hier_metrics.append(_no_skill_trial("hierarchical", "S1", max_trial_time))
            continue
        t = sess.run_trial(SimulatedUser("hierarchical", task=task, save=True,
                                         selection_time=selection_time, **up), "S1")
        hier.append(t)
        hier_metrics.append(t.metrics())
    out: dict[str, Any] = {"seed": seed, "task": task,
                           "train": [t.metrics() for t in train],
                           "low_level": [t.metrics() for t in low],
                           "hierarchical": hier_metrics,
                           "selection_time": selection_time,
                           "selector": selector_stats(selector)}
    if keep_trajectories:
        out["trajectories"] = {
            "train": [t.saved_demo.tolist() for t in train if t.saved_demo is not None],
            "low_level": [t.trajectory.tolist() for t in low],
            "hierarchical": [t.trajectory.tolist() for t in hier]}
    return out


def study2_user(seed: int, learner: str = "gp", accuracy: float = 0.775,
                selection_time: float = 4.0, make_selector: Callable[[int], Any] | None = None,
                policy: HeadingPolicy | None = None, store_path: str = ":memory:",
                lights: Mapping[str, bool] | None = None, keep_trajectories: bool = False,
                plant_params: Mapping[str, Any] | None = None,
                max_trial_time: float = 600.0,
                user_params: Mapping[str, Any] | None = None,
                session_params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Study II for one simulated user and one learner (``"gp"`` or ``"grnn"``).

    Day 1: train from S1, test from S2, train S3, test S4, train S5, test S6 (each test
    run hierarchical, guidance saved; a training run that did not end in the goal is
    repeated, at most 5 times). Day 2: a new session whose skill is loaded from the
    store, tested from S1-S6. While the skill drives, the user switches the lights
    (``lights``, default both on). ``user_params`` go to every :class:`SimulatedUser`,
    ``session_params`` to both days' :class:`Session`.
    """
    up = {"latencies": [], **dict(user_params or {})}
    policy = study_policy(learner) if policy is None else policy
    room = Room.study2()
    lights = {"left": True, "right": True} if lights is None else dict(lights)
    store = SkillStore(store_path)
    selector, selection_time = _selector(accuracy, selection_time, seed, make_selector)
    sess = Session(room, selector, store=store, policy=policy, plant_params=plant_params,
                   random_state=seed, max_trial_time=max_trial_time,
                   **dict(session_params or {}))

    def test(session: Session, start: str, day: int) -> dict[str, Any]:
        if task is None:
            return {"phase": "test", **_no_skill_trial("hierarchical", start,
                                                        max_trial_time)}
        t = session.run_trial(SimulatedUser("hierarchical", task=task, save=True,
                                            lights=lights, selection_time=selection_time, **up),
                              start, day=day)
        if keep_trajectories:
            paths.append(t.trajectory.tolist())
        return {"phase": "test", **t.metrics()}

    paths: list[list[list[float]]] = []
    day1: list[dict[str, Any]] = []
    task = None
    for train_start, test_start in (("S1", "S2"), ("S3", "S4"), ("S5", "S6")):
        got, task = _train(sess, train_start, task, selection_time, 5, up, day=1)
        day1 += [{"phase": "train", **t.metrics()} for t in got]
        day1.append(test(sess, test_start, 1))
    paths.clear()
    selector2, selection_time = _selector(accuracy, selection_time, seed, make_selector,
                                          day=2)
    sess2 = Session(room, selector2, store=store, policy=policy, plant_params=plant_params,
                    random_state=seed + 10_000, max_trial_time=max_trial_time,
                    **dict(session_params or {}))
    day2 = [test(sess2, start, 2) for start in ("S1", "S2", "S3", "S4", "S5", "S6")]
    store.close()
    out: dict[str, Any] = {"seed": seed, "learner": learner, "task": task, "day1": day1,
                           "day2": day2, "selection_time": selection_time,
                           "selector": {"day1": selector_stats(selector),
                                        "day2": selector_stats(selector2)}}
    if keep_trajectories:
        out["trajectories"] = {"day2": paths}
    return out


def run_batch(func: Callable[..., Any], seeds: Iterable[int], n_jobs: int = 1,
              progress: bool = True, desc: str | None = None, **kwargs: Any) -> list[Any]:
    """``[func(seed, **kwargs) for seed in seeds]`` in parallel with joblib and tqdm.

    Only a module-level function and picklable arguments travel, so any joblib backend
    works, e.g. on a dask.distributed cluster::

        from dask.distributed import Client
        import joblib
        client = Client("tcp://scheduler:8786")   # or LocalCluster()
        with joblib.parallel_backend("dask"):
            results = run_batch(study1_user, range(100), n_jobs=-1)

    Results come back in the order of ``seeds``.
    """
    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    seeds = list(seeds)
    par = Parallel(n_jobs=n_jobs, return_as="generator")
    gen = par(delayed(func)(s, **kwargs) for s in seeds)
    out = []
    for res in tqdm(gen, total=len(seeds), desc=desc or getattr(func, "__name__", "batch"),
                    disable=not progress):
        out.append(res)
    return out
