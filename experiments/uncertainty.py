"""How many digits of the headline survive perturbations that should not matter.

For every controller of the main job's default list (``python -m
agents.evaluate``; the two references ``optimal`` and ``mpc`` left out: their
committed histories cover the headline's episodes only and a recomputation
takes about 10 minutes), on the headline's protocol (the default grid of 12
speeds, 2 episodes, warm-up 25, 1000 steps, the last 600 measured), the spread
of the mean RMS of ``eta(1/2)`` under

- **other initial wake seeds**: ``sets`` further sets of 2 episodes per speed
  (one batched rollout of ``2 sets`` episodes per speed, seeds ``seed0 + i``
  disjoint from the headline's ``0 ... 23``); the std of the set means is what
  the headline's 2-episode mean would move by on other seeds; the mean over
  all sets is stable to ``std / sqrt(sets)``;
- **1e-9 relative perturbations of the initial state**: the headline's
  episodes with every copy's state ``x`` (beam, wake, absorber) multiplied by
  ``1 + rel N(0, 1)`` after the warm-up (``BeamTMDVecEnv.set_state``), ``n_perturbed``
  draws; the largest change of the mean;
- **float64 vs float32 policy evaluation** (the plain trained policies; a
  residual policy, a law plus a network, is left out of this part): the
  network cast to float64 and fed float64 observations (normalised in
  float64), against SB3's float32 ``predict`` on the same episodes.

The total uncertainty of a quoted mean is the largest of the three; the
headline is then rounded to the digits it leaves (``digits``: the number of
significant digits down to the uncertainty's first significant digit).
``episodes_for_1pct``: episodes per speed for a seed standard error of the
mean below 1 %.

Outputs: ``uncertainty.csv`` (per controller), ``sets.csv`` (every set's and
perturbation's mean), ``uncertainty.png`` (relative spreads per controller and
source, the 1 % line) and ``params.json``.

Run: ``python -m experiments.uncertainty [--quick] [--out DIR]``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot

NAME = "uncertainty"
#: Cells that do not exist: the float64 run of a classical law, perturbations if none drawn.
EMPTY_COLUMNS = {"uncertainty.csv": ("float64_rel", "perturbation_rel")}
#: Classical laws without tuned constants: the quick run's laws (no tuning in a test).
UNTUNED = ("none", "groundhook-velocity")


@dataclass
class Args(ExperimentArgs):
    """Arguments of the uncertainty experiment."""

    controllers: tuple[str, ...] = arg((), "controllers (default: the main job's, no references)")
    sets: int = arg(8, "further seed sets of 2 episodes per speed")
    seed0: int = arg(10000, "first seed of the further sets (the headline's are 0 ... 23)")
    rel: float = arg(1e-9, "relative std of the initial-state perturbation")
    n_perturbed: int = arg(2, "perturbation draws of the headline's episodes")
    speeds: tuple[float, ...] = arg((), "flow speeds (default: the main job's grid)")
    warmup: float = arg(25.0, "passive warm-up (time units)")
    n_steps: int = arg(1000, "control steps per episode")
    skip: int = arg(400, "leading steps discarded")

    QUICK = {"sets": 2, "speeds": (0.9, 1.2), "warmup": 2.0, "n_steps": 40, "skip": 20,
             "n_perturbed": 1}  # fmt: skip


# ------------------------------------------------------------ controllers
class Perturbed:
    """``controller`` whose env copies get their state ``x`` scaled by ``1 + rel N(0, 1)``
    once, before the first action (after the warm-up), from a seeded stream."""

    def __init__(self, controller: Any, rel: float, seed: int) -> None:
        self.inner, self.rel, self.seed = controller, rel, seed

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def bind(self, venv: Any) -> Any:
        self.venv, self.pending = venv, True
        self.inner.bind(venv)
        return self

    def predict(self, obs: np.ndarray, *a: Any, **k: Any) -> Any:
        if self.pending:
            rng = np.random.default_rng(self.seed)
            for i in range(self.venv.num_envs):
                state = self.venv.get_state(i)
                x = np.asarray(state["x"], dtype=np.float64)
                state["x"] = x * (1.0 + self.rel * rng.standard_normal(x.shape))
                self.venv.set_state(i, state)
            self.pending = False
        return self.inner.predict(obs, *a, **k)


class Float64Policy:
    """A ``PolicyController`` (SB3 PPO/A2C, ``MlpPolicy``) evaluated in ``dtype``.

    The observation normalisation (``VecNormalize``'s arithmetic, float64 in SB3
    too, then cast to ``dtype``) and the deterministic actor (features, actor
    MLP, ``action_net``: the Gaussian's mean) in ``dtype``, the action clipped
    to the action space as SB3's ``predict`` does. With ``dtype=float32`` it is
    SB3's ``predict`` (``tests/test_experiments.py`` checks this bit for bit), so
    the float64 run differs
    from the headline by the precision alone.
    """

    def __init__(self, controller: Any, dtype: Any = np.float64) -> None:
        import torch

        if controller.n_stack != 1:
            raise ValueError(f"{controller.name}: frame-stacked policies are not supported")
        self.inner, self.dtype = controller, np.dtype(dtype)
        tdtype = torch.float64 if self.dtype == np.float64 else torch.float32
        self.policy = copy.deepcopy(controller.model.policy).to(tdtype).eval()
        self.tdtype = tdtype
        space = controller.model.action_space
        self.low, self.high = space.low.astype(self.dtype), space.high.astype(self.dtype)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def bind(self, venv: Any) -> Any:
        self.inner.bind(venv)
        return self

    def predict(self, obs: np.ndarray, *a: Any, **k: Any) -> tuple[np.ndarray, None]:
        import torch

        x = np.asarray(obs, dtype=np.float32)
        vn = self.inner.vecnorm
        if vn is not None and vn.norm_obs:  # VecNormalize's arithmetic is float64 already
            std = np.sqrt(vn.obs_rms.var + vn.epsilon)
            x = np.clip((x - vn.obs_rms.mean) / std, -vn.clip_obs, vn.clip_obs)
        x = x.astype(self.dtype)  # float32: SB3's cast before the network
        with torch.no_grad():
            t = torch.as_tensor(x, dtype=self.tdtype)
            # The extractor itself: SB3's extract_features casts to float32 (preprocess_obs).
            features = self.policy.pi_features_extractor(t)
            latent = self.policy.mlp_extractor.forward_actor(features)
            action = self.policy.action_net(latent).numpy()
        return np.clip(action, self.low, self.high), None


def build(names: Sequence[str], settings: Any) -> list[Any]:
    """The controllers of ``names``, the tuned ones with the main job's constants."""
    from agents.evaluation.comparison import load_controllers
    from agents.evaluation.tuning import load_or_optimise, user_cache
    from agents.registry import make_controller, spec

    ready = load_controllers(list(names), settings)
    needs = any(ready[n] is None for n in names)
    tuned = load_or_optimise(settings, cache=user_cache()) if needs else {}
    out = [ready[n] if ready[n] is not None else make_controller(n, tuned) for n in names]
    for n in names:
        if ready[n] is None and spec(n).reference:
            raise ValueError(f"controllers: {n!r} is a reference; left out by design")
    return out


def default_names(quick: bool) -> list[str]:
    from agents.evaluation.lineup import DEFAULT_POLICY, default_controllers

    if quick:
        return [*UNTUNED, str(DEFAULT_POLICY)]
    return default_controllers(references=False)


# ------------------------------------------------------------ measurement
def grid_mean(rows: list[dict[str, Any]], episodes: slice) -> float:
    """Mean over the grid of the mean RMS of the episodes ``episodes`` of each speed."""
    return float(np.mean([np.mean(r["rms_episodes"][episodes]) for r in rows]))


def digits(value: float, uncertainty: float) -> int:
    """Significant digits of ``value`` down to the first significant digit of ``uncertainty``."""
    if not (math.isfinite(value) and value != 0):
        return 0
    if not uncertainty > 0:
        return 15  # no spread seen: every printed digit stands
    return max(1, math.floor(math.log10(abs(value))) - math.floor(math.log10(uncertainty)) + 1)


def round_sig(value: float, n: int) -> float:
    return float(f"{value:.{max(n, 1)}g}") if math.isfinite(value) else value


def measure(c: Any, args: Args, headline: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One controller: the headline, the seed sets, the perturbations, float64."""
    from agents.control.policy import PolicyController
    from agents.evaluation.rollout import rollout

    rows = rollout(c, headline)
    h = grid_mean(rows, slice(None))
    sets_rows = rollout(c, replace(headline, episodes=2 * args.sets, seed=args.seed0))
    means = [grid_mean(sets_rows, slice(2 * k, 2 * k + 2)) for k in range(args.sets)]
    table = [{"controller": c.name, "variant": "headline", "mean_rms": h}]
    table += [{"controller": c.name, "variant": f"seed set {k}", "mean_rms": m}
              for k, m in enumerate(means)]  # fmt: skip
    pert = []
    for j in range(args.n_perturbed):
        p = grid_mean(rollout(Perturbed(c, args.rel, seed=j), headline), slice(None))
        pert.append(abs(p / h - 1.0))
        table.append({"controller": c.name, "variant": f"perturbed {j}", "mean_rms": p})
    f64 = None  # not applicable: a law, not a network
    # A plain network only: a residual policy (a law plus a network) has no float64 path here.
    if type(c) is PolicyController:
        m64 = grid_mean(rollout(Float64Policy(c), headline), slice(None))
        f64 = abs(m64 / h - 1.0)
        table.append({"controller": c.name, "variant": "float64", "mean_rms": m64})
    seed_std = float(np.std(means, ddof=1)) / h if len(means) > 1 else math.nan
    pooled = float(np.mean(means))
    rel_u = max(x for x in (seed_std, max(pert, default=0.0), f64 or 0.0) if not math.isnan(x))
    n_dig = digits(h, rel_u * abs(h))
    entry = {
        "headline_mean_rms": h, "pooled_mean_rms": pooled,
        "seed_std_rel": seed_std, "pooled_se_rel": seed_std / math.sqrt(args.sets),
        "episodes_pooled": 2 * args.sets,
        "episodes_for_1pct": math.ceil(2 * (seed_std / 0.01) ** 2) if seed_std > 0 else 1,
        "perturbation_rel": max(pert, default=None),
        "float64_rel": f64, "total_rel": rel_u, "digits": n_dig,
        "headline_rounded": round_sig(h, n_dig),
    }  # fmt: skip
    return entry, table


def plot(run: Run, entries: dict[str, dict[str, Any]]) -> None:
    plt = pyplot()
    names = list(entries)
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 0.32 * len(names) + 1.5))
    for off, key, label in ((-0.25, "seed_std_rel", "other wake seeds (std, 2 episodes)"),
                            (0.0, "perturbation_rel", "1e-9 state perturbation"),
                            (0.25, "float64_rel", "float64 vs float32 policy")):  # fmt: skip
        v = np.array([entries[n][key] for n in names], dtype=float)  # None: NaN, no bar
        ax.barh(y + off, np.where(v > 0, v, np.nan) * 100, height=0.25, label=label)
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set(xscale="log", xlabel="relative change of the mean RMS, %", yticks=y)
    ax.set_yticklabels([Path(n).name for n in names], fontsize=7)
    ax.invert_yaxis()
    ax.legend(fontsize=7)
    fig.tight_layout()
    run.figure(fig, "uncertainty.png")


def main(argv: Sequence[str] | None = None) -> Run:
    from agents.evaluation.rollout import DEFAULT_SPEEDS, EvalSettings

    args = parse_args(Args, argv, __doc__)
    if args.sets < 2 or args.n_perturbed < 0 or not args.rel > 0:
        raise SystemExit("uncertainty: sets must be >= 2, n_perturbed >= 0, rel > 0")
    headline = EvalSettings(
        speeds=args.speeds or DEFAULT_SPEEDS,
        episodes=2,
        warmup=args.warmup,
        n_steps=args.n_steps,
        skip=args.skip,
    )
    names = list(args.controllers) or default_names(args.quick)
    with Run(NAME, args) as run:
        entries, table = {}, []
        for c in build(names, headline):
            print(f"{c.name} ...", flush=True)
            entries[c.name], part = measure(c, args, headline)
            e = entries[c.name]
            print(f"  mean {e['headline_mean_rms']:.6g}, seed std {100 * e['seed_std_rel']:.3g} %,"
                  f" {e['digits']} digits", flush=True)  # fmt: skip
            table += part
        run.csv("uncertainty.csv", [{"controller": Path(n).name, **e}
                                    for n, e in entries.items()])  # fmt: skip
        run.csv("sets.csv", table)
        plot(run, entries)
        # Not-applicable entries (float64 of a law) are left out of params.json.
        run.results = {Path(n).name: {k: v for k, v in e.items() if v is not None}
                       for n, e in entries.items()}  # fmt: skip
        run.params = {"settings": headline.to_dict(), "controllers": [Path(n).name for n in names]}
    return run


if __name__ == "__main__":
    main()
