"""One training job: environments, model and callbacks built from a resolved config.

``Session(cfg)`` builds everything without writing a file, so a config that
cannot be trained fails before its run directory exists; ``Session.run``
trains into a run directory with checkpoints (``agents.training.checkpoint``) and
writes the final model and statistics there. ``Session(cfg, checkpoint=...)``
continues a run from a checkpoint folder.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..common.cli import Interrupted
from ..control import algorithms as algorithms_table
from ..control.policy import MODEL_FILE, VECNORM_FILE, env_kwargs_from_config
from . import checkpoint as ckpt
from .asymmetric import policy_for

#: Reward transforms (config key ``reward``): the env's reward is the interval's
#: mean squared amplitude, which lets the largest amplitudes (lock-in peak)
#: dominate; "amplitude" trains on the interval RMS amplitude instead, which
#: weights the flow speeds as the evaluation's mean RMS does.
REWARDS = ("env", "amplitude")
#: Throughput and the cost of reaching the law, written beside the model.
TRAIN_STATS_FILE = "train_stats.json"
#: Offset of the evaluation env's seed from the training seed.
EVAL_SEED_OFFSET = 10_000


def _linear(start: float) -> Any:
    return lambda progress_remaining: progress_remaining * start


def algo_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's constructor arguments, with names mapped to objects."""
    from ..control.policy import activation

    kw = dict(cfg.get("hyperparams") or {})
    for key in ("learning_rate", "clip_range"):
        value = kw.get(key)
        if isinstance(value, str):
            try:
                if not value.startswith("lin_"):
                    raise ValueError
                kw[key] = _linear(float(value[4:]))
            except ValueError:
                raise ValueError(f"{key} must be a number or 'lin_<number>', "
                                 f"got {value!r}") from None  # fmt: skip
    pk = dict(cfg.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        pk["activation_fn"] = activation(pk["activation_fn"])
    kw["policy_kwargs"] = pk
    noise = kw.pop("action_noise_std", None)
    if noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        kw["action_noise"] = NormalActionNoise(np.zeros(1), float(noise) * np.ones(1))
    return kw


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

        extra: dict[str, Any] = (
            {"flow_speed": speeds} if speeds else {"flow_speed_range": (low, high)}
        )
        if cfg.get("randomize_params") and not speeds:  # training: a plant per copy and episode
            extra["randomize_params"] = cfg["randomize_params"]
        venv = BeamTMDVecEnv(n_envs, seed=seed, max_episode_steps=steps, **extra, **kwargs)
    else:
        import gymnasium as gym

        from vivenv.wrappers import RandomFlowSpeed, RandomParams

        randomize = cfg.get("randomize_params")

        def factory(i: int):
            def make():
                env = gym.make(cfg["env_id"], max_episode_steps=steps, **kwargs)
                if speeds:  # evaluation: the nominal plant
                    return RandomFlowSpeed(env, values=[speeds[i]])
                if randomize:  # training: a plant drawn per episode
                    env = RandomParams(env, **randomize)
                return RandomFlowSpeed(env, low=low, high=high)

            return make

        venv = DummyVecEnv([factory(i) for i in range(n_envs)])
        venv.seed(seed)
    if cfg.get("residual") is not None:  # the agent's action corrects a law's (below the lag)
        from ..control.residual import build_law
        from .wrappers import ResidualAction

        venv = ResidualAction(venv, build_law(cfg["residual"]), cfg["residual"]["bound"])
    if cfg.get("randomize_lag") is not None:
        from .wrappers import RandomLag

        # training: a lag per episode; evaluation: none (tau = 0 passes the clipped
        # action through), wrapped alike so SB3 can sync the normalisation statistics
        lags = (0.0, 0.0) if speeds else cfg["randomize_lag"]
        venv = RandomLag(venv, lags, 0 if seed is None else seed)
    reward = cfg.get("reward", "env")
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    if reward == "amplitude":
        if kwargs.get("control", "semi-active") not in ("semi-active", "semi-active-kc"):
            raise ValueError("reward 'amplitude' needs a semi-active control (no effort term)")
        venv = _amplitude_reward(venv)
    venv = VecMonitor(venv)
    n_stack = int(cfg.get("frame_stack") or 1)
    if n_stack > 1:  # the policy sees the last n_stack observations (oldest first)
        from stable_baselines3.common.vec_env import VecFrameStack

        venv = VecFrameStack(venv, n_stack)
    return venv


def _norm_kwargs(cfg: dict[str, Any], reward: bool = True) -> dict[str, Any]:
    norm = dict(cfg.get("normalize") or {})
    if not reward:
        norm.pop("norm_reward", None)
    return norm


def folderless_logger(verbose: int = 0) -> Any:
    """An SB3 logger that makes no folder and writes no file (stdout at ``verbose >= 1``).

    SB3's own default, for a ``learn()`` without ``tensorboard_log``, is
    ``logger.configure(None, ...)``, which makes an empty ``SB3-<date>``
    folder in the system temp directory on every call; ``model.set_logger``
    with this one instead leaves nothing behind.
    """
    import sys

    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    formats = [HumanOutputFormat(sys.stdout)] if verbose >= 1 else []
    return Logger(folder=None, output_formats=formats)


class Session:
    """Environments and model of one run, built from the resolved ``cfg``; writes nothing.

    Parameters
    ----------
    cfg : dict
        A resolved config (``agents.training.command.resolve``).
    checkpoint : Path, optional
        A checkpoint folder (``agents.training.checkpoint``) to continue from. The
        training env is then seeded ``seed + <steps done>``, so the resumed
        run does not replay the episodes it started with.
    """

    def __init__(self, cfg: dict[str, Any], checkpoint: Path | None = None) -> None:
        import torch
        from stable_baselines3.common.utils import set_random_seed
        from stable_baselines3.common.vec_env import VecNormalize

        self.cfg, self.checkpoint = cfg, checkpoint
        self.seed = int(cfg["seed"])
        set_random_seed(self.seed)
        # One thread: the machine is shared and small MLPs gain nothing from more.
        torch.set_num_threads(1)
        self.algo_cls = algorithms_table.get(cfg["algo"]).load_class()
        kw = algo_kwargs(cfg)
        n_envs = int(cfg["n_envs"])
        self.done = 0
        self.state: dict[str, Any] = {}
        if checkpoint is None:
            base = make_vec_env(cfg, n_envs, self.seed)
            self.env = VecNormalize(base, gamma=kw.get("gamma", 0.99), **_norm_kwargs(cfg))
            policy = policy_for(cfg.get("policy", "MlpPolicy"))
            self.model = self.algo_cls(policy, self.env, seed=self.seed, device="cpu", verbose=0,
                                       **kw)  # fmt: skip
            if cfg.get("residual") is not None:  # start from the law: a zero mean correction
                zero_action_head(self.model)
        else:
            self.state = _read_state(checkpoint)
            self.done = int(self.state.get("num_timesteps", 0))
            base = make_vec_env(cfg, n_envs, self.seed + self.done)
            self.env = ckpt.load_vecnormalize(checkpoint, base)
            self.model = ckpt.load(checkpoint, self.algo_cls, self.env)
            self.done = int(self.model.num_timesteps)
        # A bare model.learn() (a benchmark's) writes nothing either; run() logs to <run>/tb.
        self.model.set_logger(folderless_logger(self.model.verbose))
        ev = cfg.get("eval") or {}
        self.eval_speeds = [float(u) for u in ev.get("speeds") or []]
        self.eval_env = None
        if self.eval_speeds and ev.get("freq"):
            self.eval_env = VecNormalize(
                make_vec_env(cfg, len(self.eval_speeds), self.seed + EVAL_SEED_OFFSET,
                             self.eval_speeds),
                training=False, norm_reward=False, **_norm_kwargs(cfg, reward=False),
            )  # fmt: skip

    def close(self) -> None:
        self.env.close()
        if self.eval_env is not None:
            self.eval_env.close()

    def _eval_callback(self, run_dir: Path) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

        train_env = self.env

        class SaveVecNormalize(BaseCallback):
            """Keep the statistics that belong to the best model beside it."""

            def _on_step(self) -> bool:
                ckpt.save_vecnormalize_atomic(train_env, run_dir / "best" / VECNORM_FILE)
                return True

        n_envs = int(self.cfg["n_envs"])
        freq = int(self.cfg["eval"]["freq"])
        clock = self.clock

        class ReachLaw(BaseCallback):
            """Record the first evaluation at least as good as the law's (``train_stats``)."""

            def _on_step(self) -> bool:
                target = clock.get("law_eval_return")
                if clock.get("reached") is None and target is not None:
                    if self.parent.last_mean_reward >= target:
                        clock["reached"] = clock_now(clock, self.num_timesteps)
                return True

        callback = EvalCallback(
            self.eval_env, n_eval_episodes=len(self.eval_speeds),
            eval_freq=max(freq // n_envs, 1), best_model_save_path=str(run_dir / "best"),
            log_path=str(run_dir / "eval"), deterministic=True,
            callback_on_new_best=SaveVecNormalize(), callback_after_eval=ReachLaw(),
        )  # fmt: skip
        if self.state.get("best_mean_reward") is not None:
            callback.best_mean_reward = float(self.state["best_mean_reward"])
        _restore_eval_log(callback, run_dir / "eval" / "evaluations.npz", self.done)
        return callback

    def run(self, run_dir: Path, progress_bar: bool = True) -> Path:
        """Train to ``total_timesteps``; write ``model.zip`` and ``vecnormalize.pkl``.

        Raises ``Interrupted`` after saving a checkpoint on SIGINT/SIGTERM.
        """
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        from stable_baselines3.common.utils import configure_logger

        cfg, model = self.cfg, self.model
        total = int(cfg["total_timesteps"])
        model.tensorboard_log = str(run_dir / "tb")
        # What learn() would configure itself from tensorboard_log, set here since the
        # Session's folderless logger (a custom one) makes learn() keep what it finds.
        model.set_logger(configure_logger(model.verbose, model.tensorboard_log, run_dir.name,
                                          reset_num_timesteps=self.checkpoint is None))  # fmt: skip
        extra = {"total_timesteps": total, "algo": cfg["algo"], "seed": self.seed}
        target = None
        if self.eval_env is not None:  # the target of "reached the law" (before the clock)
            target = law_eval_return(cfg, self.eval_speeds, self.seed + EVAL_SEED_OFFSET)
        self.clock = {**start_clock(self.done), "law_eval_return": target}
        if self.checkpoint is not None:
            extra["resumed_from"] = self.done
        try:
            with ckpt.SignalGuard() as guard:
                saver = ckpt.checkpoint_callback(run_dir, self.env,
                                                 int(cfg.get("checkpoint_freq") or 0), guard,
                                                 extra, last_saved=self.done)  # fmt: skip
                callbacks = [saver]
                if self.eval_env is not None:
                    saver.eval_callback = self._eval_callback(run_dir)
                    callbacks.append(saver.eval_callback)
                if self.done < total:
                    model.learn(total - self.done, callback=callbacks, progress_bar=progress_bar,
                                tb_log_name=run_dir.name,
                                reset_num_timesteps=self.checkpoint is None)  # fmt: skip
                if guard.signum is not None and model.num_timesteps < total:
                    saver.save_consistent(f"signal {guard.name}")
                    raise Interrupted(
                        f"interrupted by {guard.name}: checkpoint at step {saver.last_saved} of "
                        f"{total} in {ckpt.checkpoint_root(run_dir)}; resume with: "
                        f"python -m agents.train --resume {run_dir}", guard.signum,
                    )  # fmt: skip
                stats = train_stats(self.clock, model.num_timesteps)
                ckpt.save_model_atomic(model, run_dir / MODEL_FILE)
                ckpt.save_vecnormalize_atomic(self.env, run_dir / VECNORM_FILE)
                write_train_stats(run_dir, stats)
        except KeyboardInterrupt:  # a second signal: no time for another checkpoint
            record = ckpt.latest(run_dir)
            step = record["num_timesteps"] if record else 0
            raise Interrupted(f"interrupted twice: the last checkpoint (step {step} of {total}) "
                              f"is kept; resume with: python -m agents.train --resume "
                              f"{run_dir}") from None  # fmt: skip
        finally:
            self.close()
        return run_dir


def start_clock(done: int) -> dict[str, Any]:
    """Wall and CPU clocks (this process, all threads) at the start of training."""
    return {"wall": time.perf_counter(), "cpu": time.process_time(), "steps": int(done)}


def clock_now(clock: dict[str, Any], steps: int) -> dict[str, float]:
    """Env-steps, wall and CPU seconds since ``start_clock``."""
    return {"env_steps": int(steps) - clock["steps"],
            "wall_s": time.perf_counter() - clock["wall"],
            "cpu_s": time.process_time() - clock["cpu"]}  # fmt: skip


def train_stats(clock: dict[str, Any], steps: int) -> dict[str, Any]:
    """End-to-end throughput and the cost of reaching the law (``train_stats.json``).

    ``reached_law``: env-steps, wall and CPU seconds (from the start of this
    training, evaluations included) at the first evaluation whose mean return
    is at least the scheduled law's on the same evaluation episodes
    (``law_eval_return``); None if none was, or no evaluation ran.
    """
    now = clock_now(clock, steps)
    return {
        **now,
        "env_steps_per_s": now["env_steps"] / max(now["wall_s"], 1e-12),
        "env_steps_per_cpu_s": now["env_steps"] / max(now["cpu_s"], 1e-12),
        "law_eval_return": clock.get("law_eval_return"),
        "reached_law": clock.get("reached"),
    }


def write_train_stats(run_dir: Path, stats: dict[str, Any]) -> None:
    import json

    (Path(run_dir) / TRAIN_STATS_FILE).write_text(json.dumps(stats, indent=1) + "\n")
    reached = stats["reached_law"]
    when = ("not reached" if reached is None else
            f"reached at {reached['env_steps']} steps, {reached['cpu_s']:.1f} CPU-s")  # fmt: skip
    print(f"throughput: {stats['env_steps_per_s']:.0f} env-steps/s, "
          f"{stats['env_steps_per_cpu_s']:.0f} per CPU-s ({stats['env_steps']} steps, "
          f"{stats['wall_s']:.1f} s); the law's evaluation return: {when}")  # fmt: skip


def law_eval_return(cfg: dict[str, Any], speeds: list[float], seed: int) -> float | None:
    """Mean episode return of the scheduled law (or the residual's law) on the eval episodes.

    The law runs on its own environment (damper and sensors) with the run's
    episode length, warm-up, plant and reward transform, seeded like the
    evaluation callback's env, so the two returns compare the same episodes.
    None if the law has no tuned constants.
    """
    from ..control.residual import DEFAULT_LAW, build_law, check_entry, tuned_constants

    entry = cfg.get("residual")
    if entry is None:
        try:
            entry = {**check_entry({"law": DEFAULT_LAW}), "constants": tuned_constants(DEFAULT_LAW)}
        except ValueError:
            return None
    law = build_law(entry)
    drop = ("residual", "frame_stack", "randomize_lag", "randomize_params")
    own = {k: v for k, v in cfg.items() if k not in drop}
    kwargs = {**(cfg.get("env_kwargs") or {}), **law.env_kwargs}
    kwargs.pop("privileged", None)
    if kwargs.get("control") != "semi-active-kc":  # a damper law: the run's spring options
        for key in ("stiffness_passive", "stiffness_recovery"):  # have no spring to act on
            kwargs.pop(key, None)
    own["env_kwargs"] = kwargs
    venv = make_vec_env(own, len(speeds), seed, speeds)
    try:
        law.bind(venv)
        obs, total = venv.reset(), np.zeros(len(speeds))
        for _ in range(int(cfg["max_episode_steps"])):
            obs, rewards, _, _ = venv.step(law.predict(obs)[0])
            total += rewards
    finally:
        venv.close()
    return float(np.mean(total))


def zero_action_head(model: Any) -> None:
    """Zero the weights and bias of the layer that outputs the action (mean).

    PPO's ``policy.action_net`` (the Gaussian mean; ``log_std`` is kept: the
    exploration noise), SAC/TD3's ``actor.mu``: the deterministic action is then
    exactly 0 for every observation.
    """
    import torch

    policy = model.policy
    head = getattr(policy, "action_net", None)
    if head is None:
        actor = getattr(policy, "actor", None)
        head = getattr(actor, "mu", None)
        if isinstance(head, torch.nn.Sequential):  # TD3: Linear then Tanh
            head = next(m for m in reversed(head) if isinstance(m, torch.nn.Linear))
    if not isinstance(head, torch.nn.Linear):
        raise ValueError(f"residual: cannot zero the action head of {type(model).__name__}")
    with torch.no_grad():
        head.weight.zero_()
        head.bias.zero_()
    if getattr(policy, "actor_target", None) is not None:  # TD3 starts its target equal
        policy.actor_target.load_state_dict(policy.actor.state_dict())


def _read_state(folder: Path) -> dict[str, Any]:
    import json

    path = Path(folder) / ckpt.STATE_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def _restore_eval_log(callback: Any, path: Path, done: int) -> None:
    """Continue the evaluation log of the steps before the checkpoint (it is rewritten whole)."""
    if done == 0 or not path.is_file():
        return
    with np.load(path) as log:
        keep = log["timesteps"] <= done
        callback.evaluations_timesteps = [int(t) for t in log["timesteps"][keep]]
        callback.evaluations_results = [list(r) for r in log["results"][keep]]
        callback.evaluations_length = [list(n) for n in log["ep_lengths"][keep]]
