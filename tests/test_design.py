"""Design once, evaluate anywhere (``agents.evaluation.tuning.design_settings``, issue 24).

Every tuned law is designed on a fixed design set (the nominal grid, the design
seeds, the default protocol, the nominal plant) and evaluated unchanged on any
speeds, seeds and conditions; re-tuning on the evaluated episodes is an oracle,
only with ``--retune``. These tests run on tiny protocols against the committed
design (no tuning: a tuner call fails the test).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_agents import FAKE_TUNED

from agents.control.groundhook import ScheduledDamping, ScheduledGroundhook
from agents.evaluation import command as evaluate
from agents.evaluation import comparison, suite, tuning
from agents.evaluation.conditions import Condition
from agents.evaluation.rollout import DEFAULT_SPEEDS, EvalSettings, rollout
from vivenv.envs.config import V1_KWARGS

SCHEDULED = ("groundhook-hybrid-scheduled", "passive-scheduled")
TINY = {"episodes": 1, "warmup": 1.0, "n_steps": 30, "skip": 10}
TINY_ARGV = ["--episodes", "1", "--warmup", "1", "--n-steps", "30", "--skip", "10", "--no-plot"]


@pytest.fixture
def no_tuning(monkeypatch, tmp_path):
    """The user cache empty, and any tuning fails the test."""
    monkeypatch.setenv("VIVENV_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(tuning, "optimise_baselines", lambda *a, **k: pytest.fail("tuned"))


def committed_design(env_kwargs: dict | None = None) -> dict:
    design = tuning.design_settings(EvalSettings(env_kwargs=dict(env_kwargs or {})))
    values = tuning.lookup(design, files=(tuning.DEFAULT_CACHE,), log=lambda _: None)
    assert values, "the committed tuned_baselines.json lacks the default design"
    return values


def test_the_design_set_ignores_what_is_evaluated_and_never_meets_the_default_seeds() -> None:
    odd = EvalSettings(speeds=(0.85, 2.0), episodes=3, seed=7, warmup=1.0, n_steps=30, skip=10,
                       condition=Condition(noise=0.1, params=(("k", "x", 0.8),)))  # fmt: skip
    design = tuning.design_settings(odd)
    assert design == tuning.design_settings(EvalSettings()) == tuning.design_settings()
    assert design.speeds == DEFAULT_SPEEDS and design.condition.nominal
    assert design.seed == tuning.DESIGN_SEED and design.episodes == 2
    # the device is kept: the damper's range is part of what is designed
    v1 = tuning.design_settings(EvalSettings(env_kwargs=dict(V1_KWARGS)))
    assert v1.env_kwargs == V1_KWARGS and v1.seed == tuning.DESIGN_SEED
    assert suite.DESIGN == v1
    # the scored seeds of the default evaluation and of the held-out selection (1000...)
    assert not tuning.overlaps_design(EvalSettings())
    assert not tuning.overlaps_design(EvalSettings(seed=1000))
    assert tuning.overlaps_design(EvalSettings(seed=tuning.DESIGN_SEED + 20))
    assert tuning.overlaps_design(EvalSettings(seed=tuning.DESIGN_SEED - 5))
    assert not tuning.overlaps_design(EvalSettings(seed=tuning.DESIGN_SEED - 24))


def test_the_committed_file_holds_the_designs_of_both_dampers() -> None:
    for env_kwargs in ({}, V1_KWARGS):
        values = committed_design(env_kwargs)
        assert set(tuning.TUNERS) <= set(values)
        for name in SCHEDULED:
            assert values[name]["speeds"] == list(DEFAULT_SPEEDS)


def test_two_evaluations_with_different_seeds_use_the_same_constants(no_tuning) -> None:
    names = ["none", "best-passive", "groundhook-hybrid", *SCHEDULED]
    a = comparison.run_all(names, EvalSettings(speeds=(0.9, 1.3), seed=0, **TINY))
    b = comparison.run_all(names, EvalSettings(speeds=(1.1,), seed=555, **TINY,
                                               condition=Condition(noise=0.05)))  # fmt: skip
    design = committed_design()
    assert a["tuned"] == b["tuned"] == design
    assert a["design"] == b["design"] == tuning.design_settings().to_dict()
    for name in ("best-passive", "groundhook-hybrid", *SCHEDULED):
        assert a["controllers"][name]["controller"] == b["controllers"][name]["controller"]
    table = a["controllers"]["groundhook-hybrid-scheduled"]["controller"]
    assert table["speeds"] == list(DEFAULT_SPEEDS)
    assert table["angle_deg"] == design["groundhook-hybrid-scheduled"]["angle"]
    assert a["controllers"]["best-passive"]["controller"]["c"] == design["best-passive"]["c"]


def test_a_law_off_its_design_grid_plays_its_nominal_table(no_tuning) -> None:
    # 0.85 lies between two design speeds, 2.0 beyond the last: the evaluated law is the
    # nominal table interpolated (linear in the angle, in log c) or held at its end,
    # the same episode for episode as a law with that constant value.
    speeds = (0.85, 2.0)
    s = EvalSettings(speeds=speeds, seed=3, **TINY)
    report = comparison.run_all(["none", *SCHEDULED], s)
    design = committed_design()
    dev = tuning.tuned_device()
    gh = design["groundhook-hybrid-scheduled"]
    pc = design["passive-scheduled"]
    for j, u in enumerate(speeds):
        one = EvalSettings(speeds=(u,), seed=s.seed + j, **TINY)  # the same episode
        angle = float(np.interp(u, gh["speeds"], gh["angle"]))
        c = float(np.exp(np.interp(u, pc["speeds"], np.log(pc["c"]))))
        # (c goes through log and exp once more in the one-value law: a last-bit change
        # of the float32 action moves the RMS by ~1e-8; a neighbouring entry by far more)
        for name, law, rel in (
            ("groundhook-hybrid-scheduled", ScheduledGroundhook(dev, [u], [angle]), 1e-12),
            ("passive-scheduled", ScheduledDamping(dev, [u], [c]), 1e-6),
        ):
            row = report["controllers"][name]["rows"][j]
            assert row["u"] == u
            assert row["rms"] == pytest.approx(rollout(law, one)[0]["rms"], rel=rel)
    assert angle == gh["angle"][-1] and c == pytest.approx(pc["c"][-1])  # u = 2.0: held
    assert report["controllers"]["passive-scheduled"]["controller"]["speeds"] == list(
        DEFAULT_SPEEDS
    )


def test_retune_adds_oracle_rows_and_leaves_the_design_alone(monkeypatch, tmp_path, capsys):
    design = tuning.design_settings()
    tuned_on = []

    def fake(settings, *a, **k):  # the oracle only: the design is committed
        assert settings != design
        tuned_on.append(settings)
        return dict(FAKE_TUNED)

    monkeypatch.setenv("VIVENV_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(tuning, "optimise_baselines", fake)
    out = tmp_path / "out"
    report = evaluate.run(["-c", "none", "best-passive", "groundhook-hybrid-scheduled",
                           "--speeds", "0.85", "--seed", "9", "--retune", *TINY_ARGV,
                           "--out", str(out)])  # fmt: skip
    assert [(s.speeds, s.seed) for s in tuned_on] == [((0.85,), 9)]
    saved = json.loads((out / "results.json").read_text())
    oracle = {n for n, e in saved["controllers"].items() if e.get("oracle")}
    assert oracle == {"best-passive (oracle)", "groundhook-hybrid-scheduled (oracle)"}
    law = saved["controllers"]["groundhook-hybrid-scheduled"]
    assert "oracle" not in law and law["controller"]["speeds"] == list(DEFAULT_SPEEDS)
    assert (
        saved["controllers"]["groundhook-hybrid-scheduled (oracle)"]["controller"]["speeds"]
        == FAKE_TUNED["groundhook-hybrid-scheduled"]["speeds"]
    )
    assert report["tuned"] == committed_design() and report["tuned_oracle"] == FAKE_TUNED
    assert "best-passive (oracle)" in capsys.readouterr().out


def test_scoring_the_design_episodes_is_warned_about(no_tuning, capsys) -> None:
    s = EvalSettings(speeds=(0.9,), seed=tuning.DESIGN_SEED, **TINY)
    comparison.run_all(["none", "best-passive"], s)
    assert "overlap the design's" in capsys.readouterr().out
    comparison.run_all(["none", "best-passive"], EvalSettings(speeds=(0.9,), **TINY))
    assert "overlap" not in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, match",
    [
        (
            ["--retune", "--suite", "robustness"],
            "argument --suite: the suite fixes its conditions; drop --retune",
        ),
        (["--retune=yes"], "argument --retune: ignored explicit argument 'yes'"),
        (["--seed", "-3"], "argument --seed"),
    ],
)
def test_a_bad_option_exits_2_with_one_line(argv, match, tmp_path, capsys) -> None:
    assert evaluate.main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err
    assert not (tmp_path / "o").exists()


def test_the_references_start_from_the_law_tuned_on_the_scored_episodes(no_tuning, monkeypatch):
    # Their committed histories are keyed on that warm start (an oracle may know the
    # episodes); the deployable law itself plays its design.
    seen = {}

    def fake_rollout(controller, settings, progress=None):
        law = getattr(controller, "law", controller)
        seen[controller.name] = list(getattr(law, "angles", []))
        return [{"u": u, "rms": 1.0, "rms_std": 0.0, "peak": 1.0, "stroke": 0.0, "energy": 0.0,
                 "power": 0.0, "force_rms": 0.0, "supplied_energy": 0.0, "failed": 0,
                 "rms_episodes": [1.0]} for u in settings.grid]  # fmt: skip

    monkeypatch.setattr(comparison, "rollout", fake_rollout)
    s = EvalSettings(speeds=DEFAULT_SPEEDS, episodes=2, seed=0)  # the default evaluation
    report = comparison.run_all(["none", "groundhook-hybrid-scheduled", "optimal"], s)
    oracle = tuning.lookup(EvalSettings(), files=(tuning.DEFAULT_CACHE,), log=lambda _: None)
    law = "groundhook-hybrid-scheduled"
    assert seen["optimal"] == oracle[law]["angle"] != committed_design()[law]["angle"]
    assert seen[law] == committed_design()[law]["angle"]
    assert report["tuned_references"] == {law: oracle[law]}
