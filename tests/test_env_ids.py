"""The registered ids: each says which damper it is, and none makes Gymnasium warn.

``vivenv/BeamTMD-v0`` (c in [0.05, 5], linear map) and
``vivenv/BeamTMDWide-v0`` (c in [0.05, 18], log map) are two dampers, not two
versions of one env; the wide one's former id ``vivenv/BeamTMD-v1`` stays an
alias of its spec, so the committed runs that name it still make it, without
making Gymnasium call v0 "out of date".
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import vivenv  # noqa: F401  (registers the ids)
from vivenv.envs.config import CONTROL_MODES, ENV_IDS, V1_KWARGS

IDS = sorted(i for i in gym.registry if i.startswith("vivenv/"))


def test_the_registered_ids_are_the_documented_three() -> None:
    assert IDS == sorted(ENV_IDS)
    assert gym.registry[ENV_IDS.wide_alias] is gym.registry[ENV_IDS.wide]
    assert gym.spec(ENV_IDS.wide).kwargs == V1_KWARGS
    assert gym.spec(ENV_IDS.default).kwargs == {}


def test_the_alias_makes_the_wide_damper() -> None:
    for env_id in (ENV_IDS.wide, ENV_IDS.wide_alias):
        env = gym.make(env_id)
        cfg = env.unwrapped.config
        assert (cfg.c_min, cfg.c_max, cfg.damping_map) == (0.05, 18.0, "log")
        assert env.spec.id == ENV_IDS.wide
        env.close()


@pytest.mark.parametrize("control", CONTROL_MODES)
@pytest.mark.parametrize("env_id", IDS)
def test_make_and_both_checkers_record_no_warning(env_id: str, control: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, control=control)
        gym_check_env(env.unwrapped)  # Gymnasium's checker wants the raw env
        sb3_check_env(gym.make(env_id, control=control), warn=True)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_making_v0_prints_nothing_in_a_fresh_interpreter() -> None:
    # Gymnasium's logger writes its "out of date" notice once per process, in
    # colour, to stderr: a fresh interpreter sees what a new user sees.
    code = (
        "import gymnasium as gym, vivenv; "
        "gym.make('vivenv/BeamTMD-v0'); gym.make('vivenv/BeamTMD-v1')"
    )
    done = subprocess.run([sys.executable, "-W", "error", "-c", code],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert (done.returncode, done.stderr) == (0, "")
