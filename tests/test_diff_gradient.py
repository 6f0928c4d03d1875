"""``vivenv.diff.window_cost``: the exact gradient against central differences of the numba env.

The cost is the env's own (``sum(info["eta_mid"]**2)`` from step ``skip`` on,
stepping a restored copy with the actions); the gradient's directional
derivatives on random directions equal central differences of that numba cost
within 1e-4 relative, below and at lock-in; batched copies equal single
calls; the env is left untouched; bad input is one ``ValueError`` line.
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import vivenv.diff as D  # noqa: E402
from vivenv.envs.config import V1_KWARGS  # noqa: E402
from vivenv.physics.integrate import SimulationDiverged  # noqa: E402
from vivenv.vector import BeamTMDVecEnv  # noqa: E402

N = 160
SKIP = 40
FD_STEP = 1e-4


@pytest.fixture(scope="module")
def venv():
    env = BeamTMDVecEnv(3, flow_speed=[0.7, 1.0, 0.7], warmup=20.0, **V1_KWARGS)
    env.seed(5)
    env.reset()
    return env


def numba_cost(venv, i: int, actions: np.ndarray, skip: int) -> float:
    """The window cost by stepping a restored numba copy (what the evaluation scores)."""
    state = venv.get_state(i)
    env = BeamTMDVecEnv(1, flow_speed=state["flow_speed"], warmup=0.0, **V1_KWARGS)
    env.seed(0)
    env.reset()
    env.set_state(0, state)
    cost = 0.0
    for k, a in enumerate(actions):
        _, _, _, info = env.step(np.array([[a]]))
        if k >= skip:
            cost += info[0]["eta_mid"] ** 2
    return cost


def history(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 0.025
    return np.clip(0.5 * np.sin(2 * np.pi * t / 5.0 + rng.uniform(0, 6)) + 0.1, -0.9, 0.9)


@pytest.mark.parametrize("i", [0, 1], ids=["u0.7", "u1.0-lock-in"])
def test_directional_derivatives_match_central_differences(venv, i):
    a = history(i)
    before = venv.get_state(i)
    cost, g = D.window_cost(venv, i, a, SKIP)
    assert cost == pytest.approx(numba_cost(venv, i, a, SKIP), rel=1e-9)
    assert g.shape == a.shape and np.all(np.isfinite(g))
    rng = np.random.default_rng(100 + i)
    for _ in range(2):
        d = rng.standard_normal(N)
        d /= np.linalg.norm(d)
        fd = (numba_cost(venv, i, a + FD_STEP * d, SKIP)
              - numba_cost(venv, i, a - FD_STEP * d, SKIP)) / (2 * FD_STEP)  # fmt: skip
        assert abs(fd - g @ d) <= 1e-4 * abs(g @ d)
    after = venv.get_state(i)
    np.testing.assert_array_equal(before["x"], after["x"])
    assert before["steps"] == after["steps"]


def test_batched_copies_equal_single_calls(venv):
    hist = np.stack([history(7), history(8)])
    costs, grads = D.window_cost(venv, [2, 0], hist, SKIP)
    assert costs.shape == (2,) and grads.shape == (2, N)
    for row, j in enumerate((2, 0)):
        c, g = D.window_cost(venv, j, hist[row][:, None], SKIP)
        assert g.shape == (N, 1)
        assert c == pytest.approx(costs[row], rel=1e-12)
        np.testing.assert_allclose(g[:, 0], grads[row], rtol=1e-9, atol=1e-15)
    c_only, none = D.window_cost(venv, [2, 0], hist, SKIP, grad=False)
    assert none is None
    np.testing.assert_allclose(c_only, costs, rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(i=0, actions=np.full(N, 1.5)), "actions must lie in \\[-1, 1\\]"),
        (dict(i=0, actions=np.full(N, np.nan)), "actions must be finite"),
        (dict(i=0, actions=np.zeros((N, 2))), "actions must have shape \\(n,\\) or \\(n, 1\\)"),
        (dict(i=[0, 1], actions=np.zeros(N)), "actions must have shape \\(2, n\\)"),
        (dict(i=3, actions=np.zeros(N)), "i=3 is out of range: the env has 3 copies"),
        (dict(i="0", actions=np.zeros(N)), "i must be a copy index"),
        (dict(i=0, actions=np.zeros(N), skip=N), "skip must be an integer in \\[0, 159\\]"),
    ],
)
def test_bad_input_is_one_line_naming_the_argument(venv, kwargs, match):
    kwargs.setdefault("skip", SKIP)
    with pytest.raises(ValueError, match=match) as err:
        D.window_cost(venv, **kwargs)
    assert "\n" not in str(err.value)


def test_only_the_semi_active_viscous_env():
    env = BeamTMDVecEnv(1, control="active", warmup=0.0)
    env.reset()
    with pytest.raises(ValueError, match="venv must be a semi-active env"):
        D.window_cost(env, 0, np.zeros(10))
    with pytest.raises(ValueError, match="venv must be a vivenv BeamTMDVecEnv"):
        D.window_cost(object(), 0, np.zeros(10))


def test_a_blow_up_is_reported_not_returned(venv):
    state = venv.get_state(1)
    env = BeamTMDVecEnv(1, flow_speed=1.0, warmup=0.0, **V1_KWARGS)
    env.reset()
    state["x"] = state["x"] * 1e6  # far past any physical amplitude: the step diverges
    env.set_state(0, state)
    with pytest.raises(SimulationDiverged, match="non-finite"):
        D.window_cost(env, 0, np.zeros(N), SKIP, grad=False)
