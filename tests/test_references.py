"""The reference controllers (``agents.references``): no controller beats them, cache, errors."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from agents import registry
from agents.control.groundhook import SCHEDULED_ENV
from agents.evaluation import command as evaluate
from agents.evaluation import comparison
from agents.evaluation import report as ev_report
from agents.evaluation.conditions import Condition
from agents.evaluation.rollout import EvalSettings, rollout
from agents.evaluation.tuning import lookup
from agents.references import cache as reference_cache
from agents.references.cache import ReferenceCache, decode, encode
from agents.references.gradient import GradientSettings
from agents.references.mpc import MPC, MPCSettings
from agents.references.optimal import Optimal, OptimalSettings
from agents.references.planning import Planner
from agents.registry import make_controller
from vivenv.physics.tmd import tuned_device
from vivenv.vector import BeamTMDVecEnv

POLICY = Path(evaluate.__file__).parents[1] / "policies" / "ppo-semi-active"
#: Short windows at two speeds, one below and one inside lock-in.
SHORT = EvalSettings(speeds=(0.8, 1.3), episodes=1, n_steps=160, skip=80)
#: Cheap references for the cache tests.
FAST_OPT = OptimalSettings(block=20, lead=10, candidates=6, sweeps=1)
FAST_MPC = MPCSettings(horizon=5, tail=5, samples=4)
TINY = EvalSettings(speeds=(1.0,), episodes=1, warmup=2.0, n_steps=40, skip=20)


@pytest.fixture(scope="module")
def tuned() -> dict:
    """The default evaluation's tuned baselines, from the committed file (no tuning)."""
    values = lookup(EvalSettings(), log=lambda _: None)
    assert "groundhook-hybrid-scheduled" in values, "committed tuned baselines missing"
    return values


@pytest.fixture()
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("VIVENV_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_no_controller_beats_the_references(tuned: dict, cache_dir: Path) -> None:
    """At two speeds, short windows: every semi-active competitor's RMS >= the best reference's.

    The references are deterministic (seeded), so no tolerance is needed; by
    construction ``optimal`` is never worse than its warm starts (the scheduled
    hybrid law and ``mpc``) episode by episode, and ``optimal-gradient`` (on a
    tiny budget here) never worse than its starts (the law, ``optimal``, ``mpc``).
    """
    rms = {}
    for name in ("optimal", "mpc", "optimal-gradient", "best-passive",
                 "groundhook-hybrid-scheduled", "clipped-optimal-continuous-scheduled",
                 str(POLICY)):  # fmt: skip
        c = make_controller(name, tuned)
        if name == "optimal-gradient":
            c.options, c.log = GradientSettings(evaluations=6, screen=2), None
        if name == str(POLICY):
            c.env_kwargs = {**comparison.trained_damper(name), **c.env_kwargs}
        rms[c.name] = np.array([r["rms"] for r in rollout(c, SHORT)])
    best_ref = np.minimum.reduce([rms["optimal"], rms["mpc"], rms["optimal-gradient"]])
    for name, values in rms.items():
        assert np.all(np.isfinite(values)), name
        assert np.all(best_ref <= values), (name, values, best_ref)
    assert np.all(rms["optimal-gradient"] <= rms["optimal"])
    assert np.all(rms["optimal"] <= rms["mpc"])
    assert np.all(rms["optimal"] <= rms["groundhook-hybrid-scheduled"])
    # The search finds something: the optimum is not just the warm start.
    assert np.all(rms["optimal"] < rms["groundhook-hybrid-scheduled"])


def test_replay_is_the_optimised_episode(tuned: dict, tmp_path: Path) -> None:
    """The cached window cost of the optimiser equals the evaluated RMS (exact model)."""
    law = make_controller("groundhook-hybrid-scheduled", tuned)
    cache = ReferenceCache(tmp_path / "refs.json", read_only=())
    (row,) = rollout(Optimal(law, FAST_OPT, cache), TINY)
    (entry,) = json.loads((tmp_path / "refs.json").read_text())["entries"]
    window = TINY.n_steps - TINY.skip
    assert row["rms"] == pytest.approx(math.sqrt(entry["window_cost"][0] / window), rel=1e-12)


def test_cache_hit_and_miss(tuned: dict, tmp_path: Path) -> None:
    law = make_controller("groundhook-hybrid-scheduled", tuned)
    path = tmp_path / "refs.json"
    committed = tmp_path / "committed.json"
    first = ReferenceCache(path, read_only=(committed,))
    rows = rollout(MPC(law, FAST_MPC, first), TINY)
    assert (first.hits, first.misses) == (0, 1) and path.is_file()
    again = ReferenceCache(path, read_only=(committed,))
    c = MPC(law, FAST_MPC, again)
    assert rollout(c, TINY) == rows  # replayed bit for bit
    assert (again.hits, again.misses) == (1, 0) and not c.step_times
    # Any setting the history depends on misses: another seed, other options.
    for settings, options in (
        (replace(TINY, seed=1), FAST_MPC),
        (TINY, MPCSettings(horizon=6, tail=5, samples=4)),
    ):
        other = ReferenceCache(path, read_only=(committed,))
        rollout(MPC(law, options, other), settings)
        assert (other.hits, other.misses) == (0, 1)
    assert len(json.loads(path.read_text())["entries"]) == 3
    assert not committed.exists()  # the read-only file is never written
    # The read-only file is looked up first: an entry moved there still hits.
    committed.write_text(path.read_text())
    path.unlink()
    hit = ReferenceCache(path, read_only=(committed,))
    assert rollout(MPC(law, FAST_MPC, hit), TINY) == rows and hit.hits == 1


def test_corrupt_cache_is_ignored(tuned: dict, tmp_path: Path, capsys) -> None:
    path = tmp_path / "refs.json"
    path.write_text("{not json")
    law = make_controller("groundhook-hybrid-scheduled", tuned)
    cache = ReferenceCache(path, read_only=())
    rollout(MPC(law, FAST_MPC, cache), TINY)
    assert "ignoring the unreadable reference cache" in capsys.readouterr().out
    assert cache.misses == 1 and len(json.loads(path.read_text())["entries"]) == 1


def test_encode_decode() -> None:
    a = np.random.default_rng(0).uniform(-1, 1, (3, 7)).astype(np.float32)
    assert np.array_equal(decode(encode(a), (3, 7)), a)
    with pytest.raises(ValueError, match=r"cached history has 21 actions, expected \(3, 8\)"):
        decode(encode(a), (3, 8))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: OptimalSettings(block=0), "block must be an int >= 1, got 0"),
        (lambda: OptimalSettings(lead=-1), "lead must be an int >= 0, got -1"),
        (lambda: OptimalSettings(candidates=3), "candidates must be >= 6"),
        (lambda: OptimalSettings(sigmas=(0.1, -1.0)), "sigmas must be positive"),
        (lambda: MPCSettings(horizon=2.5), "horizon must be an int >= 1, got 2.5"),
        (lambda: MPCSettings(samples=2), "samples must be an int >= 3, got 2"),
        (lambda: MPCSettings(sigma=float("nan")), "sigma must be a positive number"),
    ],
)
def test_bad_settings(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_reference_needs_the_true_plant(tuned: dict) -> None:
    c = make_controller("mpc", tuned)
    with pytest.raises(RuntimeError, match="attach"):
        c.true_states()
    noisy = EvalSettings(speeds=(1.0,), n_steps=10, skip=0, condition=Condition(noise=0.1))
    with pytest.raises(ValueError, match="plant changes \\(--set\\) only"):
        rollout(c, noisy)
    with pytest.raises(ValueError, match="'optimal' needs tuned constants"):
        make_controller("optimal", {})


def test_cli_refuses_a_reference_under_noise(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    code = evaluate.main(["-c", "optimal", "--noise", "0.1", "--speeds", "1.0",
                          "--n-steps", "20", "--skip", "0", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "'optimal' is a reference on the true plant" in err and "noise" in err
    assert not out.exists()


def test_optimality_gap_columns() -> None:
    """Gap = RMS / best reference's per speed; absent for active controllers and without refs."""

    def rows(*rms: float) -> list[dict]:
        return [{"u": u, "rms": r, "peak": r, "stroke": 0.0, "energy": 0.0, "failed": 0}
                for u, r in zip((0.8, 1.2), rms, strict=True)]  # fmt: skip

    results = {"none": rows(4.0, 8.0), "best-passive": rows(2.0, 4.0), "optimal": rows(1.0, 3.0),
               "mpc": rows(1.5, 2.0), "lqg": rows(0.5, 0.5)}  # fmt: skip
    info = {n: {"name": n} for n in results} | {"optimal": {"reference": True},
                                                 "mpc": {"reference": True}}  # fmt: skip
    out = ev_report.summarise(results, info, {"lqg": "active"})
    assert [r["optimality_gap"] for r in out["best-passive"]["rows"]] == [2.0, 2.0]
    assert out["best-passive"]["optimality_gap"] == pytest.approx(3.0 / 1.5)
    assert out["optimal"]["optimality_gap"] == pytest.approx(2.0 / 1.5)
    assert "optimality_gap" not in out["lqg"] and "optimality_gap" not in out["lqg"]["rows"][0]
    plain = ev_report.summarise({n: results[n] for n in ("none", "best-passive")},
                               {"none": {}, "best-passive": {}})  # fmt: skip
    assert all("optimality_gap" not in e for e in plain.values())


def test_committed_histories_are_read_only_data() -> None:
    """The committed file parses and holds histories of every reference of the main job."""
    path = reference_cache.DEFAULT_FILE
    entries = json.loads(path.read_text())["entries"]
    names = {e["key"]["reference"] for e in entries}
    in_main_job = {n for n in registry.REFERENCES if registry.spec(n).in_default}
    assert names == in_main_job == {"optimal", "mpc", "optimal-gradient", "optimal-adjoint"}
    for e in entries:
        assert decode(e["actions"], tuple(e["shape"])).shape == tuple(e["shape"])


def test_planner_continues_a_copy_bit_for_bit() -> None:
    """A planning copy restored from an evaluated copy's state follows it exactly."""
    kwargs = Condition(params=(("k", "x", 0.9),)).env_kwargs(
        {"params": tuned_device(), **SCHEDULED_ENV}
    )
    venv = BeamTMDVecEnv(3, seed=4, flow_speed=[0.7, 1.0, 1.3], warmup=3.0, **kwargs)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        venv.step(rng.uniform(-1, 1, (3, 1)).astype(np.float32))
    planner = Planner(venv, 6)
    planner.restore([venv.get_state(i) for i in (0, 1, 2, 2, 1, 0)])
    acts = rng.uniform(-1, 1, (3, 20)).astype(np.float32)
    trace = planner.run(20, acts[[0, 1, 2, 2, 1, 0]], np.ones(20))
    eta = []
    for h in range(20):
        _, _, _, infos = venv.step(acts[:, h : h + 1])
        eta.append([i["eta_mid"] ** 2 for i in infos])
    expected = np.array(eta).T
    assert np.array_equal(trace.cost, expected[[0, 1, 2, 2, 1, 0]])
