"""Tests of the agents package: control laws, tuning, evaluation and training."""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from agents import registry
from agents.common.cli import UsageError
from agents.control.base import damping_to_action, env_info
from agents.control.groundhook import Groundhook, ScheduledDamping, VelocityFeedback
from agents.evaluation import command as evaluate
from agents.evaluation import lineup, tuners, tuning
from agents.evaluation import report as ev_report
from agents.evaluation.rollout import EvalSettings, _Accumulator, _rows, mean_rms, rollout
from vivenv import SystemParams
from vivenv.envs.beam_tmd import BeamTMDEnv
from vivenv.physics import linear, tmd

DEVICE = tmd.tuned_device()
NAMES = ("eta", "eta_dot", "eta_ddot", "stroke", "stroke_rate", "action")
# A short evaluation: two speeds, one on each side of lock-in.
TINY = EvalSettings(speeds=(0.8, 1.3), episodes=1, warmup=2.0, n_steps=120, skip=40)
FAKE_TUNED = {
    "best-passive": {"k": DEVICE.k, "c": 2.5},
    "best-passive-kc": {"k": 12.0, "c": 2.0},
    "groundhook-velocity-continuous": {"gain": 5.0},
    "groundhook-displacement-continuous": {"gain": 5.0},
    "groundhook-hybrid": {"angle": 55.0},
    "velocity-feedback": {"gain": 2.0},
    "passive-scheduled": {"speeds": [0.8, 1.3], "c": [0.5, 8.0]},
    "groundhook-hybrid-scheduled": {"speeds": [0.8, 1.3], "angle": [70.0, 20.0]},
    "passive-kc-scheduled": {"speeds": [0.8, 1.3], "k": [15.0, 40.0], "c": [0.05, 0.05]},
    "kc-retuning": {"ratio": 0.8, "angle": 80.0, "window": 2.0},
    "kc-resetting": {"k0": 20.0, "depth": 0.5, "c": 1.0},
    "kc-retuning-feasible": {"ratio": 0.8, "angle": 80.0, "depth": 0.1, "gate": 0.5},
}


@pytest.fixture(scope="module")
def env() -> BeamTMDEnv:
    return BeamTMDEnv(params=DEVICE)


def phys_row(env: BeamTMDEnv, **values: float) -> np.ndarray:
    """Physical sensor values (others 0), shape (n_obs,)."""
    row = np.zeros(len(env.obs_names))
    for name, v in values.items():
        row[env.obs_names.index(name)] = v
    return row


def phys_obs(env: BeamTMDEnv, **values: float) -> np.ndarray:
    """An observation holding the given physical sensor values (others 0)."""
    return phys_row(env, **values) / env.obs_scale


# --------------------------------------------------------------- Den Hartog
def test_den_hartog_tuning_agrees_with_the_galerkin_model() -> None:
    # Independent of the closed forms: the first frequency of the bare beam and
    # of the beam with the absorber locked (rigid mass at midspan) give omega_1
    # and the mass ratio, hence the tuned frequency omega_1 / (1 + m).
    p = SystemParams()
    dh = tmd.den_hartog(p)
    w1 = linear.natural_frequencies(p.replace(absorber="none"), 1)[0]
    w_locked = linear.natural_frequencies(DEVICE.replace(k=1e7), 1)[0]
    m = (w1 / w_locked) ** 2 - 1  # other modes lower the locked frequency slightly
    assert dh.omega_1 == pytest.approx(w1, rel=1e-9)
    assert dh.mass_ratio == pytest.approx(m, rel=5e-3)
    assert math.sqrt(DEVICE.k / DEVICE.beta) == pytest.approx(w1 / (1 + m), rel=2e-3)


def _fixed_points(params: SystemParams) -> list[float]:
    """Heights of the two frequencies where |H| does not depend on the absorber damping."""
    w1 = params.omega_1

    def gap(w: float) -> float:
        h0, h_inf = (abs(linear.frequency_response(params, np.array([w]), c=c)[0])
                     for c in (0.0, 1e5))  # fmt: skip
        return h0 - h_inf

    grid = np.linspace(0.5 * w1, 1.3 * w1, 161)
    signs = np.sign([gap(w) for w in grid])
    roots = [brentq(gap, grid[i], grid[i + 1]) for i in np.flatnonzero(np.diff(signs))]
    assert len(roots) == 2
    return [abs(linear.frequency_response(params, np.array([w]), c=0.0)[0]) for w in roots]


def test_den_hartog_device_has_equal_fixed_points_in_the_beam_model() -> None:
    # Den Hartog's frequency ratio makes the two fixed points of the receptance
    # equally high; the beam model (all modes, light structural damping) keeps
    # that to within 1%, while a 5% stiffer spring splits them by ~10%.
    lo, hi = _fixed_points(DEVICE)
    assert lo == pytest.approx(hi, rel=1e-2)
    lo, hi = _fixed_points(DEVICE.replace(k=1.05 * DEVICE.k))
    assert abs(lo - hi) > 0.05 * hi


def _receptance(w: np.ndarray, mu: float, f: float, c: float) -> np.ndarray:
    """|X / (F/K)| of a unit undamped primary with an absorber (mass mu, tuning f)."""
    k = mu * f**2
    a, b, d = 1 - w**2 + k + 1j * w * c, -(k + 1j * w * c), k - mu * w**2 + 1j * w * c
    return np.abs(d / (a * d - b * b))


def test_den_hartog_damping_convention_is_nearly_minimax() -> None:
    # Invariant of Den Hartog's design: at f = 1/(1+m) the two fixed points
    # have equal height and the damping c = 2 zeta m Omega_n (absorber mass,
    # *primary* frequency) almost minimises the resonant peak.
    dh = tmd.den_hartog(SystemParams())
    mu, f = dh.mass_ratio, dh.freq_ratio
    w = np.linspace(0.3, 1.8, 30001)
    h0, hinf = _receptance(w, mu, f, 0.0), _receptance(w, mu, f, 1e6)
    cross = np.flatnonzero(np.diff(np.sign(h0 - hinf)))
    heights = [_receptance(w[i : i + 1], mu, f, 1.0)[0] for i in cross[-2:]]
    assert heights[0] == pytest.approx(heights[1], rel=1e-2)
    peak = _receptance(w, mu, f, 2 * dh.zeta * mu).max()
    best = min(_receptance(w, mu, f, c).max() for c in np.linspace(0.05, 1.0, 200))
    assert peak < 1.01 * best


def test_den_hartog_rejects_off_midspan_absorber() -> None:
    with pytest.raises(ValueError, match="xi_tmd=0.3"):
        tmd.den_hartog(SystemParams(xi_tmd=0.3))


# ---------------------------------------------------------------- groundhook
@pytest.mark.parametrize("signal, sensor", [("velocity", "eta_dot"), ("displacement", "eta")])
def test_on_off_groundhook_switches_on_sign(env: BeamTMDEnv, signal: str, sensor: str) -> None:
    law = Groundhook(signal, False, DEVICE).bind(env)
    opposing = phys_obs(env, **{sensor: 0.01, "stroke_rate": -0.02})
    aiding = phys_obs(env, **{sensor: 0.01, "stroke_rate": 0.02})
    still = phys_obs(env, **{sensor: 0.01})
    a, _ = law.predict(np.stack([opposing, aiding, still]))
    assert a.shape == (3, 1) and a.dtype == np.float32
    cfg = env.config
    c = [env.action_to_damping(x) for x in a[:, 0]]
    assert c == pytest.approx([cfg.c_max, cfg.c_min, cfg.c_max])
    single, state = law.predict(aiding)
    assert single.shape == (1,) and state is None


def test_hybrid_groundhook_blends_velocity_and_displacement(env: BeamTMDEnv) -> None:
    # Angle 0 is the velocity law, 90 deg the displacement law; in between the
    # switching signal cos(a) eta' + sin(a) omega_1 eta changes sign at
    # tan(a) = -eta' / (omega_1 eta).
    rng = np.random.default_rng(0)
    w1 = env.config.params.omega_1
    phys = np.stack([phys_row(env, eta=e, eta_dot=v, stroke_rate=r)
                     for e, v, r in rng.normal(0.0, 0.01, (64, 3))])  # fmt: skip

    def damping(signal: str, angle: float = 45.0) -> np.ndarray:
        return Groundhook(signal, False, DEVICE, angle=angle).bind(env).damping(phys)

    velocity, displacement = damping("velocity"), damping("displacement")
    assert np.any(velocity != displacement)  # the observations tell the laws apart
    assert np.array_equal(damping("hybrid", 0.0), velocity)
    assert np.array_equal(damping("hybrid", 90.0), displacement)
    # eta' = 0.01, omega_1 eta = -0.01 / tan(30 deg), the absorber moving down
    # relative to the beam: the signal is positive below 30 deg, negative above.
    one = phys_row(env, eta=-0.01 / math.tan(math.radians(30.0)) / w1, eta_dot=0.01,
                   stroke_rate=-0.02)[None]  # fmt: skip
    cfg = env.config
    for angle, c in ((0.0, cfg.c_max), (29.0, cfg.c_max), (31.0, cfg.c_min), (90.0, cfg.c_min)):
        law = Groundhook("hybrid", False, DEVICE, angle=angle).bind(env)
        assert law.damping(one)[0] == c, angle


def test_continuous_groundhook_gives_the_ideal_force_within_range(env: BeamTMDEnv) -> None:
    g = 0.5
    law = Groundhook("velocity", True, DEVICE, gain=g).bind(env)
    v, rel = 0.02, -0.01
    c = law.damping(np.array([[0, v, 0, 0, rel, 0]]))[0]
    assert c * rel == pytest.approx(-g * v)  # damper force on the beam = -g eta'
    big = law.damping(np.array([[0, v, 0, 0, -1e-6, 0], [0, v, 0, 0, +0.01, 0]]))
    assert big.tolist() == pytest.approx([env.config.c_max, env.config.c_min])
    law_d = Groundhook("displacement", True, DEVICE, gain=g).bind(env)
    eta = 0.001
    c = law_d.damping(np.array([[eta, 0, 0, 0, rel, 0]]))[0]
    assert c * rel == pytest.approx(-g * DEVICE.omega_1 * eta)


def test_damping_to_action_matches_env(env: BeamTMDEnv) -> None:
    info = env_info(env)
    for c in (0.0, 0.05, 1.0, 3.3, 5.0, 9.0):
        assert damping_to_action(c, info) == pytest.approx(env.damping_to_action(c))


def test_velocity_feedback_pushes_beam_against_its_velocity(env: BeamTMDEnv) -> None:
    active = BeamTMDEnv(params=DEVICE, control="active")
    law = VelocityFeedback(DEVICE, gain=3.0).bind(active)
    a, _ = law.predict(np.stack([phys_obs(active, eta_dot=0.01), phys_obs(active, eta_dot=1.0)]))
    force = [active.action_to_force(x) for x in a[:, 0]]
    # +F on the mass, -F on the beam: the beam feels -3 eta', saturated at F_max.
    assert force == pytest.approx([0.03, active.config.F_max], rel=1e-6)


def test_controller_input_checks(env: BeamTMDEnv) -> None:
    law = Groundhook("velocity", False, DEVICE)
    with pytest.raises(RuntimeError, match="bind"):
        law.predict(np.zeros(6))
    with pytest.raises(ValueError, match=r"got \(2, 5\)"):
        law.bind(env).predict(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="signal must be one of"):
        Groundhook("acceleration", False, DEVICE)
    with pytest.raises(ValueError, match="gain must be finite and > 0, got -1"):
        Groundhook("velocity", True, DEVICE, gain=-1)


def test_registry_builds_every_classical_controller() -> None:
    for name in registry.CLASSICAL:
        c = registry.make_controller(name, FAKE_TUNED)
        assert c.name == name and c.describe()["name"] == name
    assert registry.make_controller("none").env_kwargs["absorber"] == "none"
    p = registry.make_controller("best-passive", FAKE_TUNED).env_kwargs["params"]
    assert (p.k, p.c) == (DEVICE.k, 2.5)
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        registry.make_controller("nope")
    with pytest.raises(ValueError, match="needs tuned constants"):
        registry.make_controller("best-passive")


def test_scheduled_laws_look_up_the_measured_flow_speed() -> None:
    c = registry.make_controller("passive-scheduled", FAKE_TUNED)
    env = BeamTMDEnv(**c.env_kwargs)
    assert "u" in env.obs_names and env.config.c_max == 18.0 and env.config.damping_map == "log"
    c.bind(env)
    for u, want in ((0.5, 0.5), (0.8, 0.5), (1.05, 2.0), (1.3, 8.0), (2.0, 8.0)):
        phys = phys_row(env, u=u)
        assert c.damping(phys[None])[0] == pytest.approx(want)  # log-linear, held outside
        a = c.predict(phys / env.obs_scale)[0]
        assert env.unwrapped.action_to_damping(a) == pytest.approx(want, rel=1e-5)
    g = registry.make_controller("groundhook-hybrid-scheduled", FAKE_TUNED).bind(env)
    fixed = Groundhook("hybrid", False, DEVICE, angle=45.0).bind(env)
    rng = np.random.default_rng(0)
    phys = np.column_stack([rng.normal(size=(50, 5)), np.zeros(50), np.full(50, 1.05)])
    np.testing.assert_array_equal(g.damping(phys), fixed.damping(phys))  # midway: 45 degrees
    with pytest.raises(ValueError, match="increasing"):
        ScheduledDamping(DEVICE, [1.0, 0.5], [1.0, 2.0])


# ----------------------------------------------------------------- rollout
def test_settings_validation() -> None:
    with pytest.raises(ValueError, match="skip must be an int in"):
        EvalSettings(n_steps=10, skip=10)


def test_passive_rollout_matches_direct_simulation() -> None:
    # The batched evaluation of a passive absorber reproduces the Simulator:
    # same reset state, held damping, same RMS over the steady part.
    s = EvalSettings(speeds=(1.0,), episodes=1, warmup=1.0, n_steps=80, skip=20)
    ctrl = registry.make_controller("den-hartog")
    rows = rollout(ctrl, s)
    env = BeamTMDEnv(params=DEVICE, control="active", flow_speed=1.0, warmup=1.0)
    env.reset(seed=s.seed)
    eta = [env.step(np.zeros(1))[4]["eta_mid"] for _ in range(s.n_steps)]
    assert rows[0]["rms"] == pytest.approx(np.sqrt(np.mean(np.square(eta[s.skip :]))), rel=1e-9)
    assert rows[0]["peak"] == pytest.approx(np.max(np.abs(eta[s.skip :])), rel=1e-9)
    assert rows[0]["energy"] > 0 and rows[0]["failed"] == 0


def test_force_rms_is_the_actuator_effort_over_the_steady_part() -> None:
    s = EvalSettings(speeds=(1.1,), episodes=1, n_steps=60, skip=20, warmup=1.0)
    ctrl = registry.make_controller("velocity-feedback", {"velocity-feedback": {"gain": 2.0}})
    (row,) = rollout(ctrl, s)
    env = BeamTMDEnv(**{**ctrl.env_kwargs, "warmup": 1.0, "flow_speed": 1.1})
    ctrl.bind(env)
    obs, _ = env.reset(seed=s.seed)
    forces = []
    for _ in range(s.n_steps):
        obs, _, _, _, info = env.step(ctrl.predict(obs)[0])
        forces.append(info["force"])
    assert row["force_rms"] == pytest.approx(np.sqrt(np.mean(np.square(forces[s.skip :]))))
    assert row["force_rms"] > 0
    (passive_row,) = rollout(registry.make_controller("den-hartog"), s)
    assert passive_row["force_rms"] == 0.0


def test_a_failed_episode_makes_its_speed_and_the_mean_inf() -> None:
    acc = _Accumulator(4)  # two speeds x two episodes
    acc.sumsq[:], acc.count[:], acc.peak[:] = 4e-6, 1.0, 3e-3
    acc.alive[3] = False
    s = EvalSettings(speeds=(0.8, 1.3), episodes=2, n_steps=10, skip=0)
    rows = _rows(s, acc, dt=0.025)
    assert rows[0]["rms"] == pytest.approx(2e-3) and rows[0]["failed"] == 0
    assert rows[1]["rms"] == rows[1]["peak"] == math.inf and rows[1]["failed"] == 1
    assert mean_rms(rows) == math.inf


def test_a_controller_forced_to_fail_reports_inf(tmp_path, capsys) -> None:
    # A stroke limit far below the absorber's stroke ends every episode early;
    # the RMS before the failure must not count as a score.
    failing = dataclasses.replace(TINY, env_kwargs={"stroke_limit": 1e-4})
    results = {
        "none": rollout(registry.make_controller("none"), TINY),
        "best-passive": rollout(registry.make_controller("best-passive", FAKE_TUNED), TINY),
        "den-hartog": rollout(registry.make_controller("den-hartog"), failing),
    }
    info = {name: {"name": name, "law": "passive"} for name in results}
    report = {"controllers": ev_report.summarise(results, info)}
    bad, ok = report["controllers"]["den-hartog"], report["controllers"]["best-passive"]
    assert [r["failed"] for r in bad["rows"]] == [1, 1]
    assert all(r["rms"] == math.inf for r in bad["rows"])
    assert bad["mean_rms"] == bad["worst_rms"] == math.inf and bad["failed"] == 2
    assert bad["n_worse_than_none"] == 2 and math.isfinite(ok["mean_rms"])
    ev_report.write_outputs(report, tmp_path)  # JSON and the plot cope with inf
    saved = json.loads((tmp_path / "results.json").read_text())["controllers"]
    assert saved["den-hartog"]["mean_rms"] == math.inf
    ev_report.print_table(report)
    line = next(x for x in capsys.readouterr().out.splitlines() if "den-hartog" in x)
    assert "inf" in line and "2/2" in line


# ------------------------------------------------------------------ tuning
def test_search_finds_a_scalar_minimum() -> None:
    x, f = tuners._search(lambda c: (math.log(c) - math.log(3.0)) ** 2, *tuners.LOG_C_RANGE)
    assert x == pytest.approx(3.0, rel=0.03) and f < 1e-3
    x, _ = tuners._search(lambda a: abs(a - 55.0), *tuners.HYBRID_ANGLE_RANGE, log_scale=False)
    assert x == pytest.approx(55.0, abs=0.1)


def test_tuning_cache_reuses_and_recomputes(tmp_path, monkeypatch) -> None:
    calls = []

    def fake(settings, base=None, log=print, done=None):
        calls.append(settings)
        return {name: {"c": float(len(calls))} for name in tuning.TUNERS}

    monkeypatch.setattr(tuning, "optimise_baselines", fake)
    cache = tmp_path / "tuned.json"
    quiet = {"cache": cache, "log": lambda s: None}
    a = tuning.load_or_optimise(TINY, **quiet)
    b = tuning.load_or_optimise(TINY, **quiet)
    other = EvalSettings(speeds=(0.9,), episodes=1, warmup=2.0, n_steps=120, skip=40)
    c = tuning.load_or_optimise(other, **quiet)
    assert a == b and a["best-passive"] == {"c": 1.0} and c["best-passive"]["c"] == 2.0
    assert len(calls) == 2
    stored = json.loads(cache.read_text())["entries"]
    assert [e["key"]["settings"]["speeds"] for e in stored] == [[0.8, 1.3], [0.9]]


def test_physics_fingerprint_follows_the_dynamics_only(monkeypatch) -> None:
    tuning.physics_fingerprint.cache_clear()
    h = tuning.physics_fingerprint()
    assert h == tuning.cache_key(TINY)["physics_fingerprint"]
    # the same bits in a fresh process (no state leaks into the fingerprint)
    code = "from agents.evaluation import tuning; print(tuning.physics_fingerprint())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).parents[1])  # fmt: skip
    assert out.stdout.strip() == h
    # a change of the dynamics (here: the reset draws) changes it
    from vivenv.envs import reset  # where the draws read it since the envs split

    monkeypatch.setattr(reset, "WAKE_AMPLITUDE_RANGE", (0.05, 0.16))
    tuning.physics_fingerprint.cache_clear()
    try:
        assert tuning.physics_fingerprint() != h
    finally:
        tuning.physics_fingerprint.cache_clear()


def test_a_physics_change_retunes(tmp_path, monkeypatch) -> None:
    calls = []

    def fake(settings, base=None, log=print, done=None):
        calls.append(done)
        return {name: {"c": 1.0} for name in tuning.TUNERS}

    monkeypatch.setattr(tuning, "optimise_baselines", fake)
    quiet = {"cache": tmp_path / "tuned.json", "log": lambda s: None}
    tuning.load_or_optimise(TINY, **quiet)
    tuning.load_or_optimise(TINY, **quiet)
    monkeypatch.setattr(tuning, "physics_fingerprint", lambda: "0" * 64)
    tuning.load_or_optimise(TINY, **quiet)
    assert calls == [{}, {}]  # once per physics, nothing reused from the stale entry
    assert len(json.loads((tmp_path / "tuned.json").read_text())["entries"]) == 1  # stale dropped


def test_committed_tuning_cache_matches_the_default_evaluation() -> None:
    # A clean checkout must not spend minutes re-tuning: the committed cache holds the
    # designs of the default evaluation (v0 damper, and v1 for the suite) and the oracle
    # tuning on its own episodes that the references start from, for the current physics.
    # Fails after a physics change until `python -m agents.evaluate --retune --tuning-cache
    # agents/evaluation/tuned_baselines.json` (and --damper v1) has rewritten it (without
    # that option new entries go to the user's cache).
    from vivenv.envs.config import V1_KWARGS

    entries = json.loads(tuning.DEFAULT_CACHE.read_text())["entries"]
    for settings in (tuning.design_settings(), tuning.design_settings(
            EvalSettings(env_kwargs=dict(V1_KWARGS))), EvalSettings()):  # fmt: skip
        key = tuning.cache_key(settings)
        entry = next((e for e in entries if e["key"] == key), None)
        assert entry is not None, (
            "agents/evaluation/tuned_baselines.json is stale: run python -m "
            "agents.evaluate --retune --tuning-cache "
            "agents/evaluation/tuned_baselines.json"
        )
        assert set(tuning.TUNERS) <= set(entry["values"])


def test_tuning_fills_in_only_missing_entries(monkeypatch) -> None:
    seen = []
    monkeypatch.setattr(
        tuning, "TUNERS", {"a": lambda d, s, done: seen.append("a") or {"x": 1},
                           "b": lambda d, s, done: {"y": done["a"]["x"] + 1}},
    )  # fmt: skip
    out = tuning.optimise_baselines(TINY, log=lambda s: None, done={"a": {"x": 5}})
    assert out == {"a": {"x": 5}, "b": {"y": 6}} and seen == []


# ---------------------------------------------------------------- evaluate
def test_evaluate_two_speed_grid(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(tuning, "optimise_baselines", lambda *a, **k: FAKE_TUNED)
    monkeypatch.setattr(tuning, "TUNERS", dict.fromkeys(FAKE_TUNED))
    out = tmp_path / "res"
    argv = ["--controllers", "none", "best-passive", "groundhook-velocity",
            "groundhook-displacement-continuous", "--speeds", "0.8,1.3", "--episodes", "1",
            "--warmup", "2", "--n-steps", "120", "--skip", "40", "--out", str(out),
            "--tuning-cache", str(tmp_path / "t.json")]  # fmt: skip
    report = evaluate.run(argv)
    saved = json.loads((out / "results.json").read_text())
    assert set(saved["controllers"]) == {"none", "best-passive", "groundhook-velocity",
                                         "groundhook-displacement-continuous"}  # fmt: skip
    none = saved["controllers"]["none"]
    assert len(none["rows"]) == 2 and none["mean_rms"] == pytest.approx(mean_rms(none["rows"]))
    assert none["arr_vs_none"] == 0.0
    assert none["worst_rms"] == max(r["rms"] for r in none["rows"])
    assert none["n_worse_than_none"] == 0
    gh = saved["controllers"]["groundhook-velocity"]
    assert gh["n_worse_than_none"] == sum(
        r["rms"] > r0["rms"] for r, r0 in zip(gh["rows"], none["rows"], strict=True)
    )
    assert "worst RMS" in capsys.readouterr().out
    assert saved["controllers"]["best-passive"]["arr_vs_best_passive"] == 0.0
    row = saved["controllers"]["groundhook-velocity"]["rows"][1]
    assert row["arr_peak_vs_none"] == pytest.approx(
        (none["rows"][1]["peak"] - row["peak"]) / none["rows"][1]["peak"] * 100
    )
    assert (out / "results.csv").read_text().count("\n") == 1 + 4 * 2
    assert (out / "comparison.png").stat().st_size > 1000
    assert report["controllers"]["none"]["rows"][0]["u"] == 0.8


# ---------------------------------------------------------------- training
def test_config_loading_and_overrides(tmp_path) -> None:
    from agents.training import command as train

    cfg = train.load_config("ppo", "vivenv/BeamTMD-v0")
    assert cfg["policy_kwargs"]["activation_fn"] == "tanh" and "hyperparams" in cfg
    assert train.parse_overrides(["gamma=0.9", "net=[8, 8]"]) == {"gamma": 0.9, "net": [8, 8]}
    # YAML 1.1 would keep 1e-3 a string; a number on the command line is a number.
    assert train.parse_overrides(["lr=1e-3", "r=[0, 2E+1]", "name=e5", "n=3"]) == {
        "lr": 1e-3,
        "r": [0, 20.0],
        "name": "e5",
        "n": 3,
    }
    with pytest.raises(ValueError, match="key=value, got 'gamma'"):
        train.parse_overrides(["gamma"])
    with pytest.raises(ValueError, match="unknown activation_fn 'swish'"):
        train.algo_kwargs({"policy_kwargs": {"activation_fn": "swish"}})
    with pytest.raises(ValueError, match="no hyperparameter file for algo 'a2c'"):
        train.load_config("a2c", "vivenv/BeamTMD-v0", tmp_path)


def test_tiny_training_run_saves_reloads_and_evaluates(tmp_path) -> None:
    from agents.control import policy
    from agents.training import command as train
    from agents.training import rundir

    argv = ["--algo", "ppo", "--seed", "3", "--total-timesteps", "256", "--n-envs", "2",
            "-p", "n_steps=64", "batch_size=64", "n_epochs=1", "-s", "max_episode_steps=100",
            "eval.freq=128", "eval.speeds=[0.8]", "checkpoint_freq=128",
            "--run-root", str(tmp_path), "--run-name", "tiny", "--no-progress"]  # fmt: skip
    run_dir = train.run(argv)
    for f in ("model.zip", "vecnormalize.pkl", "config.yaml", "command.txt", "seed.txt",
              "best/best_model.zip", "best/vecnormalize.pkl", "eval/evaluations.npz"):  # fmt: skip
        assert (run_dir / f).is_file(), f
    assert (run_dir / "checkpoints" / "latest.json").is_file()
    assert list((run_dir / "tb").iterdir())
    assert registry.make_controller(str(run_dir / "best")).name == "tiny/best"
    assert (run_dir / "seed.txt").read_text().strip() == "3"
    cfg = policy.read_config(run_dir)
    assert train.resolve(train.TrainArgs(from_run=run_dir)) == cfg
    # command.txt: repo-relative and re-runnable (the tmp run root is left out).
    command = (run_dir / "command.txt").read_text().strip()
    assert command.startswith("python -m agents.train --algo ppo --seed 3 --total-timesteps 256")
    assert str(tmp_path) not in command and "--run-name tiny" in command
    assert train.resolve(train.parse_args(shlex.split(command)[3:])) == cfg
    versions = json.loads((run_dir / "versions.json").read_text())
    assert set(rundir.VERSIONED) | {"python", "git_commit"} <= set(versions)
    assert versions["numpy"] == np.__version__
    assert versions["git_commit"] is None or len(versions["git_commit"]) == 40
    with pytest.raises(UsageError, match="is not empty .* choose another --run-name, or pass"):
        train.run(argv)
    assert cfg["env_spec"]["obs_names"] == list(NAMES) and cfg["env_spec"]["c_max"] == 5.0
    assert cfg["env_kwargs"]["params"]["k"] == pytest.approx(DEVICE.k)
    ctrl = registry.make_controller(str(run_dir))
    assert ctrl.env_kwargs["params"] == DEVICE and "warmup" not in ctrl.env_kwargs
    rows = rollout(ctrl, TINY)
    assert [r["u"] for r in rows] == [0.8, 1.3] and all(r["rms"] > 0 for r in rows)
    a1, _ = ctrl.predict(np.zeros((4, 6), np.float32))
    a2, _ = ctrl.predict(np.zeros((4, 6), np.float32))
    assert a1.shape == (4, 1) and np.array_equal(a1, a2)


def test_training_is_seeded(tmp_path) -> None:
    from agents.control.policy import PolicyController
    from agents.training import command as train

    def run(name: str) -> np.ndarray:
        argv = ["--seed", "5", "--total-timesteps", "128", "--n-envs", "2", "-p", "n_steps=64",
                "batch_size=64", "n_epochs=1", "-s", "max_episode_steps=50",
                "env_kwargs.warmup=0.5", "--run-root", str(tmp_path), "--run-name", name,
                "--no-progress"]  # fmt: skip
        ctrl = PolicyController.load(train.run(argv))
        return np.concatenate([p.detach().numpy().ravel() for p in ctrl.model.policy.parameters()])

    first, second = run("a"), run("b")
    assert np.array_equal(first, second)


def test_seeds_trains_one_run_per_seed(tmp_path) -> None:
    from agents.training import command as train

    argv = ["--seeds", "3", "4", "--total-timesteps", "64", "--n-envs", "2", "-p", "n_steps=32",
            "batch_size=32", "n_epochs=1", "-s", "max_episode_steps=20",
            "env_kwargs.warmup=0.2", "--run-root", str(tmp_path), "--no-progress"]  # fmt: skip
    last = train.run(argv)
    dirs = sorted(p.name for p in tmp_path.iterdir())
    assert dirs == ["ppo_BeamTMD-v0_s3", "ppo_BeamTMD-v0_s4"] and last.name == dirs[-1]
    for d, seed in zip(dirs, (3, 4), strict=True):
        assert (tmp_path / d / "seed.txt").read_text().strip() == str(seed)
        assert (tmp_path / d / "model.zip").is_file()
        assert f"--seed {seed}" in (tmp_path / d / "command.txt").read_text()
    with pytest.raises(UsageError, match="not with --seed"):
        train.run(["--seeds", "1", "2", "--seed", "1"])
    with pytest.raises(UsageError, match="repeated seed"):
        train.run(["--seeds", "1", "1"])
    # Every run directory is checked before the first seed trains.
    (tmp_path / "ppo_BeamTMD-v0_s6").mkdir()
    (tmp_path / "ppo_BeamTMD-v0_s6" / "x").write_text("x")
    with pytest.raises(UsageError):
        train.run([*argv[:1], "5", "6", *argv[3:]])
    assert not (tmp_path / "ppo_BeamTMD-v0_s5").exists()


def test_from_run_applies_overrides_and_rejects_what_the_run_fixes() -> None:
    from agents.control import policy
    from agents.training import command as train

    run = Path(lineup.DEFAULT_POLICY)
    base = policy.read_config(run)
    args = train.parse_args(["--from-run", str(run), "--seed", "7", "--total-timesteps", "1000",
                             "-p", "gamma=0.95", "-s", "env_kwargs.params.k=11.0",
                             "reward=env"])  # fmt: skip
    cfg = train.resolve(args)
    assert (cfg["seed"], cfg["total_timesteps"], cfg["reward"]) == (7, 1000, "env")
    assert cfg["hyperparams"]["gamma"] == 0.95 and cfg["env_kwargs"]["params"]["k"] == 11.0
    assert cfg["hyperparams"]["n_steps"] == base["hyperparams"]["n_steps"]
    command = train.command_line(args, "again")
    assert command == ("python -m agents.train --from-run agents/policies/ppo-semi-active --seed 7 "
                       "--total-timesteps 1000 -p gamma=0.95 -s env_kwargs.params.k=11.0 "
                       "reward=env --run-name again")  # fmt: skip
    for argv, match in ((["--algo", "sac"], "drop --algo"),
                        (["--config-dir", "x"], "drop --config-dir"),
                        (["-s", "device=seed"], "instead of -s device"),
                        (["-s", "env_kwargs.params.beta=-1"], "beta")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            train.resolve(train.parse_args(["--from-run", str(run), *argv]))
    with pytest.raises(ValueError, match="set 'seed' with --seed"):
        train.resolve(train.parse_args(["-s", "seed=3"]))


def test_committed_policy_metadata_reproduces_its_config() -> None:
    from agents.control import policy
    from agents.training import command as train

    run = Path(lineup.DEFAULT_POLICY)
    command = (run / "command.txt").read_text().strip()
    argv = shlex.split(command)
    assert argv[:3] == ["python", "-m", "agents.train"] and "/" not in " ".join(argv[3:])
    cfg = train.resolve(train.parse_args(argv[3:]))
    assert cfg.pop("env_spec") == policy.env_spec_from_config(policy.read_config(run))
    assert cfg == policy.read_config(run)
    assert (run / "seed.txt").read_text().strip() == str(cfg["seed"])
    versions = json.loads((run / "versions.json").read_text())
    assert versions["git_commit"] is None and "after the fact" in versions["recorded"]


def test_policy_bind_checks_the_env_against_the_run() -> None:
    from agents.control.policy import PolicyController
    from vivenv.vector import BeamTMDVecEnv

    ctrl = PolicyController.load(lineup.DEFAULT_POLICY)
    assert ctrl.bind(BeamTMDEnv(params=DEVICE)) is ctrl
    assert ctrl.bind(BeamTMDVecEnv(2, params=DEVICE)) is ctrl
    for kwargs, match in (({"control": "active"}, "control: env has 'active', the run was "
                           "trained with 'semi-active'"),
                          ({"c_max": 4.0}, "c_max: env has 4.0"),
                          ({"c_min": 0.1}, "c_min: env has 0.1"),
                          ({"control_dt": 0.05}, "control_dt"),
                          ({"include_flow_speed": True}, "expects 6 observations")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            ctrl.bind(BeamTMDEnv(params=DEVICE, **kwargs))
    ctrl.env_spec = {**ctrl.env_spec, "obs_names": list(reversed(NAMES))}
    with pytest.raises(ValueError, match="obs_names: env has"):
        ctrl.bind(BeamTMDEnv(params=DEVICE))


def test_force_moves_a_previous_run_aside_and_deletes_nothing(tmp_path) -> None:
    from agents.training import rundir

    run = tmp_path / "run"
    (run / "best").mkdir(parents=True)
    for name in ("model.zip", "best/best_model.zip", "notes.txt"):
        (run / name).write_text("old")
    with pytest.raises(UsageError, match="is not empty .* pass --force to move it aside"):
        rundir.prepare_run_dir(run)
    assert rundir.prepare_run_dir(run, force=True) == tmp_path / "run.old1"
    assert list(run.iterdir()) == []
    assert (tmp_path / "run.old1" / "best" / "best_model.zip").read_text() == "old"
    (run / "model.zip").write_text("second")
    assert rundir.prepare_run_dir(run, force=True) == tmp_path / "run.old2"
    assert (tmp_path / "run.old2" / "model.zip").read_text() == "second"
    assert rundir.prepare_run_dir(tmp_path / "empty") is None  # new or empty: no force needed
    assert rundir.prepare_run_dir(tmp_path / "empty") is None


def test_every_committed_policy_command_reproduces_its_config() -> None:
    # command.txt must stay a reproduction when the defaults move on (the default PPO config
    # went from 16 x 256 to 64 x 64 copies x steps: the committed commands name theirs)
    from agents.control import policy
    from agents.training import command as train

    runs = sorted(p for p in lineup.POLICY_DIR.iterdir() if (p / "command.txt").is_file())
    assert len(runs) >= 10
    for run in runs:
        argv = shlex.split((run / "command.txt").read_text().strip())
        cfg = train.resolve(train.parse_args(argv[3:]))
        cfg.pop("env_spec")
        saved = {k: v for k, v in policy.read_config(run).items() if k != "env_spec"}
        assert cfg == saved, run.name
