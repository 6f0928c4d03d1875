"""The environment on an identified damper (``device="mr"``, ``mr_params=`` / ``mr_model=``).

The packaged identified dampers (``vivenv/physics/data``, made by ``vivenv
damper fit`` on the shared record) and a user's parameter file: both
checkers, seeded bit for bit, batched equals single, scaled to the beam as
the published damper is, and bad options refused with one line.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vivenv  # noqa: F401  (registers the ids)
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.physics.mr_params import SPENCER_1997, resolve_params, write_params
from vivenv.physics.mr_scaling import REFERENCE_C_MAX, default_scaling, scaling_of
from vivenv.vector import BeamTMDVecEnv

ASYM = "identified-bouc-wen-asym"


def actions(n, seed=3):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 1)).astype(np.float32)


def rollout(env, seed, acts):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in acts:
        obs, r, _, _, info = env.step(a)
        out.append(np.append(obs, [r, info["damper_force"], info["filtered_command"]]))
    return np.concatenate(out)


def test_checkers_pass_with_an_identified_damper(tmp_path):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    path = tmp_path / "P.json"
    write_params(path, resolve_params(ASYM))
    check_env(BeamTMDEnv(device="mr", mr_params=str(path)), skip_render_check=True)
    sb3_check(BeamTMDEnv(device="mr", mr_params=ASYM, warmup=1.0), warn=True)


def test_identified_damper_is_scaled_as_the_published_one():
    env = gym.make("vivenv/BeamTMD-v0", device="mr", mr_params=ASYM, mr_model="bouc-wen-asym")
    damper = env.unwrapped._batch.mr_params
    s = scaling_of(resolve_params(ASYM))
    assert damper == s.params and damper.units == "beam" and damper.eta_fall is not None
    assert s.c_eq_max == REFERENCE_C_MAX  # the full command's c_eq, as for the published
    assert s.force_capacity != default_scaling().force_capacity
    assert env.unwrapped.obs_scale[-1] == s.force_capacity
    assert env.unwrapped.config.mr_params == resolve_params(ASYM)


def test_seeded_bit_for_bit_and_not_the_published_damper():
    acts = actions(30)
    a = rollout(gym.make("vivenv/BeamTMD-v0", device="mr", mr_params=ASYM, warmup=2.0), 7, acts)
    b = rollout(gym.make("vivenv/BeamTMD-v0", device="mr", mr_params=ASYM, warmup=2.0), 7, acts)
    c = rollout(gym.make("vivenv/BeamTMD-v0", device="mr", warmup=2.0), 7, acts)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_batched_equals_single_bit_for_bit():
    B, n = 2, 20
    acts = np.stack([actions(n, seed=10 + i) for i in range(B)], axis=1)
    venv = BeamTMDVecEnv(B, seed=5, device="mr", mr_params=ASYM, warmup=2.0)
    obs = [venv.reset()]
    for k in range(n):
        obs.append(venv.step(acts[k])[0])
    for i in range(B):
        env = BeamTMDEnv(device="mr", mr_params=ASYM, warmup=2.0)
        o, _ = env.reset(seed=5 + i)
        assert np.array_equal(o, obs[0][i])
        for k in range(n):
            o, *_ = env.step(acts[k, i])
            assert np.array_equal(o, obs[k + 1][i])


def test_published_damper_by_name_file_or_default_is_one_env(tmp_path):
    path = tmp_path / "pub.json"
    write_params(path, SPENCER_1997)
    acts = actions(10)
    runs = [rollout(BeamTMDEnv(device="mr", **kw), 2, acts)
            for kw in ({}, {"mr_params": "spencer-1997"}, {"mr_params": str(path)})]  # fmt: skip
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mr_params": ASYM}, "mr_model / mr_params need device='mr'"),
        ({"device": "mr", "mr_model": "bouc-wen-asym"}, "is a 'bouc-wen' damper"),
        ({"device": "mr", "mr_model": "dahl"}, "mr_model must be one of"),
        ({"device": "mr", "mr_params": "absent.json"}, "cannot read parameter file"),
        ({"device": "mr", "mr_params": 3}, "mr_params must be None, a name"),
    ],
)
def test_bad_damper_options(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match) as err:
        BeamTMDEnv(**kwargs)
    assert "\n" not in str(err.value)
