"""Behaviour cloning and DAgger from a controller of the table (``python -m agents.imitate``).

The teacher is a controller of ``agents.registry`` (``mpc`` by default): a
reference acts on the true state of the copies (``attach``, as in the
evaluation), a law on their observation. The student is a stable-baselines3
``PPO`` ``MlpPolicy`` on a frame stack of the last ``frame_stack``
observations (``PolicyController``'s arithmetic: zeros before the first, the
newest last), normalised by a ``VecNormalize`` whose statistics are those of
the aggregated data, so the run directory is a standard one (loadable by
``PolicyController`` and ``python -m agents.evaluate -c <run>``) and the
policy can be fine-tuned with PPO afterwards.

Why by hand: the ``imitation`` library (1.0.1) pins gymnasium ~= 0.29 and
stable-baselines3 ~= 2.2.1, incompatible with this project's gymnasium 1.x and
SB3 2.x. What it would do is small: roll out, label, aggregate, regress.
The loss is the mean squared error between the student's mean action (the
Gaussian's mean, ``policy.get_distribution(obs).distribution.mean``) and the
teacher's action; the exploration noise (``log_std``) stays at its initial
value, for a later PPO fine-tuning to adapt.

- ``bc``: ``iterations`` rounds of the teacher's own episodes, one regression
  on all of them.
- ``dagger`` (Ross et al. 2011): round 0 is the teacher's episodes; in round 1
  each copy's step is the teacher's with probability ``beta``, else the
  student's; from round 2 on the student acts alone. Every visited state is
  labelled with the teacher's action, the data aggregated and the student
  retrained (continuing from its weights) after every round.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

METHODS = ("bc", "dagger")


@dataclass(frozen=True)
class ImitationSettings:
    """One imitation run (the CLI's options; defaults are the committed configuration)."""

    method: str = "dagger"
    teacher: str = "mpc"
    iterations: int = 4
    copies: int = 8
    steps: int = 400
    speed_range: tuple[float, float] = (0.5, 1.6)
    warmup: float = 25.0
    frame_stack: int = 4
    beta: float = 0.5
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    net_arch: tuple[int, ...] = (64, 64)
    log_std_init: float = -1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        for name in ("iterations", "copies", "steps", "frame_stack", "epochs", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        lo, hi = self.speed_range
        if not (0 < lo <= hi and np.isfinite(hi)):
            raise ValueError(f"speed_range must be lo:hi with 0 < lo <= hi, got {lo}:{hi}")
        if not 0 <= self.beta <= 1:
            raise ValueError(f"beta must be in [0, 1], got {self.beta!r}")
        if not (self.learning_rate > 0 and self.warmup >= 0):
            raise ValueError("learning_rate must be > 0 and warmup >= 0")

    def teacher_share(self, it: int) -> float:
        """Probability that a step of round ``it`` is the teacher's (module docstring)."""
        if self.method == "bc" or it == 0:
            return 1.0
        return self.beta if it == 1 else 0.0


@dataclass(frozen=True)
class _Episode:
    """What a reference's ``attach`` reads of the evaluation settings."""

    n_steps: int
    skip: int = 0
    condition: Any = None  # the design condition (``planning.plant_only``)


class Teacher:
    """A controller of the table acting as the labeller (module docstring)."""

    def __init__(self, controller: Any) -> None:
        if hasattr(controller, "reset"):
            raise ValueError(f"teacher {controller.name!r} has a filter state: its labels of "
                             f"states it did not visit would not be its own")  # fmt: skip
        self.c = controller
        self.is_reference = bool(getattr(controller, "reference", False))
        if self.is_reference:
            controller.cache = None  # the student's states are not worth caching

    def start(self, venv: Any, steps: int) -> None:
        self.c.bind(venv)
        if self.is_reference:  # plans over every step of the episode
            self.c.attach(venv, range(venv.num_envs), _Episode(steps, 0))

    def act(self, obs: np.ndarray) -> np.ndarray:
        a, _ = self.c.predict(obs, deterministic=True)
        return np.asarray(a, np.float32).reshape(len(obs), -1)


class Student:
    """The SB3 PPO policy on the normalised frame stack, and its regression."""

    def __init__(self, env_kwargs: dict[str, Any], s: ImitationSettings) -> None:
        import torch as th
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

        from vivenv.vector import BeamTMDVecEnv

        self.s = s
        base = BeamTMDVecEnv(1, seed=s.seed, **env_kwargs)
        self.venv = VecNormalize(VecFrameStack(base, s.frame_stack), norm_obs=True,
                                 norm_reward=False, clip_obs=10.0, training=False)  # fmt: skip
        self.model = PPO("MlpPolicy", self.venv, seed=s.seed, device="cpu",
                         policy_kwargs={"net_arch": list(s.net_arch), "activation_fn": th.nn.Tanh,
                                        "log_std_init": s.log_std_init})  # fmt: skip
        self.opt = th.optim.Adam(self.model.policy.parameters(), lr=s.learning_rate)
        self.fitted = False

    def normalise(self, stacked: np.ndarray) -> np.ndarray:
        return self.venv.normalize_obs(stacked.astype(np.float32))

    def act(self, stacked: np.ndarray) -> np.ndarray:
        a, _ = self.model.predict(self.normalise(stacked), deterministic=True)
        return np.asarray(a, np.float32).reshape(len(stacked), -1)

    def fit(self, X: np.ndarray, Y: np.ndarray, rng: np.random.Generator) -> float:
        """Set the normaliser to the data's statistics and regress; the final MSE (all data)."""
        import torch as th

        rms = self.venv.obs_rms
        rms.mean, rms.var, rms.count = X.mean(axis=0), X.var(axis=0), float(len(X))
        xt = th.as_tensor(self.normalise(X))
        yt = th.as_tensor(Y, dtype=th.float32)
        policy = self.model.policy
        policy.set_training_mode(True)
        for _ in range(self.s.epochs):
            order = rng.permutation(len(X))
            for k in range(0, len(X), self.s.batch_size):
                idx = th.as_tensor(order[k : k + self.s.batch_size])
                mean = policy.get_distribution(xt[idx]).distribution.mean
                loss = th.mean((mean - yt[idx]) ** 2)
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
        policy.set_training_mode(False)
        self.fitted = True
        with th.no_grad():
            mean = policy.get_distribution(xt).distribution.mean.clamp(-1.0, 1.0)
            return float(th.mean((mean - yt) ** 2))

    def save(self, run_dir: Path) -> None:
        from ..control.policy import MODEL_FILE, VECNORM_FILE

        self.venv.save(str(run_dir / VECNORM_FILE))
        self.model.save(run_dir / MODEL_FILE)  # last: a run directory without it is unfinished

    def close(self) -> None:
        self.venv.close()


def stack(frames: np.ndarray | None, obs: np.ndarray, n: int) -> np.ndarray:
    """``frames`` shifted by one observation, ``obs`` last (zeros before the first)."""
    d = obs.shape[1]
    if frames is None:
        frames = np.zeros((len(obs), d * n), np.float32)
    frames = np.roll(frames, -d, axis=1)
    frames[:, -d:] = obs
    return frames


Batch = tuple[np.ndarray, np.ndarray, dict[str, float]]


def collect(
    teacher: Teacher, student: Student, env_kwargs: dict[str, Any], s: ImitationSettings, it: int
) -> Batch:
    """One round: ``copies`` episodes of ``steps`` steps; (stacked obs, teacher actions, stats)."""
    from vivenv.vector import BeamTMDVecEnv

    rng = np.random.default_rng([s.seed, it])
    lo, hi = s.speed_range
    speeds = lo + (hi - lo) * (np.arange(s.copies) + rng.uniform(size=s.copies)) / s.copies
    venv = BeamTMDVecEnv(s.copies, seed=s.seed * 1000 + it * s.copies, flow_speed=list(speeds),
                         warmup=s.warmup, max_episode_steps=s.steps + 1, **env_kwargs)  # fmt: skip
    share = s.teacher_share(it) if student.fitted else 1.0
    X, Y, sq = [], [], []
    try:
        teacher.start(venv, s.steps)
        obs, frames = venv.reset(), None
        for _ in range(s.steps):
            frames = stack(frames, np.asarray(obs, np.float32), s.frame_stack)
            label = teacher.act(obs)
            X.append(frames.copy())
            Y.append(label)
            action = label
            if share < 1.0:
                own = student.act(frames)
                action = np.where(rng.uniform(size=(s.copies, 1)) < share, label, own)
            obs, _, dones, infos = venv.step(action)
            sq.append([i["eta_mid"] ** 2 for i in infos])
            if dones.any():
                raise RuntimeError(f"round {it}: an episode failed (stroke limit or divergence)")
    finally:
        venv.close()
    late = np.asarray(sq)[s.steps // 2 :]
    return np.concatenate(X), np.concatenate(Y), {"rms_late": float(np.sqrt(late.mean())),
                                                  "teacher_share": share}  # fmt: skip


def train(s: ImitationSettings, teacher_controller: Any, run_dir: Path,
          log: Callable[[str], None] = print) -> dict[str, Any]:  # fmt: skip
    """Run the rounds, save the student in ``run_dir`` (already holding the config); a summary."""
    import torch as th

    th.set_num_threads(1)
    teacher = Teacher(teacher_controller)
    env_kwargs = dict(teacher_controller.env_kwargs)
    student = Student(env_kwargs, s)
    rng = np.random.default_rng([s.seed, 10**6])
    data_x, data_y, rounds = [], [], []
    try:
        for it in range(s.iterations):
            t0 = time.perf_counter()
            X, Y, stats = collect(teacher, student, env_kwargs, s, it)
            data_x.append(X)
            data_y.append(Y)
            mse = None
            if s.method == "dagger" or it == s.iterations - 1:
                mse = student.fit(np.concatenate(data_x), np.concatenate(data_y), rng)
            rounds.append(
                {
                    "round": it,
                    "samples": int(sum(len(x) for x in data_x)),
                    "imitation_mse": mse,
                    "seconds": time.perf_counter() - t0,
                    **stats,
                }
            )
            log(f"round {it}: {rounds[-1]['samples']} samples, teacher share "
                f"{stats['teacher_share']:.2f}, late RMS {stats['rms_late']:.5f}, "
                f"imitation MSE {mse if mse is None else round(mse, 5)}, "
                f"{rounds[-1]['seconds']:.0f} s")  # fmt: skip
        student.save(run_dir)
    finally:
        student.close()
    return {"settings": asdict(s), "rounds": rounds}
