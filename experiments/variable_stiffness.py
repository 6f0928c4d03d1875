"""The variable-stiffness absorber through a flow ramp across lock-in: k(t), c(t), eta(t).

The flow speed ramps linearly from ``lo`` up to ``hi`` and back over
``duration`` time units each way (``vivenv.wrappers.FlowSchedule``'s ramp
with ``back=True``, as ``agents.evaluate --ramp``); every controller starts
from the same developed state at ``lo`` (``warmup`` time units with the
device's passive spring and damping). Drawn against time: the flow speed,
the midspan displacement, the applied spring ``k`` and damping ``c`` of
the committed variable-stiffness policy (``agents/policies/ppo-kc``), of
the classical retuning law (``kc-retuning``: Den Hartog's spring for the
measured response frequency, hybrid groundhook damping) and, for reference,
of the best fixed-spring law (``groundhook-hybrid-scheduled``, on the Den
Hartog spring). Outputs: ``ramp.png``, ``ramp.csv`` (every ``every``-th
step), ``summary.csv`` (RMS midspan amplitude over the way up and the way
down per controller).

The tuned constants come from the agents' tuning cache (committed
``agents/evaluation/tuned_baselines.json``); a law without them is left out.
``--quick``: a seconds-long smoke test (short ramp, the retuning law with
untuned constants ratio 1, angle 45 degrees).

Run: ``python -m experiments.variable_stiffness [--quick] [--out DIR]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from experiments._common import REPO_ROOT, ExperimentArgs, Run, arg, parse_args, pyplot

NAME = "variable_stiffness"
POLICY = REPO_ROOT / "agents" / "policies" / "ppo-kc"
#: Window of the damping panel's sliding mean, time units (about 1.4 first-mode periods).
C_WINDOW = 1.0
STYLE = {
    "ppo-kc": {"color": "C3", "lw": 1.2},
    "kc-retuning": {"color": "C0", "lw": 1.0},
    "groundhook-hybrid-scheduled": {"color": "0.5", "lw": 0.8},
}


@dataclass
class Args(ExperimentArgs):
    """Arguments of the flow-ramp figure."""

    lo: float = arg(0.5, "flow speed at the start and end of the ramp")
    hi: float = arg(1.6, "flow speed at the top of the ramp")
    duration: float = arg(60.0, "time units of each way (up, then down)")
    warmup: float = arg(25.0, "time units at lo before the ramp, passive device")
    seed: int = arg(0, "seed of the initial wake perturbation")
    every: int = arg(4, "write every n-th control step to ramp.csv")

    QUICK: ClassVar[dict[str, Any]] = {"duration": 1.0, "warmup": 1.0, "every": 8}


def controllers(quick: bool) -> list[Any]:
    """The policy (if committed), the retuning law and the fixed-spring reference."""
    from agents.control.stiffness import RetuningKC
    from agents.evaluation.rollout import EvalSettings
    from agents.evaluation.tuning import DEFAULT_CACHE, lookup, tuned_device
    from agents.registry import make_controller

    tuned = lookup(EvalSettings(), files=(DEFAULT_CACHE,), log=lambda _: None)
    out = []
    if (POLICY / "model.zip").is_file():
        c = make_controller(str(POLICY))
        c.name = "ppo-kc"
        out.append(c)
    if quick or "kc-retuning" not in tuned:
        out.append(RetuningKC(tuned_device(), 1.0, 45.0))
    else:
        out.append(make_controller("kc-retuning", tuned))
    if "groundhook-hybrid-scheduled" in tuned:
        out.append(make_controller("groundhook-hybrid-scheduled", tuned))
    return out


def ramp_run(controller: Any, a: Args) -> dict[str, np.ndarray]:
    """One episode through the ramp: per control step t, u, eta_mid, k, c."""
    from vivenv.vector import BeamTMDVecEnv
    from vivenv.wrappers import FlowSchedule

    kwargs = dict(controller.env_kwargs)
    venv = BeamTMDVecEnv(1, seed=a.seed, flow_speed=a.lo, warmup=a.warmup,
                         max_episode_steps=10**7, **kwargs)  # fmt: skip
    dt = venv.control_dt
    n = max(1, round(a.duration / dt))
    profile = FlowSchedule.profile(a.lo, a.hi, n, back=True)
    controller.bind(venv)
    obs = venv.reset()
    k_passive = venv.params.k
    rec: dict[str, list[float]] = {key: [] for key in ("t", "u", "eta", "k", "c")}
    for step in range(2 * n):
        venv.set_flow_speed(profile(step))
        action, _ = controller.predict(obs, deterministic=True)
        obs, _, dones, infos = venv.step(action)
        info = infos[0]
        if "termination_reason" in info:
            raise RuntimeError(f"{controller.name}: episode ended ({info['termination_reason']})")
        rec["t"].append((step + 1) * dt)
        rec["u"].append(info["flow_speed"])
        rec["eta"].append(info["eta_mid"])
        rec["k"].append(info.get("stiffness", k_passive))
        rec["c"].append(info["damping"])
    venv.close()
    return {key: np.array(v) for key, v in rec.items()}


def _geometric_mean(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Centred sliding geometric mean of ``c`` over ``C_WINDOW`` time units (a switching
    damper's c jumps every half period; its mean level is what the eye can compare)."""
    n = max(1, int(round(C_WINDOW / (t[1] - t[0])))) if len(t) > 1 else 1
    n = min(n, len(c))
    kernel = np.ones(n) / n
    return np.exp(
        np.convolve(np.log(c), kernel, mode="same")
        / np.convolve(np.ones(len(c)), kernel, mode="same")
    )


def _figure(runs: dict[str, dict[str, np.ndarray]]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True,
                           gridspec_kw={"height_ratios": [1, 2, 1.5, 1.5]})  # fmt: skip
    first = next(iter(runs.values()))
    ax[0].plot(first["t"], first["u"], "k")
    ax[0].set_ylabel("flow speed u")
    for name, r in reversed(runs.items()):  # the policy drawn last, on top
        st = STYLE.get(name, {"color": "C2", "lw": 1.0})
        ax[1].plot(r["t"], r["eta"], label=name, **st)
        ax[2].plot(r["t"], r["k"], **st)
        ax[3].plot(r["t"], _geometric_mean(r["c"], r["t"]), **st)
    ax[1].set_ylabel("midspan eta")
    ax[1].legend(loc="upper right", fontsize=8)
    ax[2].set_ylabel("spring k")
    ax[2].set_yscale("log")
    ax[3].set_ylabel(f"damping c\n(geom. mean over {C_WINDOW:g})")
    ax[3].set_yscale("log")
    ax[3].set_xlabel("time (dimensionless)")
    for x in ax:
        x.grid(alpha=0.3)
    fig.suptitle("Variable-stiffness absorber through a flow ramp across lock-in")
    return fig


def main(argv: Sequence[str] | None = None) -> Run:
    a = parse_args(Args, argv, __doc__.split("\n")[0])
    with Run(NAME, a) as run:
        runs = {c.name: ramp_run(c, a) for c in controllers(a.quick)}
        run.figure(_figure(runs), "ramp.png")
        first = next(iter(runs.values()))
        cols: dict[str, Any] = {"t": first["t"][:: a.every], "u": first["u"][:: a.every]}
        for name, r in runs.items():
            for key in ("eta", "k", "c"):
                cols[f"{name}_{key}"] = r[key][:: a.every]
        run.columns("ramp.csv", **cols)
        half = len(first["t"]) // 2
        rows = [{"controller": name,
                 "rms_up": float(np.sqrt(np.mean(r["eta"][:half] ** 2))),
                 "rms_down": float(np.sqrt(np.mean(r["eta"][half:] ** 2))),
                 "k_min": float(r["k"].min()), "k_max": float(r["k"].max())}
                for name, r in runs.items()]  # fmt: skip
        run.csv("summary.csv", rows)
        run.params = {"lo": a.lo, "hi": a.hi, "duration": a.duration, "warmup": a.warmup}
        run.results = {row["controller"]: {k: v for k, v in row.items() if k != "controller"}
                       for row in rows}  # fmt: skip
    return run


if __name__ == "__main__":
    main()
