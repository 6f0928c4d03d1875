"""Batched evaluation of one controller over a flow-speed grid.

One ``BeamTMDVecEnv`` holds a copy per (speed, episode) under the settings'
condition (``agents.evaluation.conditions``: plant, noise, lag, flow); every copy starts
from a developed state (``warmup`` time units with the device's passive
damping ``params.c``), runs ``n_steps`` control steps, and the first
``skip`` of them are discarded as the controller's transient. The metrics
come from the per-step ``info`` of the environment, sampled at the control
instants (about 29 per first-mode period at ``control_dt = 0.025``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .conditions import BatchConditions, Condition

#: Default grid: across the lock-in of the bare beam (u ~ 1.0-1.5) and of the
#: beam carrying the absorber (the absorber splits and displaces lock-in).
DEFAULT_SPEEDS = tuple(float(u) for u in np.round(np.linspace(0.5, 1.6, 12), 6))


@dataclass(frozen=True)
class EvalSettings:
    """How a controller is evaluated.

    Attributes
    ----------
    speeds : tuple of float
        Flow speeds ``u`` (dimensionless).
    episodes : int
        Episodes per speed (different seeds for the initial wake perturbation).
    seed : int
        Base seed; copy ``i`` of the batch is seeded ``seed + i``.
    warmup : float
        Time simulated before the first observation with the passive damping
        ``params.c`` (dimensionless time; the first-mode period is ~0.7).
    n_steps : int
        Control steps per episode.
    skip : int
        Leading control steps discarded as transient; the metrics cover the
        remaining ``n_steps - skip`` ("steady part").
    env_kwargs : dict
        ``BeamTMDEnv`` keyword arguments under the controller's own (e.g. the
        damping range, ``vivenv.envs.config.V1_KWARGS``).
    condition : Condition
        How the evaluated system differs from the design (``agents.evaluation.conditions``);
        nominal by default. With a ramp, every episode starts at its ``lo``
        and ``speeds`` is ignored (one row).
    mr_params : str or None
        The MR damper of the ``device="mr"`` controllers, for design (tuning)
        and evaluation alike: a parameter file of ``vivenv damper fit`` or a
        packaged name (``vivenv.physics.mr_params.PACKAGED``); None: the
        published damper. Not a mismatch condition: the laws are tuned on it.
    """

    speeds: tuple[float, ...] = DEFAULT_SPEEDS
    episodes: int = 2
    seed: int = 0
    warmup: float = 25.0
    n_steps: int = 1000
    skip: int = 400
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    condition: Condition = field(default_factory=Condition)
    mr_params: str | None = None

    def __post_init__(self) -> None:
        if not self.speeds:
            raise ValueError("speeds must not be empty")
        for name in ("episodes", "n_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if not isinstance(self.skip, int) or not 0 <= self.skip < self.n_steps:
            raise ValueError(f"skip must be an int in [0, n_steps), got {self.skip!r}")
        if not math.isfinite(self.warmup) or self.warmup < 0:
            raise ValueError(f"warmup must be finite and >= 0, got {self.warmup!r}")

    @property
    def grid(self) -> tuple[float, ...]:
        """The flow speeds actually evaluated (``speeds``, or a ramp's start)."""
        return self.condition.speeds(self.speeds)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form; a nominal condition is left out (the tuning cache's key)."""
        out = asdict(self)
        out["speeds"] = list(self.speeds)
        del out["condition"], out["mr_params"]
        if not self.condition.nominal:
            out["condition"] = self.condition.to_dict()
        if self.mr_params is not None:  # the damper itself, not how its file is named
            from vivenv.physics.mr_params import params_to_dict, resolve_params

            damper = resolve_params(self.mr_params)
            out["mr_damper"] = {"model": damper.model, **params_to_dict(damper)}
        return out

    def device_kwargs(self, controller_kwargs: dict[str, Any]) -> dict[str, Any]:
        """``mr_params`` for a ``device="mr"`` controller's env (nothing otherwise)."""
        if self.mr_params is None or controller_kwargs.get("device") != "mr":
            return {}
        return {"mr_params": self.mr_params}


@dataclass
class _Accumulator:
    """Running sums per batch copy over the steady part."""

    n: int
    sumsq: np.ndarray = field(init=False)
    peak: np.ndarray = field(init=False)
    stroke: np.ndarray = field(init=False)
    power: np.ndarray = field(init=False)
    force_sq: np.ndarray = field(init=False)
    supplied: np.ndarray = field(init=False)
    spring_in: np.ndarray = field(init=False)  # the variable spring's gross work in (>= 0)
    spring_out: np.ndarray = field(init=False)  # and out (<= 0)
    spring: bool = field(init=False, default=False)  # the controller has a variable spring
    last_stroke: np.ndarray = field(init=False)  # the stroke at the next interval's start
    count: np.ndarray = field(init=False)
    alive: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        for name in ("sumsq", "peak", "stroke", "power", "force_sq", "supplied", "spring_in",
                     "spring_out", "last_stroke", "count"):  # fmt: skip
            setattr(self, name, np.zeros(self.n))
        self.alive = np.ones(self.n, dtype=bool)

    def add(self, infos: Sequence[dict[str, Any]], mask: np.ndarray) -> None:
        eta = np.array([i["eta_mid"] for i in infos], dtype=float)
        stroke = np.abs(np.array([i["stroke"] for i in infos], dtype=float))
        power = np.array([i["power"] for i in infos], dtype=float)
        force = np.array([i["force"] for i in infos], dtype=float)
        m = mask & self.alive
        self.sumsq += np.where(m, eta * eta, 0.0)
        self.peak = np.where(m, np.maximum(self.peak, np.abs(eta)), self.peak)
        self.stroke = np.where(m, np.maximum(self.stroke, stroke), self.stroke)
        self.power += np.where(m, power, 0.0)
        self.force_sq += np.where(m, force * force, 0.0)
        self.supplied += np.where(m, supplied_energy(infos, self.last_stroke), 0.0)
        if "stiffness_work" in infos[0]:
            self.spring = True
            work = np.array([i["stiffness_work"] for i in infos], dtype=float)
            self.spring_in += np.where(m & (work > 0.0), work, 0.0)
            self.spring_out += np.where(m & (work < 0.0), work, 0.0)
        self.last_stroke = np.array([i["stroke"] for i in infos], dtype=float)
        self.count += m


def supplied_energy(infos: Sequence[dict[str, Any]], start_stroke: np.ndarray) -> np.ndarray:
    """Energy each copy's device put into the structure over the last control interval.

    The variable spring's work ``info["stiffness_work"]`` (``0.5 dk s**2`` at
    the interval's start) plus the actuator's work: its force is held over
    the interval (a zero-order hold), so ``int F v_rel dt = F (s_end - s_start)``
    exactly, ``s`` the stroke (``info["stroke"]`` at the end, ``start_stroke``
    at the start). A damper (viscous, MR) only dissipates and supplies
    nothing (its force is not ``info["force"]``; its energy is ``energy``).
    Positive: energy put in.
    """
    spring = np.array([i.get("stiffness_work", 0.0) for i in infos], dtype=float)
    force = np.array([i["force"] for i in infos], dtype=float)
    stroke = np.array([i["stroke"] for i in infos], dtype=float)
    return spring + force * (stroke - start_stroke)


def _reset_stroke(venv: Any, obs: np.ndarray) -> np.ndarray:
    """The stroke after the reset, from the true (noise-free) reset observation."""
    names = list(venv.get_attr("obs_names", [0])[0])
    if "stroke" not in names:
        return np.zeros(obs.shape[0])
    j = names.index("stroke")
    scale = np.asarray(venv.get_attr("obs_scale", [0])[0], dtype=float)
    return np.asarray(obs, dtype=float)[:, j] * scale[j]


def _control_dt(venv: Any) -> float:
    return float(venv.get_attr("control_dt", [0])[0])


def rollout(
    controller: Any,
    settings: EvalSettings,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``controller`` on every (speed, episode) at once.

    Parameters
    ----------
    controller
        Object with ``env_kwargs``, ``bind(env)`` and SB3-style ``predict``. A
        reference (``controller.reference`` true, ``agents.references``) is
        also given the env, its rows and the settings (``attach``), to read
        the true state of its copies.
    settings : EvalSettings
    progress : callable, optional
        Called with the number of control steps just done.

    Returns
    -------
    list of dict
        One row per speed: ``u``, ``rms`` (mean over episodes), ``rms_std``,
        ``peak``, ``stroke`` (max |stroke|), ``energy`` (damper energy over
        the steady part), ``power`` (its mean rate), ``failed`` (episodes
        that terminated on a failure: stroke limit or divergence, also
        during the warm-up, which the env reports on the first step). A speed
        with a failed episode has ``rms = peak = inf`` (and ``rms_std`` NaN):
        the amplitude before the failure would flatter a diverging controller,
        so ``mean_rms`` of such a controller is inf too. ``stroke``,
        ``energy`` and ``power`` cover the steps before the failure.
        ``rms_episodes``: the RMS of each episode (inf if it failed), for the
        statistics over seeds and episodes (``agents.evaluation.stats``). ``force_rms``:
        the RMS actuator force over the steady part (0 for semi-active and
        passive devices), the active controllers' effort. ``supplied_energy``:
        the net energy the device put in over the steady part (``supplied_energy``;
        0 for dampers, the spring work of a variable spring, the actuator work
        of active control; positive: energy in), mean over the episodes. A
        variable-spring controller (``control="semi-active-kc"``) also has
        ``spring_work_in`` and ``spring_work_out``: the sums of the spring
        work's positive steps (>= 0) and of its negative steps (<= 0) over the
        steady part, mean over the episodes; their sum is the spring's part of
        ``supplied_energy``.
    """
    from vivenv.vector import BeamTMDVecEnv

    cond = settings.condition
    speeds = np.repeat(np.asarray(settings.grid, float), settings.episodes)
    kwargs = cond.env_kwargs({**settings.env_kwargs, **controller.env_kwargs,
                              **settings.device_kwargs(controller.env_kwargs)})  # fmt: skip
    kwargs["warmup"] = settings.warmup
    # One step more than is played, so the last step does not truncate: the vector
    # env would auto-reset every copy into a new warm-up, thrown away.
    venv = BeamTMDVecEnv(
        len(speeds), seed=settings.seed, flow_speed=list(speeds),
        max_episode_steps=settings.n_steps + 1, **kwargs,
    )  # fmt: skip
    try:
        controller.bind(venv)
        if getattr(controller, "reference", False):  # reads the true state of its copies
            controller.attach(venv, range(len(speeds)), settings)
        acc = _Accumulator(len(speeds))
        # A warm-up that diverged shows as a "diverged" termination on the first step.
        obs = venv.reset()
        acc.last_stroke = _reset_stroke(venv, obs)
        applied = BatchConditions(cond, venv, settings.seed)
        obs = applied.observe(obs)
        steady = np.zeros(len(speeds), dtype=bool)
        for step in range(settings.n_steps):
            applied.before_step(step)
            action, _ = controller.predict(obs, deterministic=True)
            action = applied.act(np.asarray(action, np.float32).reshape(len(speeds), -1))
            obs, _, dones, infos = venv.step(action)
            obs = applied.observe(obs)
            steady[:] = step >= settings.skip
            acc.add(infos, steady)
            # A failure is a termination (also on the last step), not the time limit.
            acc.alive &= np.array(["termination_reason" not in i for i in infos])
            if progress is not None:
                progress(1)
        dt = _control_dt(venv)
    finally:
        venv.close()
    return _rows(settings, acc, dt)


def _rows(settings: EvalSettings, acc: _Accumulator, dt: float) -> list[dict[str, Any]]:
    count = np.maximum(acc.count, 1)
    rms = np.sqrt(acc.sumsq / count)
    power = acc.power / count
    energy = acc.power * dt
    force_rms = np.sqrt(acc.force_sq / count)
    e = settings.episodes
    rows = []
    for i, u in enumerate(settings.grid):
        s = slice(i * e, (i + 1) * e)
        ok = bool(acc.alive[s].all())
        rows.append(
            {
                "u": u,
                "rms": float(rms[s].mean()) if ok else math.inf,
                "rms_std": float(rms[s].std()) if ok else math.nan,
                "peak": float(acc.peak[s].mean()) if ok else math.inf,
                "stroke": float(acc.stroke[s].max()),
                "energy": float(energy[s].mean()),
                "power": float(power[s].mean()),
                "force_rms": float(force_rms[s].mean()),
                "supplied_energy": float(acc.supplied[s].mean()),
                **(
                    {
                        "spring_work_in": float(acc.spring_in[s].mean()),
                        "spring_work_out": float(acc.spring_out[s].mean()),
                    }
                    if acc.spring
                    else {}
                ),
                "failed": int((~acc.alive[s]).sum()),
                "rms_episodes": [
                    float(x) if a else math.inf for x, a in zip(rms[s], acc.alive[s], strict=True)
                ],
            }
        )
    return rows


def mean_rms(rows: Sequence[dict[str, Any]]) -> float:
    """The headline figure: RMS midspan amplitude averaged over the grid (inf if any failed)."""
    return float(np.mean([r["rms"] for r in rows]))


def worst_rms(rows: Sequence[dict[str, Any]]) -> float:
    """The largest per-speed RMS midspan amplitude over the grid (inf if any failed)."""
    return float(max(r["rms"] for r in rows))


def change_vs(entry: dict[str, Any], ref: dict[str, Any]) -> float:
    """Per cent change of ``mean_rms`` against ``ref``'s (negative: better)."""
    m, r = entry["mean_rms"], ref["mean_rms"]
    if not (math.isfinite(m) and math.isfinite(r)) or r <= 0:
        return math.inf if not math.isfinite(m) else math.nan
    return 100.0 * (m / r - 1.0)
