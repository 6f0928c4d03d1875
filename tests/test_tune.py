"""rl-baselines3-zoo on the registered env, and a local Optuna/ASHA search (slow).

The zoo test runs ``python -m rl_zoo3.train`` with the committed hyperparameter
files ``agents/zoo/*.yml`` for a few thousand steps (log folder in tmp_path).
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents.tune import command as tune

REPO = Path(__file__).resolve().parents[1]
ZOO = REPO / "agents" / "zoo"


def zoo_train(algo: str, log: Path, steps: int, *hyperparams: str) -> Path:
    """Train with the zoo for ``steps``; the run folder it wrote."""
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", "vivenv/BeamTMD-v0",
           "--gym-packages", "vivenv", "--conf-file", str(ZOO / f"{algo}.yml"), "-n", str(steps),
           "--log-folder", str(log), "--seed", "0", "--eval-freq", "-1", "--vec-env", "dummy",
           # a tensorboard folder of its own: without one SB3's logger makes SB3-<date>
           # in the system temp directory
           "--tensorboard-log", str(log / "tb"),
           "--hyperparams", *hyperparams]  # fmt: skip
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    (run,) = (log / algo).iterdir()
    return run


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_zoo_files_mirror_the_agents_configs(algo: str) -> None:
    zoo = yaml.safe_load((ZOO / f"{algo}.yml").read_text())["vivenv/BeamTMD-v0"]
    ours = yaml.safe_load((REPO / "agents" / "configs" / f"{algo}.yaml").read_text())["default"]
    assert zoo["n_envs"] == ours["n_envs"] and zoo["n_timesteps"] == ours["total_timesteps"]
    for key, value in ours["hyperparams"].items():
        assert zoo[key] == value, key
    assert zoo["env_kwargs"]["params"] == "tuned"  # agents' default device, "den-hartog"
    assert ours["device"] == "den-hartog"
    wrapper = zoo["env_wrapper"][0]["vivenv.wrappers.RandomFlowSpeed"]
    assert [wrapper["low"], wrapper["high"]] == ours["flow_speed_range"]


def test_zoo_trains_ppo_on_the_registered_env(tmp_path) -> None:
    pytest.importorskip("rl_zoo3")
    run = zoo_train("ppo", tmp_path, 4096, "n_envs:2", "n_steps:512", "batch_size:256")
    assert (run / "vivenv-BeamTMD-v0.zip").is_file()
    assert (run / "vivenv-BeamTMD-v0" / "vecnormalize.pkl").is_file()
    with open(next(run.glob("0.monitor.csv"))) as fh:
        episodes = list(csv.reader(fh))[2:]
    assert episodes and all(int(e[1]) == 1000 for e in episodes)  # full 1000-step episodes


@pytest.mark.slow
def test_zoo_trains_sac_on_the_registered_env(tmp_path) -> None:
    pytest.importorskip("rl_zoo3")
    run = zoo_train("sac", tmp_path, 1200, "n_envs:2", "learning_starts:200",
                    "gradient_steps:1")  # fmt: skip
    assert (run / "vivenv-BeamTMD-v0.zip").is_file()


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # starts Ray: tests/conftest.py
def test_local_search_prunes_and_writes_the_best_config(tmp_path, capsys) -> None:
    pytest.importorskip("ray")
    out = tmp_path / "search"
    argv = ["--search", "--n-trials", "4", "--num-cpus", "2",
            "--space", "learning_rate=loguniform:1e-4:3e-3",
            "policy_kwargs.net_arch=choice:[16],[64]",
            "--total-timesteps", "2048", "--n-envs", "2", "-p", "n_steps=128", "batch_size=128",
            "--report-every", "512", "--eval-speeds", "0.9,1.3", "--eval-steps", "100",
            "--eval-warmup", "2", "--out", str(out)]  # fmt: skip
    assert tune.main(argv) == 0, capsys.readouterr().err
    with open(out / tune.SUMMARY_FILE) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["status"] for r in rows} <= {"ok", "pruned"}
    assert {r["policy_kwargs.net_arch"] for r in rows} <= {"[16]", "[64]"}
    ok = sorted((float(r["score"]), r) for r in rows if r["status"] == "ok")
    best = yaml.safe_load((out / tune.BEST_FILE).read_text())
    assert best["hyperparams"]["learning_rate"] == pytest.approx(float(ok[0][1]["learning_rate"]))


def beam_tmd(env_config: dict):
    """The RLlib env creator of docs/cluster.md: imports vivenv inside the worker."""
    import gymnasium as gym

    import vivenv  # noqa: F401 - registers vivenv/BeamTMD-v0 in this worker
    from vivenv.wrappers import RandomFlowSpeed

    env_config = dict(env_config)
    low, high = env_config.pop("flow_speed_range", (0.5, 1.6))
    env = gym.make("vivenv/BeamTMD-v0", params="tuned", **env_config)
    return RandomFlowSpeed(env, low=low, high=high)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # starts Ray: tests/conftest.py
def test_rllib_builds_the_env_in_its_workers() -> None:
    # ray[rllib] pins an older gymnasium than this project's, so the cluster
    # extra leaves it out; where it is installed, the documented recipe works.
    pytest.importorskip("tree")  # dm-tree: one of ray[rllib]'s own requirements
    ppo = pytest.importorskip("ray.rllib.algorithms.ppo")
    import ray
    from ray import cloudpickle
    from ray.tune.registry import register_env

    from vivenv.raytasks import ray_init

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers lack this module
    ray_init(num_cpus=2)
    try:
        register_env("beam_tmd", beam_tmd)
        config = (ppo.PPOConfig().environment("beam_tmd", env_config={"warmup": 2.0,
                                                                      "max_episode_steps": 200})
                  .env_runners(num_env_runners=1, rollout_fragment_length=200)
                  .training(train_batch_size=400, minibatch_size=200, num_epochs=1))  # fmt: skip
        algo = config.build_algo()
        result = algo.train()
        algo.stop()
    finally:
        ray.shutdown()
    assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 400


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # starts Ray: tests/conftest.py
def test_a_trial_is_the_run_its_command_reproduces(tmp_path, capsys) -> None:
    import shlex

    from agents.training import command as train
    from agents.tune.trial import score_policy

    pytest.importorskip("ray")
    out = tmp_path / "seeds"
    argv = ["--seeds", "0", "--num-cpus", "1", "--total-timesteps", "2048", "--n-envs", "2",
            "-p", "n_steps=256", "batch_size=128", "--report-every", "512",
            "--eval-speeds", "0.9,1.3", "--eval-steps", "100", "--eval-warmup", "2",
            "--out", str(out)]  # fmt: skip
    assert tune.main(argv) == 0, capsys.readouterr().err
    with open(out / tune.SUMMARY_FILE) as fh:
        (row,) = list(csv.DictReader(fh))
    run = Path(row["run_dir"])
    command = shlex.split((run / "command.txt").read_text())[3:]  # after python -m agents.train
    again = train.run([*command, "--run-root", str(tmp_path / "again")])
    cfg = yaml.safe_load((again / "config.yaml").read_text())
    plan = tune.make_plan(tune.parse_args([*argv[:-1], str(tmp_path / "unused")]))
    score = score_policy(cfg, again / "model.zip", again / "vecnormalize.pkl", plan.evaluation)
    assert score == float(row["score"])  # bit for bit: checkpoint scoring left training alone


def test_result_rows_keep_a_trial_an_interrupt_kept_from_starting() -> None:
    # Ctrl-C during agents.tune: Ray returns the trials that never started with config None;
    # the summary lists them as such instead of failing on them
    from types import SimpleNamespace as NS

    from agents.tune.command import result_rows

    plan = NS(seed=7, dims={"lr": NS(decode=lambda v: 10.0**v)})
    done = NS(metrics={"final": True, "score": 2.0, "trial_id": "a", "seed": 1},
              config={"lr": -3.0, "seed": 1}, error=None)  # fmt: skip
    pruned = NS(metrics={"score": 3.0, "trial_id": "b"}, config={"lr": -4.0}, error=None)
    never = NS(metrics=None, config=None, error=None)
    rows = result_rows([never, pruned, done], plan)
    assert [r["status"] for r in rows] == ["ok", "pruned", "not started"]
    assert rows[0]["lr"] == pytest.approx(1e-3) and rows[0]["seed"] == 1
    assert rows[1]["seed"] == 7 and rows[2]["lr"] == "" and math.isnan(rows[2]["score"])
