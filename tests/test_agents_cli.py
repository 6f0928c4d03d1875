"""The agents' command lines: exit codes, one-line errors, nothing written on bad input.

The installed console scripts and ``python -m`` run as subprocesses with
``PYTHONPATH`` at this checkout (the installed scripts may point at another).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_agents import FAKE_TUNED

from agents.evaluation import command as evaluate
from agents.evaluation import tuning
from agents.evaluation.rollout import EvalSettings
from agents.training import command as train

REPO = Path(__file__).resolve().parents[1]
POLICY = REPO / "agents" / "policies" / "ppo-semi-active"
#: A training of a few hundred steps (about a second once imported).
TINY_TRAIN = ("--total-timesteps 256 --n-envs 2 -p n_steps=64 batch_size=64 n_epochs=1 "
              "-s max_episode_steps=20 env_kwargs.warmup=0.2 policy_kwargs.net_arch=[8] "
              "--no-progress")  # fmt: skip
#: An evaluation of a few hundred steps.
TINY_EVAL = "--speeds 0.9,1.2 --episodes 1 --warmup 1 --n-steps 30 --skip 10 --no-plot"


def env_for_subprocess(cache_dir: Path) -> dict[str, str]:
    """Import this checkout's code; keep the tuning cache in ``cache_dir``."""
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path, "VIVENV_CACHE_DIR": str(cache_dir),
            "MPLBACKEND": "Agg"}  # fmt: skip


def seed_cache(cache_dir: Path, settings: EvalSettings) -> None:
    """Tuned constants for ``settings`` in ``cache_dir``, so no tuning runs."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    entry = {"key": tuning.cache_key(settings), "values": FAKE_TUNED}
    (cache_dir / tuning.CACHE_FILE).write_text(json.dumps({"entries": [entry]}))


TINY_SETTINGS = EvalSettings(speeds=(0.9, 1.2), episodes=1, warmup=1.0, n_steps=30, skip=10)


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    """Bad inputs on disk: a file, an empty folder, a truncated model, malformed YAML."""
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "empty").mkdir()
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    for name in ("config.yaml", "vecnormalize.pkl"):
        shutil.copy(POLICY / name, corrupt / name)
    (corrupt / "model.zip").write_bytes((POLICY / "model.zip").read_bytes()[:3000])
    bad = tmp_path / "bad_yaml"
    bad.mkdir()
    (bad / "ppo.yaml").write_text("default: [1, 2\n")
    no_steps = tmp_path / "no_steps"
    no_steps.mkdir()
    table = yaml.safe_load((REPO / "agents" / "configs" / "ppo.yaml").read_text())
    del table["default"]["max_episode_steps"]
    (no_steps / "ppo.yaml").write_text(yaml.safe_dump(table))
    (tmp_path / "cache.json").write_text("{not json")
    for name, text in (("bad_run", "algo: [ppo\n"), ("list_run", "- 1\n")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.yaml").write_text(text)
    return {"tmp": tmp_path}


TRAIN_USAGE = [
    (
        "-s env_kwargs.control=semi-active-kc env_kwargs.stiffness_passive=true "
        "env_kwargs.stiffness_recovery=2",
        "config entry env_kwargs: stiffness_recovery must be in \\[0, 1\\], got 2",
    ),
    (
        "-s env_kwargs.control=semi-active-kc env_kwargs.stiffness_recovery=0.5",
        "stiffness_recovery=0.5 needs stiffness_passive=True",
    ),
    ("--seed -1", "argument --seed: must be >= 0, got '-1'"),
    ("--seed 1.5", "argument --seed: must be an int, got '1.5'"),
    ("--total-timesteps -5", "argument --total-timesteps: must be >= 1, got '-5'"),
    ("--n-envs 0", "argument --n-envs: must be >= 1, got '0'"),
    ("--n-envs 100000", "argument --n-envs: must be <= 1024"),
    ("--checkpoint-freq -1", "argument --checkpoint-freq: must be >= 0"),
    ("--algo a2c", "argument --algo: invalid choice: 'a2c' \\(choose from"),
    (
        "--env-id nosuch/Env-v0",
        "env_id must be a registered vivenv environment id .* got 'nosuch/Env-v0'",
    ),
    ("--env-id CartPole-v1", "env_id must be a registered vivenv environment id"),
    ("--config-dir {tmp}/bad_yaml", "bad_yaml/ppo.yaml is not valid YAML \\(line 2"),
    ("--config-dir {tmp}/no_steps -s reward=env", "config has no 'max_episode_steps' entry"),
    ("--config-dir {tmp}/nowhere", "no hyperparameter file for algo 'ppo'"),
    ("-p nosuch=1", "unknown ppo hyperparameter 'nosuch' \\(-p nosuch=...\\); allowed: "),
    ("-p n_step=64", "did you mean 'n_steps'\\?"),
    ("-p gamma=abc", "hyperparameter gamma \\(-p gamma=...\\) must be a number, got 'abc'"),
    ("-p gamma=2", "hyperparameter gamma .* must lie in \\[0, 1\\], got 2"),
    ("-p batch_size=0", "hyperparameter batch_size .* must lie in \\[1, "),
    ("-p n_epochs=1.5", "hyperparameter n_epochs .* must be an int, got 1.5"),
    ("-p learning_rate=lin_x", "learning_rate must be a number or 'lin_<number>'"),
    ("-p policy=CnnPolicy", "hyperparameter 'policy' is set by agents.train"),
    ("-p gamma", "must be key=value, got 'gamma'"),
    ("-p net=[8,", "override 'net=\\[8,': the value is not valid YAML"),
    ("-s max_episode_steps=abc", "config entry max_episode_steps must be an int, got 'abc'"),
    ("-s max_episode_steps=0", "config entry max_episode_steps must be >= 1, got 0"),
    ("-s nosuchkey=1", "unknown config entry 'nosuchkey'; known: "),
    ("-s seed=3", "set 'seed' with --seed"),
    ("-s env_kwargs.nope=1", "config entry env_kwargs: .*unexpected keyword argument 'nope'"),
    ("-s env_kwargs.control=foo", "control must be one of"),
    ("-s env_kwargs.warmup=1e12", "env_kwargs.warmup must be <= 10000, got 1000000000000.0"),
    ("-s env_kwargs.params.beta=-1", "beta must be > 0, got -1"),
    ("-s device=foo", "device must be one of \\['den-hartog', 'seed'\\], got 'foo'"),
    ("-s reward=foo", "config entry reward must be one of \\('env', 'amplitude'\\)"),
    ("-s vec_env=foo", "config entry vec_env must be one of"),
    ("-s flow_speed_range=[2,1]", "flow_speed_range must have low <= high"),
    ("-s flow_speed_range=[0,1e6]", "flow_speed_range must lie in \\[0, 100\\]"),
    ("-p learning_rate=-1e-3", "hyperparameter learning_rate .* must lie in \\[0, inf\\]"),
    ("-s eval.speeds=[-1]", "eval.speeds entry must be >= 0, got -1"),
    ("-s eval.nope=1", "unknown config entry eval.nope"),
    ("-s checkpoint_freq=-1", "config entry checkpoint_freq must be >= 0, got -1"),
    ("-s policy_kwargs.activation_fn=swish", "the config does not build: .*'swish'"),
    ("-s normalize.nope=1", "the config does not build: .*'nope'"),
    ("--from-run {tmp}/empty", "run directory '.*empty' has no config.yaml"),
    ("--from-run {tmp}/bad_run", "bad_run/config.yaml is not a readable YAML file"),
    ("--from-run {tmp}/list_run", "list_run/config.yaml must hold a mapping, got list"),
    ("--resume {tmp}/bad_run", "argument --resume: .*bad_run/config.yaml is not a readable"),
    ("-s hyperparams=3", "config entry hyperparams must be a mapping, got 3"),
    ("-s eval=3", "config entry eval must be a mapping, got 3"),
    ("-p train_freq=3", "unknown ppo hyperparameter 'train_freq'"),
    ("--algo sac -p buffer_size=0", "hyperparameter buffer_size .* must lie in \\[1, "),
    (f"--from-run {POLICY} --algo sac", "drop --algo"),
    ("--resume {tmp}/nowhere", "argument --resume: run directory '.*nowhere' does not exist"),
    ("--resume {tmp}/empty", "argument --resume: run directory .* has no config.yaml"),
    ("--resume {tmp}/empty --seed 3", "--resume takes everything from the run; drop --seed"),
    ("--run-root {tmp}/a_file", "cannot create run directory .*'.*a_file' is not a directory"),
    ("--run-name ../x", "argument --run-name: must be a plain folder name"),
    ("--bogus", "unrecognized arguments: --bogus"),
]


EVALUATE_USAGE = [
    (
        "--set stiffness_recovery=1.5",
        "argument --set: stiffness_recovery: must be in \\[0, 1\\], got '1.5'",
    ),
    ("--set stiffness_recovery=x", "argument --set: stiffness_recovery: not a number: 'x'"),
    (
        "--set stiffness_recovery=0.5 --set stiffness_recovery=0.2",
        "argument --set: stiffness_recovery given 2 times",
    ),
    ("--speeds 1e6", "argument --speeds: speeds must be finite and in \\[0, 100\\], got '1e6'"),
    ("--speeds abc", "argument --speeds: speeds must be 'lo:hi:n' or 'u1,u2,...', got 'abc'"),
    ("--speeds 1:2:0", "the count n must be >= 1"),
    ("--speeds 0:1:100000", "the count n must be <= 10000"),
    ("--speeds nan", "must be finite"),
    ("--speeds 0:1:5000 --episodes 3", "5000 speeds x 3 episodes = 15000 copies, at most"),
    ("--episodes 0", "argument --episodes: must be >= 1, got '0'"),
    ("--episodes x", "argument --episodes: must be an int, got 'x'"),
    ("--seed -1", "argument --seed: must be >= 0, got '-1'"),
    ("--warmup -1", "argument --warmup: must be >= 0, got '-1'"),
    ("--warmup 1e12", "argument --warmup: must be <= 10000, got '1e12'"),
    ("--warmup inf", "argument --warmup: must be finite, got 'inf'"),
    ("--n-steps 0", "argument --n-steps: must be >= 1, got '0'"),
    ("--n-steps 10 --skip 10", "argument --skip: must be < --n-steps \\(10\\), got 10"),
    ("--skip -1", "argument --skip: must be >= 0"),
    ("--out {tmp}/a_file", "argument --out: '.*a_file' exists and is not a directory"),
    ("--out {tmp}/a_file/sub", "argument --out: cannot create .* is not a directory"),
    ("--tuning-cache {tmp}", "argument --tuning-cache: .* is a directory, not a file"),
    ("--tuning-cache {tmp}/cache.json", "argument --tuning-cache: .* is not a tuning cache"),
    ("-c nosuch", "unknown controller 'nosuch': not one of none, passive"),
    ("-c {tmp}/nowhere", "unknown controller '.*nowhere'"),
    ("-c {tmp}/empty", "cannot use '.*empty': ValueError: run directory .* has no config.yaml"),
    ("-c none {tmp}/corrupt", "cannot use '.*corrupt': .*model.zip"),
    ("-c {tmp}/bad_run", "cannot use .*bad_run/config.yaml is not a readable YAML file"),
    ("-c", "argument --controllers/-c: expected at least one argument"),
    ("--bogus", "unrecognized arguments: --bogus"),
]


def _one_error_line(capsys, prog: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"{prog}: error: ") and "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize("argv, match", TRAIN_USAGE, ids=[a for a, _ in TRAIN_USAGE])
def test_train_usage_errors_exit_2_with_one_line_and_write_nothing(
    files, capsys, argv: str, match: str
) -> None:
    tmp = files["tmp"]
    before = sorted(p.name for p in tmp.iterdir())
    args = shlex.split(argv.format(tmp=tmp))
    if "--run-root" not in args and "--resume" not in args:
        args += ["--run-root", str(tmp / "runs")]
    # The case's options come last (repeated -p / -s accumulate; a later key wins).
    tiny = shlex.split(TINY_TRAIN)
    if "no_steps" in argv:  # the case is a config without that entry
        tiny.remove("max_episode_steps=20")
    code = train.main([*tiny, *args] if "--resume" not in args else args)
    line = _one_error_line(capsys, "vivenv-train")
    assert code == 2
    assert re.search(match, line), line
    assert sorted(p.name for p in tmp.iterdir()) == before  # no run directory


@pytest.mark.parametrize("argv, match", EVALUATE_USAGE, ids=[a for a, _ in EVALUATE_USAGE])
def test_evaluate_usage_errors_exit_2_before_any_work(
    files, capsys, monkeypatch, argv: str, match: str
) -> None:
    tmp = files["tmp"]
    monkeypatch.setattr(evaluate, "run_all", lambda *a, **k: pytest.fail("evaluation ran"))
    args = shlex.split(argv.format(tmp=tmp))
    out = [] if "--out" in args else ["--out", str(tmp / "out")]
    base = [] if "-c" in args else ["-c", "none"]
    before = sorted(p.name for p in tmp.iterdir())
    code = evaluate.main([*base, *shlex.split(TINY_EVAL), *out, *args])
    line = _one_error_line(capsys, "vivenv-evaluate")
    assert code == 2
    assert re.search(match, line), line
    assert sorted(p.name for p in tmp.iterdir()) == before  # no output folder


def test_debug_shows_the_traceback(capsys) -> None:
    assert train.main(["--n-envs", "0", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("vivenv-train: error:")


def test_a_runtime_failure_exits_1_with_one_line(tmp_path, capsys, monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(evaluate, "run_all", boom)
    argv = ["-c", "none", *shlex.split(TINY_EVAL), "--out", str(tmp_path / "o")]
    assert evaluate.main(argv) == 1
    line = _one_error_line(capsys, "vivenv-evaluate")
    assert line == "vivenv-evaluate: error: OSError: [Errno 28] No space left on device"


def test_ctrl_c_exits_130_with_one_line(tmp_path, capsys, monkeypatch) -> None:
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluate, "run_all", interrupt)
    argv = ["-c", "none", *shlex.split(TINY_EVAL), "--out", str(tmp_path / "o")]
    assert evaluate.main(argv) == 130
    assert capsys.readouterr().err == "vivenv-evaluate: interrupted\n"


def test_main_returns_0_and_run_returns_the_report(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv(tuning.CACHE_ENV_VAR, str(tmp_path / "cache"))
    seed_cache(tmp_path / "cache", TINY_SETTINGS)
    argv = ["-c", "none", "den-hartog", *shlex.split(TINY_EVAL), "--out", str(tmp_path / "o")]
    assert evaluate.main(argv) == 0
    assert capsys.readouterr().err == ""
    first = (tmp_path / "o" / "results.json").read_bytes()
    report = evaluate.run(argv)
    assert set(report["controllers"]) == {"none", "best-passive", "den-hartog"}
    # the committed design, not the seeded entry of the evaluated (tiny) settings
    design = tuning.lookup(tuning.design_settings(), files=(tuning.DEFAULT_CACHE,))
    assert design and report["tuned"] == design
    # Seeded and without a run time: the same evaluation writes the same bytes.
    assert (tmp_path / "o" / "results.json").read_bytes() == first


def _installed(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        pytest.skip(f"{name} is not installed (pip install -e '.[rl]' provides it)")
    return path


def test_installed_vivenv_evaluate_exits_0_on_success_and_2_on_bad_input(tmp_path) -> None:
    exe = _installed("vivenv-evaluate")
    seed_cache(tmp_path / "cache", TINY_SETTINGS)
    env = env_for_subprocess(tmp_path / "cache")
    argv = [exe, "-c", "none", *shlex.split(TINY_EVAL), "--out", str(tmp_path / "o")]
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stderr == "" and "mean RMS" in done.stdout
    assert json.loads((tmp_path / "o" / "results.json").read_text())["controllers"]["none"]
    bad = subprocess.run([exe, "--speeds", "1e6"], env=env, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert bad.stderr.startswith("vivenv-evaluate: error: argument --speeds: ")


def test_installed_vivenv_train_exits_0_on_success_and_2_on_bad_input(tmp_path) -> None:
    exe = _installed("vivenv-train")
    env = env_for_subprocess(tmp_path / "cache")
    argv = [exe, *shlex.split(TINY_TRAIN), "--run-root", str(tmp_path), "--run-name", "r"]
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "r" / "model.zip").is_file()
    assert f"run directory: {tmp_path / 'r'}" in done.stdout
    bad = subprocess.run([exe, "--seed", "-1"], env=env, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert (bad.returncode, bad.stderr) == (
        2,
        "vivenv-train: error: argument --seed: must be >= 0, got '-1'\n",
    )


def test_python_m_entry_points_exit_with_the_status(tmp_path) -> None:
    env = env_for_subprocess(tmp_path / "cache")
    for module, argv in (("agents.train", ["--n-envs", "0"]),
                         ("agents.evaluate", ["--episodes", "0"])):  # fmt: skip
        done = subprocess.run([sys.executable, "-m", module, *argv], env=env, cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert list(tmp_path.iterdir()) == []


def _git(*args: str) -> str:
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}
    return subprocess.run(["git", *args], cwd=REPO, env=env, capture_output=True, text=True,
                          check=True, timeout=60).stdout  # fmt: skip


def test_evaluate_on_a_new_grid_leaves_the_checkout_clean(tmp_path) -> None:
    # A grid no cache holds: the laws keep their committed design, and --retune tunes
    # the oracle on it (a few seconds at this size), stored in the user's cache, never
    # in agents/evaluation/tuned_baselines.json.
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout")
    committed = tuning.DEFAULT_CACHE.read_bytes()
    status = _git("status", "--porcelain")
    cache = tmp_path / "cache"
    argv = [sys.executable, "-m", "agents.evaluate", "-c", "none", "den-hartog", "--speeds",
            "0.85,1.15", "--episodes", "1", "--warmup", "1", "--n-steps", "24", "--skip", "8",
            "--retune", "--no-plot", "--out", str(tmp_path / "out")]  # fmt: skip
    done = subprocess.run(argv, env=env_for_subprocess(cache), cwd=REPO, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert _git("status", "--porcelain") == status
    assert tuning.DEFAULT_CACHE.read_bytes() == committed
    entries = json.loads((cache / tuning.CACHE_FILE).read_text())["entries"]
    assert [e["key"]["settings"]["speeds"] for e in entries] == [[0.85, 1.15]]
    assert (tmp_path / "out" / "results.json").is_file()


@pytest.mark.slow  # a clone recompiles the numba kernels: minutes on a loaded machine
def test_main_job_in_a_fresh_clone_writes_only_untracked_files(tmp_path) -> None:
    # The README's command (no --out) on a tiny grid, in a fresh clone of this checkout's
    # HEAD, running the clone's own code: its outputs go to the git-ignored runs/evaluate/main
    # (named on the last line), so the clone stays clean; results/main is left as committed.
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True,
                   capture_output=True, timeout=120)  # fmt: skip
    committed = (clone / "results" / "main" / "results.json").read_bytes()
    env = {**env_for_subprocess(tmp_path / "cache"), "PYTHONPATH": str(clone)}
    argv = [
        sys.executable,
        "-m",
        "agents.evaluate",
        "-c",
        "none",
        "den-hartog",
        "--speeds",
        "1.0",
        "--episodes",
        "1",
        "--warmup",
        "1",
        "--n-steps",
        "24",
        "--skip",
        "8",
    ]
    done = subprocess.run(argv, env=env, cwd=clone, capture_output=True, text=True,
                          timeout=900)  # fmt: skip
    assert done.returncode == 0, done.stderr
    out = Path("runs", "evaluate", "main")
    assert done.stdout.strip().splitlines()[-1].startswith(f"wrote {out}/results.json")
    assert json.loads((clone / out / "results.json").read_text())["settings"]["speeds"] == [1.0]
    status = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=all"],
        cwd=clone,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert status == ""
    assert (clone / "results" / "main" / "results.json").read_bytes() == committed


def test_user_cache_location(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv(tuning.CACHE_ENV_VAR, str(tmp_path))
    assert tuning.user_cache() == tmp_path / "tuned_baselines.json"
    monkeypatch.delenv(tuning.CACHE_ENV_VAR)
    package = Path(tuning.__file__).parents[1]
    assert package not in tuning.user_cache().parents


def test_committed_cache_is_read_first_and_never_written(tmp_path, monkeypatch) -> None:
    committed = tmp_path / "committed.json"
    entry = {"key": tuning.cache_key(TINY_SETTINGS), "values": FAKE_TUNED}
    committed.write_text(json.dumps({"entries": [entry]}))
    monkeypatch.setattr(tuning, "optimise_baselines", lambda *a, **k: pytest.fail("tuned"))
    user = tmp_path / "user.json"
    quiet = {"cache": user, "log": lambda s: None, "read_only": (committed,)}
    assert tuning.load_or_optimise(TINY_SETTINGS, **quiet) == FAKE_TUNED
    assert not user.exists()
    monkeypatch.setattr(tuning, "optimise_baselines", lambda *a, **k: {"x": 1})
    other = EvalSettings(speeds=(0.7,), episodes=1, warmup=1.0, n_steps=30, skip=10)
    before = committed.read_bytes()
    tuning.load_or_optimise(other, **quiet)
    assert committed.read_bytes() == before and user.is_file()
    user.write_text("{corrupt")  # a damaged user cache is a warning, not a failure
    logs: list[str] = []
    tuning.load_or_optimise(other, cache=user, log=logs.append, read_only=(committed,))
    assert any("ignoring the unreadable tuning cache" in s for s in logs)


def test_a_diverging_warmup_scores_its_speed_inf() -> None:
    from agents import registry
    from agents.evaluation.rollout import rollout

    s = EvalSettings(speeds=(100.0, 1.0), episodes=1, warmup=1.0, n_steps=20, skip=5)
    rows = rollout(registry.make_controller("none"), s)
    assert rows[0]["rms"] == float("inf") and rows[0]["failed"] == 1
    assert 0 < rows[1]["rms"] < float("inf") and rows[1]["failed"] == 0


def test_repeated_set_and_hyperparam_options_accumulate() -> None:
    from agents.training.command import parse_args

    a = parse_args(["-s", "reward=env", "-s", "env_kwargs.control=active", "-p", "gamma=0.9",
                    "-p", "n_steps=64"])  # fmt: skip
    assert a.settings == ["reward=env", "env_kwargs.control=active"]
    assert a.hyperparams == ["gamma=0.9", "n_steps=64"]
    assert parse_args([]).settings == []  # the default list is not shared between calls


def test_batched_training_env_applies_the_env_ids_registered_settings() -> None:
    # vivenv/BeamTMD-v1's damper range reaches the batched training env as gym.make's does
    from agents.training.command import TrainArgs, resolve
    from agents.training.session import make_vec_env

    for vec_env in ("batched", "dummy"):
        cfg = resolve(TrainArgs(env_id="vivenv/BeamTMD-v1", settings=[f"vec_env={vec_env}"]))
        venv = make_vec_env(cfg, 2, seed=0)
        config = venv.get_attr("config", [0])[0]
        assert (config.c_max, config.damping_map) == (18.0, "log"), vec_env


def test_domain_randomisation_from_the_config() -> None:
    from agents.common.cli import UsageError
    from agents.training.command import TrainArgs, resolve
    from agents.training.session import make_vec_env

    dr = "randomize_params={ranges: {beta: [0.5, 1.5], k: [0.8, 1.2]}}"
    runs = {}
    for vec_env in ("dummy", "batched"):  # per-env wrappers or per-copy plants: the same draws
        venv = make_vec_env(resolve(TrainArgs(settings=[f"vec_env={vec_env}", dr])), 3, seed=0)
        obs = [venv.reset()]
        drawn = [info["params"] for info in venv.unwrapped.reset_infos]  # under VecMonitor
        obs += [venv.step(np.full((3, 1), a, dtype=np.float32))[0] for a in (-0.5, 0.3, 0.9)]
        runs[vec_env] = drawn, obs
    drawn, obs = runs["batched"]
    assert drawn == runs["dummy"][0]
    for a, b in zip(obs, runs["dummy"][1], strict=True):
        np.testing.assert_array_equal(a, b)
    betas = [d["beta"] for d in drawn]
    assert len(set(betas)) == 3 and all(0.15 <= b <= 0.45 for b in betas)  # x0.5-1.5 of 0.3
    with pytest.raises(UsageError, match=r"randomize_params: unknown key 'rangez'"):
        resolve(TrainArgs(settings=["vec_env=dummy", "randomize_params={ranges: {}, rangez: 1}"]))
