"""RandomLag: the ActuatorLag wrapper's arithmetic per copy, a lag drawn per episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_vector import actions_for, single_rollouts

from agents.training.wrappers import RandomLag
from vivenv.vector import BeamTMDVecEnv
from vivenv.wrappers import ActuatorLag

ENV_ID = "vivenv/BeamTMD-v0"


def test_a_fixed_lag_equals_actuator_lag_on_single_envs_bit_for_bit():
    B, seed, T, tau = 3, 5, 7, 0.08
    base = BeamTMDVecEnv(B, seed=seed, flow_speed=1.1, max_episode_steps=T)
    venv = RandomLag(base, (tau, tau), 0)
    makers = [lambda: ActuatorLag(gym.make(ENV_ID, flow_speed=1.1, max_episode_steps=T), tau)] * B
    actions = actions_for(16, B, seed=3)
    ref = single_rollouts(makers, [seed + i for i in range(B)], actions)
    np.testing.assert_array_equal(venv.reset(), ref[0])
    for k, acts in enumerate(actions):
        obs, rews, dones, infos = venv.step(acts)
        np.testing.assert_array_equal(obs, ref[k + 1][0])
        np.testing.assert_array_equal(rews, ref[k + 1][1])
        assert all(i["lag_tau"] == tau for i in infos)
    assert np.sum([r[2].sum() for r in ref[1:]]) == 2 * B  # crossed two resets


def test_lags_are_drawn_per_copy_and_episode_from_the_seed():
    def taus(seed):
        venv = RandomLag(BeamTMDVecEnv(3, seed=0, max_episode_steps=2), (0.0, 0.2), seed)
        venv.reset()
        seen = [venv.tau.copy()]
        for _ in range(2):
            venv.step(np.zeros((3, 1), dtype=np.float32))
        seen.append(venv.tau.copy())
        return np.array(seen)

    a = taus(1)
    np.testing.assert_array_equal(a, taus(1))
    assert not np.array_equal(a, taus(2))
    assert len(set(a[0])) == 3 and np.all(a[0] != a[1])  # per copy; redrawn at the reset
    assert np.all((a >= 0.0) & (a <= 0.2))


def test_lag_range_errors_are_one_line():
    venv = BeamTMDVecEnv(2)
    with pytest.raises(ValueError, match=r"randomize_lag must satisfy 0 <= low <= high"):
        RandomLag(venv, (0.2, 0.1), 0)
    with pytest.raises(ValueError, match=r"randomize_lag must be \[low, high\]"):
        RandomLag(venv, "fast", 0)


def test_train_config_entry_builds_the_wrapper_and_checks_its_range():
    from agents.common.cli import UsageError
    from agents.training.command import TrainArgs, resolve
    from agents.training.session import make_vec_env

    cfg = resolve(TrainArgs(settings=["randomize_lag=[0.0, 0.15]"]))
    venv = make_vec_env(cfg, 2, seed=0)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
    assert all(0.0 <= i["lag_tau"] <= 0.15 for i in infos)
    with pytest.raises(UsageError, match=r"config entry randomize_lag must satisfy"):
        resolve(TrainArgs(settings=["randomize_lag=[0.3, 0.1]"]))


def test_evaluation_envs_of_a_lag_config_pass_actions_through():
    from agents.training.command import TrainArgs, resolve
    from agents.training.session import make_vec_env

    cfg = resolve(TrainArgs(settings=["randomize_lag=[0.05, 0.15]"]))
    plain = make_vec_env(resolve(TrainArgs()), 2, seed=0, speeds=[1.0, 1.2])
    wrapped = make_vec_env(cfg, 2, seed=0, speeds=[1.0, 1.2])
    np.testing.assert_array_equal(plain.reset(), wrapped.reset())
    for a in (-1.5, 0.4, 0.9):
        acts = np.full((2, 1), a, dtype=np.float32)
        np.testing.assert_array_equal(plain.step(acts)[0], wrapped.step(acts)[0])


def test_a_frame_stacked_policy_evaluates_as_it_trained(tmp_path):
    """frame_stack: VecFrameStack in training; PolicyController stacks the same way."""
    import pickle

    from stable_baselines3 import PPO

    from agents.control.policy import PolicyController
    from agents.training import command as train
    from agents.training.session import make_vec_env

    argv = ["--total-timesteps", "128", "--n-envs", "2", "-p", "n_steps=64", "batch_size=64",
            "n_epochs=1", "-s", "frame_stack=3", "eval.freq=0", "--run-root", str(tmp_path),
            "--run-name", "fs", "--no-progress"]  # fmt: skip
    run = train.run(argv)
    policy = PolicyController.load(run)
    assert policy.n_stack == 3
    cfg = train.resolve(train.TrainArgs(settings=["frame_stack=3"]))
    venv = make_vec_env(cfg, 2, seed=4, speeds=[0.9, 1.3])  # VecFrameStack outermost
    assert venv.observation_space.shape == (3 * 6,)
    model = PPO.load(run / "model.zip", device="cpu")
    with open(run / "vecnormalize.pkl", "rb") as fh:
        norm = pickle.load(fh)
    base = venv.venv  # the unstacked observations, as the evaluation's rollout sees them
    policy.bind(base)
    stacked = venv.reset()
    obs = stacked[:, -6:]
    for _ in range(5):
        ours, _ = policy.predict(obs)
        theirs, _ = model.predict(norm.normalize_obs(stacked), deterministic=True)
        np.testing.assert_array_equal(ours, theirs)
        stacked, _, _, _ = venv.step(theirs)
        obs = stacked[:, -6:]
