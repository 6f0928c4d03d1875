"""Privileged information (``privileged=True``): the true state beside the observation.

The option must leave the default environment bit for bit as it was (its
space, its observations, the physics fingerprint the committed tuned
constants were made with), give the default observation unchanged in
``"obs"`` and exactly ``get_state``'s state in ``"privileged"``, pass both
environment checkers, agree between the single and the vector env, and
train with SB3's ``MultiInputPolicy``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import vivenv  # noqa: F401  (registers the ids)
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.vector import BeamTMDVecEnv

ROOT = Path(__file__).resolve().parents[1]
STEPS = 200


def _actions(n: int, seed: int = 3, dim: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, dim)).astype(np.float32)


def _true_state(env: gym.Env) -> np.ndarray:
    """What ``privileged`` must hold: ``get_state``'s state, damper states, flow speed."""
    snap = env.unwrapped.get_state()
    parts = [snap["x"], snap.get("mr", []), [snap["flow_speed"]]]
    return np.concatenate(parts).astype(np.float32)


def _run(env: gym.Env, seed: int, actions: np.ndarray) -> list:
    out = [env.reset(seed=seed)[0]]
    for a in actions:
        out.append(env.step(a)[0])
    return out


# ----------------------------------------------------------------- the default is untouched
def test_default_env_keeps_its_box_space_and_observations() -> None:
    env = gym.make("vivenv/BeamTMD-v0")
    explicit = gym.make("vivenv/BeamTMD-v0", privileged=False)
    assert type(env.observation_space) is spaces.Box
    assert env.observation_space == explicit.observation_space
    assert env.observation_space.shape == (6,) and env.observation_space.dtype == np.float32
    assert not env.unwrapped.privileged
    a = _actions(STEPS)
    for x, y in zip(_run(env, 5, a), _run(explicit, 5, a), strict=True):
        assert type(x) is np.ndarray and x.tobytes() == y.tobytes()


def test_physics_fingerprint_is_the_committed_one() -> None:
    from agents.common.fingerprint import physics_fingerprint

    entries = json.loads((ROOT / "agents" / "evaluation" / "tuned_baselines.json").read_text())[
        "entries"
    ]
    committed = {str(e["key"]["physics_fingerprint"]) for e in entries}
    assert physics_fingerprint() in committed


# ----------------------------------------------------------------- what the dict holds
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"observation": "full", "include_flow_speed": True}, {"device": "mr"}],
    ids=["sensors", "full+u", "mr"],
)
def test_obs_is_the_default_observation_and_privileged_the_true_state(kwargs) -> None:
    plain = gym.make("vivenv/BeamTMD-v1", warmup=2.0, **kwargs)
    priv = gym.make("vivenv/BeamTMD-v1", warmup=2.0, privileged=True, **kwargs)
    space = priv.observation_space
    assert isinstance(space, spaces.Dict) and set(space) == {"obs", "privileged"}
    assert space["obs"] == plain.observation_space
    names = priv.unwrapped.privileged_names
    n_mr = 3 if kwargs.get("device") == "mr" else 0
    assert len(names) == priv.unwrapped.sim.asm.n_state + n_mr + 1 and names[-1] == "u"
    assert space["privileged"].shape == (len(names),)
    a = _actions(STEPS)
    o, _ = plain.reset(seed=11)
    p, _ = priv.reset(seed=11)
    for k in range(STEPS + 1):
        assert p["obs"].tobytes() == o.tobytes(), f"step {k}"
        assert p["privileged"].dtype == np.float32
        assert p["privileged"].tobytes() == _true_state(priv).tobytes(), f"step {k}"
        assert space.contains(p)
        if k == STEPS // 2:  # the flow speed is part of it, as set
            plain.unwrapped.set_flow_speed(1.3)
            priv.unwrapped.set_flow_speed(1.3)
        if k < STEPS:
            o, r, *_ = plain.step(a[k])
            p, rp, *_ = priv.step(a[k])
            assert r == rp
    assert p["privileged"][-1] == np.float32(1.3)
    assert not np.array_equal(p["privileged"][:-1], 0.0)


def test_privileged_follows_set_state() -> None:
    env = BeamTMDEnv(privileged=True, warmup=1.0)
    env.reset(seed=2)
    snap = env.get_state()
    first = [env.step(a)[0]["privileged"] for a in _actions(20)]
    env.set_state(snap)
    again = [env.step(a)[0]["privileged"] for a in _actions(20)]
    assert all(x.tobytes() == y.tobytes() for x, y in zip(first, again, strict=True))


def test_sensor_noise_noises_the_sensors_only() -> None:
    from vivenv.wrappers import SensorNoise

    plain = SensorNoise(gym.make("vivenv/BeamTMD-v0"), 0.1)
    priv = SensorNoise(gym.make("vivenv/BeamTMD-v0", privileged=True), 0.1)
    assert priv.observation_space == priv.env.observation_space
    clean = gym.make("vivenv/BeamTMD-v0", privileged=True)
    x, y, z = plain.reset(seed=4)[0], priv.reset(seed=4)[0], clean.reset(seed=4)[0]
    for k, a in enumerate(_actions(30)):
        assert y["obs"].tobytes() == x.tobytes(), k  # the same noise on the same sensors
        assert y["privileged"].tobytes() == _true_state(priv).tobytes(), k  # exact
        assert y["privileged"].tobytes() == z["privileged"].tobytes(), k  # the same physics
        assert not np.array_equal(y["obs"][:5], z["obs"][:5]), k  # noise is there
        x, y, z = plain.step(a)[0], priv.step(a)[0], clean.step(a)[0]


# ----------------------------------------------------------------- checkers and SB3
def test_gymnasium_and_sb3_checkers_pass() -> None:
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    gym_check(gym.make("vivenv/BeamTMD-v0", privileged=True).unwrapped, skip_render_check=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its advice on unbounded boxes; errors still raise
        sb3_check(BeamTMDEnv(privileged=True), warn=True)


def test_vector_env_agrees_with_single_envs_bit_for_bit() -> None:
    B, T, horizon = 8, 45, 30  # 8 copies: the tiled step; an auto-reset at step 30
    speeds = [0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4]
    venv = BeamTMDVecEnv(B, seed=40, flow_speed=speeds, max_episode_steps=horizon,
                         privileged=True, warmup=1.0)  # fmt: skip
    assert venv.observation_space == BeamTMDEnv(privileged=True).observation_space
    singles = [BeamTMDEnv(flow_speed=u, privileged=True, warmup=1.0) for u in speeds]
    got = venv.reset()
    want = [env.reset(seed=40 + i)[0] for i, env in enumerate(singles)]
    actions = _actions(T * B, seed=8).reshape(T, B, 1)
    for t in range(T + 1):
        for key in ("obs", "privileged"):
            assert got[key].tobytes() == np.stack([w[key] for w in want]).tobytes(), (t, key)
        if t == T:
            break
        got, rewards, dones, infos = venv.step(actions[t])
        for i, env in enumerate(singles):
            obs, r, *_ = env.step(actions[t, i])
            assert np.float32(r) == rewards[i]
            assert bool(dones[i]) == (t + 1 == horizon)
            if dones[i]:
                term = infos[i]["terminal_observation"]
                assert all(term[k].tobytes() == obs[k].tobytes() for k in obs)
                obs, _ = env.reset()
            want[i] = obs


def test_sb3_multi_input_ppo_trains_on_it() -> None:
    from stable_baselines3 import PPO

    from agents.training.session import folderless_logger

    venv = BeamTMDVecEnv(4, seed=0, privileged=True, warmup=1.0)
    model = PPO("MultiInputPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0,
                device="cpu", policy_kwargs={"net_arch": [16]})  # fmt: skip
    model.set_logger(folderless_logger())  # SB3's default makes a folder in the temp dir
    model.learn(256)
    assert model.num_timesteps == 256
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 1)


# ----------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", ["yes", 1, None])
def test_bad_privileged_is_one_line_naming_the_parameter(bad) -> None:
    with pytest.raises(ValueError, match=r"^privileged must be True or False, got ") as err:
        gym.make("vivenv/BeamTMD-v0", privileged=bad)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=r"^privileged must be True or False"):
        BeamTMDVecEnv(2, privileged=bad)
