"""A lossy energy store on the feasible spring (stiffness_recovery) and the gross spring work."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from vivenv.envs import batch_soa
from vivenv.envs import config as C
from vivenv.envs import row_step as RS
from vivenv.envs import stiffness as S
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.physics.presets import preset
from vivenv.vector import BeamTMDVecEnv

FEAS = {"control": "semi-active-kc", "params": preset("tuned"), **C.V1_KWARGS,
        "stiffness_passive": True}  # fmt: skip


def _actions(n, shape, seed=0):
    return np.random.default_rng(seed).uniform(-1.1, 1.1, (n, *shape)).astype(np.float32)


def _run(eta, n=300, seed=4, k_rate=None, u=1.2):
    env = BeamTMDEnv(flow_speed=u, warmup=2.0, k_rate=k_rate, stiffness_recovery=eta, **FEAS)
    _, info = env.reset(seed=seed)
    steps = [info]
    for a in _actions(n, (2,), seed=6):
        *_, term, trunc, info = env.step(a)
        assert not (term or trunc)
        steps.append(info)
    return steps


@pytest.mark.parametrize("eta", [0.0, 0.3, 0.7])
def test_budget_holds_after_every_step_on_random_actions(eta):
    steps = _run(eta)
    cfg = C.make_config(**FEAS, k_rate=None)
    targets = S.action_to_stiffness(cfg, _actions(300, (2,), seed=6)[:, 1])
    assert steps[0]["stiffness_work_in"] == steps[0]["stiffness_work_out"] == 0.0
    w_in = w_out = 0.0  # the gross sums, by hand, in step order
    n_cut = n_stiff = 0
    for prev, info, target in zip(steps[:-1], steps[1:], targets, strict=True):
        k0, k = prev["stiffness"], info["stiffness"]
        work = info["stiffness_work"]
        assert work == 0.5 * (k - k0) * prev["stroke"] * prev["stroke"]
        if work > 0.0:
            w_in += work
        elif work < 0.0:
            w_out += work
        assert info["stiffness_work_in"] == w_in and info["stiffness_work_out"] == w_out
        assert w_in <= eta * -w_out  # exactly, in floating point, after every step
        n_stiff += k > k0
        n_cut += target > k0 * (1 + 1e-9) and k < target * (1 - 1e-9)  # a stiffening cut
        if target < k0:
            assert k == pytest.approx(target, rel=1e-14)  # a softening always applies
    assert n_cut > 10  # the rule acted
    if eta == 0.0:
        assert w_in == 0.0 and n_stiff == 0  # it can only soften (no sampled stroke is 0)
    else:
        assert n_stiff > 10 and w_in > 0.0
        # the cut spends the budget: what came back is most of what the store was credited
        assert w_in > 0.5 * eta * -w_out


def test_a_lossier_store_lets_less_energy_back_in():
    # the same commands: the share of the released energy put back falls with eta
    ratios = []
    for eta in (1.0, 0.7, 0.3):
        last = _run(eta)[-1]
        ratios.append(last["stiffness_work_in"] / -last["stiffness_work_out"])
    assert ratios[0] <= 1.0 + 1e-12 and ratios[1] <= 0.7 and ratios[2] <= 0.3
    assert ratios[0] > ratios[1] > ratios[2] > 0.0


def test_eta_one_is_todays_rule_bit_for_bit():
    assert C.make_config(**FEAS).stiffness_recovery == 1.0
    assert RS.step_config(C.make_config(**FEAS))["k_recovery"][0] == 1.0
    env = BeamTMDEnv(**FEAS, stiffness_recovery=1.0)
    assert "stiffness_recovery" not in env._settings  # the settings of today's env unchanged
    runs = []
    for kw in ({}, {"stiffness_recovery": 1.0}, {"stiffness_recovery": 1}):
        e = BeamTMDEnv(flow_speed=1.3, warmup=1.0, k_rate=None, **FEAS, **kw)
        e.reset(seed=1)
        runs.append([e.step(a) for a in _actions(80, (2,), seed=3)])
    for steps in zip(*runs, strict=True):
        for o, r, *_, info in steps[1:]:
            assert np.array_equal(o, steps[0][0]) and r == steps[0][1] and info == steps[0][4]
    # today's invariant: the running net sum, not the gross sums, is what is kept <= 0
    assert max(s[4]["stiffness_work_total"] for s in runs[0]) <= 0.0


def test_lossy_spring_keeps_the_budget_exactly():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        prev = float(rng.uniform(5, 150))
        ks = prev + float(rng.choice([1e-14, 1e-6, 1.0, 50.0])) * prev
        s = float(rng.choice([0.0, 1e-9, 1e-3, 0.05]))
        w_out = float(rng.choice([0.0, 1e-30, 1e-12, 1e-6, 1.0]))
        eta = float(rng.choice([0.0, 0.2, 0.5, 0.999]))
        w_in = eta * w_out * float(rng.choice([0.0, 0.5, 1.0]))
        k = S.lossy_spring(prev, ks, s, w_in, w_out, eta)
        assert prev <= k <= ks
        assert w_in + 0.5 * (k - prev) * s * s <= eta * w_out
        if s == 0.0:
            assert k == ks  # a stiffening at zero stroke is free
    # the closed form: budget 0.5 * 0.02 = 0.01 at s = 0.1 pays dk = 2 * 0.01 / 0.01 = 2
    assert S.lossy_spring(10.0, 20.0, 0.1, 0.0, 0.02, 0.5) == pytest.approx(12.0)


@pytest.mark.parametrize("n", [2, batch_soa.MIN_COPIES + 1])
def test_batched_equals_single_bit_for_bit(n):
    speeds = np.linspace(0.8, 1.5, n)
    kw = dict(warmup=0.5, k_rate=None, stiffness_recovery=0.4, **FEAS)
    venv = BeamTMDVecEnv(n, seed=5, flow_speed=list(speeds), max_episode_steps=40, **kw)
    assert venv._batch.soa == (n >= batch_soa.MIN_COPIES)
    singles = [BeamTMDEnv(flow_speed=u, **kw) for u in speeds]
    obs = venv.reset()
    assert np.array_equal(obs, np.array([e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]))
    for a in _actions(30, (n, 2), seed=1):
        obs, rew, _, infos = venv.step(a)
        for i, e in enumerate(singles):
            o, r, _, _, info = e.step(a[i])
            assert np.array_equal(obs[i], o) and rew[i] == np.float32(r)
            assert {k: v for k, v in infos[i].items() if k in info} == info
            assert info["stiffness_work_in"] <= 0.4 * -info["stiffness_work_out"]


@pytest.mark.parametrize(
    "make",
    [
        lambda **kw: BeamTMDEnv(**kw),
        lambda **kw: BeamTMDVecEnv(1, **kw),
        lambda **kw: gym.make("vivenv/BeamTMD-v1", **kw),
    ],
)
def test_bad_input(make):
    kc = {"control": "semi-active-kc"}
    for bad in (1.5, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match=r"stiffness_recovery must be in \[0, 1\], got") as e:
            make(**kc, stiffness_passive=True, stiffness_recovery=bad)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="stiffness_recovery=0.5 needs stiffness_passive=True"):
        make(**kc, stiffness_recovery=0.5)
    for bad in ("0.5", True, None):
        with pytest.raises(TypeError, match="stiffness_recovery must be a number in"):
            make(**kc, stiffness_passive=True, stiffness_recovery=bad)
    make(**kc, stiffness_recovery=1.0)  # today's value is fine on the ideal spring too
    make(control="semi-active", stiffness_recovery=1.0)


# ------------------------------------------------------------------ the evaluation
def test_rollout_reports_the_gross_spring_work_of_the_steady_part():
    from agents.control.resetting import ResettingKC
    from agents.evaluation.rollout import EvalSettings, rollout
    from agents.evaluation.tuning import tuned_device

    s = EvalSettings(speeds=(1.0,), episodes=1, warmup=2.0, n_steps=120, skip=40)
    law = ResettingKC(tuned_device(), 15.0, 0.5, 1.0)
    law.env_kwargs = {**law.env_kwargs, "stiffness_recovery": 0.5}
    (row,) = rollout(law, s)
    venv = BeamTMDVecEnv(1, seed=0, flow_speed=[1.0], max_episode_steps=121, warmup=2.0,
                         **law.env_kwargs)  # fmt: skip
    law.bind(venv)
    obs, works = venv.reset(), []
    for _ in range(120):
        obs, _, _, infos = venv.step(law.predict(obs)[0])
        works.append(infos[0]["stiffness_work"])
    works = np.array(works[40:])
    assert row["spring_work_in"] == pytest.approx(works[works > 0].sum(), rel=1e-12)
    assert row["spring_work_out"] == pytest.approx(works[works < 0].sum(), rel=1e-12)
    assert row["spring_work_in"] > 0.0 > row["spring_work_out"]
    # in + out is the spring's net work: the whole supplied energy of a semi-active device
    assert row["spring_work_in"] + row["spring_work_out"] == pytest.approx(
        row["supplied_energy"], rel=1e-9
    )
    from agents.control.base import ZeroAction

    (plain,) = rollout(ZeroAction("passive", {}), s)  # no variable spring: no spring columns
    assert "spring_work_in" not in plain and "spring_work_out" not in plain


def test_evaluate_set_is_a_device_setting_not_a_plant_change(tmp_path):
    from agents.evaluation.command import parse_args
    from agents.evaluation.comparison import settings_of, stiffness_recovery_of

    args = parse_args(["--set", "stiffness_recovery=0.5", "--set", "k=x0.9",
                       "--out", str(tmp_path)])  # fmt: skip
    assert stiffness_recovery_of(args.sets) == 0.5
    assert settings_of(args).condition.params == (("k", "x", 0.9),)
    assert stiffness_recovery_of(parse_args(["--out", str(tmp_path)]).sets) == 1.0


def test_committed_lossy_store_policy_keeps_its_budget():
    from agents import registry
    from agents.evaluation.lineup import COMMITTED_POLICIES, POLICY_DIR

    path = POLICY_DIR / "ppo-kc-passive-eta05"
    assert path in COMMITTED_POLICIES
    policy = registry.make_controller(str(path))
    assert policy.env_kwargs["stiffness_passive"] is True
    assert policy.env_kwargs["stiffness_recovery"] == 0.5
    speeds = [0.7, 1.0, 1.4]
    venv = BeamTMDVecEnv(3, seed=3, flow_speed=speeds, warmup=5.0, max_episode_steps=301,
                         **policy.env_kwargs)  # fmt: skip
    policy.bind(venv)
    obs = venv.reset()
    for _ in range(300):
        obs, _, dones, infos = venv.step(policy.predict(obs, deterministic=True)[0])
        assert not dones.any()
        for i in infos:
            assert i["stiffness_work_in"] <= 0.5 * -i["stiffness_work_out"]
    venv.close()
    assert max(i["stiffness_work_in"] for i in infos) > 0.0  # it does use the store


def test_the_lossless_store_leaves_the_reference_cache_keys_as_they_were():
    # the committed reference histories were keyed before the option existed
    from agents.references.cache import _env_key
    from agents.references.planning import config_kwargs

    key = _env_key(config_kwargs(C.make_config(**FEAS)))
    assert "stiffness_recovery" not in key and key["stiffness_passive"] is True
    lossy = _env_key(config_kwargs(C.make_config(**FEAS, stiffness_recovery=0.5)))
    assert lossy == {**key, "stiffness_recovery": 0.5}
