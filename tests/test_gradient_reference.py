"""``optimal-gradient`` (``agents.references.gradient``): FD gradient, monotone search, replay."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation.rollout import EvalSettings, rollout
from agents.evaluation.tuning import lookup
from agents.references.cache import ReferenceCache
from agents.references.gradient import GradientSettings, OptimalGradient, optimise_gradient
from agents.references.lockstep import WindowCost, perturbed
from agents.references.mpc import MPC, MPCSettings
from agents.references.optimal import Optimal, OptimalSettings
from agents.registry import make_controller
from vivenv.vector import BeamTMDVecEnv

#: A short episode: 40 steps, the last 20 scored, the last 30 optimised.
TINY = EvalSettings(speeds=(0.8, 1.2), episodes=1, warmup=2.0, n_steps=40, skip=20)
FAST = GradientSettings(lead=10, evaluations=6, screen=3, block=8)


@pytest.fixture(scope="module")
def law():
    values = lookup(EvalSettings(), log=lambda _: None)
    return make_controller("groundhook-hybrid-scheduled", values)


@pytest.fixture(scope="module")
def episodes(law):
    """The evaluated env of ``TINY`` and its copies' states after the warm-up."""
    kw = {**law.env_kwargs, "warmup": TINY.warmup}
    venv = BeamTMDVecEnv(2, seed=0, flow_speed=list(TINY.speeds), **kw)
    venv.reset()
    return venv, [venv.get_state(i) for i in range(2)]


def test_forward_difference_matches_central(episodes) -> None:
    """At an interior point, every coordinate: forward (h = 1e-5) vs central (h = 1e-3).

    The central difference's error is O(h**2) (~1e-6 relative here), the forward
    one's O(h) (~1e-5): agreement to 1e-3 checks the batched perturbation
    bookkeeping (which copy moves which step, block starts, float32 steps).
    """
    venv, states = episodes
    wc = WindowCost(venv, TINY, start=10, block=8, step=1e-5)
    try:
        x = np.random.default_rng(0).uniform(-0.9, 0.9, (2, 30)).astype(np.float32)
        f, g = wc.value_and_grad(states, x)
        assert np.allclose(f, wc.value(states, x), rtol=0, atol=0)
        h = np.float32(1e-3)
        up = np.repeat(x[:, None], 30, axis=1)  # (episode, coordinate, step)
        down = up.copy()
        idx = np.arange(30)
        up[:, idx, idx] += h
        down[:, idx, idx] -= h
        pts = np.concatenate([up, down], axis=1).reshape(-1, 30)
        val = wc.value([s for s in states for _ in range(60)], pts).reshape(2, 2, 30)
        width = up[:, idx, idx].astype(float) - down[:, idx, idx].astype(float)
        central = (val[:, 0] - val[:, 1]) / width
    finally:
        wc.close()
    assert np.all(np.abs(central) > 0)  # every action moves the window cost
    np.testing.assert_allclose(g, central, rtol=1e-3, atol=0)


def test_perturbation_stays_in_the_bounds() -> None:
    a = np.array([-1.0, 0.0, 1.0, 1.0 - 1e-6], np.float32)
    moved = perturbed(a, 1e-5)
    assert np.all(moved != a) and np.all(np.abs(moved) <= 1.0)
    assert moved.dtype == np.float32 and moved[2] < 1.0 and moved[0] > -1.0


def test_search_is_monotone_and_deterministic(law, episodes) -> None:
    """Never worse than any start; the same inputs give the same history bit for bit."""
    venv, states = episodes
    noise = np.random.default_rng(1).uniform(-1, 1, (2, TINY.n_steps)).astype(np.float32)
    runs = [optimise_gradient(states, venv, law, TINY, FAST, {"noise": noise}) for _ in range(2)]
    a, b = runs
    assert np.array_equal(a.history, b.history) and np.array_equal(a.cost, b.cost)
    assert a.starts == ("law", "noise")
    assert np.all(a.cost <= a.start_cost.min(axis=1))
    assert np.all(a.cost < a.start_cost.min(axis=1))  # the search finds something
    # The reported cost is the history's: evaluated again from the episode's start
    # (summed in another order, hence not bit for bit).
    wc = WindowCost(venv, TINY, start=0, block=8, step=1e-5)
    try:
        np.testing.assert_allclose(wc.value(states, a.history), a.cost, rtol=1e-12, atol=0)
    finally:
        wc.close()
    assert not a.interrupted and a.trail_cost.shape[1] == 2
    assert np.all(np.diff(a.trail_cost, axis=0) <= 0)  # best so far never rises
    assert a.trail_evals[-1].max() <= FAST.screen + FAST.evaluations


def test_interrupt_keeps_the_best_so_far(law, episodes) -> None:
    venv, states = episodes
    seen: list[str] = []

    def stop_after_two(line: str) -> None:
        seen.append(line)
        if len(seen) == 2:
            raise KeyboardInterrupt

    r = optimise_gradient(states, venv, law, TINY, FAST, None, stop_after_two)
    assert r.interrupted and len(r.trail_cost) == 2 and "batch    2" in seen[-1]
    assert np.all(r.cost <= r.start_cost.min(axis=1))


def test_a_killed_run_resumes_bit_for_bit(law, episodes, tmp_path: Path) -> None:
    """The journal's answers are replayed: the resumed run is the uninterrupted one."""
    venv, states = episodes
    whole = optimise_gradient(states, venv, law, TINY, FAST)
    path = tmp_path / "journal.npz"
    lines: list[str] = []

    def stop_after_three(line: str) -> None:
        lines.append(line)
        if len(lines) == 3:
            raise KeyboardInterrupt

    cut = optimise_gradient(states, venv, law, TINY, FAST, None, stop_after_three, path)
    assert cut.interrupted and path.is_file()
    resumed = optimise_gradient(states, venv, law, TINY, FAST, None, lines.append, path)
    assert "resuming from" in lines[3] and "(6 evaluations)" in lines[3]  # 3 batches of 2
    assert np.array_equal(resumed.history, whole.history)
    assert np.array_equal(resumed.cost, whole.cost) and resumed.values == whole.values
    assert resumed.env_steps < whole.env_steps


def test_replay_equals_the_optimised_cost_and_hits_the_cache(law, tmp_path: Path) -> None:
    """The evaluated RMS is the optimiser's window cost; a second evaluation replays it."""
    settings = EvalSettings(speeds=(0.8,), episodes=1, warmup=2.0, n_steps=40, skip=20)
    path = tmp_path / "refs.json"
    optimal = Optimal(law, OptimalSettings(block=10, lead=10, candidates=6, sweeps=1),
                      ReferenceCache(path, read_only=()))  # fmt: skip
    mpc = MPC(law, MPCSettings(horizon=5, tail=5, samples=4), ReferenceCache(path, read_only=()))
    c = OptimalGradient(law, FAST, ReferenceCache(path, read_only=()), optimal, mpc)
    c.log = None
    (row,) = rollout(c, settings)
    assert c.result is not None and c.result.starts == ("law", "optimal", "mpc")
    window = settings.n_steps - settings.skip
    cost = float(c.result.cost[0])
    assert row["rms"] == pytest.approx(math.sqrt(cost / window), rel=1e-12)
    entry = [e for e in json.loads(path.read_text())["entries"]
             if e["key"]["reference"] == "optimal-gradient"]  # fmt: skip
    assert len(entry) == 1 and entry[0]["window_cost"] == [cost]
    again = OptimalGradient(law, FAST, ReferenceCache(path, read_only=()), optimal, mpc)
    assert rollout(again, settings) == [row] and again.result is None
    assert not list(tmp_path.glob("optimal-gradient-journal-*"))  # removed once cached


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"lead": -1}, "lead must be an int >= 0, got -1"),
        ({"evaluations": 0}, "evaluations must be an int >= 1, got 0"),
        ({"screen": 7, "evaluations": 6}, r"screen must be <= evaluations \(6\), got 7"),
        ({"step": 0.0}, r"step must be a number in \(0, 0.1\], got 0.0"),
        ({"step": float("nan")}, "step must be a number"),
        ({"block": 2.0}, "block must be an int >= 1, got 2.0"),
    ],
)
def test_bad_settings(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GradientSettings(**kwargs)
