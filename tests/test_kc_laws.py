"""Classical laws and the committed policy of the variable-stiffness absorber
(agents.control.stiffness)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agents.control.stiffness import KC_ENV, RetuningKC, ScheduledKC
from agents.evaluation.conditions import BatchConditions, Condition
from agents.evaluation.rollout import EvalSettings, rollout
from vivenv.envs.stiffness import action_to_stiffness
from vivenv.physics.tmd import tuned_device
from vivenv.vector import BeamTMDVecEnv

DEV = tuned_device()
POLICY = Path(__file__).resolve().parents[1] / "agents" / "policies" / "ppo-kc"
QUICK = EvalSettings(speeds=(0.9, 1.3), episodes=1, warmup=2.0, n_steps=30, skip=10)


def _phys(c, **values):
    """A physical observation batch with the named sensors set (others zero)."""
    names = c.info.obs_names
    n = len(next(iter(values.values())))
    phys = np.zeros((n, len(names)))
    for name, v in values.items():
        phys[:, names.index(name)] = v
    return phys


def test_frequency_estimate_of_a_harmonic_response():
    c = RetuningKC(DEV, ratio=1.0, angle=45.0).bind(BeamTMDVecEnv(1, **c_kwargs()))
    dt, w, amp = c.info.control_dt, 11.3, 0.004
    for k in range(2000):  # 50 time units, 25 windows
        t = k * dt
        est = c.frequency(_phys(c, eta=[amp * math.cos(w * t)],
                                eta_dot=[-amp * w * math.sin(w * t)]))  # fmt: skip
    # exact for a harmonic up to the window's ripple at 2 w (alpha / (2 w dt) ~ 2 %)
    assert est[0] == pytest.approx(w, rel=0.03)
    # Den Hartog's spring for that frequency, within the env's range
    a = c._act(_phys(c, eta=[amp], eta_dot=[0.0]))
    k = action_to_stiffness(c.info.config, a[0, 1])
    assert k == pytest.approx(DEV.beta * c.frequency(_phys(c, eta=[amp], eta_dot=[0.0]))[0] ** 2,
                              rel=0.05)  # fmt: skip


def c_kwargs():
    return {"params": DEV, **KC_ENV}


def test_scheduled_law_gives_its_table_at_the_design_speeds():
    speeds, ks, cs = [0.8, 1.2], [12.0, 40.0], [0.3, 2.0]
    law = ScheduledKC(DEV, speeds, ks, cs)
    venv = BeamTMDVecEnv(2, include_flow_speed=True, **KC_ENV, params=DEV)
    law.bind(venv)
    act, _ = law.predict(np.zeros((2, len(venv.obs_names))) + _u_column(venv, speeds))
    assert act.shape == (2, 2)
    np.testing.assert_allclose([venv.action_to_stiffness(a) for a in act[:, 1]], ks, rtol=1e-6)
    np.testing.assert_allclose([venv.action_to_damping(a) for a in act[:, 0]], cs, rtol=1e-6)


def _u_column(venv, speeds):
    col = np.zeros((len(speeds), len(venv.obs_names)))
    col[:, venv.obs_names.index("u")] = speeds
    return col


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: RetuningKC(DEV, 0.0, 45.0), "ratio must be finite and > 0"),
        (lambda: RetuningKC(DEV, 1.0, 45.0, window=math.nan), "window must be finite"),
        (lambda: ScheduledKC(DEV, [1.0], [-1.0], [1.0]), "k and c must be > 0"),
        (lambda: ScheduledKC(DEV, [1.0, 0.9], [1.0, 2.0], [1.0, 1.0]), "increasing"),
    ],
)
def test_bad_constants(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_laws_run_in_the_batched_evaluation():
    for law in (RetuningKC(DEV, 0.8, 80.0), ScheduledKC(DEV, [0.9, 1.3], [18.0, 39.0],
                                                         [0.05, 0.05])):  # fmt: skip
        rows = rollout(law, QUICK)
        assert all(math.isfinite(r["rms"]) and r["failed"] == 0 for r in rows)


def test_lag_acts_on_the_damper_only():
    venv = BeamTMDVecEnv(2, **c_kwargs())
    venv.reset()
    cond = BatchConditions(Condition(lag=0.1), venv, 0)
    start = cond.applied.copy()
    out = cond.act(np.array([[1.0, 0.3], [-1.0, -0.7]], np.float32))
    alpha = -math.expm1(-venv.control_dt / 0.1)
    np.testing.assert_allclose(out[:, 0], start + alpha * (np.array([1.0, -1.0]) - start),
                               rtol=1e-6)  # fmt: skip
    np.testing.assert_array_equal(out[:, 1], np.float32([0.3, -0.7]))


@pytest.mark.skipif(not (POLICY / "model.zip").is_file(), reason="no committed ppo-kc")
def test_committed_policy_refuses_another_spring():
    from agents.control.policy import PolicyController

    pc = PolicyController.load(str(POLICY))
    kwargs = {**c_kwargs(), "include_flow_speed": True}
    pc.bind(BeamTMDVecEnv(1, **kwargs))
    with pytest.raises(ValueError, match="k_rate"):
        pc.bind(BeamTMDVecEnv(1, **{**kwargs, "k_rate": 2.0}))
