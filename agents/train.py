"""Train an SB3 agent on ``vivenv/BeamTMD-v0`` with randomised flow speed.

Examples
--------
::

    python -m agents.train --algo ppo --seed 0
    python -m agents.train --algo sac --total-timesteps 50000 -p learning_rate=1e-3
    python -m agents.train --from-run agents/policies/ppo-semi-active   # reproduce a run
    python -m agents.train --from-run agents/policies/ppo-semi-active --seed 1  # vary it

Hyperparameters live in ``agents/configs/<algo>.yaml``, keyed by environment
id with a ``default`` entry (the env entry is merged over it). Every run
directory receives the model, the VecNormalize statistics, the resolved
config, the command that reproduces it (from the repository root), the seed
and the software versions (see ``agents.policy``). An existing non-empty run
directory is refused unless ``--force``.

``--from-run`` starts from the resolved config of a run; ``--seed``,
``--total-timesteps``, ``--n-envs``, ``-p`` and ``-s`` apply on top of it
(the new ``command.txt`` records them), while ``--algo``, ``--env-id``,
``--config-dir`` and ``-s device=...`` are refused: the run fixes them.
"""

from __future__ import annotations

import argparse
import copy
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vivenv import SystemParams

from .policy import (
    ENV_SPEC_KEY,
    MODEL_FILE,
    VECNORM_FILE,
    activation,
    algorithms,
    env_kwargs_from_config,
    env_spec_from_config,
    read_config,
)
from .rundir import prepare_run_dir, repo_path, repo_relative, write_run_files
from .tuning import tuned_device

CONFIG_DIR = Path(__file__).with_name("configs")
DEFAULT_ALGO = "ppo"
DEFAULT_ENV_ID = "vivenv/BeamTMD-v0"
DEFAULT_RUN_ROOT = Path("runs")
DEVICES = {"den-hartog": tuned_device, "seed": lambda: SystemParams()}
#: Config keys with an option of their own (``-s key=...`` would be overwritten).
OWN_OPTIONS = {"algo": "--algo", "env_id": "--env-id", "seed": "--seed"}


@dataclass
class TrainArgs:
    """Command-line arguments of ``agents.train``."""

    algo: str | None = None
    """SB3 algorithm: ppo (default), sac or td3. Not with ``from_run``."""
    env_id: str | None = None
    """Key of the hyperparameter entry in the YAML file (default ``DEFAULT_ENV_ID``).
    Not with ``from_run``."""
    seed: int | None = None
    """Seeds numpy, torch, the environments and the run name (default 0, or the
    seed of ``from_run``)."""
    total_timesteps: int | None = None
    """Overrides the config's total_timesteps."""
    n_envs: int | None = None
    """Overrides the config's number of parallel copies."""
    hyperparams: list[str] = field(default_factory=list)
    """Overrides ``key=value`` of the algorithm's arguments (YAML values)."""
    settings: list[str] = field(default_factory=list)
    """Overrides ``dotted.key=value`` of the config itself (e.g. ``reward=amplitude``,
    ``env_kwargs.warmup=5``)."""
    config_dir: Path | None = None
    """Folder of the per-algorithm YAML files (default ``agents/configs``). Not with
    ``from_run``."""
    run_root: Path = DEFAULT_RUN_ROOT
    """Parent folder of run directories."""
    run_name: str | None = None
    """Run directory name (default ``<algo>_<env>_s<seed>``, or ``<run>_rerun``)."""
    from_run: Path | None = None
    """Start from the resolved config of this run directory (overrides apply on top)."""
    progress_bar: bool = True
    """Show a progress bar."""
    force: bool = False
    """Write into an existing non-empty run directory, replacing a previous run's outputs."""


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into a copy of ``base`` (nested dicts merged, others replaced)."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_config(algo: str, env_id: str, config_dir: Path | str = CONFIG_DIR) -> dict[str, Any]:
    """The ``default`` entry of ``<algo>.yaml`` with the ``env_id`` entry merged over it."""
    path = Path(config_dir) / f"{algo}.yaml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file for algo {algo!r}: {path} does not exist")
    table = yaml.safe_load(path.read_text()) or {}
    if "default" not in table:
        raise ValueError(f"{path} has no 'default' entry")
    return deep_merge(table["default"], table.get(env_id) or {})


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["a=1", "b=[64, 64]"]`` -> ``{"a": 1, "b": [64, 64]}`` (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"hyperparameter override must be key=value, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def resolve(args: TrainArgs) -> dict[str, Any]:
    """The complete, self-contained configuration of a run.

    Raises ValueError for options that would be ignored: ``-s`` of a key
    with its own option, and with ``from_run`` the ones the run fixes.
    """
    settings = parse_overrides(args.settings)
    for key, option in OWN_OPTIONS.items():
        if key in settings:
            raise ValueError(f"set {key!r} with {option}, not with -s {key}=...")
    cfg = _from_run(args, settings) if args.from_run is not None else _fresh(args, settings)
    cfg[ENV_SPEC_KEY] = env_spec_from_config({**cfg, ENV_SPEC_KEY: None})
    return cfg


def _fresh(args: TrainArgs, settings: dict[str, Any]) -> dict[str, Any]:
    algo, env_id = args.algo or DEFAULT_ALGO, args.env_id or DEFAULT_ENV_ID
    cfg = load_config(algo, env_id, args.config_dir or CONFIG_DIR)
    _apply_overrides(cfg, args, settings)
    cfg.update(algo=algo, env_id=env_id, seed=0 if args.seed is None else args.seed)
    device = cfg.pop("device", "den-hartog")
    if device not in DEVICES:
        raise ValueError(f"device must be one of {sorted(DEVICES)}, got {device!r}")
    env_kwargs = dict(cfg.get("env_kwargs") or {})
    env_kwargs["params"] = DEVICES[device]().replace(**(env_kwargs.get("params") or {})).to_dict()
    cfg["env_kwargs"] = env_kwargs
    cfg["device"] = device
    return cfg


def _from_run(args: TrainArgs, settings: dict[str, Any]) -> dict[str, Any]:
    fixed = {"--algo": args.algo, "--env-id": args.env_id, "--config-dir": args.config_dir}
    given = [option for option, value in fixed.items() if value is not None]
    if given:
        raise ValueError(f"--from-run takes the algorithm, env id and config from the run; "
                         f"drop {', '.join(given)}")  # fmt: skip
    if "device" in settings:
        raise ValueError("with --from-run the device is resolved already: "
                         "set env_kwargs.params.<field>=... instead of -s device=...")  # fmt: skip
    cfg = read_config(args.from_run)
    cfg.pop(ENV_SPEC_KEY, None)  # recomputed: the overrides may change it
    _apply_overrides(cfg, args, settings)
    if args.seed is not None:
        cfg["seed"] = args.seed
    env_kwargs = cfg.get("env_kwargs") or {}
    if isinstance(env_kwargs.get("params"), dict):  # validate overridden fields
        env_kwargs["params"] = SystemParams(**env_kwargs["params"]).to_dict()
    return cfg


def _apply_overrides(cfg: dict[str, Any], args: TrainArgs, settings: dict[str, Any]) -> None:
    """``-s``, ``-p``, ``--total-timesteps`` and ``--n-envs``, in place."""
    for dotted, value in settings.items():
        *path, last = dotted.split(".")
        node = cfg
        for key in path:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise ValueError(f"config key {dotted!r}: {key!r} is not a section")
        node[last] = value
    cfg["hyperparams"] = deep_merge(cfg.get("hyperparams") or {}, parse_overrides(args.hyperparams))
    if args.total_timesteps is not None:
        cfg["total_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs


def _linear(start: float) -> Any:
    return lambda progress_remaining: progress_remaining * start


def algo_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's constructor arguments, with names mapped to objects."""
    kw = dict(cfg.get("hyperparams") or {})
    for key in ("learning_rate", "clip_range"):
        value = kw.get(key)
        if isinstance(value, str):
            if not value.startswith("lin_"):
                raise ValueError(f"{key} must be a number or 'lin_<number>', got {value!r}")
            kw[key] = _linear(float(value[4:]))
    pk = dict(cfg.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        pk["activation_fn"] = activation(pk["activation_fn"])
    kw["policy_kwargs"] = pk
    noise = kw.pop("action_noise_std", None)
    if noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        kw["action_noise"] = NormalActionNoise(np.zeros(1), float(noise) * np.ones(1))
    return kw


#: Reward transforms (config key ``reward``): the env's reward is the interval's
#: mean squared amplitude, which lets the largest amplitudes (lock-in peak)
#: dominate; "amplitude" trains on the interval RMS amplitude instead, which
#: weights the flow speeds as the evaluation's mean RMS does.
REWARDS = ("env", "amplitude")


def _amplitude_reward(venv: Any) -> Any:
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class AmplitudeReward(VecEnvWrapper):
        """``r -> -sqrt(-r)``: minus the RMS of ``eta(1/2)/eta_ref`` over the interval."""

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rew, dones, infos = self.venv.step_wait()
            return obs, -np.sqrt(np.maximum(-rew, 0.0)), dones, infos

    return AmplitudeReward(venv)


def make_vec_env(cfg: dict[str, Any], n_envs: int, seed: int, speeds: list[float] | None = None):
    """Training (random ``u`` per episode) or evaluation (fixed ``speeds``) VecEnv."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    kwargs = env_kwargs_from_config(cfg)
    steps = int(cfg["max_episode_steps"])
    low, high = cfg["flow_speed_range"]
    if cfg.get("vec_env", "batched") == "batched":
        from vivenv.vector import BeamTMDVecEnv

        extra = {"flow_speed": speeds} if speeds else {"flow_speed_range": (low, high)}
        venv = BeamTMDVecEnv(n_envs, seed=seed, max_episode_steps=steps, **extra, **kwargs)
    else:
        import gymnasium as gym

        from vivenv.wrappers import RandomFlowSpeed

        def factory(i: int):
            def make():
                env = gym.make(cfg["env_id"], max_episode_steps=steps, **kwargs)
                if speeds:
                    return RandomFlowSpeed(env, values=[speeds[i]])
                return RandomFlowSpeed(env, low=low, high=high)

            return make

        venv = DummyVecEnv([factory(i) for i in range(n_envs)])
        venv.seed(seed)
    reward = cfg.get("reward", "env")
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    if reward == "amplitude":
        if kwargs.get("control", "semi-active") != "semi-active":
            raise ValueError("reward 'amplitude' needs control='semi-active' (no effort term)")
        venv = _amplitude_reward(venv)
    return VecMonitor(venv)


def _callbacks(cfg: dict[str, Any], run_dir: Path, train_env: Any, seed: int) -> list[Any]:
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CheckpointCallback,
        EvalCallback,
    )
    from stable_baselines3.common.vec_env import VecNormalize

    n_envs = int(cfg["n_envs"])
    ev = cfg.get("eval") or {}
    speeds = [float(u) for u in ev.get("speeds", [])]
    callbacks: list[Any] = []
    if cfg.get("checkpoint_freq"):
        callbacks.append(CheckpointCallback(
            max(int(cfg["checkpoint_freq"]) // n_envs, 1), str(run_dir / "checkpoints"),
            name_prefix="model", save_vecnormalize=True,
        ))  # fmt: skip
    if speeds and ev.get("freq"):

        class SaveVecNormalize(BaseCallback):
            """Keep the statistics that belong to the best model beside it."""

            def _on_step(self) -> bool:
                train_env.save(str(run_dir / "best" / VECNORM_FILE))
                return True

        eval_env = VecNormalize(make_vec_env(cfg, len(speeds), seed + 10_000, speeds),
                                training=False, norm_reward=False,
                                **_norm_kwargs(cfg, reward=False))  # fmt: skip
        callbacks.append(EvalCallback(
            eval_env, n_eval_episodes=len(speeds), eval_freq=max(int(ev["freq"]) // n_envs, 1),
            best_model_save_path=str(run_dir / "best"), log_path=str(run_dir / "eval"),
            deterministic=True, callback_on_new_best=SaveVecNormalize(),
        ))  # fmt: skip
    return callbacks


def _norm_kwargs(cfg: dict[str, Any], reward: bool = True) -> dict[str, Any]:
    norm = dict(cfg.get("normalize") or {})
    if not reward:
        norm.pop("norm_reward", None)
    return norm


def command_line(args: TrainArgs, run_name: str) -> str:
    """The command that reproduces the run from the repository root.

    Built from the parsed options, not copied from ``sys.argv``: no
    interpreter path, paths relative to the repository, and a run root
    outside it (e.g. a temporary folder) left to the default.
    """
    parts = ["python", "-m", "agents.train"]
    if args.from_run is not None:
        parts += ["--from-run", repo_path(args.from_run)]
    else:
        parts += ["--algo", args.algo or DEFAULT_ALGO]
        if args.env_id not in (None, DEFAULT_ENV_ID):
            parts += ["--env-id", str(args.env_id)]
        if args.config_dir is not None and Path(args.config_dir).resolve() != CONFIG_DIR.resolve():
            parts += ["--config-dir", repo_path(args.config_dir)]
    if args.seed is not None or args.from_run is None:
        parts += ["--seed", str(args.seed or 0)]
    for option, value in (("--total-timesteps", args.total_timesteps), ("--n-envs", args.n_envs)):
        if value is not None:
            parts += [option, str(value)]
    if args.hyperparams:
        parts += ["-p", *args.hyperparams]
    if args.settings:
        parts += ["-s", *args.settings]
    root = repo_relative(args.run_root)
    if root is not None and root != DEFAULT_RUN_ROOT.as_posix():
        parts += ["--run-root", root]
    parts += ["--run-name", run_name]
    if not args.progress_bar:
        parts.append("--no-progress")
    return shlex.join(parts)


def train(cfg: dict[str, Any], run_dir: Path, progress_bar: bool = True) -> Path:
    """Train according to the resolved ``cfg``; write model and statistics into ``run_dir``."""
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    seed = int(cfg["seed"])
    set_random_seed(seed)
    # One thread: the machine is shared and small MLPs gain nothing from more.
    torch.set_num_threads(1)
    table = algorithms()
    if cfg["algo"] not in table:
        raise ValueError(f"algo must be one of {sorted(table)}, got {cfg['algo']!r}")
    kw = algo_kwargs(cfg)
    env = VecNormalize(make_vec_env(cfg, int(cfg["n_envs"]), seed),
                       gamma=kw.get("gamma", 0.99), **_norm_kwargs(cfg))  # fmt: skip
    model = table[cfg["algo"]](cfg.get("policy", "MlpPolicy"), env, seed=seed, device="cpu",
                               tensorboard_log=str(run_dir / "tb"), verbose=0, **kw)  # fmt: skip
    model.learn(int(cfg["total_timesteps"]), callback=_callbacks(cfg, run_dir, env, seed),
                progress_bar=progress_bar, tb_log_name=run_dir.name)  # fmt: skip
    model.save(run_dir / MODEL_FILE)
    env.save(str(run_dir / VECNORM_FILE))
    env.close()
    return run_dir


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    p = argparse.ArgumentParser(prog="vivenv-train", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=sorted(("ppo", "sac", "td3")),
                   help=f"default {DEFAULT_ALGO}")  # fmt: skip
    p.add_argument("--env-id", help=f"default {DEFAULT_ENV_ID}")
    p.add_argument("--seed", type=int, help="default 0, or the seed of --from-run")
    p.add_argument("--total-timesteps", type=int)
    p.add_argument("--n-envs", type=int)
    p.add_argument("-p", "--hyperparams", nargs="*", default=[], metavar="KEY=VALUE",
                   help="algorithm arguments")  # fmt: skip
    p.add_argument("-s", "--set", dest="settings", nargs="*", default=[],
                   metavar="DOTTED.KEY=VALUE", help="config entries")  # fmt: skip
    p.add_argument("--config-dir", type=Path, help="default agents/configs")
    p.add_argument("--run-root", type=Path, default=DEFAULT_RUN_ROOT)
    p.add_argument("--run-name")
    p.add_argument("--from-run", type=Path, help="start from the config of this run directory "
                   "(overrides apply on top)")  # fmt: skip
    p.add_argument("--no-progress", dest="progress_bar", action="store_false")
    p.add_argument("--force", action="store_true",
                   help="write into an existing non-empty run directory")  # fmt: skip
    return TrainArgs(**vars(p.parse_args(argv)))


def main(argv: list[str] | None = None) -> Path:
    """Entry point of ``vivenv-train`` / ``python -m agents.train``."""
    args = parse_args(sys.argv[1:] if argv is None else list(argv))
    cfg = resolve(args)
    env_short = str(cfg["env_id"]).split("/")[-1]
    name = args.run_name or f"{cfg['algo']}_{env_short}_s{cfg['seed']}"
    if args.from_run is not None and args.run_name is None:
        name = f"{Path(args.from_run).name}_rerun"
    run_dir = args.run_root / name
    prepare_run_dir(run_dir, args.force)
    write_run_files(run_dir, cfg, command_line(args, name))
    train(cfg, run_dir, progress_bar=args.progress_bar)
    print(f"run directory: {run_dir}")
    return run_dir


if __name__ == "__main__":
    main()
