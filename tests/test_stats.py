"""The interval estimators of agents.evaluation.stats against closed forms and known cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.evaluation import stats


def test_iqm_of_known_samples() -> None:
    assert stats.iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats.iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)  # cuts one per side
    assert stats.iqm([7.0]) == 7.0
    # One failed (inf) run of eight is cut, not averaged in.
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, math.inf]) == pytest.approx(4.5)
    with pytest.raises(ValueError, match="empty"):
        stats.iqm([])


def test_probability_of_improvement_closed_forms() -> None:
    better = {0: [1.0, 2.0], 1: [0.1, 0.2, 0.3]}
    worse = {0: [3.0, 4.0, 5.0], 1: [0.5]}
    assert stats.probability_of_improvement(better, worse) == 1.0
    assert stats.probability_of_improvement(worse, better) == 0.0
    assert stats.probability_of_improvement(better, better) == 0.5  # identical samples
    # Half the pairs win on one task, all on the other: (0.5 + 1) / 2.
    assert stats.probability_of_improvement({0: [1, 3], 1: [0]}, {0: [2], 1: [1]}) == 0.75


def test_bootstrap_ci_covers_the_mean_of_normal_samples() -> None:
    # The percentile interval of the mean of n = 40 normal draws covers the true
    # mean in about 95 % of repetitions.
    rng = np.random.default_rng(1)
    hits, reps = 0, 200
    for r in range(reps):
        x = rng.normal(2.0, 1.0, 40)
        lo, hi = stats.stratified_bootstrap_ci({0: x}, np.mean, seed=r, n_resamples=400)
        hits += lo <= 2.0 <= hi
    assert 0.89 <= hits / reps <= 0.99


def test_bootstrap_is_stratified_and_seeded() -> None:
    scores = {0: [1.0, 1.1, 0.9, 1.05], 1: [10.0, 10.2, 9.8, 10.1]}
    a = stats.stratified_bootstrap_ci(scores, np.mean, seed=3)
    assert a == stats.stratified_bootstrap_ci(scores, np.mean, seed=3)
    # Every resample keeps four runs of each task: the pooled mean stays near 5.5.
    assert 5.3 < a[0] < 5.5 < a[1] < 5.7
    assert stats.stratified_bootstrap_ci({0: [2.0], 1: [3.0]}) == (2.5, 2.5)


def test_summary_reports_iqm_interval_and_improvement() -> None:
    rng = np.random.default_rng(0)
    method = {t: rng.normal(0.8, 0.05, 10) for t in range(3)}
    base = {t: rng.normal(1.0, 0.05, 10) for t in range(3)}
    out = stats.summary(method, base, n_resamples=300)
    assert out["ci_low"] <= out["iqm"] <= out["ci_high"] and out["n_scores"] == 30
    assert out["prob_improvement"] > 0.95 and out["poi_ci_low"] <= out["prob_improvement"]
    assert "prob_improvement" not in stats.summary(method, n_resamples=100)


def test_a_task_with_one_score_is_held_fixed_not_refused() -> None:
    # scipy's bootstrap refuses a one-observation sample; one value resampled with replacement
    # is that value, so the task enters every resample unchanged (here: the evaluation of a
    # single seed with one episode at one speed and several at the others)
    from agents.evaluation.stats import iqm, stratified_bootstrap_ci, summary

    rng = np.random.default_rng(3)
    method = {0.5: rng.normal(1.0, 0.1, 6), 0.6: [2.0], 0.7: rng.normal(3.0, 0.2, 4)}
    baseline = {0.5: rng.normal(1.1, 0.1, 6), 0.6: [1.9], 0.7: rng.normal(3.1, 0.2, 4)}
    out = summary(method, baseline, n_resamples=400)
    pooled = np.concatenate([np.ravel(v) for v in method.values()])
    assert out["ci_low"] <= out["iqm"] <= out["ci_high"]
    assert pooled.min() <= out["ci_low"] < out["ci_high"] <= pooled.max()
    assert out["poi_ci_low"] <= out["prob_improvement"] <= out["poi_ci_high"]
    assert out["poi_ci_low"] < out["poi_ci_high"]  # the other tasks still vary
    # the vectorised IQM and the generic statistic path broadcast the fixed task alike
    generic = stratified_bootstrap_ci(method, statistic=lambda x: iqm(x), n_resamples=400)
    assert generic == stratified_bootstrap_ci(method, n_resamples=400)
    # every task with one score: no resampling at all, the interval is the point
    single = summary({0.5: [1.0], 0.6: [2.0]}, {0.5: [1.5], 0.6: [1.5]})
    assert single["ci_low"] == single["ci_high"] == single["iqm"]
    assert single["poi_ci_low"] == single["poi_ci_high"] == single["prob_improvement"] == 0.5


def test_runs_equal_but_for_the_seed_are_pooled_imitation_sections_included(tmp_path) -> None:
    # agents.imitate records the seed twice (top level and its imitation section): still one
    # configuration; another value anywhere else makes another configuration
    import yaml

    from agents.evaluation.comparison import group_runs

    def run(name, seed, iterations=3):
        d = tmp_path / name
        d.mkdir()
        cfg = {"seed": seed, "algo": "ppo", "imitation": {"iterations": iterations, "seed": seed}}
        (d / "config.yaml").write_text(yaml.safe_dump(cfg))
        return str(d)

    runs = [run("dagger_s0", 0), run("dagger_s1", 1), run("other_s2", 2, iterations=5)]
    assert group_runs(runs) == {"dagger (2 seeds)": runs[:2]}
