"""Asymmetric actor-critic: the actor reads the sensors only, the critic the true state too.

One tiny residual training through the CLI (``agents/configs/asymmetric``,
v1 damper, 2 copies, two PPO updates) gives the run every test reads. The
actor's independence of the privileged entry is checked with randomised
weights (a zero action head would hide any dependence), against a plain
``MultiInputPolicy`` that does depend on it; deployment is checked bit for
bit against the training wrapper fed the true state.
"""

from __future__ import annotations

import shlex

import numpy as np
import pytest
import torch

from agents.control.asymmetric import AsymmetricPolicy, deployed_observation
from agents.control.policy import PolicyController, ResidualPolicy
from agents.control.residual import DEFAULT_LAW, build_law, tuned_constants
from agents.training.wrappers import ResidualAction
from vivenv.envs.config import V1_KWARGS
from vivenv.vector import BeamTMDVecEnv

#: One worker runs the module (``--dist loadgroup``): the training fixture runs once.
pytestmark = pytest.mark.xdist_group("asymmetric")
ENV = {"control": "semi-active", "include_flow_speed": True, **V1_KWARGS}
SPEEDS = [0.55, 0.75, 1.25]
#: A tiny asymmetric residual training (as tests/test_residual.py's TINY; two updates).
TINY = ("--config-dir agents/configs/asymmetric --env-id vivenv/BeamTMD-v1 --seed 3 "
        "--total-timesteps 128 --n-envs 2 -p n_steps=32 batch_size=32 n_epochs=2 "
        "-s max_episode_steps=40 env_kwargs.warmup=0.5 policy_kwargs.net_arch=[8] "
        "eval.freq=0 --no-progress")  # fmt: skip


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from agents.training import command as train

    root = tmp_path_factory.mktemp("asym")
    assert train.main([*shlex.split(TINY), "--run-root", str(root), "--run-name", "r"]) == 0
    return root / "r"


def venv(privileged: bool, T: int = 60, seed: int = 7) -> BeamTMDVecEnv:
    law = build_law({"law": DEFAULT_LAW, "constants": tuned_constants(DEFAULT_LAW)})
    return BeamTMDVecEnv(len(SPEEDS), seed=seed, flow_speed=SPEEDS, max_episode_steps=T,
                         warmup=1.0, params=law.env_kwargs["params"], privileged=privileged,
                         **ENV)  # fmt: skip


def _randomise(policy: torch.nn.Module, seed: int = 0) -> None:
    """Every weight drawn from N(0, 1): any path from an input to the output then shows."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in policy.parameters():
            p.copy_(torch.randn(p.shape, generator=gen))


def _inputs(policy: PolicyController, n: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Sensor observations and true states of a short privileged rollout (raw)."""
    env = venv(True)
    obs, sensors, states = env.reset(), [], []
    for k in range(n):
        sensors.append(obs["obs"].copy())
        states.append(obs["privileged"].copy())
        obs, *_ = env.step(np.full((len(SPEEDS), 1), 0.3 * np.sin(k), np.float32))
    return np.concatenate(sensors), np.concatenate(states)


def _actions_values(model, vecnorm, sensors, states):
    obs = vecnorm.normalize_obs({"obs": sensors, "privileged": states})
    actions, _ = model.predict(obs, deterministic=True)
    tensor, _ = model.policy.obs_to_tensor(obs)
    with torch.no_grad():
        values = model.policy.predict_values(tensor).numpy()
    return actions, values


def test_the_actor_ignores_the_privileged_entry_and_the_critic_reads_it(run):
    policy = PolicyController.load(run)
    model = policy.model
    assert isinstance(model.policy, AsymmetricPolicy)
    _randomise(model.policy)
    sensors, true = _inputs(policy)
    rng = np.random.default_rng(1)
    fills = {"true": true, "random": rng.normal(0.0, 3.0, true.shape).astype(np.float32),
             "nan": np.full_like(true, np.nan)}  # fmt: skip
    out = {k: _actions_values(model, policy.vecnorm, sensors, v) for k, v in fills.items()}
    assert np.all(np.isfinite(out["true"][0])) and np.ptp(out["true"][0]) > 0
    for key in ("random", "nan"):
        assert out[key][0].tobytes() == out["true"][0].tobytes(), key  # actions bit for bit
    assert np.all(np.isfinite(out["random"][1]))
    assert np.max(np.abs(out["random"][1] - out["true"][1])) > 1e-3  # the critic reads the state
    assert np.all(np.isnan(out["nan"][1]))
    # What the deployed controller feeds the model: the same actions, from the sensors alone.
    fed = policy._model_input(sensors)
    assert np.all(np.isnan(fed["privileged"]))
    deployed, _ = model.predict(fed, deterministic=True)
    assert deployed.tobytes() == out["true"][0].tobytes()


def test_a_plain_dict_policy_would_read_the_privileged_entry(run):
    """The check above can fail: SB3's MultiInputPolicy on the same inputs depends on it."""
    from stable_baselines3 import PPO

    policy = PolicyController.load(run)
    plain = PPO("MultiInputPolicy", venv(True), n_steps=32, batch_size=32, device="cpu")
    _randomise(plain.policy)
    sensors, true = _inputs(policy, 5)
    a_true, _ = _actions_values(plain, policy.vecnorm, sensors, true)
    a_zero, _ = _actions_values(plain, policy.vecnorm, sensors, np.zeros_like(true))
    assert a_true.tobytes() != a_zero.tobytes()


def test_deployment_reads_the_sensors_and_matches_training_bit_for_bit(run):
    policy = PolicyController.load(run)
    assert isinstance(policy, ResidualPolicy) and "privileged" not in policy.env_kwargs
    T = 50
    wrapped = ResidualAction(venv(True, T), policy.law, policy.bound)  # training: the true state
    plain = venv(False, T)  # deployment: a plain env
    policy.bind(plain)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    corrections = []
    for _ in range(T + 3):  # past an auto-reset
        corr, _ = policy.model.predict(policy.vecnorm.normalize_obs(obs_w), deterministic=True)
        act, _ = policy.predict(obs_p)
        obs_w, *_ = wrapped.step(corr)
        obs_p, *_ = plain.step(act)
        np.testing.assert_array_equal(wrapped.applied, act)
        np.testing.assert_array_equal(obs_w["obs"], obs_p)
        corrections.append(corr)
    assert np.any(np.asarray(corrections) != 0.0)  # trained: the correction is not zero
    with pytest.raises(ValueError, match="sensor observation only"):
        deployed_observation(policy.model.observation_space, obs_w)


def test_agents_evaluate_loads_the_run(run, tmp_path, capsys):
    from agents.evaluation import command as evaluate

    out = tmp_path / "eval"
    argv = ["-c", str(run), "--speeds", "0.9", "--episodes", "1", "--n-steps", "30",
            "--skip", "10", "--warmup", "0.5", "--no-plot", "--out", str(out)]  # fmt: skip
    assert evaluate.main(argv) == 0, capsys.readouterr().err
    assert "r" in (out / "results.csv").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (TINY + " -s env_kwargs.privileged=false", "needs env_kwargs.privileged: true"),
        (TINY + " -s env_kwargs.privileged=1", "privileged must be true or false, got 1"),
        (TINY + " -s policy=MlpPolicy", "privileged: true needs policy AsymmetricPolicy"),
        (TINY + " -s policy=MultiInputPolicy", "policy must be one of"),
        (TINY + " -s frame_stack=2", "frame_stack must be 1 with policy AsymmetricPolicy"),
        (TINY + " -s policy_kwargs.share_features_extractor=true", "sets it itself"),
        ("--algo sac -s policy=AsymmetricPolicy env_kwargs.privileged=true --no-progress",
         r"needs algo one of \('ppo',\), got 'sac'"),
    ],
    ids=["not-privileged", "privileged-1", "plain-policy", "unknown-policy", "frame-stack",
         "shared-extractor", "sac"],
)  # fmt: skip
def test_bad_asymmetric_configs_exit_2_with_one_line_before_any_file(tmp_path, capsys, argv,
                                                                     message):  # fmt: skip
    import re

    from agents.training import command as train

    root = tmp_path / "runs"
    code = train.main([*shlex.split(argv), "--run-root", str(root)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert not root.exists()


def test_the_algorithm_table_names_the_asymmetric_policy_for_ppo_only() -> None:
    from agents.control.algorithms import TABLE
    from agents.training.asymmetric import ASYMMETRIC

    assert [n for n, a in TABLE.items() if ASYMMETRIC in a.policies] == ["ppo"]
