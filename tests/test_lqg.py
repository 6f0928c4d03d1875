"""LQR / Kalman / LQG and clipped-optimal control: closed forms, invariants, batching."""

import math

import numpy as np
import pytest

from agents.control.lqg import DAMPING_LEVELS, LQG
from agents.control.lqg_design import (
    design,
    dlqr,
    kalman_prior,
    lqr,
    sampled_cost,
    sampled_noise,
    zoh,
)
from agents.registry import CLASSICAL, OPTIMAL, make_controller
from vivenv import SystemParams
from vivenv.physics.tmd import tuned_device

DEVICE = tuned_device(SystemParams())
DT = 0.025
DOUBLE_INTEGRATOR = (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]))


# ------------------------------------------------------------- closed forms
def test_continuous_lqr_of_the_double_integrator():
    # x'' = u, cost int q x**2 + r u**2: K = [sqrt(q/r), sqrt(2 sqrt(q/r))]
    A, B = DOUBLE_INTEGRATOR
    for q, r in ((1.0, 1.0), (4.0, 0.25)):
        K, P = lqr(A, B, np.diag([q, 0.0]), np.array([[r]]))
        w = math.sqrt(q / r)
        np.testing.assert_allclose(K[0], [w, math.sqrt(2.0 * w)], rtol=1e-10)
        assert np.all(np.linalg.eigvals(A - B @ K).real < 0)


def test_discrete_lqr_of_a_scalar_system():
    # P = q + a^2 P - (a b P)^2 / (r + b^2 P): the positive root of
    # b^2 P^2 + (r (1 - a^2) - q b^2) P - q r = 0, and K = a b P / (r + b^2 P)
    for a, b, q, r in ((1.2, 0.5, 1.0, 0.3), (0.9, 2.0, 0.1, 5.0)):
        lin = r * (1 - a * a) - q * b * b
        P = (-lin + math.sqrt(lin * lin + 4 * b * b * q * r)) / (2 * b * b)
        K, Pn = dlqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
        np.testing.assert_allclose(Pn[0, 0], P, rtol=1e-10)
        np.testing.assert_allclose(K[0, 0], a * b * P / (r + b * b * P), rtol=1e-10)
        assert abs(a - b * K[0, 0]) < 1


def test_zoh_and_sampled_cost_of_the_double_integrator():
    A, B = DOUBLE_INTEGRATOR
    h = 0.3
    Ad, Bd = zoh(A, B, h)
    np.testing.assert_allclose(Ad, [[1, h], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(Bd[:, 0], [h * h / 2, h], rtol=1e-14)
    # (1/h) int_0^h (x + v t + u t^2 / 2)^2 dt
    Qd, Sd, Rd = sampled_cost(A, B, np.diag([1.0, 0.0]), h)
    np.testing.assert_allclose(Qd, [[1, h / 2], [h / 2, h * h / 3]], rtol=1e-12)
    np.testing.assert_allclose(Sd[:, 0], [h * h / 6, h**3 / 8], rtol=1e-12)
    np.testing.assert_allclose(Rd[0, 0], h**4 / 20, rtol=1e-12)


def test_sampled_integrals_of_a_stiff_scalar_mode():
    # lambda dt = 100: the plain Van Loan exponential loses every digit here
    lam, w = 4000.0, 3.0
    Qd, Sd, Rd = sampled_cost(np.array([[-lam]]), np.array([[1.0]]), np.eye(1), DT)
    e = math.exp(-lam * DT)
    np.testing.assert_allclose(Qd[0, 0], (1 - e * e) / (2 * lam * DT), rtol=1e-12)
    # x = x0 e^{-lam t} + u (1 - e^{-lam t}) / lam
    s = (1 - e) / lam - (1 - e * e) / (2 * lam)
    np.testing.assert_allclose(Sd[0, 0], s / lam / DT, rtol=1e-10)
    np.testing.assert_allclose(sampled_noise(np.array([[-lam]]), np.array([[w]]), DT)[0, 0],
                               w * (1 - e * e) / (2 * lam), rtol=1e-12)  # fmt: skip


def test_kalman_prior_of_a_scalar_system():
    # P = a^2 (P - P^2 / (P + r)) + q
    a, q, r = 1.1, 0.2, 0.5
    P = kalman_prior(np.array([[a]]), np.eye(1), np.array([[q]]), np.array([[r]]))[0, 0]
    assert abs(a * a * (P - P * P / (P + r)) + q - P) < 1e-12


# ------------------------------------------------------------- the design
def _design(u, active):
    return design(DEVICE, u, active=active, dt=DT, eta_ref=0.0234, force_weight=0.4,
                  obs_scale=np.ones(5))  # fmt: skip


@pytest.mark.parametrize("active", [True, False])
def test_design_stabilises_lock_in_and_its_cost_to_go(active):
    for u in (0.6, 1.0, 1.4):
        d = _design(u, active)
        B = d.ss.B_F if active else d.ss.B_c
        Ad, Bd = zoh(d.ss.A, B, DT)
        assert np.abs(np.linalg.eigvals(Ad)).max() > 1.0  # lock-in: the design plant is unstable
        Acl = Ad - Bd @ d.K
        assert np.abs(np.linalg.eigvals(Acl)).max() < 1.0
        # the Kalman error dynamics (I - G C) Ad are stable too
        S = d.ss.C @ d.P0 @ d.ss.C.T + d.Rv
        G = d.P0 @ d.ss.C.T @ np.linalg.inv(S)
        assert np.abs(np.linalg.eigvals((np.eye(d.ss.n) - G @ d.ss.C) @ Ad)).max() < 1.0
    # Bellman: the summed sampled cost of the closed loop is x0^T P x0
    c_eta, _ = d.ss.output("eta")
    Qd, Sd, Rd = sampled_cost(d.ss.A, B, np.outer(c_eta, c_eta) / 0.0234**2, DT)
    x = np.random.default_rng(0).standard_normal(d.ss.n) * 1e-3
    x0, total = x.copy(), 0.0
    for _ in range(20000):
        f = -d.K @ x
        total += x @ Qd @ x + 2 * x @ Sd @ f + f @ (Rd + 0.4) @ f
        x = Acl @ x
    np.testing.assert_allclose(total, x0 @ d.P @ x0, rtol=1e-6)


def test_about_rest_no_stabilising_design_exists():
    # the reason for WAKE_AMPLITUDE: about rest the wake combinations loading
    # modes 3, 5, ... grow at lam Ws / 2 and are practically uncontrollable
    for u in (0.6, 1.0, 1.4):
        try:
            d = design(DEVICE, u, active=True, dt=DT, eta_ref=0.0234, force_weight=0.4,
                       obs_scale=np.ones(5), wake_amplitude=0.0)  # fmt: skip
        except np.linalg.LinAlgError:
            continue
        Ad, Bd = zoh(d.ss.A, d.ss.B_F, DT)
        assert np.abs(np.linalg.eigvals(Ad - Bd @ d.K)).max() > 1.0


# ------------------------------------------------------------- the controller
def _vec(n, control, **kw):
    from vivenv.vector import BeamTMDVecEnv

    return BeamTMDVecEnv(n, seed=3, flow_speed=[0.9, 1.2][:n], params=DEVICE, control=control,
                         warmup=5.0, max_episode_steps=50, **kw)  # fmt: skip


@pytest.mark.parametrize("mode", ["active", "clipped", "continuous"])
def test_rows_are_independent_and_episode_start_resets(mode):
    control = "active" if mode == "active" else "semi-active"
    venv = _vec(2, control, include_flow_speed=True)
    ctl = LQG(DEVICE, mode, scheduled=True).bind(venv)
    obs = venv.reset()
    history, actions = [obs], []
    for _ in range(6):
        a, _ = ctl.predict(obs)
        actions.append(a)
        obs, *_ = venv.step(a)
        history.append(obs)
    assert np.all(np.abs(np.array(actions)) <= 1.0)
    # one copy alone gets the same actions from a fresh controller
    solo = LQG(DEVICE, mode, scheduled=True).bind(venv)
    for k in range(6):
        a, _ = solo.predict(history[k][1:])
        np.testing.assert_allclose(a, actions[k][1:], rtol=1e-5, atol=1e-6)
    # episode_start forgets the estimate: as a fresh controller on this observation
    fresh = LQG(DEVICE, mode, scheduled=True).bind(venv)
    np.testing.assert_array_equal(ctl.predict(obs, episode_start=np.array([True, True]))[0],
                                  fresh.predict(obs)[0])  # fmt: skip
    # and so does reset()
    ctl.predict(obs)
    ctl.reset()
    again = LQG(DEVICE, mode, scheduled=True).bind(venv)
    np.testing.assert_array_equal(ctl.predict(obs)[0], again.predict(obs)[0])
    venv.close()


def test_clipped_optimal_switching_rule():
    venv = _vec(1, "semi-active")
    ctl = LQG(DEVICE, "clipped").bind(venv)
    lo, hi = ctl.info.c_min, ctl.info.c_max
    c_prev = np.full(4, 1.0)
    v = np.array([1.0, 1.0, 1.0, -1.0])  # measured damper force f = c_prev * v
    f_c = np.array([2.0, 0.5, -1.0, -2.0])  # more, less, opposite, more (negative)
    np.testing.assert_array_equal(ctl._semi_active(f_c, c_prev, v), [hi, lo, lo, hi])
    cont = LQG(DEVICE, "continuous").bind(venv)
    f_c, v = np.array([1.0, -1.0, 1e3, 1e-9]), np.array([0.5, 0.5, 1.0, 1.0])
    c = cont._semi_active(f_c, np.ones(4), v)  # wanted damping 2, wrong sign, above, below
    assert c[1] == lo and c[2] == hi and c[3] == lo
    step = math.log(hi / lo) / (DAMPING_LEVELS - 1)  # the levels are even in log c
    assert abs(math.log(c[0] / 2.0)) <= 0.5 * step + 1e-12
    venv.close()


def test_registry_names():
    for name, (mode, scheduled) in OPTIMAL.items():
        assert name in CLASSICAL
        c = make_controller(name)
        assert c.name == name and c.mode == mode and c.scheduled == scheduled
        assert c.env_kwargs.get("include_flow_speed", False) == scheduled
    with pytest.raises(ValueError, match="mode must be"):
        LQG(DEVICE, "skyhook")
    venv = _vec(1, "semi-active")
    with pytest.raises(ValueError, match="lqg needs control='active'"):
        LQG(DEVICE).bind(venv)
    venv.close()


def test_scheduled_lqg_quenches_lock_in():
    from agents.control.base import passive
    from agents.evaluation.rollout import EvalSettings, rollout

    s = EvalSettings(speeds=(1.2,), episodes=1, warmup=10.0, n_steps=400, skip=300)
    base = rollout(passive("p", DEVICE), s)[0]["rms"]
    lqg = rollout(make_controller("lqg-scheduled"), s)[0]["rms"]
    assert lqg < 0.2 * base
