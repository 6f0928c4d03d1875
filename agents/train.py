"""Train an SB3 agent on ``vivenv/BeamTMD-v0`` with randomised flow speed.

Examples
--------
::

    python -m agents.train --algo ppo --seed 0
    python -m agents.train --algo sac --total-timesteps 50000 -p learning_rate=1e-3
    python -m agents.train --from-run agents/policies/ppo-semi-active   # reproduce a run

Hyperparameters live in ``agents/configs/<algo>.yaml``, keyed by environment
id with a ``default`` entry (the env entry is merged over it). Every run
directory receives the model, the VecNormalize statistics, the resolved
config, the command line and the seed (see ``agents.policy``).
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
    COMMAND_FILE,
    CONFIG_FILE,
    MODEL_FILE,
    SEED_FILE,
    VECNORM_FILE,
    activation,
    algorithms,
    env_kwargs_from_config,
    read_config,
)
from .tuning import tuned_device

CONFIG_DIR = Path(__file__).with_name("configs")
DEFAULT_ENV_ID = "vivenv/BeamTMD-v0"
DEVICES = {"den-hartog": tuned_device, "seed": lambda: SystemParams()}


@dataclass
class TrainArgs:
    """Command-line arguments of ``agents.train``."""

    algo: str = "ppo"
    """SB3 algorithm: ppo, sac or td3."""
    env_id: str = DEFAULT_ENV_ID
    """Key of the hyperparameter entry in the YAML file."""
    seed: int = 0
    """Seeds numpy, torch, the environments and the run name."""
    total_timesteps: int | None = None
    """Overrides the config's total_timesteps."""
    n_envs: int | None = None
    """Overrides the config's number of parallel copies."""
    hyperparams: list[str] = field(default_factory=list)
    """Overrides ``key=value`` of the algorithm's arguments (YAML values)."""
    settings: list[str] = field(default_factory=list)
    """Overrides ``dotted.key=value`` of the config itself (e.g. ``reward=amplitude``,
    ``env_kwargs.warmup=5``)."""
    config_dir: Path = CONFIG_DIR
    """Folder of the per-algorithm YAML files."""
    run_root: Path = Path("runs")
    """Parent folder of run directories."""
    run_name: str | None = None
    """Run directory name (default ``<algo>_<env>_s<seed>``)."""
    from_run: Path | None = None
    """Re-run the resolved config of this run directory."""
    progress_bar: bool = True
    """Show a progress bar."""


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
    """The complete, self-contained configuration of a run."""
    if args.from_run is not None:
        cfg = read_config(args.from_run)
        return cfg
    cfg = load_config(args.algo, args.env_id, args.config_dir)
    for dotted, value in parse_overrides(args.settings).items():
        *path, last = dotted.split(".")
        node = cfg
        for key in path:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise ValueError(f"config key {dotted!r}: {key!r} is not a section")
        node[last] = value
    cfg["hyperparams"] = deep_merge(cfg.get("hyperparams") or {}, parse_overrides(args.hyperparams))
    cfg.update(algo=args.algo, env_id=args.env_id, seed=args.seed)
    if args.total_timesteps is not None:
        cfg["total_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    device = cfg.pop("device", "den-hartog")
    if device not in DEVICES:
        raise ValueError(f"device must be one of {sorted(DEVICES)}, got {device!r}")
    env_kwargs = dict(cfg.get("env_kwargs") or {})
    env_kwargs["params"] = DEVICES[device]().replace(**(env_kwargs.get("params") or {})).to_dict()
    cfg["env_kwargs"] = env_kwargs
    cfg["device"] = device
    return cfg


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


def write_run_files(run_dir: Path, cfg: dict[str, Any], argv: list[str]) -> None:
    """Config, command line and seed: enough to reproduce the run."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / CONFIG_FILE).write_text(yaml.safe_dump(cfg, sort_keys=False))
    cmd = " ".join(shlex.quote(a) for a in [sys.executable, "-m", "agents.train", *argv])
    (run_dir / COMMAND_FILE).write_text(cmd + "\n")
    (run_dir / SEED_FILE).write_text(f"{cfg['seed']}\n")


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
    p.add_argument("--algo", default="ppo", choices=sorted(("ppo", "sac", "td3")))
    p.add_argument("--env-id", default=DEFAULT_ENV_ID)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-timesteps", type=int)
    p.add_argument("--n-envs", type=int)
    p.add_argument("-p", "--hyperparams", nargs="*", default=[], metavar="KEY=VALUE",
                   help="algorithm arguments")  # fmt: skip
    p.add_argument("-s", "--set", dest="settings", nargs="*", default=[],
                   metavar="DOTTED.KEY=VALUE", help="config entries")  # fmt: skip
    p.add_argument("--config-dir", type=Path, default=CONFIG_DIR)
    p.add_argument("--run-root", type=Path, default=Path("runs"))
    p.add_argument("--run-name")
    p.add_argument("--from-run", type=Path, help="reproduce the run in this directory")
    p.add_argument("--no-progress", dest="progress_bar", action="store_false")
    return TrainArgs(**vars(p.parse_args(argv)))


def main(argv: list[str] | None = None) -> Path:
    """Entry point of ``vivenv-train`` / ``python -m agents.train``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    cfg = resolve(args)
    env_short = str(cfg["env_id"]).split("/")[-1]
    name = args.run_name or f"{cfg['algo']}_{env_short}_s{cfg['seed']}"
    if args.from_run is not None and args.run_name is None:
        name = f"{Path(args.from_run).name}_rerun"
    run_dir = args.run_root / name
    write_run_files(run_dir, cfg, argv)
    train(cfg, run_dir, progress_bar=args.progress_bar)
    print(f"run directory: {run_dir}")
    return run_dir


if __name__ == "__main__":
    main()
