"""End-to-end PPO training throughput: the default config before and after, and faster ones.

Each case is a resolved ``agents.train`` config (``agents/configs/ppo.yaml``'s
default with a few overrides), trained through ``agents.training.session.Session``
(the batched env, VecNormalize, the amplitude reward, SB3's PPO: what
``python -m agents.train`` runs, without the evaluation callback and the
files). Cases run in alternating rounds so a shared machine's load falls on
all alike; each round trains ``--steps`` env-steps from scratch (after one
warm-up round that compiles or loads numba's cache). Reported per case: the
median over rounds of env-steps per wall second and per CPU second of this
process (``process_time``: the steadier figure on a loaded machine), and the
ratio to the first case (``before``).

``before`` is the default PPO config as it was (16 copies x 256 steps per
update, minibatches of 512, 10 epochs: 80 gradient steps per 4096 env-steps);
``default`` is today's (``agents/configs/ppo.yaml``: 64 copies x 64 steps, the
same minibatches and epochs, so the same gradient work, in a quarter of the
rollout's policy calls). ``full-batch`` (128 x 32, one minibatch of 4096, 10
epochs: 10 gradient steps) and ``fast`` (128 x 32, 1024, 4 epochs: 16) cut the
gradient work, which dominates what is left, and learn less per env-step
(``python -m experiments.training_cost``; ``results/learning/training_cost/``:
3 seeds x 300k steps, final evaluation return ``before`` -108.3 +- 1.1,
``default`` -108.8 +- 1.8, ``full-batch`` -233 +- 43, with lr 1e-3 -122 +- 3).
Torch runs on one thread in all (``Session`` sets it).

Run: ``python benchmarks/bench_train.py [--steps 32768] [--rounds 3] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

#: The cases: overrides of ``agents/configs/ppo.yaml``'s default (``-p`` / ``--n-envs``).
BEFORE = {"n_envs": 16, "hyperparams": {"n_steps": 256}}
FULL_BATCH = {"n_envs": 128, "hyperparams": {"n_steps": 32, "batch_size": 4096}}
FAST = {"n_envs": 128, "hyperparams": {"n_steps": 32, "batch_size": 1024, "n_epochs": 4}}
CASES: dict[str, dict[str, Any]] = {"before": BEFORE, "default": {}, "full-batch": FULL_BATCH,
                                    "fast": FAST}  # fmt: skip


def config(case: dict[str, Any], steps: int) -> dict[str, Any]:
    """The resolved config of ``case`` with ``steps`` total and no evaluation."""
    from agents.training.command import TrainArgs, resolve

    hp = [f"{k}={v}" for k, v in (case.get("hyperparams") or {}).items()]
    args = TrainArgs(algo="ppo", total_timesteps=steps, n_envs=case.get("n_envs"),
                     hyperparams=hp, settings=["eval.freq=0"])  # fmt: skip
    return resolve(args)


def train_once(cfg: dict[str, Any]) -> tuple[float, float, int]:
    """(wall s, CPU s, env-steps) of one training from scratch, building included."""
    from agents.training.session import Session

    t0, c0 = time.perf_counter(), time.process_time()
    session = Session(cfg)
    try:
        session.model.learn(int(cfg["total_timesteps"]))
        steps = int(session.model.num_timesteps)
    finally:
        session.close()
    return time.perf_counter() - t0, time.process_time() - c0, steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=32768, help="env-steps per training")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--json", action="store_true", help="print the results as JSON too")
    args = p.parse_args(argv)
    cfgs = {name: config(case, args.steps) for name, case in CASES.items()}
    for cfg in cfgs.values():  # warm: numba's cache, torch's first calls
        train_once({**cfg, "total_timesteps": cfg["n_envs"] * cfg["hyperparams"]["n_steps"]})
    seen: dict[str, list[tuple[float, float, int]]] = {name: [] for name in cfgs}
    for r in range(args.rounds):
        for name, cfg in cfgs.items():
            seen[name].append(train_once(cfg))
            wall, cpu, n = seen[name][-1]
            print(f"round {r + 1} {name:>6}: {n} steps in {wall:6.1f} s wall, {cpu:6.1f} CPU-s")
    out = {}
    for name, runs in seen.items():
        hp = cfgs[name]["hyperparams"]
        out[name] = {
            "n_envs": cfgs[name]["n_envs"],
            **{k: hp[k] for k in ("n_steps", "batch_size", "n_epochs")},
            "env_steps_per_s": statistics.median(n / w for w, _, n in runs),
            "env_steps_per_cpu_s": statistics.median(n / c for _, c, n in runs),
        }
    base = out["before"]
    for name, row in out.items():
        row["ratio_wall"] = row["env_steps_per_s"] / base["env_steps_per_s"]
        row["ratio_cpu"] = row["env_steps_per_cpu_s"] / base["env_steps_per_cpu_s"]
        print(f"{name:>6} (n_envs {row['n_envs']}, n_steps {row['n_steps']}, batch "
              f"{row['batch_size']}, epochs {row['n_epochs']}): "
              f"{row['env_steps_per_s']:8,.0f} env-steps/s wall ({row['ratio_wall']:.2f}x), "
              f"{row['env_steps_per_cpu_s']:8,.0f} /CPU-s ({row['ratio_cpu']:.2f}x)")  # fmt: skip
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
