"""Ensemble Kalman filter on copies of the Galerkin-wake model (``mpc-observer``).

The estimate of the full model state (modes, absorber and the distributed
wake, ``vivenv.physics.model``) is built only from what a deployed
controller has: the sensor channels of the observation, the damping it
applied and the measured flow speed (the ``u`` channel). The model is the
env's own (a ``Planner``'s copies, built from the evaluated env's
configuration); the true state is never read.

Why an ensemble filter (a deterministic square-root one, the ETKF) and not
an EKF/UKF: the model is a stiff, nonlinear 86-state system integrated by
compiled kernels that have no Jacobian, and the measurement includes the
beam acceleration, itself a nonlinear function of the state. An ensemble
propagates copies through the exact compiled step (no linearisation, no
Jacobian code to keep in step with the kernels) and reads the predicted
measurement from the copies' own observation; every member of every
evaluated copy advances in one batched step. The update is done in
ensemble space (``members x members``), so its cost does not grow with the
state size. The ensemble is small against the state (32 vs 86), so the
filter needs

- relaxation to prior spread (RTPS, Whitaker & Hamill 2012) against the
  collapse of the spread after each update, instead of a multiplicative
  inflation that would grow the unobservable (neutral) wake directions
  without bound;
- additive noise on the wake variables (the model error is largest there:
  the wake phase is what the sensors see least).

No localisation: all sensors sit at two points (midspan, absorber) and the
states are modal or smooth along the span, so there is no distance that
would say which correlations are spurious.

Prior (no knowledge of the wake's phase): modal states zero-mean Gaussian
with a modal decay, the absorber likewise, and every member's wake a
spanwise-coherent oscillation of random amplitude and uniformly random
phase, with per-node phase jitter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vivenv.physics.model import mode_shapes, state_offsets, wake_points

from .base import _check_int
from .planning import Planner

#: Sensor channels the filter assimilates (names of ``BeamTMDEnv.obs_names``).
MEASURED = ("eta", "eta_dot", "eta_ddot", "stroke", "stroke_rate")


@dataclass(frozen=True)
class FilterSettings:
    """The ensemble filter of ``mpc-observer``.

    Attributes
    ----------
    members : int
        Ensemble members per evaluated copy.
    obs_std : float
        Measurement error standard deviation, in the observation's units (the
        env's scaled sensors; ``eta`` is in units of ``eta_ref``).
    rtps : float
        Relaxation to prior spread in [0, 1] (0: none; 1: the spread never shrinks).
    wake_noise : float
        Standard deviation of the additive noise on each wake variable per
        control step (its momentum gets ``Omega_0s u`` times it).
    prior_amplitude : float
        Prior standard deviation of the first modal displacement (the others
        decay as ``n**-2``; velocities are ``Omega_1`` times them).
    wake_amplitude : tuple of float
        Range of the prior's uniformly drawn wake amplitude.
    phase_jitter : float
        Standard deviation of the prior's per-node wake phase (radians).
    adapt : float
        Rate in [0, 1) of the online estimate of each channel's measurement
        variance from the innovations (``obs_std`` is its floor; 0: fixed).
    seed : int
    """

    members: int = 32
    obs_std: float = 0.005
    rtps: float = 0.7
    wake_noise: float = 0.05
    prior_amplitude: float = 0.01
    wake_amplitude: tuple[float, float] = (1.0, 3.5)
    phase_jitter: float = 0.3
    adapt: float = 0.02
    seed: int = 0

    def __post_init__(self) -> None:
        _check_int("members", self.members, 4)
        _check_int("seed", self.seed, 0)
        for name in ("obs_std", "prior_amplitude"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name in ("rtps", "phase_jitter", "wake_noise"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        if self.rtps > 1:
            raise ValueError(f"rtps must be in [0, 1], got {self.rtps!r}")
        if not 0 <= self.adapt < 1:
            raise ValueError(f"adapt must be in [0, 1), got {self.adapt!r}")
        lo, hi = self.wake_amplitude
        if not (0 <= lo <= hi and np.isfinite(hi)):
            raise ValueError(f"wake_amplitude must be (low, high), 0 <= low <= high, got "
                             f"{self.wake_amplitude!r}")  # fmt: skip


class EnsembleFilter:
    """ETKF over ``members`` model copies for each of ``n`` evaluated copies (module docstring).

    Parameters
    ----------
    env : BeamTMDVecEnv
        The evaluated env: only its configuration (the model) and sensor layout are read.
    n : int
        Evaluated copies (the batch of ``predict``).
    settings : FilterSettings
    """

    def __init__(self, env: Any, n: int, settings: FilterSettings) -> None:
        cfg = env.get_attr("config", [0])[0]
        names = tuple(env.get_attr("obs_names", [0])[0])
        if "u" not in names:
            raise ValueError("mpc-observer needs the measured flow speed: an observation "
                             "with the 'u' channel (include_flow_speed=True)")  # fmt: skip
        self.i_u, self.i_a = names.index("u"), names.index("action")
        self.i_meas = [names.index(s) for s in MEASURED]
        self.s, self.n, self.m = settings, n, settings.members
        self.rng = np.random.default_rng(settings.seed)
        self.models = Planner(env, n * self.m)
        p = cfg.params
        self.n_modes, self.n_wake = p.n_modes, p.n_wake if p.wake == "distributed" else 1
        self.i_v, self.i_z, self.i_q, self.i_p = state_offsets(self.n_modes, self.n_wake)
        self.phi_w = mode_shapes(self.n_modes, wake_points(p))  # (Nw, N)
        self.delta_w, self.omega_0s = float(p.delta_w), float(p.Omega_0s)
        self.omega_1 = float(np.pi**2)
        # No random stream in the snapshots: the model copies never draw, and rebuilding
        # a generator per member and step was most of the filter's cost.
        self.template = [{**self.models.env.get_state(j), "rng": None} for j in range(n * self.m)]
        self.X = np.zeros((n, self.m, len(self.template[0]["x"])))
        self.r2 = np.full((n, len(MEASURED)), settings.obs_std**2)
        self.t = 0
        self.restarts = 0
        self.fresh = np.zeros(n, dtype=bool)

    # ------------------------------------------------------------------ public
    def start(self, obs: np.ndarray) -> None:
        """Draw the prior for every copy (the first assimilation follows the first step)."""
        self.t = 0
        self.X = self._prior(obs[:, self.i_u])
        self.r2[:] = self.s.obs_std**2
        self._write(obs)

    def step(self, obs: np.ndarray) -> None:
        """Advance the members one control step and assimilate ``obs``, observed after it.

        The action applied over that step is the observation's own ``action``
        channel (what the damper did, so also right under an actuator lag).
        """
        m = self.m
        a = np.repeat(np.asarray(obs[:, self.i_a], np.float32), m).reshape(-1, 1)
        pred, _, dones, _ = self.models.env.step(a)
        self.t += 1
        X = np.stack([self.models.env.get_state(j)["x"] for j in range(self.n * m)])
        self.X = X.reshape(self.n, m, -1)
        pred = np.asarray(pred, float).reshape(self.n, m, -1)
        # A diverged member was auto-reset (done) or is no longer finite: replace it.
        failed = dones.reshape(self.n, m) | ~np.isfinite(self.X).all(axis=2)
        failed |= ~np.isfinite(pred).all(axis=2)
        if failed.any():
            self._replace_failed(failed, pred)
        self._add_wake_noise(obs[:, self.i_u])
        self._update(pred, obs)
        self._write(obs)

    def mean(self) -> np.ndarray:
        """The state estimate of every copy, shape ``(n, n_state)``."""
        return self.X.mean(axis=1)

    def estimates(self, obs: np.ndarray) -> list[dict[str, Any]]:
        """Snapshots of the estimated states, for ``Planner.restore`` (the measured obs in them)."""
        xm = self.mean()
        out = []
        for i in range(self.n):
            s = dict(self.template[i * self.m])
            s.update(x=xm[i], flow_speed=float(obs[i, self.i_u]), action=float(obs[i, self.i_a]),
                     obs=np.asarray(obs[i], np.float32), steps=self.t, status=0)  # fmt: skip
            out.append(s)
        return out

    def close(self) -> None:
        self.models.close()

    # ----------------------------------------------------------------- private
    def _prior(self, u: np.ndarray) -> np.ndarray:
        s, rng, n, m = self.s, self.rng, self.n, self.m
        X = np.zeros((n, m, self.X.shape[2]))
        modes = np.arange(1, self.n_modes + 1)
        sd = s.prior_amplitude * modes**-2.0
        X[:, :, : self.n_modes] = rng.standard_normal((n, m, self.n_modes)) * sd
        v = rng.standard_normal((n, m, self.n_modes)) * sd * self.omega_1
        X[:, :, self.i_v : self.i_z] = v
        X[:, :, self.i_z : self.i_z + 2] = (rng.standard_normal((n, m, 2))
                                            * [2 * sd[0], 2 * sd[0] * self.omega_1])  # fmt: skip
        amp = rng.uniform(*s.wake_amplitude, size=(n, m, 1))
        phase = rng.uniform(0, 2 * np.pi, (n, m, 1))
        phase = phase + s.phase_jitter * rng.standard_normal((n, m, self.n_wake))
        w = (self.omega_0s * u)[:, None, None]
        q, qdot = amp * np.cos(phase), -amp * w * np.sin(phase)
        eta_t = v @ self.phi_w.T  # beam velocity at the wake points, (n, m, Nw)
        X[:, :, self.i_q : self.i_p] = q
        X[:, :, self.i_p :] = qdot - self.delta_w * eta_t  # p = q' - delta_w eta_t
        return X

    def _add_wake_noise(self, u: np.ndarray) -> None:
        if self.s.wake_noise == 0:
            return
        sd = self.s.wake_noise
        shape = (self.n, self.m, self.n_wake)
        self.X[:, :, self.i_q : self.i_p] += sd * self.rng.standard_normal(shape)
        w = (self.omega_0s * u)[:, None, None]
        self.X[:, :, self.i_p :] += sd * w * self.rng.standard_normal(shape)

    def _replace_failed(self, failed: np.ndarray, pred: np.ndarray) -> None:
        for i in np.flatnonzero(failed.any(axis=1)):
            ok = ~failed[i]
            if ok.any():
                self.X[i, ~ok] = self.X[i, ok].mean(axis=0)
                pred[i, ~ok] = pred[i, ok].mean(axis=0)
            else:  # the whole ensemble was lost: start this copy again from the prior
                self.restarts += 1
                u = np.array([pred[i, 0, self.i_u]])
                self.X[i] = self._prior(np.broadcast_to(u, (self.n,)))[i]
                pred[i] = 0.0  # finite; this copy skips the update (``fresh``)
                self.fresh[i] = True

    def _update(self, pred: np.ndarray, obs: np.ndarray) -> None:
        y = np.asarray(obs, float)[:, self.i_meas]
        Y = pred[:, :, self.i_meas]
        keep = self.fresh  # copies restarted from the prior this step: no update
        if self.s.adapt > 0:  # E[d^2] = var(Y) + R: the innovations measure the sensor noise
            d2 = (y - Y.mean(axis=1)) ** 2 - Y.var(axis=1, ddof=1)
            r2 = (1 - self.s.adapt) * self.r2 + self.s.adapt * np.maximum(d2, self.s.obs_std**2)
            self.r2 = np.where(keep[:, None], self.r2, r2)
        Xa = etkf(self.X, Y, y, np.sqrt(self.r2), self.s.rtps)
        self.X = np.where(keep[:, None, None], self.X, Xa)
        self.fresh = np.zeros(self.n, dtype=bool)

    def _write(self, obs: np.ndarray) -> None:
        """Put the members' states into the model copies (measured flow speed, applied action)."""
        env, m = self.models.env, self.m
        for i in range(self.n):
            u, a = float(obs[i, self.i_u]), float(obs[i, self.i_a])
            for k in range(m):
                j = i * m + k
                s = self.template[j]
                s.update(x=self.X[i, k], flow_speed=u, action=a, status=0)
                env.set_state(j, s)


def etkf(X: np.ndarray, Y: np.ndarray, y: np.ndarray, r: float, rtps: float = 0.0) -> np.ndarray:
    """ETKF analysis of a batch of ensembles, then relaxation to prior spread.

    Parameters
    ----------
    X : ndarray, shape (n, m, d)
        ``m`` members of ``n`` ensembles (the forecast states).
    Y : ndarray, shape (n, m, p)
        The members' predicted measurements.
    y : ndarray, shape (n, p)
        The measurements.
    r : float or ndarray, shape (n, p)
        Measurement error standard deviation (every channel, or per ensemble and channel).
    rtps : float
        Relaxation to prior spread in [0, 1].

    Returns
    -------
    ndarray, shape (n, m, d)
        The analysis members. Their mean is the Kalman update of the forecast
        mean with the ensemble's covariances (the mean of ``Y`` standing for
        ``H`` of the mean), their anomalies ``A (I + S^T S)^{-1/2}``.
    """
    m = X.shape[1]
    r = np.broadcast_to(np.asarray(r, float), y.shape)[:, None, :]
    xm, ym = X.mean(axis=1, keepdims=True), Y.mean(axis=1, keepdims=True)
    A, S = X - xm, (Y - ym) / (r * np.sqrt(m - 1))
    d = (y[:, None, :] - ym) / r  # (n, 1, p)
    lam, U = np.linalg.eigh(np.eye(m) + S @ S.transpose(0, 2, 1))  # (n, m, m), SPD
    Ut = U.transpose(0, 2, 1)
    w = U @ ((Ut @ (S @ d.transpose(0, 2, 1))) / lam[:, :, None])  # (n, m, 1)
    xa = xm + (w.transpose(0, 2, 1) @ A) / np.sqrt(m - 1)
    Aa = (U @ (Ut / np.sqrt(lam)[:, :, None])) @ A  # symmetric root: keeps the mean
    if rtps > 0:
        sf, sa = A.std(axis=1, keepdims=True), Aa.std(axis=1, keepdims=True)
        Aa = Aa * np.where(sa > 0, 1 + rtps * (sf - sa) / np.where(sa > 0, sa, 1.0), 1.0)
    return xa + Aa
