"""Flow wrappers: the flow speed drawn per episode, swept within one, or made turbulent.

``RandomFlowSpeed`` draws ``u`` at each reset; ``FlowSchedule`` and
``FlowTurbulence`` set it step by step and stack (a schedule, at most one,
sets the level; every turbulence multiplies it; the outermost of them sets
the speed before each step). ``agents.conditions.BatchConditions`` applies
the same arithmetic to a ``BeamTMDVecEnv`` (bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from .. import validation as V
from ._common import find_wrapper, require_env

SCHEDULE_MODES = ("ramp", "steps")
#: Reset options that set the flow speed of an episode.
RESET_FLOW_OPTIONS = ("flow_speed", "flow_speed_range", "flow_speed_values")
# Tag of the FlowTurbulence generator's seed sequence, keeping its stream
# independent of the environment's own (seeded with the same integer).
_TURBULENCE_STREAM = 0x7B5


def turbulence_rng(seed: int) -> np.random.Generator:
    """The ``FlowTurbulence`` generator of an episode reset with ``seed`` (independent stream)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_TURBULENCE_STREAM,)))


class RandomFlowSpeed(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Draw the flow speed ``u`` afresh at every reset.

    ``u ~ U(low, high)`` or uniformly from ``values``, drawn from the base
    environment's ``np_random`` right after it is (re)seeded, so
    ``reset(seed=s)`` reproduces the draw. ``reset(options={"flow_speed": u})``
    still fixes ``u`` (for evaluation). It cannot be combined with a
    ``FlowSchedule``, which owns ``u`` (ValueError, in either order).

    Parameters
    ----------
    env : gymnasium.Env
        A (wrapped) ``BeamTMDEnv``.
    low, high : float, optional
        The range, ``0 <= low <= high``.
    values : sequence of float, optional
        Alternatively, the speeds to choose from.
    """

    def __init__(
        self,
        env: gym.Env,
        low: float | None = None,
        high: float | None = None,
        values: Sequence[float] | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, low=low, high=high, values=values)
        require_env(env)
        if find_wrapper(env, FlowSchedule) is not None:
            raise ValueError(
                f"RandomFlowSpeed cannot wrap a FlowSchedule (the schedule sets u), got env={env}"
            )
        if values is not None:
            if low is not None or high is not None:
                raise ValueError(
                    f"give either low/high or values, got low={low!r}, high={high!r} and values"
                )
            self.values: tuple[float, ...] | None = V.flow_values(values)
            self.low = self.high = None
        else:
            if low is None or high is None:
                raise ValueError(
                    f"need both low and high (or values), got low={low!r}, high={high!r}"
                )
            self.low, self.high = V.flow_range((low, high))
            self.values = None
        super().__init__(env)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        opts = dict(options or {})
        if opts.get("flow_speed") is None:
            # The base env draws u from its np_random after seeding, before its state.
            if self.values is not None:
                opts["flow_speed_values"] = self.values
            else:
                opts["flow_speed_range"] = (self.low, self.high)
        return self.env.reset(seed=seed, options=opts)


class _FlowWrapper(gym.Wrapper):
    """Base of the wrappers that set the flow speed step by step (they stack).

    Each keeps its own state (``_advance`` gives its contribution to the speed
    of the next step); only the outermost one in a chain sets the speed, after
    asking every flow wrapper inside it: the schedule's level first, then the
    turbulence factors.
    """

    _outermost = True
    #: The speed of the episode (set at reset by wrappers that do not own it).
    _u_episode = 0.0

    def _claim_inner(self) -> None:
        env = self.env
        while isinstance(env, gym.Wrapper):
            if isinstance(env, _FlowWrapper):
                env._outermost = False
            env = env.env

    def _chain(self) -> list[_FlowWrapper]:
        out, env = [], self
        while isinstance(env, gym.Wrapper):
            if isinstance(env, _FlowWrapper):
                out.append(env)
            env = env.env
        return out

    def _advance(self, u: float) -> float:
        raise NotImplementedError

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        if self._outermost:
            chain = self._chain()
            schedules = [w for w in chain if isinstance(w, FlowSchedule)]
            u = schedules[0]._advance(0.0) if schedules else self._u_episode
            for w in chain:
                if not isinstance(w, FlowSchedule):
                    u = w._advance(u)
            self.env.unwrapped.set_flow_speed(u)
        return self.env.step(action)


@dataclass(frozen=True)
class SpeedProfile:
    """``FlowSchedule``'s speed of step ``k`` as a picklable callable (``profile(k)``)."""

    start: float
    stop: float
    n: int
    mode: str = "ramp"
    levels: int = 5
    back: bool = False

    def __call__(self, k: int) -> float:
        f = max(1.0 - abs(1.0 - k / self.n), 0.0) if self.back else min(k / self.n, 1.0)
        if self.mode == "steps":
            f = min(math.floor(self.levels * f), self.levels - 1) / (self.levels - 1)
        return self.start + (self.stop - self.start) * f


class FlowSchedule(_FlowWrapper, gym.utils.RecordConstructorArgs):
    """Sweep the flow speed within an episode, to watch lock-in and hysteresis.

    The episode starts (and warms up) at ``start``; step ``k`` (0-based) is
    taken at ``u_k = start + (stop - start) f_k``:

    - ``mode="ramp"``: ``f_k = min(k / n, 1)`` (reaches ``stop`` after ``n``
      steps and stays there); with ``back=True``, ``f_k = max(1 - |1 - k / n|, 0)``:
      up to ``stop`` over ``n`` steps, back to ``start`` over the next ``n``,
      then ``start``;
    - ``mode="steps"``: ``levels`` equal plateaus, ``f`` of the ramp rounded
      down to ``i / (levels - 1)``, ``i = min(floor(levels f), levels - 1)``.

    ``start > stop`` sweeps down. ``n`` is ``steps``, or ``duration /
    control_dt`` rounded, or (neither given) the TimeLimit's
    ``max_episode_steps``. A ``FlowTurbulence`` inside or outside multiplies
    the scheduled speed; two schedules in one chain are refused.

    The schedule owns the flow speed: ``reset`` raises ValueError if
    ``options`` asks for another one (a ``flow_speed`` other than ``start``,
    a ``flow_speed_range`` or ``flow_speed_values``), and a
    ``RandomFlowSpeed`` inside or outside it is refused at construction.

    Parameters
    ----------
    env : gymnasium.Env
    start, stop : float
        Flow speeds (>= 0).
    duration : float, optional
        Length of the sweep (one way) in (dimensionless) time.
    steps : int, optional
        Length of the sweep (one way) in env steps.
    mode : {"ramp", "steps"}
    levels : int
        Number of plateaus in ``mode="steps"`` (>= 2).
    back : bool
        Sweep back to ``start`` after reaching ``stop``.
    """

    def __init__(
        self,
        env: gym.Env,
        start: float,
        stop: float,
        duration: float | None = None,
        steps: int | None = None,
        mode: str = "ramp",
        levels: int = 5,
        back: bool = False,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, start=start, stop=stop, duration=duration, steps=steps, mode=mode,
            levels=levels, back=back,
        )  # fmt: skip
        require_env(env)
        if find_wrapper(env, RandomFlowSpeed) is not None:
            raise ValueError(
                f"FlowSchedule cannot wrap a RandomFlowSpeed (the schedule sets u), got env={env}"
            )
        if find_wrapper(env, FlowSchedule) is not None:
            raise ValueError(f"FlowSchedule cannot wrap another FlowSchedule, got env={env}")
        self.start = V.nonnegative("start", start)
        self.stop = V.nonnegative("stop", stop)
        if mode not in SCHEDULE_MODES:
            raise ValueError(f"mode must be one of {SCHEDULE_MODES}, got {mode!r}")
        if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 2:
            raise ValueError(f"levels must be an int >= 2, got {levels!r}")
        if not isinstance(back, (bool, np.bool_)):
            raise ValueError(f"back must be a bool, got {back!r}")
        self.mode = mode
        self.levels = int(levels)
        self.back = bool(back)
        super().__init__(env)
        self._claim_inner()
        self.n_steps = self._schedule_length(duration, steps)
        self._at = self.profile(self.start, self.stop, self.n_steps, mode, self.levels, self.back)
        self._k = 0

    @staticmethod
    def profile(
        start: float, stop: float, n: int, mode: str = "ramp", levels: int = 5, back: bool = False
    ) -> SpeedProfile:
        """The schedule as a function of the step index ``k`` (see the class docstring)."""
        return SpeedProfile(start, stop, n, mode, levels, back)

    def _schedule_length(self, duration: float | None, steps: int | None) -> int:
        if duration is not None and steps is not None:
            raise ValueError(f"give duration or steps, not both (got {duration!r} and {steps!r})")
        if steps is not None:
            if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
                raise ValueError(f"steps must be an int >= 1, got {steps!r}")
            return int(steps)
        if duration is not None:
            duration = V.nonnegative("duration", duration)
            n = round(duration / self.env.get_wrapper_attr("control_dt"))
            if n < 1:
                raise ValueError(f"duration must span a control interval, got {duration!r}")
            return n
        spec = self.env.spec
        if spec is None or spec.max_episode_steps is None:
            raise ValueError("give duration or steps: the env has no max_episode_steps")
        return int(spec.max_episode_steps)

    def speed_at(self, k: int) -> float:
        """The scheduled flow speed of step ``k`` (0-based) of an episode."""
        return self._at(k)

    def _advance(self, u: float) -> float:
        u = self._at(self._k)
        self._k += 1
        return u

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        opts = dict(options or {})
        u = opts.get("flow_speed")
        if u is not None and u != self.start:
            raise ValueError(
                f"options['flow_speed']={u!r} conflicts with the FlowSchedule, which starts "
                f"at start={self.start!r}"
            )
        for key in ("flow_speed_range", "flow_speed_values"):
            if opts.get(key) is not None:
                raise ValueError(
                    f"options[{key!r}]={opts[key]!r} conflicts with the FlowSchedule, which "
                    "sets the flow speed itself"
                )
        self._k = 0
        opts["flow_speed"] = self.start
        return self.env.reset(seed=seed, options=opts)


class FlowTurbulence(_FlowWrapper, gym.utils.RecordConstructorArgs):
    """Flow-speed fluctuation: ``u_k = U_k (1 + intensity x_k)``, clipped at 0.

    ``x`` is an Ornstein-Uhlenbeck process of unit variance and correlation
    time ``T = time_scale``: autocorrelation ``exp(-|s| / T)``, one-sided
    spectrum ``4 T / (1 + (omega T)**2)`` (a Lorentzian: flat below ``1/T``,
    falling as ``omega**-2`` above). It is sampled exactly at the control
    steps, ``x_{k+1} = a x_k + sqrt(1 - a**2) N(0, 1)``, ``a = exp(-control_dt / T)``,
    starting from ``x_0 ~ N(0, 1)`` (stationary) at every reset, and held over
    each control interval. ``U_k`` is the speed of the episode (its reset
    speed, or a ``FlowSchedule``'s level). The warm-up runs at ``U``. So
    ``intensity`` is the turbulence intensity (std of ``u / U - 1``); the
    default ``T = 2`` is about three shedding periods at u = 1
    (``2 pi / Omega_0s`` = 0.71).

    The generator is seeded at ``reset(seed=s)`` from ``s`` on a stream of
    its own (``turbulence_rng``), independent of the env's and of
    ``SensorNoise``'s. A reset without flow-speed options restarts at the
    speed the episode was given (the turbulence does not carry over).

    Parameters
    ----------
    env : gymnasium.Env
    intensity : float
        In [0, 1].
    time_scale : float
        ``T`` (dimensionless time), > 0.
    """

    def __init__(self, env: gym.Env, intensity: float, time_scale: float = 2.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, intensity=intensity, time_scale=time_scale)
        require_env(env)
        self.intensity = V.nonnegative("intensity", intensity, 1.0)
        self.time_scale = V.positive("time_scale", time_scale)
        super().__init__(env)
        self._claim_inner()
        dt = self.env.get_wrapper_attr("control_dt")
        self.a = math.exp(-dt / self.time_scale)
        self.b = math.sqrt(1.0 - self.a * self.a)
        self._rng = np.random.default_rng()
        self._x = 0.0
        self._u_episode = float(self.env.unwrapped.flow_speed)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        opts = dict(options or {})
        owned = find_wrapper(self.env, (FlowSchedule, RandomFlowSpeed)) is not None
        given = any(opts.get(k) is not None for k in RESET_FLOW_OPTIONS)
        if not owned and not given:
            opts["flow_speed"] = self._u_episode
        if seed is not None:
            self._rng = turbulence_rng(seed)
        result = self.env.reset(seed=seed, options=opts)
        self._u_episode = float(self.env.unwrapped.flow_speed)
        self._x = float(self._rng.standard_normal())
        return result

    def _advance(self, u: float) -> float:
        u = max(u * (1.0 + self.intensity * self._x), 0.0)
        self._x = self.a * self._x + self.b * float(self._rng.standard_normal())
        return u
