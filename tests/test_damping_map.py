"""The semi-active action -> damping map: one implementation, two shapes, v0 and v1."""

import gymnasium as gym
import numpy as np
import pytest

import vivenv  # noqa: F401
from agents.control.base import damping_to_action, env_info
from vivenv.envs import config
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.vector import BeamTMDVecEnv


@pytest.mark.parametrize("kind", config.DAMPING_MAPS)
def test_map_and_inverse_round_trip(kind):
    cfg = config.make_config(c_min=0.05, c_max=18.0, damping_map=kind)
    a = np.linspace(-1, 1, 41)
    c = config.action_to_damping(cfg, a)
    assert c[0] == pytest.approx(0.05) and c[-1] == pytest.approx(18.0)
    assert np.all(np.diff(c) > 0)
    np.testing.assert_allclose(config.damping_to_action(cfg, c), a, atol=1e-12)
    if kind == "log":  # equal ratios per action step
        np.testing.assert_allclose(c[1:] / c[:-1], (18.0 / 0.05) ** (1 / 40), rtol=1e-12)
    else:
        np.testing.assert_allclose(np.diff(c), (18.0 - 0.05) / 40, rtol=1e-9)
    # clipping at both ends, and below c_min on the log map
    assert config.damping_to_action(cfg, 100.0) == 1.0
    assert config.damping_to_action(cfg, 0.0) == -1.0


@pytest.mark.parametrize("kind", config.DAMPING_MAPS)
def test_compiled_step_applies_the_same_map(kind):
    env = BeamTMDEnv(c_max=18.0, damping_map=kind, params="tuned")
    env.reset(seed=0)
    for a in (-1.0, -0.3, 0.2, 1.0):
        info = env.step(np.array([a], np.float32))[4]
        assert info["damping"] == env.action_to_damping(np.float32(a))  # bit for bit


def test_controllers_use_the_env_map():
    env = BeamTMDEnv(c_max=18.0, damping_map="log")
    c = np.array([0.05, 0.3, 2.0, 18.0])
    np.testing.assert_array_equal(damping_to_action(c, env_info(env)),
                                  config.damping_to_action(env.config, c))  # fmt: skip


def test_v1_is_registered_with_the_wide_log_range():
    env = gym.make("vivenv/BeamTMD-v1").unwrapped
    cfg = env.config
    assert (cfg.c_min, cfg.c_max, cfg.damping_map) == (0.05, 18.0, "log")
    assert cfg.dt == config.ENV_DT  # within the absorber's damping limit
    assert BeamTMDVecEnv(2, **config.V1_KWARGS).config == cfg


def test_log_map_validation():
    with pytest.raises(ValueError, match=r"damping_map='log' needs c_min > 0, got c_min=0.0"):
        config.make_config(c_min=0.0, damping_map="log")
    with pytest.raises(ValueError, match=r"damping_map must be one of \('linear', 'log'\)"):
        config.make_config(damping_map="exp")
