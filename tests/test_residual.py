"""Residual policies: the action map, the law bit for bit at zero, training == evaluation.

The law is ``groundhook-hybrid-scheduled`` with the committed tuned constants
(``agents.control.residual``), on ``vivenv/BeamTMD-v1``'s damper with the
measured flow speed, as the residual config trains it.
"""

from __future__ import annotations

import json
import shlex

import numpy as np
import pytest

from agents.control.policy import ResidualPolicy
from agents.control.residual import (
    DEFAULT_LAW,
    build_law,
    check_bound,
    check_entry,
    residual_action,
    tuned_constants,
)
from agents.training.wrappers import ResidualAction
from vivenv.envs.config import V1_KWARGS
from vivenv.vector import BeamTMDVecEnv

ENV = {"control": "semi-active", "include_flow_speed": True, **V1_KWARGS}
SPEEDS = [0.55, 0.75, 1.25]
#: A tiny residual training through the CLI (v1 damper, 2 copies, one PPO update).
TINY = ("--config-dir agents/configs/residual --env-id vivenv/BeamTMD-v1 --seed 3 "
        "--total-timesteps 64 --n-envs 2 -p n_steps=32 batch_size=32 n_epochs=2 "
        "-s max_episode_steps=40 env_kwargs.warmup=0.5 policy_kwargs.net_arch=[8] "
        "eval.freq=0 --no-progress")  # fmt: skip


@pytest.fixture(scope="module")
def law_entry():
    return {"law": DEFAULT_LAW, "bound": 0.5, "constants": tuned_constants(DEFAULT_LAW)}


def venv(T: int = 60, seed: int = 7) -> BeamTMDVecEnv:
    params = build_law({"law": DEFAULT_LAW, "constants": tuned_constants(DEFAULT_LAW)})
    return BeamTMDVecEnv(len(SPEEDS), seed=seed, flow_speed=SPEEDS, max_episode_steps=T,
                         warmup=1.0, params=params.env_kwargs["params"], **ENV)  # fmt: skip


def test_the_action_map_adds_a_clipped_bounded_correction_and_clips():
    law = np.array([[1.0], [-1.0], [0.2], [-0.3]], np.float32)
    pol = np.array([[1.0], [-1.0], [0.5], [3.0]], np.float32)  # 3 is clipped to 1 first
    out = residual_action(law, pol, 0.5)
    np.testing.assert_allclose(out, [[1.0], [-1.0], [0.45], [0.2]], rtol=0, atol=1e-7)
    assert out.dtype == np.float32 and out.shape == law.shape
    np.testing.assert_array_equal(residual_action(law, np.zeros_like(law), 1.0), law)
    assert residual_action([0.9], [-1.0], 1.0)[0] == pytest.approx(-0.1, abs=1e-7)
    assert residual_action([-0.6], [-1.0], 1.0)[0] == -1.0  # clipped below


@pytest.mark.parametrize("bad", [0, 0.0, -0.1, 1.5, float("nan"), float("inf"), "big", True, None])
def test_a_bound_outside_zero_one_is_refused(bad):
    with pytest.raises(ValueError, match=r"residual.bound must be a number in \(0, 1\]"):
        check_bound(bad)
    assert check_bound(1) == 1.0 and check_bound("0.25") == 0.25


def test_entries_naming_unknown_laws_keys_or_references_are_refused():
    with pytest.raises(ValueError, match="residual.law must be a controller of the table"):
        check_entry({"law": "no-such-law"})
    with pytest.raises(ValueError, match="deployable viscous law"):
        check_entry({"law": "optimal"})
    with pytest.raises(ValueError, match="unknown residual entry 'gain'"):
        check_entry({"law": DEFAULT_LAW, "gain": 2})
    assert check_entry({}) == {"law": DEFAULT_LAW, "bound": 0.5}


def test_a_zero_correction_is_the_law_bit_for_bit_over_an_episode(law_entry):
    """Through an auto-reset: the wrapper's env and the law's own env see the same states."""
    T = 60
    wrapped = ResidualAction(venv(T), build_law(law_entry), law_entry["bound"])
    plain, law = venv(T), build_law(law_entry)
    law.bind(plain)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    np.testing.assert_array_equal(obs_w, obs_p)
    switches = 0
    for _ in range(T + 5):  # past the first episode's end
        a_law, _ = law.predict(obs_p)
        obs_w, r_w, d_w, _ = wrapped.step(np.zeros((len(SPEEDS), 1), np.float32))
        obs_p, r_p, d_p, _ = plain.step(a_law)
        np.testing.assert_array_equal(wrapped.applied, a_law)
        np.testing.assert_array_equal(obs_w, obs_p)
        np.testing.assert_array_equal(r_w, r_p)
        np.testing.assert_array_equal(d_w, d_p)
        switches += int(np.any(a_law != a_law[0]))
    assert switches > 0  # the law does act (on-off switching), not a constant


def test_a_law_that_misses_a_sensor_is_refused_by_the_wrapper(law_entry):
    no_u = BeamTMDVecEnv(2, seed=0, **V1_KWARGS)
    with pytest.raises(ValueError, match="no sensor 'u'"):
        ResidualAction(no_u, build_law(law_entry), 0.5)


def test_training_starts_from_the_law_and_evaluation_rebuilds_the_same_actions(tmp_path, capsys):
    from agents.control.policy import PolicyController
    from agents.training import command as train
    from agents.training.session import Session, law_eval_return

    assert train.main([*shlex.split(TINY), "--run-root", str(tmp_path), "--run-name", "r"]) == 0
    run = tmp_path / "r"
    cfg = train.read_config(run)
    assert cfg["residual"]["law"] == DEFAULT_LAW and cfg["residual"]["bound"] == 0.5
    assert cfg["residual"]["constants"]["angle"] == tuned_constants(DEFAULT_LAW)["angle"]
    stats = json.loads((run / "train_stats.json").read_text())
    assert stats["env_steps"] == 64 and stats["env_steps_per_cpu_s"] > 0
    assert "throughput:" in capsys.readouterr().out

    # A fresh session (zero action head): the deterministic correction is exactly 0.
    fresh = Session(cfg)
    obs = fresh.env.reset()
    assert np.all(fresh.model.predict(obs, deterministic=True)[0] == 0.0)
    # ... and its evaluation return is the law's, the target of train_stats' reached_law.
    from stable_baselines3.common.evaluation import evaluate_policy

    ev_cfg = {**cfg, "eval": {"freq": 10, "speeds": [0.6, 1.2]}}
    fresh = Session(ev_cfg)
    returns, _ = evaluate_policy(fresh.model, fresh.eval_env, n_eval_episodes=2,
                                 return_episode_rewards=True)  # fmt: skip
    target = law_eval_return(ev_cfg, [0.6, 1.2], int(cfg["seed"]) + 10_000)
    assert np.mean(returns) == pytest.approx(target, rel=1e-6)

    # The trained run: the evaluation controller gives the wrapper's actions bit for bit.
    policy = PolicyController.load(run)
    assert isinstance(policy, ResidualPolicy) and policy.bound == 0.5 and policy.n_stack == 1
    T = 50
    wrapped = ResidualAction(venv(T), build_law(cfg["residual"]), 0.5)
    plain = venv(T)
    policy.bind(plain)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    corrections = []
    for _ in range(T + 3):
        corr, _ = policy.model.predict(policy.vecnorm.normalize_obs(obs_w), deterministic=True)
        act, _ = policy.predict(obs_p)
        obs_w, *_ = wrapped.step(corr)
        obs_p, *_ = plain.step(act)
        np.testing.assert_array_equal(wrapped.applied, act)
        np.testing.assert_array_equal(obs_w, obs_p)
        corrections.append(corr)
    assert np.any(np.asarray(corrections) != 0.0)  # trained: the correction is not zero


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["-s", "residual.bound=0"], r"residual.bound must be a number in \(0, 1\], got 0"),
        (["-s", "residual.bound=1.5"], r"residual.bound must be a number in \(0, 1\], got 1.5"),
        (["-s", "residual.law=nope"], "residual.law must be a controller of the table"),
        (["-s", "residual.law=mpc"], "deployable viscous law"),
        (["-s", "residual.scale=2"], "unknown residual entry 'scale'"),
        (["-s", "env_kwargs.include_flow_speed=false"], r"reads the sensor\(s\) \['u'\]"),
        (["--env-id", "vivenv/BeamTMD-v0"], "cannot act on this env: its c_max is 18.0"),
        (["--algo", "a2c"], "invalid choice"),
    ],
)
def test_bad_residual_inputs_exit_2_with_one_line_before_any_file(tmp_path, capsys, extra,
                                                                  message):  # fmt: skip
    from agents.training import command as train

    argv = shlex.split(TINY)
    if "--env-id" in extra:  # replace the config's env id
        i = argv.index("--env-id")
        del argv[i : i + 2]
    if "--algo" in extra:
        del argv[:2]  # no --config-dir: the algo is refused before any config is read
    root = tmp_path / "runs"
    code = train.main([*argv, *extra, "--run-root", str(root)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(message, err), err
    assert not root.exists()
