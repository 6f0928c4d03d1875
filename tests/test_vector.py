"""BeamTMDVecEnv: equal to B single environments, SB3 VecEnv semantics, validation."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from _envtools import assert_all_parameters_changed
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.vector import BeamTMDVecEnv
from vivenv.wrappers import RandomFlowSpeed

ENV_ID = "vivenv/BeamTMD-v0"


def actions_for(n_steps, B, seed=0):
    return np.random.default_rng(seed).uniform(-1.2, 1.2, (n_steps, B, 1)).astype(np.float32)


def single_rollouts(makers, seeds, actions):
    """Per step: stacked obs, rewards, dones and infos of B gym.make envs with SB3 autoreset."""
    envs = [make() for make in makers]
    obs = [env.reset(seed=s)[0] for env, s in zip(envs, seeds, strict=True)]
    steps = [np.array(obs)]
    for acts in actions:
        row_obs, rews, dones, infos = [], [], [], []
        for env, a in zip(envs, acts, strict=True):
            o, r, term, trunc, info = env.step(a)
            info["TimeLimit.truncated"] = trunc and not term
            if term or trunc:
                info["terminal_observation"] = o
                o, _ = env.reset()
            row_obs.append(o)
            rews.append(r)
            dones.append(term or trunc)
            infos.append(info)
        steps.append((np.array(row_obs), np.float32(rews), np.array(dones), infos))
    return steps


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("control", ["semi-active", "active"])
def test_equals_single_envs_bit_for_bit(parallel, control):
    B, seed, n_steps, T = 3, 100, 25, 10
    speeds = [0.9, 1.05, 1.2]
    venv = BeamTMDVecEnv(B, seed=seed, flow_speed=speeds, max_episode_steps=T, parallel=parallel,
                         control=control, warmup=1.0)  # fmt: skip
    makers = [
        lambda u=u: gym.make(ENV_ID, flow_speed=u, max_episode_steps=T, control=control, warmup=1.0)
        for u in speeds
    ]
    actions = actions_for(n_steps, B)
    ref = single_rollouts(makers, [seed + i for i in range(B)], actions)
    assert_steps_equal(venv, ref, actions)
    assert np.sum([r[2].sum() for r in ref[1:]]) == 2 * B  # two episode ends crossed


def assert_steps_equal(venv, ref, actions, each_step=None):
    """``venv`` reset and stepped with ``actions`` gives ``single_rollouts``' ``ref`` exactly
    (observations, rewards, dones, infos); ``each_step()`` is called after every step."""
    np.testing.assert_array_equal(venv.reset(), ref[0])
    for k, acts in enumerate(actions):
        obs, rews, dones, infos = venv.step(acts)
        r_obs, r_rews, r_dones, r_infos = ref[k + 1]
        np.testing.assert_array_equal(obs, r_obs)
        np.testing.assert_array_equal(rews, r_rews)
        np.testing.assert_array_equal(dones, r_dones)
        for info, r_info in zip(infos, r_infos, strict=True):
            assert info.keys() == r_info.keys()
            for key, value in info.items():
                np.testing.assert_array_equal(value, r_info[key])
        if each_step is not None:
            each_step()


def test_random_flow_speed_per_copy_equals_wrapped_singles():
    B, seed, T = 4, 7, 6
    venv = BeamTMDVecEnv(B, seed=seed, flow_speed_range=(0.8, 1.4), max_episode_steps=T)
    makers = [lambda: RandomFlowSpeed(gym.make(ENV_ID, max_episode_steps=T), low=0.8, high=1.4)] * B
    actions = actions_for(15, B, seed=1)
    ref = single_rollouts(makers, [seed + i for i in range(B)], actions)
    np.testing.assert_array_equal(venv.reset(), ref[0])
    for k, acts in enumerate(actions):
        obs, rews, _, infos = venv.step(acts)
        np.testing.assert_array_equal(obs, ref[k + 1][0])
        np.testing.assert_array_equal(rews, ref[k + 1][1])
        assert [i["flow_speed"] for i in infos] == [i["flow_speed"] for i in ref[k + 1][3]]
    assert len({round(u, 12) for u in venv.flow_speeds}) == B


def test_parallel_kernel_equals_serial_for_many_copies():
    runs = []
    for parallel in (False, True):
        venv = BeamTMDVecEnv(16, seed=3, flow_speed_range=(0.8, 1.4), parallel=parallel)
        venv.reset()
        runs.append([venv.step(a)[:2] for a in actions_for(20, 16)])
    for (o1, r1), (o2, r2) in zip(*runs, strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


def test_sb3_autoreset_and_seed_semantics():
    venv = BeamTMDVecEnv(2, max_episode_steps=3, flow_speed=1.2, warmup=5.0)
    venv.seed(5)
    first = venv.reset()
    for _ in range(3):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), np.float32))
    assert dones.tolist() == [True, True] and rewards.dtype == np.float32
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert all("terminal_observation" in i for i in infos)
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])
    assert [r["time"] for r in venv.reset_infos] == [0.0, 0.0]
    venv.seed(5)
    np.testing.assert_array_equal(venv.reset(), first)


def test_stroke_limit_termination_in_batch():
    venv = BeamTMDVecEnv(2, seed=0, stroke_limit=1e-7, warmup=10.0, flow_speed=[1.2, 0.0])
    venv.reset()
    _, _, dones, infos = venv.step(np.zeros((2, 1), np.float32))
    # u = 0: no lift, the structure stays at rest and within the limit.
    assert dones.tolist() == [True, False]
    assert infos[0]["termination_reason"] == "stroke_limit"
    assert infos[0]["TimeLimit.truncated"] is False and "terminal_observation" in infos[0]


def test_default_failure_penalty_counts_to_max_episode_steps():
    kwargs = {"stroke_limit": 1e-7, "warmup": 10.0}
    single = BeamTMDEnv(flow_speed=1.2, failure_penalty=0.0, **kwargs)
    single.reset(seed=0)
    r = single.step(np.zeros(1, np.float32))[1]
    rewards = []
    for penalty in (None, 0.0):
        venv = BeamTMDVecEnv(2, seed=0, max_episode_steps=40, flow_speed=[1.2, 0.0],
                             failure_penalty=penalty, **kwargs)  # fmt: skip
        venv.reset()
        _, rew, dones, _ = venv.step(np.zeros((2, 1), np.float32))
        assert dones.tolist() == [True, False]
        rewards.append(rew)
    assert rewards[0][0] == np.float32(r - 2.0 * 39)  # 39 of the 40 steps not played
    assert rewards[1][0] == np.float32(r)
    assert rewards[0][1] == rewards[1][1]  # the copy that did not fail pays nothing


def test_attribute_access_and_methods():
    venv = BeamTMDVecEnv(3, seed=0, flow_speed=[0.8, 1.0, 1.2])
    assert venv.get_attr("flow_speed") == [0.8, 1.0, 1.2]
    venv.set_attr("flow_speed", 1.1, indices=[0])
    venv.env_method("set_flow_speed", 0.9, indices=2)
    assert venv.get_attr("flow_speed") == [1.1, 1.0, 0.9]
    assert venv.env_method("action_to_damping", 1.0) == [5.0] * 3
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 3
    assert venv.get_attr("obs_names", indices=[1])[0][0] == "eta"
    with pytest.raises(AttributeError, match="no attribute 'bogus'"):
        venv.get_attr("bogus")
    with pytest.raises(AttributeError, match="only 'flow_speed' can be set"):
        venv.set_attr("control", "active")


@pytest.mark.parametrize(
    ("args", "kwargs", "exc", "match"),
    [
        ((0,), {}, ValueError, r"n_envs must be >= 1, got 0"),
        ((2.0,), {}, TypeError, r"n_envs must be an int, got 2.0"),
        ((2,), {"flow_speed": [1.0]}, ValueError, r"flow_speed needs one value per copy \(2\)"),
        ((2,), {"flow_speed_range": (1.0, 0.5)}, ValueError, r"low <= high, got \(1.0, 0.5\)"),
        ((2,), {"max_episode_steps": 0}, ValueError, r"max_episode_steps must be >= 1, got 0"),
        ((2,), {"control": "x"}, ValueError, r"control must be one of .* got 'x'"),
        ((2,), {"render_mode": "human"}, ValueError, r"render_mode must be None or 'rgb_array'"),
    ],
)
def test_validation(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        BeamTMDVecEnv(*args, **kwargs)


def test_bad_actions_leave_every_copy_untouched():
    venv, twin = (BeamTMDVecEnv(3, seed=0, max_episode_steps=2) for _ in range(2))
    venv.reset()
    twin.reset()
    venv.step(np.full((3, 1), 0.5, np.float32))
    twin.step(np.full((3, 1), 0.5, np.float32))
    X = venv._batch.buf.X.copy()
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 1\)"):
        venv.step(np.zeros(4))
    with pytest.raises(
        ValueError, match=r"actions must have shape \(3, 1\) or \(3,\), got \(1, 3\)"
    ):
        venv.step(np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"actions must be finite; copy 1 got nan$"):
        venv.step(np.array([[0.0], [np.nan], [0.1]]))
    with pytest.raises(ValueError, match=r"copy 0 got inf \(non-finite copies: \[0, 2\]\)"):
        venv.step(np.array([[np.inf], [0.0], [-np.inf]]))
    np.testing.assert_array_equal(venv._batch.buf.X, X)  # no copy advanced
    # and the episode goes on as if the bad batches never came (the same truncation step)
    a = np.full((3, 1), -0.2, np.float32)
    for (o1, r1, d1, _), (o2, r2, d2, _) in zip(
        [venv.step(a) for _ in range(2)], [twin.step(a) for _ in range(2)], strict=True
    ):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)


def test_sb3_wrappers_pickle_and_images():
    venv = BeamTMDVecEnv(2, seed=0, render_mode="rgb_array")
    wrapped = VecNormalize(VecMonitor(venv))
    wrapped.reset()
    for _ in range(3):
        wrapped.step(np.zeros((2, 1), np.float32))
    clone = pickle.loads(pickle.dumps(venv))
    a = np.full((2, 1), 0.5, np.float32)
    np.testing.assert_array_equal(clone.step(a)[0], venv.step(a)[0])
    images = venv.get_images()
    assert len(images) == 2 and images[0].shape == (240, 480, 3)
    assert venv.render(mode="rgb_array").dtype == np.uint8


@pytest.mark.slow
def test_ppo_smoke_on_batched_env():
    from stable_baselines3 import PPO

    from agents.training.session import folderless_logger

    base = BeamTMDVecEnv(8, seed=0, flow_speed_range=(0.8, 1.4), max_episode_steps=200)
    venv = VecNormalize(VecMonitor(base))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.set_logger(folderless_logger())  # SB3's default makes a folder in the temp dir
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=4096)
    assert_all_parameters_changed(before, model)
    # VecNormalize saw the observations: its running mean left its initial zeros
    assert venv.obs_rms.count > 4096 and np.all(venv.obs_rms.mean != 0.0)
