"""Evaluation conditions: the batched path equals the single env with wrappers, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import registry
from agents.control.groundhook import Groundhook
from agents.evaluation.conditions import (
    BatchConditions,
    Condition,
    parse_ramp,
    parse_set,
    wrap_env,
)
from agents.evaluation.rollout import EvalSettings, rollout
from vivenv.envs import batch as batch_module
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.physics.tmd import tuned_device
from vivenv.vector import BeamTMDVecEnv
from vivenv.wrappers import FlowSchedule, FlowTurbulence

DEVICE = tuned_device()
N = 50


def _batched(cond: Condition, speeds: list[float], seed: int, kw: dict) -> np.ndarray:
    venv = BeamTMDVecEnv(len(speeds), seed=seed, flow_speed=speeds, max_episode_steps=N + 1, **kw)
    ctrl = Groundhook("hybrid", False, DEVICE, angle=40.0).bind(venv)
    obs = venv.reset()
    applied = BatchConditions(cond, venv, seed)
    obs = applied.observe(obs)
    out = [obs]
    for k in range(N):
        applied.before_step(k)
        a, _ = ctrl.predict(obs)
        obs, _, _, _ = venv.step(applied.act(np.asarray(a, np.float32).reshape(-1, 1)))
        obs = applied.observe(obs)
        out.append(obs)
    return np.array(out)


def _single(cond: Condition, u: float, seed: int, kw: dict) -> np.ndarray:
    env = wrap_env(BeamTMDEnv(flow_speed=u, **kw), cond)
    ctrl = Groundhook("hybrid", False, DEVICE, angle=40.0).bind(env)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(N):
        a, _ = ctrl.predict(obs)
        obs, *_ = env.step(np.asarray(a, np.float32))
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize(
    "cond",
    [
        Condition(noise=0.2),
        Condition(lag=0.1),
        Condition(ramp=(0.8, 1.4, 0.5)),
        Condition(turbulence=0.2, turbulence_time=0.3),
        Condition(
            params=(("k", "x", 0.8), ("beta", "=", 0.1)),
            noise=0.1,
            lag=0.05,
            ramp=(0.9, 1.3, 0.4),
            turbulence=0.1,
        ),  # fmt: skip
    ],
    ids=["noise", "lag", "ramp", "turbulence", "combined"],
)
def test_batched_conditions_equal_the_wrapped_single_env(cond: Condition) -> None:
    kw = cond.env_kwargs({"params": DEVICE, "control": "semi-active", "warmup": 1.0,
                          "include_flow_speed": True})  # fmt: skip
    speeds = [cond.ramp[0] if cond.ramp else u for u in (0.9, 1.1, 1.3)]
    batched = _batched(cond, speeds, 7, kw)
    for i in (0, 2):
        np.testing.assert_array_equal(_single(cond, speeds[i], 7 + i, kw), batched[:, i])


def test_turbulence_is_an_ou_process_of_the_documented_scale() -> None:
    T, dt = 2.0, 0.025
    env = FlowTurbulence(BeamTMDEnv(flow_speed=1.0, absorber="none"), 0.1, T)
    env.reset(seed=3)
    rng = np.random.default_rng(0)  # the OU update alone, long enough for statistics
    a = math.exp(-dt / T)
    assert env.a == pytest.approx(a) and env.b == pytest.approx(math.sqrt(1 - a * a))
    x = np.empty(200_000)
    x[0] = rng.standard_normal()
    z = rng.standard_normal(x.size)
    for k in range(1, x.size):
        x[k] = env.a * x[k - 1] + env.b * z[k]
    assert x.std() == pytest.approx(1.0, abs=0.05)
    lag = round(T / dt)  # autocorrelation exp(-1) at one correlation time
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(math.exp(-1), abs=0.05)
    us = [env.step(np.zeros(1, np.float32))[4]["flow_speed"] for _ in range(40)]
    assert 0.6 < min(us) and max(us) < 1.4 and len(set(us)) == 40


def test_turbulence_does_not_carry_over_into_the_next_episode() -> None:
    env = FlowTurbulence(BeamTMDEnv(flow_speed=1.2, absorber="none"), 0.2)
    for seed in (1, 2):
        env.reset(seed=seed)
        assert env.unwrapped.flow_speed == 1.2
        for _ in range(5):
            env.step(np.zeros(1, np.float32))
    assert env.unwrapped.flow_speed != 1.2


def test_flow_schedule_goes_up_and_back_and_stacks_with_turbulence() -> None:
    env = FlowSchedule(BeamTMDEnv(absorber="none"), start=0.8, stop=1.2, steps=4, back=True)
    env.reset(seed=0)
    us = [env.step(np.zeros(1, np.float32))[4]["flow_speed"] for _ in range(10)]
    assert us == pytest.approx([0.8, 0.9, 1.0, 1.1, 1.2, 1.1, 1.0, 0.9, 0.8, 0.8])
    # Turbulence outside or inside the schedule multiplies its level the same way.
    runs = []
    for outer in (True, False):
        base = BeamTMDEnv(absorber="none")
        if outer:
            env = FlowTurbulence(FlowSchedule(base, 0.8, 1.2, steps=4, back=True), 0.1)
        else:
            env = FlowSchedule(FlowTurbulence(base, 0.1), 0.8, 1.2, steps=4, back=True)
        env.reset(seed=4)
        runs.append([env.step(np.zeros(1, np.float32))[4]["flow_speed"] for _ in range(10)])
    assert runs[0] == runs[1] and runs[0] != pytest.approx(us)
    with pytest.raises(ValueError, match="cannot wrap another FlowSchedule"):
        FlowSchedule(FlowSchedule(BeamTMDEnv(), 0.8, 1.2, steps=4), 1.2, 0.8, steps=4)


def test_plant_change_keeps_the_controller_design() -> None:
    cond = Condition(params=(("k", "x", 0.7), ("beta", "=", 0.1), ("mu", "x", 2.0)))
    plant = cond.plant(DEVICE)
    assert plant.k == pytest.approx(0.7 * DEVICE.k) and plant.beta == 0.1
    assert plant.mu == 2 * DEVICE.mu and plant.c == DEVICE.c
    kw = cond.env_kwargs({"params": DEVICE, "control": "semi-active", "c_max": 18.0})
    assert kw["dt"] is None and kw["params"] == plant
    BeamTMDEnv(**kw)  # beta = 0.1 with c up to 18 needs the smaller step dt=None picks
    s = EvalSettings(speeds=(1.0,), episodes=1, warmup=1.0, n_steps=30, skip=10)
    nominal = rollout(registry.make_controller("den-hartog"), s)[0]["rms"]
    soft = EvalSettings(**{**s.__dict__, "condition": Condition(params=(("k", "x", 0.7),))})
    assert rollout(registry.make_controller("den-hartog"), soft)[0]["rms"] != nominal


def test_a_rollout_resets_each_copy_once(monkeypatch) -> None:
    calls = []
    original = batch_module.BatchState.reset_row
    monkeypatch.setattr(batch_module.BatchState, "reset_row",
                        lambda self, i, *a: calls.append(i) or original(self, i, *a))  # fmt: skip
    s = EvalSettings(speeds=(0.8, 1.2), episodes=2, warmup=1.0, n_steps=20, skip=5)
    rows = rollout(registry.make_controller("den-hartog"), s)
    assert sorted(calls) == [0, 1, 2, 3] and all(r["failed"] == 0 for r in rows)
    assert [len(r["rms_episodes"]) for r in rows] == [2, 2]


@pytest.mark.parametrize(
    "text, expected",
    [("k=x0.7", ("k", "x", 0.7)), ("beta=0.1", ("beta", "=", 0.1)), ("m_a=*2", ("m_a", "x", 2.0))],
)
def test_parse_set(text, expected) -> None:
    assert parse_set(text) == expected


@pytest.mark.parametrize(
    "text, match",
    [
        ("q=1", "NAME one of"),
        ("k", "NAME one of"),
        ("k=abc", "not a number"),
        ("k=nan", "must be finite"),
    ],  # fmt: skip
)
def test_parse_set_rejects(text, match) -> None:
    with pytest.raises(ValueError, match=match):
        parse_set(text)


def test_condition_validation() -> None:
    assert parse_ramp("0.6:1.5:10") == (0.6, 1.5, 10.0)
    with pytest.raises(ValueError, match="LO:HI:DURATION"):
        parse_ramp("0.6:1.5")
    with pytest.raises(ValueError, match=r"noise must be in \[0, 1000\], got -1"):
        Condition(noise=-1)
    with pytest.raises(ValueError, match=r"turbulence must be in \[0, 1\]"):
        Condition(turbulence=2.0)
    with pytest.raises(ValueError, match="ramp duration"):
        Condition(ramp=(0.5, 1.0, 0.0))
    with pytest.raises(ValueError, match="beta"):
        Condition(params=(("beta", "=", -1.0),))
    assert Condition().nominal and Condition().describe() == "nominal"
    assert Condition(noise=0.1, lag=0.2).describe() == "noise 0.1, lag 0.2"
