"""``vivenv.diff.BeamTMDGymnax``: the twin as a gymnax env, held to the Gymnasium env.

From the same state (a numba ``get_state()`` snapshot) and the same actions, an
episode of the functional env equals ``gym.make("vivenv/BeamTMD-v0")``'s:
``eta_mid`` within 1e-9 of its largest value over 1000 steps at lock-in, the
float32 observations (full state and flow speed included) and rewards to
float32 rounding, truncation at the same step, divergence ended and rolled
back the same way; its warm-up from the same drawn state is the numba
env's; the gradient of a step's reward is the numba env's central
difference. The gymnax API: spaces, dtypes, ``jit(vmap)`` over copies with
different flow speeds (one drawn from a range), auto-reset at the time
limit (``step_batch``, which computes resets only when one is due, equal to
``vmap(step)``), one-line errors on refused settings. Compiles are few: one episode
scan, one warm-up, one step gradient, one batched episode.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnax")
jax = pytest.importorskip("jax")

import gymnasium as gym  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import vivenv  # noqa: E402, F401  (registers the env ids)
from vivenv.diff import BeamTMDGymnax, EnvState  # noqa: E402
from vivenv.envs.actions import damping_to_action  # noqa: E402
from vivenv.envs.reset import draw_reset  # noqa: E402
from vivenv.physics.model import state_offsets  # noqa: E402

N_STEPS = 1000
PARITY = 1e-9
KW = dict(flow_speed=1.0, warmup=25.0, observation="full", include_flow_speed=True)


def f32_close(got, want) -> None:
    """Equal to float32 rounding of the largest entry.

    Per entry would be too strict: the antisymmetric modes (``y_2``, ``y_4`` ...
    of the full state) stay at round-off, 1e-18 of the symmetric ones, and the
    twin's sums in another order round off differently there.
    """
    want = np.asarray(want, dtype=np.float64)
    np.testing.assert_allclose(np.asarray(got, dtype=np.float64), want, rtol=3e-7,
                               atol=3e-7 * np.abs(want).max())  # fmt: skip


def actions(n: int, dt: float) -> np.ndarray:
    """A smooth history that also leaves [-1, 1] (the clipping is part of the step)."""
    t = np.arange(n) * dt
    a = 1.3 * np.sin(2 * np.pi * t / 7.0) + 0.25 * np.cos(2 * np.pi * t / 2.3)
    return a.astype(np.float32)[:, None]


def test_an_episode_equals_the_gymnasium_envs():
    env = gym.make("vivenv/BeamTMD-v0", **KW)  # TimeLimit(1000) around BeamTMDEnv
    base = env.unwrapped
    u, x0 = draw_reset(np.random.default_rng(4), base.config, base.sim.asm, 1.0, None)
    obs0, _ = env.reset(seed=0, options={"state": x0})
    genv = BeamTMDGymnax(**KW)
    assert genv.obs_names == base.obs_names and len(genv.obs_names) == 93
    # the warm-up from the same drawn state: 2000 passive steps
    g_obs0, g0 = jax.jit(genv.reset_to)(x0, u)
    x_env = base.state
    assert np.max(np.abs(np.asarray(g0.x) - x_env)) / np.max(np.abs(x_env)) < PARITY
    f32_close(g_obs0, obs0)
    assert not bool(g0.warmup_diverged)

    # the episode from the numba env's snapshot
    state = genv.state_from_snapshot(base.get_state())
    f32_close(genv.get_obs(state), obs0)
    acts = actions(N_STEPS, base.control_dt)
    params = genv.default_params

    @jax.jit
    def run(s, A):
        def body(s, a):
            o, s, r, term, info = genv.step_env(jax.random.key(0), s, a, params)
            return s, (o, r, term, genv.is_truncated(s, params), info["eta_mid"])

        return jax.lax.scan(body, s, A)

    _, (obs, rew, term, trunc, eta) = run(state, jnp.asarray(acts))
    e_obs, e_rew, e_eta, e_end = [], [], [], []
    for k in range(N_STEPS):
        o, r, te, tr, info = env.step(acts[k])
        e_obs.append(o), e_rew.append(r), e_eta.append(info["eta_mid"]), e_end.append((te, tr))
    e_eta = np.array(e_eta)
    scale = np.max(np.abs(e_eta))
    assert scale > 1e-3  # a developed vibration, not a decayed one
    assert np.max(np.abs(np.asarray(eta) - e_eta)) / scale < PARITY
    assert obs.dtype == jnp.float32 and rew.dtype == jnp.float32
    f32_close(obs, np.array(e_obs))
    f32_close(rew, np.array(e_rew))
    assert not np.any(term) and [te for te, _ in e_end] == [False] * N_STEPS
    assert np.flatnonzero(trunc).tolist() == [N_STEPS - 1]
    assert [k for k, (_, tr) in enumerate(e_end) if tr] == [N_STEPS - 1]

    # divergence: terminated, rolled back, a finite observation, the numba env's reward
    blown = state.replace(x=state.x * 1e6)
    _, (obs, rew, term, _, _) = run(blown, jnp.asarray(acts))
    snap = base.get_state()
    snap.update(x=np.asarray(blown.x), steps=0, status=0)
    base.set_state(snap)
    o, r, te, _, info = base.step(acts[0])
    assert te and info["termination_reason"] == "diverged"
    assert bool(term[0]) and np.all(np.isfinite(np.asarray(obs)))
    f32_close(obs[0], o)
    assert float(rew[0]) == pytest.approx(r, rel=3e-7)


def test_the_step_reward_gradient_is_the_numba_envs_central_difference():
    env = gym.make("vivenv/BeamTMD-v0", flow_speed=1.0, warmup=10.0).unwrapped
    env.reset(seed=1)
    snap = env.get_state()
    genv = BeamTMDGymnax(flow_speed=1.0).with_transition_gradients()
    state = genv.state_from_snapshot(snap)

    def reward(a):
        return genv.step_env(jax.random.key(0), state, a, genv.default_params)[2]

    a, h = 0.3, 1e-4
    g = float(jax.jit(jax.grad(lambda a: reward(a).astype(jnp.float64)))(jnp.float64(a)))

    def numba_reward(a):
        env.set_state(snap)
        return env.step(np.array([a]))[1]

    fd = (numba_reward(a + h) - numba_reward(a - h)) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4)


def test_gymnax_api_vmap_over_flow_speeds_truncation_and_bad_settings():
    env = BeamTMDGymnax(max_episode_steps=4)
    assert env.name == "BeamTMDGymnax" and env.num_actions == 1
    act, obs_sp = env.action_space(), env.observation_space(env.default_params)
    assert act.shape == (1,) and act.dtype == jnp.float32 and (act.low, act.high) == (-1.0, 1.0)
    assert obs_sp.shape == (6,) and obs_sp.dtype == jnp.float32
    # the Gymnasium env's bounds (float32's largest value on the physical channels)
    assert float(obs_sp.low[5]) == -1.0 and float(obs_sp.high[0]) == np.finfo(np.float32).max
    p = env.default_params
    assert p.max_steps_in_episode == 4 and p.flow_speed == 1.0 and np.isnan(p.flow_speed_low)
    # three copies: u = 0.6, u = 1.4, and u drawn from [1.2, 1.3] at each reset
    copies = [p.replace(flow_speed=0.6), p.replace(flow_speed=1.4),
              p.replace(flow_speed_low=1.2, flow_speed_high=1.3)]  # fmt: skip
    P = jax.tree.map(lambda *v: jnp.asarray(v), *copies)
    n = 6

    @jax.jit
    def episode(key):
        k0, k1 = jax.random.split(key)
        obs0, s0 = jax.vmap(env.reset)(jax.random.split(k0, 3), P)

        def pick(o, s, r, te, tr, info):
            return o, s.time, s.flow_speed, r, te, tr, info["final_observation"]

        def body(carry, k):
            a = jnp.full((3, 1), 0.5, jnp.float32)
            keys = jax.random.split(k, 3)
            looped = jax.vmap(env.step)(keys, carry[0], a, P)
            batched = env.step_batch(keys, carry[1], a, P)  # resets only when one is due
            return (looped[1], batched[1]), (pick(*looped), pick(*batched))

        return obs0, s0, jax.lax.scan(body, (s0, s0), jax.random.split(k1, n))[1]

    obs0, s0, (looped, batched) = episode(jax.random.key(7))
    obs, time, u, rew, term, trunc, final = looped
    for got, want in zip(batched, looped, strict=True):  # step_batch is vmap(step), bit for bit
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert isinstance(s0, EnvState) and s0.x.shape == (3, env.n_state)
    assert s0.x.dtype == jnp.float64 and s0.time.dtype == jnp.int32
    assert obs0.shape == (3, 6) and obs0.dtype == jnp.float32 and obs.shape == (n, 3, 6)
    assert bool(jnp.all(jax.vmap(obs_sp.contains)(obs0)))
    u0 = np.asarray(s0.flow_speed)
    assert u0[:2].tolist() == [0.6, 1.4] and 1.2 <= u0[2] <= 1.3
    # the wake starts on its small oscillation: amplitude in [0.05, 0.15], beam at rest
    _, _, i_q, i_p = state_offsets(env.spec.n_modes, env.spec.n_wake)
    q = np.asarray(s0.x[:, i_q:i_p])
    assert np.all(s0.x[:, :i_q] == 0.0) and np.all((np.abs(q) <= 0.15) & (q == q[:, :1]))
    # truncated after 4 steps, then auto-reset: a fresh episode, a new draw for copy 3
    assert np.asarray(time)[:, 0].tolist() == [1, 2, 3, 0, 1, 2]
    assert np.flatnonzero(np.asarray(trunc)[:, 0]).tolist() == [3] and not np.any(term)
    assert np.all(np.asarray(trunc)[3]) and not np.array_equal(obs[3], final[3])
    assert np.array_equal(obs[2], final[2])
    u = np.asarray(u)
    assert np.all(u[:, 0] == 0.6) and np.all(u[:, 1] == 1.4)
    assert u[3, 2] != u0[2] and 1.2 <= u[3, 2] <= 1.3 and u[2, 2] == u0[2]
    rew = np.asarray(rew)
    assert rew.dtype == np.float32 and np.all(rew < 0) and len(set(rew[2].tolist())) == 3
    # the applied action is observed; a fresh episode shows the passive damping's action
    assert np.all(np.asarray(final)[:, :, 5] == 0.5)
    a_reset = np.float32(damping_to_action(env.config, env.config.params.c))
    assert np.all(np.asarray(obs0)[:, 5] == a_reset) and np.all(np.asarray(obs)[3, :, 5] == a_reset)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(control="active"), "control='active' is not supported by BeamTMDGymnax"),
        (dict(device="mr"), "device='mr' is not supported by BeamTMDGymnax"),
        (dict(stroke_limit=0.05), "stroke_limit=0.05 is not supported"),
        (dict(n_envs=4), "n_envs=4 is not an argument of BeamTMDGymnax"),
        (dict(privileged=True), "privileged=True is not supported"),
        (dict(flow_sped=1.0), "'flow_sped' is not a keyword argument of the env"),
        (dict(c_max=-1.0), "c_max must be > 0"),
        (dict(flow_speed_range=(1.4, 0.8)), "flow_speed_range must have low <= high"),
        (dict(max_episode_steps=0), "max_episode_steps must be"),
    ],
)
def test_refused_settings_are_one_line_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        BeamTMDGymnax(**kwargs)
    assert "\n" not in str(err.value)


def test_the_docstring_example_runs():
    import doctest

    from vivenv.diff import gymnax_env

    result = doctest.testmod(gymnax_env)
    assert result.attempted >= 4 and result.failed == 0
