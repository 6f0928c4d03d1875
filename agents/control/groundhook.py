"""The groundhook family, velocity feedback and the speed-scheduled laws.

Semi-active laws on the viscous damper (``agents.control.base`` has the
interface); their constants (gains, mixing angles, per-speed tables) come
from ``agents.evaluation.tuning``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.envs.config import V1_KWARGS

from .base import REQUIRED_SENSORS, Controller, damping_to_action

GROUNDHOOK_SIGNALS = ("velocity", "displacement", "hybrid")


class Groundhook(Controller):
    """Semi-active groundhook law on a variable damper.

    The ideal groundhook force on the beam is ``-g x`` with ``x`` the
    structure's velocity (``signal="velocity"``) or ``omega_1`` times its
    displacement (``"displacement"``, so ``g`` keeps damping units), or a
    mix of the two, ``x = cos(a) eta' + sin(a) omega_1 eta`` (``"hybrid"``,
    a phase-shifted switching signal; not one of the classical laws). A damper
    can only give ``c v_rel``, so:

    - on-off: ``c = c_high`` when ``v_rel * x <= 0`` (the damper force then
      opposes ``x``), else ``c_low``;
    - continuous: ``c = clip(-g x / v_rel, c_low, c_high)``, the damping that
      reproduces the ideal force where it can (``c_low`` where the sign is wrong).

    Parameters
    ----------
    signal : {"velocity", "displacement"}
    continuous : bool
    gain : float
        ``g`` of the continuous law (damping units, dimensionless), > 0.
    angle : float
        Mixing angle ``a`` of the hybrid signal, degrees.
    c_low, c_high : float, optional
        Damping levels; default to the environment's ``c_min`` and ``c_max``.
    params : SystemParams
        The device (beam and absorber) the law drives.
    """

    def __init__(
        self,
        signal: str,
        continuous: bool,
        params: SystemParams,
        gain: float = 1.0,
        c_low: float | None = None,
        c_high: float | None = None,
        angle: float = 45.0,
    ) -> None:
        if signal not in GROUNDHOOK_SIGNALS:
            raise ValueError(f"signal must be one of {GROUNDHOOK_SIGNALS}, got {signal!r}")
        if not np.isfinite(gain) or gain <= 0:
            raise ValueError(f"gain must be finite and > 0, got {gain!r}")
        super().__init__({"params": params, "control": "semi-active"})
        # The design's frequency, not the plant's: a mismatched plant is not known.
        self.omega_1 = float(params.omega_1)
        self.signal, self.continuous, self.gain = signal, bool(continuous), float(gain)
        self.c_low, self.c_high = c_low, c_high
        self.angle = float(angle)
        if not np.isfinite(self.angle):
            raise ValueError(f"angle must be finite, got {angle!r}")
        self.name = f"groundhook-{signal}" + ("-continuous" if continuous else "")

    def _sensors(self) -> tuple[str, ...]:
        return REQUIRED_SENSORS

    def levels(self) -> tuple[float, float]:
        assert self.info is not None
        lo = self.info.c_min if self.c_low is None else self.c_low
        hi = self.info.c_max if self.c_high is None else self.c_high
        return lo, hi

    def damping(self, phys: np.ndarray) -> np.ndarray:
        """Commanded damping ``c`` for physical observations ``(B, n_obs)``."""
        assert self.info is not None
        v_rel = self._col(phys, "stroke_rate")
        vel = self._col(phys, "eta_dot")
        disp = self.omega_1 * self._col(phys, "eta")
        if self.signal == "velocity":
            x = vel
        elif self.signal == "displacement":
            x = disp
        else:
            a = np.radians(self._angle(phys))
            x = np.cos(a) * vel + np.sin(a) * disp
        lo, hi = self.levels()
        if not self.continuous:
            return np.where(v_rel * x <= 0.0, hi, lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            wanted = -self.gain * x / v_rel
        # v_rel = 0: the damper exerts no force whatever c is; stay ready (high)
        # if a force is wanted.
        wanted = np.where(v_rel == 0.0, np.where(x == 0.0, lo, hi), wanted)
        return np.clip(np.where(v_rel * x <= 0.0, wanted, lo), lo, hi)

    def _angle(self, phys: np.ndarray) -> float | np.ndarray:
        return self.angle

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        return damping_to_action(self.damping(phys), self.info)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "law": "groundhook", "signal": self.signal,
                               "continuous": self.continuous}  # fmt: skip
        if self.continuous:
            out["gain"] = self.gain
        if self.signal == "hybrid":
            out["angle_deg"] = self.angle
        if self.info is not None:
            out["c_low"], out["c_high"] = self.levels()
        return out


class VelocityFeedback(Controller):
    """Active absorber: actuator force ``F = g eta'`` on the mass (``-g eta'`` on the beam).

    The beam sees a skyhook damper of coefficient ``g`` at the absorber
    position, reacted against the absorber mass; ``F`` saturates at
    ``F_max``. The absorber keeps its passive damping ``params.c``.
    """

    name = "velocity-feedback"

    def __init__(self, params: SystemParams, gain: float) -> None:
        if not np.isfinite(gain) or gain < 0:
            raise ValueError(f"gain must be finite and >= 0, got {gain!r}")
        super().__init__({"params": params, "control": "active"})
        self.gain = float(gain)

    def _sensors(self) -> tuple[str, ...]:
        return ("eta_dot",)

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        force = self.gain * self._col(phys, "eta_dot")
        return np.clip(force / self.info.F_max, -1.0, 1.0)

    def describe(self) -> dict[str, Any]:
        p = self.env_kwargs["params"]
        return {"name": self.name, "law": "velocity feedback", "gain": self.gain,
                "k": p.k, "c": p.c}  # fmt: skip


# ----------------------------------------------------------- scheduled laws
def _schedule(speeds: Any, values: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(speeds, dtype=float)
    v = np.asarray(values, dtype=float)
    if u.ndim != 1 or u.size < 1 or v.shape != u.shape:
        raise ValueError(f"{what}: need one value per speed, got {u.shape} speeds, {v.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v)) and np.all(np.diff(u) > 0)):
        raise ValueError(f"{what}: speeds must be finite and increasing, values finite")
    return u, v


#: What the scheduled laws need from the environment: the measured flow speed
#: (an anemometer) and the semi-active range of ``vivenv/BeamTMD-v1``.
SCHEDULED_ENV = {"control": "semi-active", "include_flow_speed": True, **V1_KWARGS}


class ScheduledDamping(Controller):
    """``passive-scheduled``: a constant-damping design looked up from the measured flow speed.

    ``c(u) = exp(interp(u, speeds, log c_i))``: the damping ``c_i`` tuned for
    each speed ``u_i`` of the design grid (a passive TMD per speed),
    interpolated linearly in ``log c`` between them and held at the end
    values outside the grid (``numpy.interp``). ``u`` is read from the
    observation (``include_flow_speed=True``); it runs on the semi-active
    device of ``vivenv/BeamTMD-v1`` (``c`` in [0.05, 18], log map), whose
    range covers the best constant damping at every speed tried.
    """

    def __init__(self, params: SystemParams, speeds: Any, c: Any,
                 name: str = "passive-scheduled") -> None:  # fmt: skip
        self.speeds, c_arr = _schedule(speeds, c, name)
        if np.any(c_arr <= 0):
            raise ValueError(f"{name}: damping values must be > 0, got {c_arr.tolist()}")
        self.c = c_arr
        self._log_c = np.log(c_arr)
        super().__init__({"params": params, **SCHEDULED_ENV})
        self.name = name

    def _sensors(self) -> tuple[str, ...]:
        return ("u",)

    def damping(self, phys: np.ndarray) -> np.ndarray:
        return np.exp(np.interp(self._col(phys, "u"), self.speeds, self._log_c))

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        return damping_to_action(self.damping(phys), self.info)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "scheduled constant damping",
                "speeds": self.speeds.tolist(), "c": self.c.tolist()}  # fmt: skip


class ScheduledGroundhook(Groundhook):
    """``groundhook-hybrid-scheduled``: the hybrid on-off law, its angle looked up from ``u``.

    ``a(u) = interp(u, speeds, a_i)`` (degrees, linear, held outside the
    grid), ``a_i`` tuned per design speed; on the ``vivenv/BeamTMD-v1`` damper.
    """

    def __init__(self, params: SystemParams, speeds: Any, angles: Any,
                 name: str = "groundhook-hybrid-scheduled") -> None:  # fmt: skip
        self.speeds, self.angles = _schedule(speeds, angles, name)
        super().__init__("hybrid", False, params, angle=float(self.angles[0]))
        self.env_kwargs.update(SCHEDULED_ENV)
        self.name = name

    def _sensors(self) -> tuple[str, ...]:
        return (*REQUIRED_SENSORS, "u")

    def _angle(self, phys: np.ndarray) -> np.ndarray:
        return np.interp(self._col(phys, "u"), self.speeds, self.angles)

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out.pop("angle_deg", None)
        out.update(name=self.name, speeds=self.speeds.tolist(), angle_deg=self.angles.tolist())
        return out


# ---------------------------------------------------------------- builders
def build_groundhook(b: Any, signal: str, continuous: bool = False,
                     tuned: tuple[str, ...] = ()) -> Groundhook:  # fmt: skip
    """A groundhook law on the design device; ``tuned``: the constants it takes
    from its tuned entry (``gain``, ``angle``)."""
    return Groundhook(signal, continuous, b.device, **{k: b.constants[k] for k in tuned})


def build_velocity_feedback(b: Any) -> VelocityFeedback:
    """``velocity-feedback`` with its tuned gain."""
    return VelocityFeedback(b.device, b.constants["gain"])


def build_scheduled_damping(b: Any) -> ScheduledDamping:
    """``passive-scheduled`` from its tuned per-speed damping."""
    return ScheduledDamping(b.device, b.constants["speeds"], b.constants["c"])


def build_scheduled_groundhook(b: Any) -> ScheduledGroundhook:
    """``groundhook-hybrid-scheduled`` from its tuned per-speed angles."""
    return ScheduledGroundhook(b.device, b.constants["speeds"], b.constants["angle"])
