"""The twin (``vivenv.diff``) against the numba env: the same arithmetic, the same episodes.

The numba kernels are the reference. From the same state (``get_state`` after a
seeded reset and warm-up) and the same smooth open-loop action history, the
twin's ``eta_mid`` over 1000 control steps equals the env's ``info["eta_mid"]``
within 1e-9 of its largest value, below, at and above lock-in (v0 and v1
damper ranges); its constants and assembled arrays are the kernels'.
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import vivenv.diff as D  # noqa: E402
from vivenv.diff import twin as T  # noqa: E402
from vivenv.envs.config import V1_KWARGS  # noqa: E402
from vivenv.physics import kernels as K  # noqa: E402
from vivenv.physics.model import assemble  # noqa: E402
from vivenv.physics.params import SystemParams  # noqa: E402
from vivenv.vector import BeamTMDVecEnv  # noqa: E402

N_STEPS = 1000
PARITY = 1e-9


def smooth_history(n: int, dt: float, phase: float = 0.0) -> np.ndarray:
    t = np.arange(n) * dt
    return 0.6 * np.sin(2 * np.pi * t / 7.0 + phase) + 0.25 * np.cos(2 * np.pi * t / 2.3)


def test_constants_and_arrays_are_the_kernels():
    assert (T.SERIES_TOL, T.DEGENERATE_SPLIT, T.REFRESH_MARGIN) == (
        K._SERIES_TOL, K._DEGENERATE_SPLIT, K.REFRESH_MARGIN)  # fmt: skip
    assert T._ETD_SCALAR == K._ETD_SCALAR
    p = SystemParams()
    asm = assemble(p)
    for h in (0.0125, 0.00625):
        assert T.refresh_tolerance(p, h) == K.refresh_tolerance.py_func(asm.kernel, h)
    venv = BeamTMDVecEnv(1, warmup=0.0)
    spec = D.step_spec(venv.config)
    tm = D.twin_model(p, spec)
    for name in ("modal", "P", "L", "D1", "wq"):
        np.testing.assert_array_equal(np.asarray(getattr(tm, name)), getattr(asm, name))
    np.testing.assert_array_equal(np.asarray(tm.sc), asm.scalars)
    # the tabulated blocks are the kernel's blocks at each level (first levels checked)
    ws = K.workspace(asm.n_state, asm.n_modes, asm.D1.shape[0])
    for level in (0, 1, 3, 7):
        s_add, g_add = np.zeros(asm.n_modes), np.zeros(asm.n_modes)
        ws[:] = 0.0
        K.frozen_axial.py_func(level * spec.S_tol, asm.modal, asm.scalars, asm.n_modes,
                               s_add, g_add)  # fmt: skip
        N = asm.n_modes
        A, C = ws[K.WS_BLOCK : K.WS_BLOCK + 2], ws[K.WS_COEF : K.WS_COEF + 12]
        K.block_coefficients(asm.modal, asm.scalars[0], s_add, g_add, spec.dt, A, C,
                             asm.n_modes)  # fmt: skip
        A, C = A[:, :N], C[:, :N]
        np.testing.assert_allclose(np.asarray(tm.blocks[level]), A, rtol=1e-15, atol=0)
        coef = np.asarray(tm.coef[level]).reshape(12, -1)
        np.testing.assert_allclose(coef, C, rtol=1e-12, atol=1e-15 * np.abs(C).max())


@pytest.mark.parametrize(
    "u, kwargs",
    [(0.6, V1_KWARGS), (1.0, {}), (1.4, {})],
    ids=["u0.6-v1", "u1.0-lock-in-v0", "u1.4-v0"],
)
def test_eta_mid_over_1000_steps_equals_the_numba_env(u, kwargs):
    venv = BeamTMDVecEnv(1, flow_speed=u, warmup=25.0, **kwargs)
    venv.seed(11)
    venv.reset()
    state = venv.get_state(0)
    acts = smooth_history(N_STEPS, venv.control_dt, phase=u)
    eta_env = np.empty(N_STEPS)
    for k in range(N_STEPS):
        _, _, _, info = venv.step(acts[k : k + 1, None])
        eta_env[k] = info[0]["eta_mid"]
    spec = D.step_spec(venv.config)
    tm = D.twin_model(venv.config.params, spec)
    run = jax.jit(D.rollout, static_argnums=(1, 5))
    _, out = run(tm, spec, state["x"], state["flow_speed"], acts, False)
    eta_twin = np.asarray(out.eta_mid)
    assert bool(np.all(out.finite))
    scale = np.max(np.abs(eta_env))
    assert scale > 1e-3  # a real response, not a decayed one
    assert np.max(np.abs(eta_twin - eta_env)) / scale < PARITY
    # the reward's mean square and the damper power, too
    rew = -np.asarray(out.mean_eta2) / venv.config.eta_ref**2
    assert rew[-1] == pytest.approx(float(venv._batch.buf.rew[0]), rel=1e-9)


def test_sensors_are_the_env_observation():
    venv = BeamTMDVecEnv(1, flow_speed=1.1, warmup=10.0)
    venv.seed(2)
    obs = venv.reset()
    st = venv.get_state(0)
    spec = D.step_spec(venv.config)
    tm = D.twin_model(venv.config.params, spec)
    c = T.damping_of_action(spec, st["action"])
    s = np.asarray(T.sensors(tm, spec, st["x"], st["flow_speed"], c))
    np.testing.assert_allclose(s / venv.obs_scale[:5], obs[0, :5], rtol=1e-6)
