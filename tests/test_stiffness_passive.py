"""The energy-feasible variable spring (stiffness_passive=True) and the supplied-energy column."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from agents.evaluation.rollout import supplied_energy
from vivenv.envs import batch_soa
from vivenv.envs import config as C
from vivenv.envs import stiffness as S
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.physics.presets import preset
from vivenv.vector import BeamTMDVecEnv

KC = {"control": "semi-active-kc", "params": preset("tuned"), **C.V1_KWARGS}
FEAS = {**KC, "stiffness_passive": True}
INFINITE_BOUND = "A Box observation space m"


def _actions(n, shape, seed=0):
    return np.random.default_rng(seed).uniform(-1.1, 1.1, (n, *shape)).astype(np.float32)


def _expected_spring(cfg, prev, a_k, s, total):
    """The rule, written out again: rate limit, then a stiffening cut to the store."""
    target = S.action_to_stiffness(cfg, a_k)
    ks = min(max(target, prev - S.k_step(cfg)), prev + S.k_step(cfg))
    if ks <= prev or 0.5 * (ks - prev) * s * s <= -total:
        return ks, False
    return ks, True  # cut: somewhere in [prev, ks), using the store


@pytest.mark.parametrize("k_rate", [None, 20.0])
def test_no_step_supplies_net_energy_on_random_actions(k_rate):
    env = BeamTMDEnv(flow_speed=1.2, warmup=2.0, k_rate=k_rate, **FEAS)
    _, info = env.reset(seed=4)
    assert info["stiffness_work_total"] == 0.0
    n_cut = n_stiff = 0
    for a in _actions(400, (2,), seed=6):
        prev, s, total = info["stiffness"], info["stroke"], info["stiffness_work_total"]
        ks, cut = _expected_spring(env.config, prev, a[1], s, total)
        _, _, term, trunc, info = env.step(a)
        assert not (term or trunc)
        k, work = info["stiffness"], info["stiffness_work"]
        assert work == 0.5 * (k - prev) * s * s  # the bookkeeping, bit for bit
        assert info["stiffness_work_total"] == total + work
        assert info["stiffness_work_total"] <= 0.0  # never a net supply, at any step
        if cut:
            n_cut += 1
            assert prev <= k < ks * (1 + 1e-14) and work <= -total
        else:
            # softenings and paid-for stiffenings apply as commanded (the compiled map
            # may differ from numpy's in the last bit)
            assert k == pytest.approx(ks, rel=1e-14)
        n_stiff += k > prev
    assert n_cut > 10 and n_stiff > 10  # the rule did act, and stiffening still happens


def test_softening_only_is_the_ideal_spring_bit_for_bit():
    # a spring commanded only downwards (from the device's own) never meets the rule
    a0 = S.stiffness_to_action(C.make_config(**KC), preset("tuned").k)
    a_k = np.linspace(a0, -1.0, 80)
    runs = []
    for kw in (KC, FEAS):
        env = BeamTMDEnv(flow_speed=1.0, warmup=1.0, k_rate=None, **kw)
        env.reset(seed=2)
        runs.append([env.step(np.array([0.3, a], np.float32)) for a in a_k])
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(*runs, strict=True):
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2


def test_default_is_the_ideal_spring():
    assert C.make_config(**KC).stiffness_passive is False
    env = BeamTMDEnv(**KC)
    assert "stiffness_passive" not in env._settings  # the settings of a default env unchanged
    runs = []
    for kw in (KC, {**KC, "stiffness_passive": False}):
        e = BeamTMDEnv(flow_speed=1.3, warmup=1.0, k_rate=None, **kw)
        e.reset(seed=1)
        runs.append([e.step(a) for a in _actions(40, (2,), seed=3)])
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(*runs, strict=True):
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2
    # ... which does supply net energy on the same actions: the option is not vacuous
    assert max(i["stiffness_work_total"] for *_, i in runs[0]) > 0.0


def test_gymnasium_and_sb3_checkers():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("vivenv/BeamTMD-v1", control="semi-active-kc", stiffness_passive=True)
    assert env.unwrapped.config.stiffness_passive is True
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert [str(w.message) for w in caught if INFINITE_BOUND not in str(w.message)] == []


def test_seeded_bit_for_bit():
    acts = _actions(60, (2,), seed=8)
    runs = []
    for _ in range(2):
        env = BeamTMDEnv(flow_speed=0.9, warmup=1.0, k_rate=None, **FEAS)
        env.reset(seed=7)
        runs.append([env.step(a) for a in acts])
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(*runs, strict=True):
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2


@pytest.mark.parametrize("n", [3, batch_soa.MIN_COPIES + 1])
def test_batched_equals_single_bit_for_bit(n):
    speeds = np.linspace(0.7, 1.5, n)
    venv = BeamTMDVecEnv(n, seed=5, flow_speed=list(speeds), max_episode_steps=40, warmup=0.5,
                         k_rate=None, **FEAS)  # fmt: skip
    assert venv._batch.soa == (n >= batch_soa.MIN_COPIES)
    singles = [BeamTMDEnv(flow_speed=u, warmup=0.5, k_rate=None, **FEAS) for u in speeds]
    obs = venv.reset()
    assert np.array_equal(obs, np.array([e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]))
    for a in _actions(35, (n, 2), seed=1):
        obs, rew, _, infos = venv.step(a)
        for i, e in enumerate(singles):
            o, r, _, _, info = e.step(a[i])
            assert np.array_equal(obs[i], o) and rew[i] == np.float32(r)
            assert {k: v for k, v in infos[i].items() if k in info} == info
            assert info["stiffness_work_total"] <= 0.0


@pytest.mark.parametrize(
    "make",
    [
        lambda **kw: BeamTMDEnv(**kw),
        lambda **kw: BeamTMDVecEnv(1, **kw),
        lambda **kw: gym.make("vivenv/BeamTMD-v1", **kw),
    ],
)
def test_bad_input(make):
    with pytest.raises(ValueError, match="stiffness_passive=True needs control='semi-active-kc'"
                       ".*got control='semi-active'") as err:  # fmt: skip
        make(control="semi-active", stiffness_passive=True)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="got control='active'"):
        make(control="active", stiffness_passive=True)
    with pytest.raises(TypeError, match="stiffness_passive must be a bool, got 'yes'"):
        make(control="semi-active-kc", stiffness_passive="yes")
    make(control="semi-active", stiffness_passive=False)  # False is fine everywhere


def test_feasible_spring_keeps_the_store_exactly():
    # the cut uses the store up to the margin and never beyond it, also where rounding bites
    rng = np.random.default_rng(0)
    for _ in range(2000):
        prev = float(rng.uniform(5, 150))
        ks = prev + float(rng.choice([1e-14, 1e-6, 1.0, 50.0])) * prev
        s = float(rng.choice([0.0, 1e-9, 1e-3, 0.05]))
        total = -float(rng.choice([0.0, 1e-30, 1e-12, 1e-6, 1.0]))
        k = S.feasible_spring(prev, ks, s, total)
        assert prev <= k <= ks
        assert 0.5 * (k - prev) * s * s + total <= 0.0
        if s == 0.0:
            assert k == ks  # a stiffening at zero stroke is free
    assert S.feasible_spring(10.0, 20.0, 0.1, -0.5 * 4.0 * 0.01) == pytest.approx(14.0)


# --------------------------------------------------------------- supplied energy
def test_actuator_work_on_a_harmonic_stroke_closed_form():
    # s = A sin(w t), a zero-order-held force F0 cos(w t): per period int F v dt = pi F0 A
    A, F0, w, n = 0.02, 0.3, 8.0, 400
    t = np.arange(n + 1) * (2 * math.pi / w) / n
    s = A * np.sin(w * t)
    total = 0.0
    for k in range(1, n + 1):
        info = {"force": F0 * math.cos(w * t[k - 1]), "stroke": s[k]}
        total += float(supplied_energy([info], np.array([s[k - 1]]))[0])
    assert total == pytest.approx(math.pi * F0 * A, rel=2 * math.pi / n)
    # a constant force: exactly F0 times the change of the stroke, for any motion
    info = {"force": F0, "stroke": 0.013}
    assert supplied_energy([info], np.array([-0.004]))[0] == pytest.approx(F0 * 0.017, rel=1e-15)


def test_spring_work_of_a_switching_spring_on_a_harmonic_stroke():
    # s = A sin(w t) sampled at quarter periods: stiffen by dk at the zeros, soften at the
    # peaks; summed 0.5 dk s**2 over m periods is -m dk A**2 (each softening -0.5 dk A**2)
    A, dk, m = 0.03, 7.0, 5
    s = A * np.sin(0.5 * math.pi * np.arange(4 * m + 1))
    k, total = 20.0, 0.0
    for j in range(1, 4 * m + 1):
        new = 20.0 + dk if abs(s[j - 1]) < 1e-12 else 20.0  # the change at the interval start
        info = {"stiffness_work": 0.5 * (new - k) * s[j - 1] ** 2, "force": 0.0, "stroke": s[j]}
        total += float(supplied_energy([info], np.array([s[j - 1]]))[0])
        k = new
    assert total == pytest.approx(-m * dk * A * A, rel=1e-12)


def test_rollout_reports_the_spring_work_of_the_steady_part():
    from agents.control.resetting import ResettingKC
    from agents.evaluation.rollout import EvalSettings, rollout
    from agents.evaluation.tuning import tuned_device

    s = EvalSettings(speeds=(1.0,), episodes=1, warmup=2.0, n_steps=120, skip=40)
    law = ResettingKC(tuned_device(), 15.0, 0.5, 1.0)
    (row,) = rollout(law, s)
    # the same episode by hand: the spring work of the steps after skip, summed
    venv = BeamTMDVecEnv(1, seed=0, flow_speed=[1.0], max_episode_steps=121, warmup=2.0,
                         **law.env_kwargs)  # fmt: skip
    law.bind(venv)
    obs, works = venv.reset(), []
    for _ in range(120):
        obs, _, _, infos = venv.step(law.predict(obs)[0])
        works.append(infos[0]["stiffness_work"])
        assert infos[0]["stiffness_work_total"] <= 0.0
    assert row["supplied_energy"] == pytest.approx(sum(works[40:]), rel=1e-12)
    assert row["supplied_energy"] < 0  # the resetting law takes energy out
