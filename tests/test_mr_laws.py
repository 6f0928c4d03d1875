"""The MR damper's control laws (``agents.control.mr``) and their tuning-cache keys."""

from __future__ import annotations

import numpy as np
import pytest

from agents import registry
from agents.control.mr import ConstantCommand, MaxDissipation, MRGroundhook
from agents.evaluation import lineup, tuning
from agents.evaluation import report as ev_report
from agents.evaluation.rollout import EvalSettings, mean_rms, rollout
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.physics import tmd
from vivenv.physics.mr_scaling import default_scaling

DEVICE = tmd.tuned_device()
V_MAX = default_scaling().params.v_max
F_CAP = default_scaling().force_capacity
FAKE_MR = {"mr-best-constant": {"v": 0.5}, "mr-groundhook-velocity-continuous": {"gain": 0.3},
           "mr-groundhook-displacement-continuous": {"gain": 0.3}}  # fmt: skip


@pytest.fixture(scope="module")
def env() -> BeamTMDEnv:
    return BeamTMDEnv(params=DEVICE, device="mr")


def phys(env: BeamTMDEnv, **values: float) -> np.ndarray:
    row = np.zeros(len(env.obs_names))
    for name, v in values.items():
        row[env.obs_names.index(name)] = v
    return row


def act(law, env, **values):
    return float(law.predict(phys(env, **values) / env.obs_scale)[0][0])


def test_every_mr_law_builds_binds_and_gives_valid_actions(env) -> None:
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 1.0, (5, len(env.obs_names))).astype(np.float32)
    for name in registry.MR_CONTROLLERS:
        law = registry.make_controller(name, FAKE_MR)
        assert law.name == name and law.describe()["name"] == name
        assert law.env_kwargs["device"] == "mr"
        a, _ = law.bind(env).predict(obs)
        assert a.shape == (5, 1) and a.dtype == np.float32
        assert np.all((a >= -1.0) & (a <= 1.0))
    with pytest.raises(ValueError, match="needs tuned constants"):
        registry.make_controller("mr-best-constant")


def test_mr_laws_refuse_a_viscous_env() -> None:
    viscous = BeamTMDEnv(params=DEVICE)
    for name in ("mr-passive-off", "mr-clipped-optimal"):
        with pytest.raises(ValueError, match="damper_force|device='mr'"):
            registry.make_controller(name).bind(viscous)


def test_on_off_decisions_on_hand_built_sensors(env) -> None:
    gh = MRGroundhook("velocity", False, DEVICE).bind(env)
    assert act(gh, env, eta_dot=0.1, stroke_rate=-0.2) == 1.0  # opposes the beam: full on
    assert act(gh, env, eta_dot=0.1, stroke_rate=0.2) == -1.0  # would push it: off
    en = MaxDissipation(DEVICE).bind(env)
    assert act(en, env, eta_dot=0.1, damper_force=-0.05) == 1.0  # f eta' < 0: dissipates
    assert act(en, env, eta_dot=0.1, damper_force=0.05) == -1.0
    cont = MRGroundhook("velocity", True, DEVICE, gain=2.0).bind(env)
    # command v_max * g |x| / f_cap: action 2 v / v_max - 1
    want = 2.0 * min(2.0 * 0.1 / F_CAP, 1.0) - 1.0
    assert act(cont, env, eta_dot=0.1, stroke_rate=-0.2) == pytest.approx(want, abs=1e-6)
    assert act(cont, env, eta_dot=0.1, stroke_rate=0.2) == -1.0
    assert act(ConstantCommand("c", DEVICE, 0.25 * V_MAX).bind(env), env) == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="v must be in"):
        ConstantCommand("c", DEVICE, 3.0)


def test_clipped_optimal_switches_on_the_measured_force_and_suppresses_lock_in() -> None:
    s = EvalSettings(speeds=(1.2,), episodes=1, warmup=5.0, n_steps=240, skip=120)
    law = registry.make_controller("mr-clipped-optimal")
    env = BeamTMDEnv(**law.env_kwargs)
    law.bind(env)
    a = [law.predict(env.reset(seed=0)[0])[0]]
    for _ in range(60):
        obs, *_ = env.step(a[-1])
        a.append(law.predict(obs)[0])
    assert set(np.unique(np.round(a, 6))) == {-1.0, 1.0}  # bang-bang in the command
    none = mean_rms(rollout(registry.make_controller("none"), s))
    for name in ("mr-clipped-optimal", "mr-lyapunov"):
        assert mean_rms(rollout(registry.make_controller(name), s)) < 0.5 * none


def test_tuning_cache_keys_on_the_device() -> None:
    s = EvalSettings()
    viscous, mr = tuning.cache_key(s), tuning.cache_key(s, device="mr")
    assert "device" not in viscous and mr["device"] == "mr"  # viscous keys as before
    assert mr["mr_fingerprint"] == tuning.mr_fingerprint() and len(mr["mr_fingerprint"]) == 64
    assert set(tuning.tuners("mr")) == registry.MR_NEEDS_TUNING
    with pytest.raises(ValueError, match="device must be"):
        tuning.tuners("hydraulic")


def test_evaluate_device_option_and_two_device_table() -> None:
    from agents.common.cli import UsageError
    from agents.evaluation import command as evaluate

    assert evaluate.parse_args(["--device", "mr"]).out.name == "mr"
    with pytest.raises(UsageError, match="--device"):
        evaluate.parse_args(["--device", "mr", "--suite", "robustness"])
    names = lineup.mr_controllers()
    assert names.index("groundhook-velocity") < names.index("mr-groundhook-velocity")
    entry = {"mean_rms": 0.005}
    rows = ev_report.device_table({
        "groundhook-velocity": {**entry, "arr_vs_best_passive": 20.0},
        "mr-groundhook-velocity": {**entry, "arr_vs_best_passive": 5.0},
        "mr-energy": {**entry, "arr_vs_best_passive": 7.0},  # no counterpart: not a row
    })  # fmt: skip
    assert [(r["mr"], r["survives"]) for r in rows] == [("mr-groundhook-velocity", 0.25)]
