"""Interval estimates over seeds and episodes (Agarwal et al. 2021, "statistical precipice").

Scores are grouped by task (here: a flow speed, or a (condition, speed)
pair): ``scores[task]`` is a 1-D array of one score per run of that task (a
training seed x an evaluation episode). Lower is better throughout (an RMS
amplitude, or its ratio to a reference). The estimators:

- ``iqm``: the interquartile mean of all scores pooled, the mean of the
  middle 50 % (``scipy.stats.trim_mean(x, 0.25)``): robust to an outlying
  run, more efficient than the median;
- ``stratified_bootstrap_ci``: a percentile bootstrap interval of a
  statistic, resampling the runs of each task with replacement,
  independently per task (stratified: every resample keeps every task and
  its number of runs), via ``scipy.stats.bootstrap``; seeded;
- ``probability_of_improvement``: ``P(X < Y)`` averaged over tasks, ``X`` a
  score of the method and ``Y`` one of the baseline on the same task, ties
  counting one half (the Mann-Whitney U statistic over ``n m`` pairs).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps

#: Bootstrap resamples and confidence level of the reported intervals.
N_RESAMPLES = 2000
CONFIDENCE = 0.95


def iqm(x: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean of the scores between the 25th and 75th percentile.

    ``scipy.stats.trim_mean(x, 0.25)`` (cuts ``floor(0.25 n)`` scores at each
    end). ``inf`` scores (failed episodes) are ranked last, so up to a quarter
    of them do not make the IQM infinite.
    """
    a = np.asarray(x, dtype=float).ravel()
    if a.size == 0:
        raise ValueError("iqm of an empty sample")
    return float(sps.trim_mean(np.sort(a), 0.25))


def _iqm_axis(*xs: np.ndarray, axis: int = -1) -> np.ndarray:
    """``iqm`` of the pooled samples along the last axis (for the vectorised bootstrap)."""
    x = np.sort(np.concatenate(xs, axis=-1), axis=-1)
    return np.asarray(sps.trim_mean(x, 0.25, axis=-1))


def _poi_axis(n: int) -> Callable[..., np.ndarray]:
    """``probability_of_improvement`` of the first ``n`` samples over the last ``n``, vectorised."""

    def poi(*xs: np.ndarray, axis: int = -1) -> np.ndarray:
        per_task = []
        for x, y in zip(xs[:n], xs[n:], strict=True):
            x, y = x[..., :, None], y[..., None, :]
            per_task.append(np.mean((x < y) + 0.5 * (x == y), axis=(-2, -1)))
        return np.mean(per_task, axis=0)

    return poi


def _bootstrap(
    samples: tuple[np.ndarray, ...],
    statistic: Callable[..., np.ndarray],
    seed: int,
    n_resamples: int,
    confidence: float,
) -> tuple[float, float]:
    """``scipy.stats.bootstrap`` of ``statistic(*samples)``, a single-score sample held fixed.

    SciPy refuses a sample of one observation; resampling one value with replacement always
    returns it, so the sample is passed to ``statistic`` unchanged (broadcast to the resamples'
    shape) and only the others are resampled: the same distribution.
    """
    varying = [i for i, a in enumerate(samples) if a.size > 1]
    if not varying:
        point = float(statistic(*samples))
        return point, point

    def stat(*xs: np.ndarray, axis: int = -1) -> np.ndarray:
        lead = xs[0].shape[:-1]
        full = [np.broadcast_to(a, (*lead, a.size)) for a in samples]
        for i, x in zip(varying, xs, strict=True):
            full[i] = x
        return statistic(*full, axis=-1)

    res = sps.bootstrap(tuple(samples[i] for i in varying), stat, vectorized=True,
                        n_resamples=n_resamples, confidence_level=confidence,
                        method="percentile", batch=500,
                        random_state=np.random.default_rng(seed))  # fmt: skip
    lo, hi = res.confidence_interval
    return float(lo), float(hi)


def _tasks(scores: Mapping[Any, Sequence[float]]) -> list[np.ndarray]:
    arrays = [np.asarray(v, dtype=float).ravel() for v in scores.values()]
    if not arrays or any(a.size == 0 for a in arrays):
        raise ValueError("every task needs at least one score")
    return arrays


def stratified_bootstrap_ci(
    scores: Mapping[Any, Sequence[float]],
    statistic: Callable[[np.ndarray], float] = iqm,
    seed: int = 0,
    n_resamples: int = N_RESAMPLES,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` of the pooled scores, stratified by task.

    A task with a single run contributes that run to every resample; if no
    task has two runs the interval is the point estimate.
    """
    arrays = _tasks(scores)

    def pooled(*xs: np.ndarray, axis: int = -1) -> np.ndarray:
        x = np.concatenate(xs, axis=-1)
        if x.ndim == 1:
            return np.asarray(statistic(x))
        return np.array([statistic(row) for row in x.reshape(-1, x.shape[-1])]).reshape(
            x.shape[:-1]
        )

    return _bootstrap(
        tuple(arrays), _iqm_axis if statistic is iqm else pooled, seed, n_resamples, confidence
    )


def probability_of_improvement(
    method: Mapping[Any, Sequence[float]], baseline: Mapping[Any, Sequence[float]]
) -> float:
    """``P(X < Y)`` averaged over the tasks of ``method`` (lower scores are better).

    Per task, the fraction of pairs (method run, baseline run) where the
    method scores lower, ties counting 1/2. ``baseline`` must have every task.
    """
    out = []
    for task, xs in method.items():
        x = np.asarray(xs, dtype=float).ravel()[:, None]
        y = np.asarray(baseline[task], dtype=float).ravel()[None, :]
        out.append(float(np.mean((x < y) + 0.5 * (x == y))))
    if not out:
        raise ValueError("no tasks")
    return float(np.mean(out))


def summary(
    method: Mapping[Any, Sequence[float]],
    baseline: Mapping[Any, Sequence[float]] | None = None,
    seed: int = 0,
    n_resamples: int = N_RESAMPLES,
) -> dict[str, Any]:
    """IQM, its 95 % stratified-bootstrap interval and, with a baseline, P(improvement).

    Returns ``{"iqm", "ci_low", "ci_high", "n_tasks", "n_scores"}`` (plus
    ``"prob_improvement"`` and its interval ``"poi_ci_low"``, ``"poi_ci_high"``
    when a baseline is given: a bootstrap of method and baseline runs, each
    stratified by task).
    """
    arrays = _tasks(method)
    lo, hi = stratified_bootstrap_ci(method, seed=seed, n_resamples=n_resamples)
    out: dict[str, Any] = {
        "iqm": iqm(np.concatenate(arrays)),
        "ci_low": lo,
        "ci_high": hi,
        "n_tasks": len(arrays),
        "n_scores": int(sum(a.size for a in arrays)),
    }
    if baseline is not None:
        keys = list(method)
        out["prob_improvement"] = probability_of_improvement(method, baseline)
        samples = tuple(np.asarray(method[k], float).ravel() for k in keys) + tuple(
            np.asarray(baseline[k], float).ravel() for k in keys
        )
        out["poi_ci_low"], out["poi_ci_high"] = _bootstrap(
            samples, _poi_axis(len(keys)), seed + 1, n_resamples, CONFIDENCE
        )
    return out
