"""The algorithm table and its two sb3-contrib learners: TQC and RecurrentPPO.

The table (``agents.control.algorithms``) drives the CLI choices of
``agents.train`` and ``agents.tune``, the config checks and the policy loader;
a tiny TQC and a tiny recurrent training write run directories that
``agents.evaluate`` loads; a recurrent policy keeps one LSTM state per
evaluated copy, reset at each episode start.
"""

from __future__ import annotations

import json
import re
import shlex

import numpy as np
import pytest
from test_agents_cli import TINY_EVAL, TINY_SETTINGS, seed_cache

from agents.control import algorithms
from agents.control.policy import PolicyController, ResidualPolicy
from agents.evaluation import command as evaluate
from agents.evaluation import tuning
from agents.training import command as train
from agents.tune import command as tune
from vivenv.vector import BeamTMDVecEnv

#: A few hundred steps of each learner, on the residual configs (v1 damper, measured u).
TINY = {
    "recurrent-ppo": "--algo recurrent-ppo --config-dir agents/configs/recurrent "
    "-p n_steps=32 batch_size=32 n_epochs=1 -s policy_kwargs.lstm_hidden_size=8",
    "tqc": "--algo tqc --config-dir agents/configs/residual "
    "-p learning_starts=64 batch_size=32 train_freq=4 gradient_steps=1 buffer_size=1000",
}
COMMON = ("--env-id vivenv/BeamTMD-v1 --total-timesteps 256 --n-envs 2 --no-progress "
          "-s max_episode_steps=40 env_kwargs.warmup=0.5 policy_kwargs.net_arch=[8] "
          "eval.freq=0")  # fmt: skip


def classes() -> dict[str, type]:
    """Every algorithm of the table, its class loaded as the policy loader loads it."""
    return {name: row.load_class() for name, row in algorithms.TABLE.items()}


def _parser_choices(parse_args, argv_tail: list[str]) -> set[str] | None:
    """The ``--algo`` values of the table that a parser accepts."""
    ok = set()
    for name in algorithms.names():
        ok.add(parse_args(["--algo", name, *argv_tail]).algo)
    return ok


def test_the_table_drives_the_cli_choices_and_the_loader_classes() -> None:
    from sb3_contrib import TQC, RecurrentPPO

    assert {"ppo", "sac", "td3", "tqc", "recurrent-ppo"} <= set(algorithms.names())
    assert classes()["tqc"] is TQC and classes()["recurrent-ppo"] is RecurrentPPO
    assert algorithms.get("tqc").off_policy and not algorithms.get("tqc").recurrent
    assert algorithms.get("recurrent-ppo").recurrent
    assert algorithms.get("recurrent-ppo").policies == ("MlpLstmPolicy",)
    assert _parser_choices(train.parse_args, []) == set(algorithms.names())
    assert _parser_choices(tune.parse_args, []) == set(algorithms.names())
    # the choices come from the table: a row added there is a choice of both CLIs
    extra = algorithms.Algorithm("a2c", "stable_baselines3", "A2C")
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(algorithms.TABLE, "a2c", extra)
        assert train.parse_args(["--algo", "a2c"]).algo == "a2c"
        assert tune.parse_args(["--algo", "a2c"]).algo == "a2c"
    with pytest.raises(ValueError, match=r"algo must be one of \[.*'tqc'.*\], got 'nope'"):
        algorithms.get("nope")


@pytest.mark.parametrize("entry", ["agents.train", "agents.tune"])
def test_an_unknown_algo_is_one_line_exit_2_before_any_file(tmp_path, capsys, entry) -> None:
    out = tmp_path / "out"
    if entry == "agents.train":
        code = train.main(["--algo", "a2c", "--run-root", str(out)])
        prog = "vivenv-train"
    else:
        code = tune.main(["--algo", "a2c", "--out", str(out)])
        prog = "agents.tune"
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"{prog}: error: ") and "'a2c'" in err[0] and "tqc" in err[0]
    assert "recurrent-ppo" in err[0] and not out.exists()


def test_a_run_of_an_unknown_algo_is_refused_by_the_loader(tmp_path) -> None:
    (tmp_path / "config.yaml").write_text("algo: a2c\n")
    with pytest.raises(ValueError, match=r"run config algo must be one of \[.*'tqc'"):
        PolicyController.load(tmp_path)


def test_an_mlp_policy_for_recurrent_ppo_is_refused(tmp_path, capsys) -> None:
    argv = [*shlex.split(TINY["recurrent-ppo"]), *shlex.split(COMMON), "-s", "policy=MlpPolicy",
            "--run-root", str(tmp_path / "runs")]  # fmt: skip
    assert train.main(argv) == 2
    err = capsys.readouterr().err
    assert "policy must be one of" in err and "MlpLstmPolicy" in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("algo", sorted(TINY))
def test_a_tiny_training_writes_a_run_that_agents_evaluate_loads(
    tmp_path, monkeypatch, capsys, algo
) -> None:
    argv = [*shlex.split(TINY[algo]), *shlex.split(COMMON), "--run-root", str(tmp_path),
            "--run-name", "r"]  # fmt: skip
    assert train.main(argv) == 0
    run = tmp_path / "r"
    stats = json.loads((run / "train_stats.json").read_text())
    assert stats["env_steps"] >= 256 and stats["env_steps_per_cpu_s"] > 0
    policy = PolicyController.load(run)
    assert isinstance(policy, ResidualPolicy)  # both configs are residual
    assert policy.recurrent == (algo == "recurrent-ppo")
    assert type(policy.model) is classes()[algo]
    # agents.tune scores a checkpoint as agents.evaluate plays the run: law and correction
    from agents.evaluation.rollout import mean_rms, rollout
    from agents.tune.trial import score_policy

    played = mean_rms(rollout(PolicyController.load(run), TINY_SETTINGS))
    cfg = train.read_config(run)
    assert score_policy(cfg, run / "model.zip", run / "vecnormalize.pkl", TINY_SETTINGS) == played
    monkeypatch.setenv(tuning.CACHE_ENV_VAR, str(tmp_path / "cache"))
    seed_cache(tmp_path / "cache", TINY_SETTINGS)
    capsys.readouterr()
    out = tmp_path / "eval"
    assert evaluate.main(["-c", "none", str(run), *shlex.split(TINY_EVAL), "--out", str(out)]) == 0
    rows = json.loads((out / "results.json").read_text())["controllers"]["r"]
    assert np.isfinite(rows["mean_rms"]) and rows["mean_rms"] > 0


def _recurrent_model(n: int):
    """An untrained RecurrentPPO (random weights: its actions depend on the history)."""
    import torch
    from sb3_contrib import RecurrentPPO

    torch.manual_seed(0)
    env = BeamTMDVecEnv(n, seed=0, flow_speed=[0.8] * n, max_episode_steps=30, warmup=0.2)
    model = RecurrentPPO("MlpLstmPolicy", env, n_steps=8, batch_size=8, seed=1, device="cpu",
                         policy_kwargs={"net_arch": [8], "lstm_hidden_size": 8})  # fmt: skip
    return model, env


def _play(model, env, obs, starts=None) -> np.ndarray:
    policy = PolicyController(model, None, {}, "rec", recurrent=True).bind(env)
    steps = [policy.predict(obs[t], episode_start=None if starts is None else starts[t])[0]
             for t in range(len(obs))]  # fmt: skip
    return np.stack(steps).reshape(len(obs), -1)


def test_a_recurrent_batch_gives_each_copy_its_own_actions_bit_for_bit() -> None:
    n, T = 3, 25
    model, env = _recurrent_model(n)
    rng = np.random.default_rng(4)
    obs = rng.normal(size=(T, n, env.observation_space.shape[0])).astype(np.float32)
    batch = _play(model, env, obs)
    for i in range(n):
        one = BeamTMDVecEnv(1, seed=0, flow_speed=[0.8], max_episode_steps=30, warmup=0.2)
        np.testing.assert_array_equal(_play(model, one, obs[:, i : i + 1])[:, 0], batch[:, i])
    # The state is carried: the same observation gives another action after a history.
    fresh = model.predict(obs[5], None, np.ones(n, bool), deterministic=True)[0].reshape(n)
    assert not np.array_equal(fresh, batch[5])
    # A new rollout (bind) starts from a zero state: the same actions again.
    np.testing.assert_array_equal(_play(model, env, obs), batch)


def test_an_episode_start_resets_only_that_copys_state() -> None:
    n, T, k = 3, 20, 8
    model, env = _recurrent_model(n)
    rng = np.random.default_rng(5)
    obs = rng.normal(size=(T, n, env.observation_space.shape[0])).astype(np.float32)
    starts = np.zeros((T, n), bool)
    starts[0] = True
    starts[k, 1] = True  # copy 1 begins a new episode at step k
    played = _play(model, env, obs, starts)
    np.testing.assert_array_equal(played[:k], _play(model, env, obs[:k]))  # the same until k
    # copy 1 from step k on: as a copy that starts there; the others go on unchanged
    one = BeamTMDVecEnv(1, seed=0, flow_speed=[0.8], max_episode_steps=30, warmup=0.2)
    np.testing.assert_array_equal(played[k:, 1], _play(model, one, obs[k:, 1:2])[:, 0])
    np.testing.assert_array_equal(played[:, [0, 2]], _play(model, env, obs)[:, [0, 2]])
    assert not np.array_equal(played[k:, 1], _play(model, env, obs)[k:, 1])


@pytest.mark.parametrize(
    ("algo", "extra", "message"),
    [
        ("recurrent-ppo", ["-p", "buffer_size=100"], "unknown recurrent-ppo hyperparameter"),
        ("recurrent-ppo", ["-p", "n_epochs=0"], r"n_epochs .* must lie in \[1, 10000\], got 0"),
        ("recurrent-ppo", ["-p", "action_noise_std=0.1"], "unknown recurrent-ppo hyperparameter"),
        ("tqc", ["-p", "top_quantiles_to_drop_per_net=1.5"], "must be an int, got 1.5"),
        ("tqc", ["-p", "tau=2"], r"tau .* must lie in \[0, 1\], got 2"),
        ("tqc", ["-p", "n_epochs=3"], "unknown tqc hyperparameter 'n_epochs'"),
    ],
)
def test_their_hyperparameters_are_checked_like_the_others(tmp_path, capsys, algo, extra,
                                                           message) -> None:  # fmt: skip
    argv = [*shlex.split(TINY[algo]), *shlex.split(COMMON), *extra,
            "--run-root", str(tmp_path / "runs")]  # fmt: skip
    assert train.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
    assert not (tmp_path / "runs").exists()
    # ... and the learner's own options and ours pass the check
    from agents.training.checks import hyperparameter_names

    assert "action_noise_std" in hyperparameter_names("tqc")
    assert "top_quantiles_to_drop_per_net" in hyperparameter_names("tqc")
    assert "action_noise_std" not in hyperparameter_names("recurrent-ppo")


@pytest.mark.parametrize("algo", sorted(TINY))
def test_an_interrupted_run_resumes_to_the_total_and_the_same_weights(
    tmp_path, monkeypatch, algo
) -> None:
    import shutil

    from test_train_resume import interrupt_after_first_checkpoint

    from agents.common.cli import Interrupted
    from agents.training import checkpoint as ckpt

    argv = [*shlex.split(TINY[algo]), *shlex.split(COMMON), "--total-timesteps", "256",
            "--checkpoint-freq", "64", "--run-root", str(tmp_path), "--run-name", "r"]  # fmt: skip
    interrupt_after_first_checkpoint(monkeypatch)
    with pytest.raises(Interrupted):
        train.run(argv)
    run = tmp_path / "r"
    record = ckpt.latest(run)
    assert 64 <= record["num_timesteps"] < 256 and not (run / "model.zip").exists()
    assert (record["path"] / ckpt.REPLAY_FILE).is_file() == algorithms.get(algo).off_policy
    shutil.copytree(run, tmp_path / "copy")
    for folder in (run, tmp_path / "copy"):
        train.run(["--resume", str(folder), "--no-progress"])

    def params(folder):
        model = classes()[algo].load(folder / "model.zip", device="cpu")
        assert model.num_timesteps >= 256
        return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])

    np.testing.assert_array_equal(params(run), params(tmp_path / "copy"))
