"""BeamTMDEnv: registration, API conformance and semantics against the simulator."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")  # the "human" render mode must not need a display

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env as gym_check_env  # noqa: E402

from vivenv.envs.beam_tmd import BeamTMDEnv  # noqa: E402
from vivenv.envs.config import ENV_DT, ETA_REF  # noqa: E402
from vivenv.physics.model import M_PHI_MID, midspan_displacement, stroke  # noqa: E402

ENV_ID = "vivenv/BeamTMD-v0"
CONTROLS = ("semi-active", "active")
ABSORBERS = ("tmd", "none")
from _envtools import rollout  # noqa: E402


# ---------------------------------------------------------------- registration
def test_registered_with_versioned_id_and_time_limit():
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "vivenv.envs.beam_tmd:BeamTMDEnv"
    assert spec.max_episode_steps == 1000
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, BeamTMDEnv)
    env.close()


def test_import_does_not_load_torch_or_sb3():
    code = (
        "import sys, vivenv, gymnasium as gym; gym.make('vivenv/BeamTMD-v0').reset(seed=0); "
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_documented_full_observation_size_is_the_real_one():
    doc = BeamTMDEnv.__doc__
    m = re.search(r"\(6 \+ 2N \+ 2 \+ 2Nw entries: (\d+) by\s+default, N = (\d+) modes and "
                  r"Nw = (\d+) wake points\)", doc)  # fmt: skip
    assert m is not None
    count, N, Nw = map(int, m.groups())
    env = BeamTMDEnv(observation="full")
    assert (N, Nw) == (env.sim.asm.n_modes, env.sim.asm.n_wake)
    assert env.observation_space.shape == (count,) == (6 + 2 * N + 2 + 2 * Nw,)


def test_docstring_examples_run():
    import doctest

    import vivenv.envs.beam_tmd
    import vivenv.vector

    for module in (vivenv.envs.beam_tmd, vivenv.vector):
        assert doctest.testmod(module).failed == 0


# ---------------------------------------------------------------- checkers
@pytest.mark.parametrize("control", CONTROLS)
@pytest.mark.parametrize("absorber", ABSORBERS)
def test_gymnasium_and_sb3_checkers(control, absorber):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(ENV_ID, control=control, absorber=absorber, include_flow_speed=True)
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_full_observation_passes_checker():
    env = gym.make(ENV_ID, observation="full", control="active")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


# ---------------------------------------------------------------- semantics
def test_step_is_the_simulator_with_held_controls():
    env = BeamTMDEnv(flow_speed=1.2, warmup=5.0)
    env.reset(seed=3)
    x = env.state
    a = 0.3
    obs, reward, *_, info = env.step(np.array([a], np.float32))
    c = env.action_to_damping(np.float32(a))
    sim = env.sim
    stats = sim.advance(x, env.config.n_sub, 1.2, c=c)
    np.testing.assert_array_equal(env.state, x)
    assert reward == -stats[0] / ETA_REF**2
    assert info["damping"] == c and info["force"] == 0.0
    assert info["power"] == stats[2]
    assert info["time"] == pytest.approx(env.control_dt)


def test_observation_is_scaled_physics():
    env = BeamTMDEnv(flow_speed=1.1, warmup=5.0, observation="full", include_flow_speed=True)
    env.reset(seed=1)
    obs, *_ = env.step(np.array([-0.5], np.float32))
    asm, x = env.sim.asm, env.state
    phys = obs.astype(np.float64) * env.obs_scale
    N = asm.n_modes
    c = env.action_to_damping(-0.5)
    acc = env.sim.rhs(x, 1.1, c=c)[N : 2 * N]
    expected = [
        midspan_displacement(asm, x),
        x[asm.sl_v] @ asm.modal[M_PHI_MID],
        acc @ asm.modal[M_PHI_MID],
        stroke(asm, x),
    ]
    np.testing.assert_allclose(phys[:4], expected, rtol=1e-6)
    np.testing.assert_allclose(phys[6 : 6 + asm.n_state], x, rtol=1e-6, atol=1e-12)
    assert obs[5] == -0.5 and obs[-1] == np.float32(1.1)
    assert env.obs_names[:6] == ("eta", "eta_dot", "eta_ddot", "stroke", "stroke_rate", "action")
    assert len(env.obs_names) == obs.shape[0] == 6 + asm.n_state + 1
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


def test_action_maps():
    env = BeamTMDEnv(c_min=0.1, c_max=2.0, F_max=0.4)
    assert env.action_to_damping(-1) == pytest.approx(0.1)
    assert env.action_to_damping(1) == pytest.approx(2.0)
    assert env.action_to_damping(7) == pytest.approx(2.0)
    assert env.damping_to_action(env.action_to_damping(0.25)) == pytest.approx(0.25)
    assert env.damping_to_action(100.0) == 1.0
    assert env.force_to_action(0.2) == pytest.approx(0.5)
    assert env.force_to_action(-3.0) == -1.0
    assert env.action_to_force(0.5) == pytest.approx(0.2)


def test_active_control_force_and_effort():
    env = BeamTMDEnv(control="active", effort_weight=0.3, flow_speed=1.0)
    env.reset(seed=0)
    x = env.state
    obs, reward, *_, info = env.step(np.array([2.0], np.float32))  # clipped to 1
    assert info["force"] == env.config.F_max and info["damping"] == env.params.c
    stats = env.sim.advance(x, env.config.n_sub, 1.0, c=env.params.c, Fa=env.config.F_max)
    assert reward == -stats[0] / ETA_REF**2 - 0.3
    assert obs[5] == 1.0


@pytest.mark.parametrize("control", CONTROLS)
def test_bare_beam_ignores_the_action(control):
    runs = [
        rollout(BeamTMDEnv(absorber="none", control=control), np.full((30, 1), a, np.float32), 4)
        for a in (-1.0, 1.0)
    ]
    for (o1, r1, i1), (o2, r2, i2) in zip(*runs, strict=True):
        np.testing.assert_array_equal(o1[:5], o2[:5])
        assert r1 == r2 and i1["eta_mid"] == i2["eta_mid"]
        assert o1[3] == 0.0 and i1["damping"] == 0.0 and i1["force"] == 0.0


def test_eta_ref_makes_locked_in_bare_beam_score_about_minus_one():
    # The documented calibration: at the peak of lock-in (u = 1.2) the
    # uncontrolled, developed bare beam scores about -1 per step.
    env = BeamTMDEnv(absorber="none", flow_speed=1.2, warmup=100.0)
    env.reset(seed=0)
    rewards = [env.step(np.zeros(1, np.float32))[1] for _ in range(400)]
    assert -1.25 < np.mean(rewards) < -0.8


def test_integration_step_divides_control_interval():
    env = BeamTMDEnv()
    assert env.sim.dt == ENV_DT == 0.0125
    assert env.config.n_sub * env.sim.dt == pytest.approx(env.control_dt, rel=1e-12)
    assert BeamTMDEnv(dt=0.0025).config.n_sub == 10
    auto = BeamTMDEnv(control_dt=0.03, dt=None).sim.dt
    assert auto <= ENV_DT and (0.03 / auto) == pytest.approx(round(0.03 / auto))
    with pytest.raises(ValueError, match=r"control_dt=0.025 must be a whole number .* dt=0.002"):
        BeamTMDEnv(dt=0.002)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"control": "passive"}, ValueError, "control must be one of .* got 'passive'"),
        ({"absorber": "mtmd"}, ValueError, "absorber must be one of .* got 'mtmd'"),
        ({"observation": "pixels"}, ValueError, "observation must be one of .* got 'pixels'"),
        ({"c_min": 1.0, "c_max": 0.5}, ValueError, r"c_max must be > c_min=1.0, got 0.5"),
        ({"c_min": -0.1}, ValueError, r"c_min must be >= 0, got -0.1"),
        ({"F_max": 0.0}, ValueError, r"F_max must be > 0, got 0.0"),
        ({"flow_speed": -1.0}, ValueError, r"flow_speed must be >= 0, got -1.0"),
        ({"flow_speed": float("nan")}, ValueError, r"flow_speed must be finite, got nan"),
        ({"stroke_limit": 0}, ValueError, r"stroke_limit must be > 0, got 0"),
        ({"eta_ref": "big"}, TypeError, r"eta_ref must be a real number, got 'big'"),
        ({"warmup": -2.0}, ValueError, r"warmup must be >= 0, got -2.0"),
        ({"failure_penalty": -1.0}, ValueError, r"failure_penalty must be >= 0, got -1.0"),
        ({"control_dt": 1e6}, ValueError, r"control_dt must be <= 100.0 time units, got 1000000.0"),
        ({"control_dt": 20.0, "dt": 1e-4}, ValueError, r"control_dt=20.0 takes 200000 integ"),
        ({"params": 3}, TypeError, r"params must be a SystemParams, a preset name or None, got 3"),
        ({"params": "nope"}, ValueError, r"unknown preset 'nope'"),
        ({"include_flow_speed": 1}, TypeError, r"include_flow_speed must be a bool, got 1"),
        ({"render_mode": "ansi"}, ValueError, r"render_mode must be None or one of .* 'ansi'"),
    ],
)
def test_invalid_arguments(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        BeamTMDEnv(**kwargs)


def test_params_preset_and_absorber_override():
    env = BeamTMDEnv(params="in-vacuo", absorber="none")
    assert env.params.absorber == "none" and env.params.m_a == 0.0
    assert env.params.omega_1 == pytest.approx(np.pi**2)


def test_bad_actions_raise_and_leave_the_state():
    env = BeamTMDEnv()
    env.reset(seed=0)
    env.step(np.array([0.2], np.float32))
    x = env.state
    with pytest.raises(ValueError, match=r"action must be finite, got array\(\[nan\]"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match=r"action must be an array of shape \(1,\), got array"):
        env.step(np.zeros(2))
    with pytest.raises(TypeError, match=r"action must be an array of shape \(1,\), got None"):
        env.step(None)
    np.testing.assert_array_equal(env.state, x)
    assert env.last_action == pytest.approx(0.2)
    assert env.step(0.1)[0][5] == pytest.approx(0.1)  # a bare number is accepted
