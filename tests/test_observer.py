"""``mpc-observer``: the ETKF (``agents.references.estimator``) and the controller built on it."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from agents import registry
from agents.evaluation.rollout import EvalSettings, rollout
from agents.evaluation.tuning import lookup
from agents.references import WARM_START_LAW
from agents.references.estimator import MEASURED, EnsembleFilter, FilterSettings, etkf
from agents.references.mpc import MPC, MPCSettings
from agents.references.mpc_observer import MPCObserver
from vivenv.vector import BeamTMDVecEnv

#: The two speeds of the references' test (below and inside lock-in), short windows.
SHORT = EvalSettings(speeds=(0.8, 1.3), episodes=1, n_steps=160, skip=80)


@pytest.fixture(scope="module")
def tuned() -> dict:
    values = lookup(EvalSettings(), log=lambda _: None)
    assert WARM_START_LAW in values, "committed tuned baselines missing"
    return values


class NoTruth:
    """A vector env that refuses ``get_state``: what a deployed controller may not read."""

    def __init__(self, env: Any) -> None:
        self._env = env

    def get_state(self, index: int) -> dict:
        raise AssertionError("mpc-observer read the true state")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)


def test_etkf_mean_is_the_kalman_update_of_the_ensemble() -> None:
    """Linear measurement: the ETKF mean and covariance equal the Kalman formulas' (closed form)."""
    rng = np.random.default_rng(3)
    n, m, d, p, r = 2, 12, 5, 3, 0.3
    X = rng.standard_normal((n, m, d))
    H = rng.standard_normal((p, d))
    y = rng.standard_normal((n, p))
    Xa = etkf(X, X @ H.T, y, r)
    for i in range(n):
        P = np.cov(X[i].T)
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + r * r * np.eye(p))
        xm = X[i].mean(axis=0)
        np.testing.assert_allclose(Xa[i].mean(axis=0), xm + K @ (y[i] - H @ xm), atol=1e-10)
        np.testing.assert_allclose(np.cov(Xa[i].T), (np.eye(d) - K @ H) @ P, atol=1e-10)
    # Relaxation to prior spread: rtps = 1 keeps every variable's spread, the mean unchanged.
    Xr = etkf(X, X @ H.T, y, r, rtps=1.0)
    np.testing.assert_allclose(Xr.std(axis=1), X.std(axis=1), rtol=1e-10)
    np.testing.assert_allclose(Xr.mean(axis=1), Xa.mean(axis=1), atol=1e-12)


def test_filter_tracks_the_modes_and_the_locked_wake(tuned: dict) -> None:
    """From a random-phase prior, the law acting: after 100 steps the modal state is within
    5 % and, at lock-in (u = 1), the wake within 40 % (RMS error / RMS)."""
    law = registry.make_controller(WARM_START_LAW, tuned)
    env = BeamTMDVecEnv(1, seed=0, flow_speed=[1.0], warmup=25.0, max_episode_steps=500,
                        **law.env_kwargs)  # fmt: skip
    law.bind(env)
    obs = env.reset()
    f = EnsembleFilter(NoTruth(env), 1, FilterSettings())
    f.start(obs)
    err, ref = [], []
    for t in range(200):
        a, _ = law.predict(obs)
        obs, _, _, _ = env.step(a)
        f.step(obs)
        if t >= 100:
            x = env.get_state(0)["x"]  # the test reads the truth; the filter never does
            err.append(f.mean()[0] - x)
            ref.append(x)
    err, ref = np.array(err), np.array(ref)
    modes, wake = slice(0, 10), slice(22, 54)
    assert np.sqrt((err[:, modes] ** 2).mean() / (ref[:, modes] ** 2).mean()) < 0.05
    assert np.sqrt((err[:, wake] ** 2).mean() / (ref[:, wake] ** 2).mean()) < 0.4
    f.close()
    env.close()


def test_filter_learns_the_sensor_noise(tuned: dict) -> None:
    """Sensor noise 0.1 (as ``--noise 0.1``, not told to the filter): the innovation-based
    estimate of the measurement error finds it (within 30 %) and the modes stay within 20 %."""
    law = registry.make_controller(WARM_START_LAW, tuned)
    env = BeamTMDVecEnv(1, seed=0, flow_speed=[1.0], warmup=25.0, max_episode_steps=500,
                        **law.env_kwargs)  # fmt: skip
    law.bind(env)
    names = env.get_attr("obs_names", [0])[0]
    idx = [names.index(s) for s in MEASURED]
    rng = np.random.default_rng(0)
    obs = env.reset()
    f = EnsembleFilter(NoTruth(env), 1, FilterSettings())
    f.start(obs)
    err, ref = [], []
    for t in range(200):
        a, _ = law.predict(obs)
        obs, _, _, _ = env.step(a)
        noisy = obs.copy()
        noisy[:, idx] += 0.1 * rng.standard_normal((1, len(idx)))
        f.step(noisy)
        if t >= 100:
            x = env.get_state(0)["x"]
            err.append(f.mean()[0] - x)
            ref.append(x)
    err, ref = np.array(err), np.array(ref)
    assert np.all(np.abs(np.sqrt(f.r2) / 0.1 - 1) < 0.3), np.sqrt(f.r2)
    assert np.sqrt((err[:, :10] ** 2).mean() / (ref[:, :10] ** 2).mean()) < 0.2
    assert f.restarts == 0
    f.close()
    env.close()


def test_never_reads_the_true_state_and_acts(tuned: dict) -> None:
    law = registry.make_controller(WARM_START_LAW, tuned)
    c = MPCObserver(law, MPCSettings(horizon=4, tail=6, samples=4), FilterSettings(members=8),
                    settle=5)  # fmt: skip
    env = BeamTMDVecEnv(2, seed=1, flow_speed=[0.8, 1.3], warmup=5.0, **c.env_kwargs)
    venv = NoTruth(env)
    c.bind(venv)
    obs = env.reset()
    for _ in range(12):
        a, _ = c.predict(obs)
        assert a.shape == (2, 1) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1)
        obs, _, _, _ = env.step(a)
    assert c.t == 11 and len(c.step_times) == 12
    env.close()


def test_plans_on_the_design_model_not_the_plant(tuned: dict) -> None:
    """Under a plant change the filter's and planner's model is the design's (a deployed one)."""
    law = registry.make_controller(WARM_START_LAW, tuned)
    c = MPCObserver(law, MPCSettings(horizon=2, tail=2, samples=3), FilterSettings(members=4),
                    settle=1)  # fmt: skip
    design = c.env_kwargs["params"]
    plant = replace(design, k=0.8 * design.k, wake="uniform")
    env = BeamTMDVecEnv(
        1, seed=0, flow_speed=[1.0], warmup=1.0, **{**c.env_kwargs, "params": plant}
    )
    c.bind(NoTruth(env))
    obs = env.reset()
    for _ in range(3):
        a, _ = c.predict(obs)
        obs, _, _, _ = env.step(a)
    for model in (c.filter.models.env, c.planner.env):
        assert model.get_attr("config", [0])[0].params == design
    assert c.filter.n_wake == design.n_wake and np.all(np.isfinite(a))
    env.close()


def test_does_not_beat_mpc(tuned: dict) -> None:
    """The estimate cannot beat the truth: at u = 0.8 and 1.3, RMS(mpc-observer) >= RMS(mpc)."""
    law = registry.make_controller(WARM_START_LAW, tuned)
    mpc = MPC(law, MPCSettings(), cache=None)
    want = np.array([r["rms"] for r in rollout(mpc, SHORT)])
    obs = registry.make_controller("mpc-observer", tuned)
    got = np.array([r["rms"] for r in rollout(obs, SHORT)])
    assert np.all(np.isfinite(got)) and np.all(got >= want), (got, want)


def test_registry_entry_and_bad_input(tuned: dict) -> None:
    spec = registry.spec("mpc-observer")
    assert not spec.reference and "mpc-observer" not in registry.REFERENCES
    assert "mpc-observer" in registry.CLASSICAL
    c = registry.make_controller("mpc-observer", tuned)
    assert not getattr(c, "reference", False) and c.describe()["filter"]["members"] == 32
    with pytest.raises(ValueError, match="members must be an int >= 4, got 2"):
        FilterSettings(members=2)
    with pytest.raises(ValueError, match="adapt must be in"):
        FilterSettings(adapt=1.0)
    with pytest.raises(ValueError, match="rtps must be in"):
        FilterSettings(rtps=1.5)
    with pytest.raises(ValueError, match="obs_std must be a positive number"):
        FilterSettings(obs_std=0.0)
    env = BeamTMDVecEnv(1, seed=0, flow_speed=[1.0])  # no 'u' channel
    with pytest.raises(ValueError, match="needs the measured flow speed"):
        EnsembleFilter(env, 1, FilterSettings())
    env.close()
