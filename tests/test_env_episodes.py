"""BeamTMDEnv: episodes, determinism, failure, pickling, rendering, SB3."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")  # the "human" render mode must not need a display

import gymnasium as gym  # noqa: E402

from vivenv.envs import batch as _batch  # noqa: E402
from vivenv.envs.beam_tmd import BeamTMDEnv  # noqa: E402
from vivenv.envs.config import ETA_REF  # noqa: E402

ENV_ID = "vivenv/BeamTMD-v0"
CONTROLS = ("semi-active", "active")
ABSORBERS = ("tmd", "none")
# check_env's only complaint: the documented unbounded physical channels.
INFINITE_BOUND = "A Box observation space m"
from _envtools import assert_all_parameters_changed, assert_same, random_actions, rollout  # noqa: E402


# ---------------------------------------------------------------- episodes
def test_reset_draws_wake_from_np_random_and_is_reproducible():
    env = BeamTMDEnv()
    asm = env.sim.asm
    env.reset(seed=5)
    x1 = env.state
    env.reset(seed=5)
    np.testing.assert_array_equal(env.state, x1)
    env.reset(seed=6)
    assert not np.array_equal(env.state, x1)
    q = x1[asm.sl_q]
    assert np.all(q == q[0]) and np.all(x1[: 2 * asm.n_modes + 2] == 0.0)
    amp = np.hypot(q[0], x1[asm.sl_qd][0] / (env.params.Omega_0s * env.flow_speed))
    assert 0.05 <= amp <= 0.15


@pytest.mark.parametrize("control", CONTROLS)
def test_same_seed_same_trajectory_bit_for_bit(control):
    actions = random_actions(150)
    runs = [rollout(gym.make(ENV_ID, control=control), actions, seed=11) for _ in range(2)]
    assert_same(*runs)
    # and an unseeded second episode continues the seeded stream identically
    envs = [gym.make(ENV_ID, control=control) for _ in range(2)]
    for env in envs:
        rollout(env, actions[:5], seed=2)
    assert_same(*(rollout(env, actions[:20], seed=None) for env in envs))


def test_reset_options():
    env = BeamTMDEnv()
    _, info = env.reset(seed=0, options={"flow_speed": 1.3})
    assert info["flow_speed"] == 1.3 and env.flow_speed == 1.3
    env.reset(seed=0)
    assert env.flow_speed == 1.3  # persists until changed
    env.set_flow_speed(0.7)
    assert env.step(np.zeros(1, np.float32))[4]["flow_speed"] == 0.7
    x0 = np.zeros(env.sim.n_state)
    x0[0] = 0.01
    env.reset(options={"state": x0})
    np.testing.assert_array_equal(env.state, x0)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['speed'\]"):
        env.reset(options={"speed": 1.0})
    with pytest.raises(ValueError, match=r"flow_speed must be >= 0, got -0.5"):
        env.set_flow_speed(-0.5)


def test_warmup_is_rounded_up_to_whole_steps():
    steps = [BeamTMDEnv(warmup=w).config.n_warmup for w in (0.0, 1e-4, 0.03, 25.0)]
    assert steps == [0, 1, 3, 2000]  # dt = 0.0125: 0.03 is 2.4 steps; 25.0 not 2001
    states = []
    for w in (0.0, 1e-4):
        env = BeamTMDEnv(warmup=w)
        env.reset(seed=0)
        states.append(env.state)
    assert not np.array_equal(*states)  # a tiny warm-up still integrates one step


def test_warmup_develops_the_vibration():
    env = BeamTMDEnv(absorber="none", flow_speed=1.2, warmup=30.0)
    obs, info = env.reset(seed=0)
    peak = max(abs(env.step(np.zeros(1, np.float32))[4]["eta_mid"]) for _ in range(40))
    assert peak > 0.02  # the developed lock-in amplitude (~0.033), not the initial rest


def test_stroke_limit_terminates_and_time_limit_truncates():
    env = gym.make(ENV_ID, stroke_limit=1e-7, flow_speed=1.2, warmup=10.0)
    env.reset(seed=0)
    _, _, terminated, truncated, info = env.step(np.zeros(1, np.float32))
    assert terminated and not truncated and info["termination_reason"] == "stroke_limit"
    env = gym.make(ENV_ID, max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


def episode_return(env, policy, seed=0):
    """Return, length and termination flag of one episode of ``policy(obs)``."""
    obs, _ = env.reset(seed=seed)
    total, k = 0.0, 0
    while True:
        obs, r, term, trunc, _ = env.step(policy(obs))
        total, k = total + r, k + 1
        if term or trunc:
            return total, k, term


def test_failing_on_purpose_does_not_pay():
    def zero(obs):
        return np.zeros(1, np.float32)

    def pump(obs):  # push along the stroke rate: breaks the stroke limit within steps
        return np.array([1.0 if obs[4] >= 0 else -1.0], np.float32)

    returns = {}
    for penalty in (None, 0.0):
        env = gym.make(ENV_ID, control="active", stroke_limit=0.01, failure_penalty=penalty)
        r_zero, k_zero, term_zero = episode_return(env, zero)
        r_pump, k_pump, term_pump = episode_return(env, pump)
        assert (k_zero, term_zero) == (1000, False) and term_pump and k_pump < 50
        returns[penalty] = r_zero, r_pump, k_pump
    r_zero, r_pump, k_pump = returns[None]
    assert r_pump < r_zero  # the default penalty removes the incentive...
    assert returns[0.0][1] > returns[0.0][0]  # ...which without it is real
    assert r_pump == pytest.approx(returns[0.0][1] - 2.0 * (1000 - k_pump), rel=1e-12)


def test_default_failure_penalty_counts_to_the_episode_length():
    step = np.zeros(1, np.float32)

    def first_reward(env):
        env.reset(seed=0)
        return env.step(step)[1]

    kwargs = {"stroke_limit": 1e-7, "flow_speed": 1.2, "warmup": 10.0}
    base = first_reward(BeamTMDEnv(failure_penalty=0.0, **kwargs))
    assert first_reward(BeamTMDEnv(**kwargs)) == base - 2.0 * 999  # no spec: T = 1000
    assert first_reward(BeamTMDEnv(failure_penalty=7.0, **kwargs)) == base - 7.0
    gym.register(
        "vivenv-test/Short-v0", entry_point="vivenv.envs.beam_tmd:BeamTMDEnv", max_episode_steps=50
    )
    try:
        assert first_reward(gym.make("vivenv-test/Short-v0", **kwargs)) == base - 2.0 * 49
    finally:
        del gym.registry["vivenv-test/Short-v0"]


def test_divergence_terminates_with_rolled_back_state():
    env = BeamTMDEnv(failure_penalty=50.0)
    x0 = np.zeros(env.sim.n_state)
    x0[env.sim.asm.sl_q] = 1e6  # a wake far outside its limit cycle blows up
    env.reset(options={"state": x0})
    obs, reward, terminated, _, info = env.step(np.zeros(1, np.float32))
    assert terminated and info["termination_reason"] == "diverged"
    np.testing.assert_array_equal(env.state, x0)
    assert np.all(np.isfinite(obs)) and reward <= -50.0


def test_one_compiled_call_per_step(monkeypatch):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    calls = []
    kernel = _batch.step_rows
    monkeypatch.setattr(_batch, "step_rows", lambda *a: calls.append(1) or kernel(*a))
    for _ in range(5):
        env.step(np.zeros(1, np.float32))
    assert len(calls) == 5


# ---------------------------------------------------------------- pickling
def test_pickle_mid_episode_restores_the_trajectory():
    env = gym.make(ENV_ID, control="active")
    actions = random_actions(40, seed=3)
    env.reset(seed=9)
    for a in actions[:20]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in actions[20:]:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


# ---------------------------------------------------------------- rendering
def test_rgb_frame_shows_the_deflection_and_absorber():
    env = BeamTMDEnv(render_mode="rgb_array")
    asm = env.sim.asm
    x0 = np.zeros(asm.n_state)
    x0[0] = ETA_REF  # first mode up: midspan deflects up
    env.reset(options={"state": x0})
    frame = env.render()
    assert frame.shape == (240, 480, 3) and frame.dtype == np.uint8
    r = env._renderer
    blue = np.all(frame == (30, 60, 160), axis=-1)
    col = 300  # off midspan, clear of the absorber's suspension
    rows = np.flatnonzero(blue[:, col])
    xi = (col - 40) / r.span_px
    lift = r.exaggeration * r.span_px * ETA_REF * np.sqrt(2) * np.sin(np.pi * xi)
    assert lift > 20 and abs(rows.mean() - (r.row0 - lift)) < 1.5
    assert np.any(np.all(frame == (200, 40, 40), axis=-1))  # the absorber mass
    bare = BeamTMDEnv(render_mode="rgb_array", absorber="none")
    bare.reset(options={"state": x0})
    assert not np.any(np.all(bare.render() == (200, 40, 40), axis=-1))


def test_render_modes_and_close_twice():
    env = BeamTMDEnv(render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.step(np.zeros(1, np.float32))
    pickle.dumps(env)  # the window is not pickled
    env.close()
    env.close()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert BeamTMDEnv().render() is None
    assert any("render_mode" in str(w.message) for w in caught)


# ---------------------------------------------------------------- SB3
def test_runs_under_subproc_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "module:id" makes gym.make import vivenv in the fresh worker processes.
    venv = make_vec_env(f"vivenv:{ENV_ID}", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = venv.reset()
    for _ in range(5):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), np.float32))
    assert obs.shape == (2, 6) and np.all(rewards <= 0) and "eta_mid" in infos[0]
    venv.close()


@pytest.mark.slow
def test_ppo_smoke_on_random_flow_speed():
    from stable_baselines3 import PPO

    from agents.training.session import folderless_logger
    from vivenv.wrappers import RandomFlowSpeed

    env = RandomFlowSpeed(gym.make(ENV_ID, max_episode_steps=200), low=0.8, high=1.4)
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.set_logger(folderless_logger())  # SB3's default makes a folder in the temp dir
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=2048)
    assert_all_parameters_changed(before, model)
    # every finished 200-step episode reached the Monitor (10 of them in 2048 steps)
    lengths = [ep["l"] for ep in model.ep_info_buffer]
    assert lengths == [200] * 10


def test_same_seed_same_rewards_in_a_fresh_process():
    code = (
        "import numpy as np, gymnasium as gym, vivenv\n"
        "env = gym.make('vivenv/BeamTMD-v0', control='active', flow_speed=1.2)\n"
        "env.reset(seed=123)\n"
        "acts = np.random.default_rng(4).uniform(-1, 1, (50, 1)).astype(np.float32)\n"
        "rewards = [float(env.step(a)[1]) for a in acts]\n"
    )
    here: dict = {}
    exec(code, here)
    out = subprocess.run(
        [sys.executable, "-c", code + "print(repr(rewards))"],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    assert out.strip() == repr(here["rewards"])  # repr: every digit of every float
    assert len(set(here["rewards"])) == 50
