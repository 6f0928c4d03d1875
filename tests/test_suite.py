"""The robustness suite, the condition options and the seed statistics of agents.evaluate."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml
from test_agents import FAKE_TUNED

from agents.common.cli import UsageError
from agents.evaluation import command as evaluate
from agents.evaluation import comparison, lineup, suite, tuning

QUICK = ["--episodes", "1", "--warmup", "2", "--n-steps", "40", "--skip", "20"]


@pytest.fixture
def fake_tuning(monkeypatch, tmp_path):
    monkeypatch.setattr(tuning, "optimise_baselines", lambda *a, **k: dict(FAKE_TUNED))
    monkeypatch.setenv("VIVENV_CACHE_DIR", str(tmp_path / "cache"))


def test_quick_suite_writes_json_csv_and_heatmap(tmp_path, fake_tuning) -> None:
    out = tmp_path / "suite"
    report = evaluate.run(["--suite", "robustness", "--quick", "-c", "none", "best-passive",
                           "passive-scheduled", "groundhook-hybrid-scheduled",
                           "--out", str(out)])  # fmt: skip
    saved = json.loads((out / "results.json").read_text())
    names = [e.name for e in suite.quick_suite()]
    assert list(saved["conditions"]) == names == list(report["conditions"])
    for c in saved["conditions"].values():
        assert set(c["controllers"]) == {"none", "best-passive", "passive-scheduled",
                                         "groundhook-hybrid-scheduled"}  # fmt: skip
        assert c["controllers"]["best-passive"]["arr_vs_best_passive"] == 0.0
    ramp = saved["conditions"]["ramp 0.8:1.3"]
    assert [r["u"] for r in ramp["controllers"]["none"]["rows"]] == [0.8]
    assert saved["conditions"]["held-out speeds"]["settings"]["speeds"] == [1.8]
    beta = saved["conditions"]["beta=0.1"]["settings"]["condition"]
    assert beta["params"] == [["beta", "=", 0.1]]
    # Designed once, on the nominal design with the v1 damper; never on a condition.
    assert saved["design"]["env_kwargs"]["c_max"] == 18.0 and "condition" not in saved["design"]
    assert (out / "suite.csv").read_text().count("\n") == 1 + 4 * len(names)
    assert (out / "heatmap.png").stat().st_size > 5000
    assert saved["statistics"]["best-passive"]["prob_improvement"] == 0.5


def test_conditions_on_the_command_line_and_oracle_retune(tmp_path, fake_tuning) -> None:
    out = tmp_path / "one"
    argv = ["-c", "none", "best-passive", "--speeds", "0.8,1.3", *QUICK, "--set", "k=x0.7",
            "--noise", "0.1", "--lag", "0.05", "--turbulence", "0.1", "--retune",
            "--out", str(out), "--no-plot"]  # fmt: skip
    report = evaluate.run(argv)
    assert set(report["controllers"]) == {"none", "best-passive", "best-passive (oracle)"}
    cond = report["settings"]["condition"]
    assert cond["params"] == [["k", "x", 0.7]] and cond["noise"] == 0.1 and cond["lag"] == 0.05
    assert "tuned_oracle" in report and set(report["statistics"]) >= {"best-passive (oracle)"}


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--set", "q=1"], "argument --set: expected NAME=VALUE"),
        (["--set", "beta=-1"], "beta"),
        (["--ramp", "1:2"], "argument --ramp: expected LO:HI:DURATION"),
        (["--turbulence", "3"], "argument --turbulence"),
        (["--quick"], "argument --quick: only with --suite"),
        (["--suite", "robustness", "--noise", "0.1"], "the suite fixes its conditions"),
        (["--baseline", "nope"], "argument --baseline: must be one of"),
        (["-c", "runs_nowhere/*"], "matches no run directory"),
    ],
)
def test_condition_options_are_checked_before_any_work(argv, match, tmp_path) -> None:
    with pytest.raises(UsageError, match=match):
        evaluate.run([*argv, "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists()


def test_cli_usage_error_is_one_line_exit_2(tmp_path) -> None:
    p = subprocess.run([sys.executable, "-m", "agents.evaluate", "--set", "k=abc", "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "not a number" in p.stderr


def test_seeds_of_one_configuration_are_pooled(tmp_path, fake_tuning) -> None:
    runs = tmp_path / "runs"
    for seed in (0, 1):
        d = runs / f"ppo_BeamTMD-v0_s{seed}"
        shutil.copytree(lineup.DEFAULT_POLICY, d)
        cfg = yaml.safe_load((d / "config.yaml").read_text())
        cfg["seed"] = seed
        (d / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert comparison.expand_controllers([str(runs)]) == sorted(str(p) for p in runs.iterdir())
    report = evaluate.run(["-c", str(runs), "--speeds", "0.8,1.3", "--episodes", "2",
                           "--warmup", "2", "--n-steps", "40", "--skip", "20",
                           "--out", str(tmp_path / "o"), "--no-plot"])  # fmt: skip
    pooled = report["statistics"]["ppo_BeamTMD-v0 (2 seeds)"]
    assert pooled["n_scores"] == 2 * 2 * 2 and pooled["n_tasks"] == 2
    assert pooled["ci_low"] <= pooled["iqm"] <= pooled["ci_high"]
    assert pooled["controllers"] == ["ppo_BeamTMD-v0_s0", "ppo_BeamTMD-v0_s1"]
    # The v0-trained policy runs on its own damper even when the laws use v1's.
    assert comparison.trained_damper(str(runs / "ppo_BeamTMD-v0_s0")) == {
        "c_min": 0.05,
        "c_max": 5.0,
        "damping_map": "linear",
    }


def test_suite_entries_describe_their_protocol_changes() -> None:
    by_name = {e.name: e for e in suite.robustness_suite()}
    assert by_name["long episodes"].describe() == "n_steps=4000"
    assert by_name["held-out speeds"].describe().startswith("speeds=0.35,0.45")
    assert by_name["ramp 0.7:1.5"].describe() == ("ramp 0.7:1.5:22.5; n_steps=2000; skip=200; "
                                                  "episodes=4")  # fmt: skip
    assert len(by_name) == 24 + len(MODEL_FORM) and by_name["nominal"].describe() == "nominal"
    # The default outputs are untracked (runs/ is git-ignored); results/ only when asked.
    assert evaluate.parse_args(["--suite", "robustness"]).out.as_posix() == (
        "runs/evaluate/robustness"
    )
    assert evaluate.parse_args([]).out.as_posix() == "runs/evaluate/main"
    assert evaluate.parse_args(["--device", "mr"]).out.as_posix() == "runs/evaluate/mr"
    assert evaluate.parse_args(["--out", "results/main"]).out.as_posix() == "results/main"


# ------------------------------------------------------------ model-form conditions
MODEL_FORM = {  # name: (field, op, value) as the suite must state it
    "A x0.5": ("delta_w", "x", 0.5), "A x2": ("delta_w", "x", 2.0),
    "eps x0.5": ("lam", "x", 0.5), "eps x2": ("lam", "x", 2.0),
    "C_L0 x0.75": ("c_L", "x", 0.75), "C_L0 x1.25": ("c_L", "x", 1.25),
    "St x0.75": ("Omega_0s", "x", 0.75), "St x1.25": ("Omega_0s", "x", 1.25),
    "C_D x0.5": ("c_D", "x", 0.5), "C_D x1.5": ("c_D", "x", 1.5),
    "one wake oscillator": ("wake", "=", "uniform"),
    "mid-plane stretching": ("nonlinearity", "=", "stretching"),
}  # fmt: skip


def test_model_form_suite_is_the_stated_conditions_in_both_suites() -> None:
    mf = suite.entries(suite="model-form")
    assert [e.name for e in mf] == ["nominal", *MODEL_FORM]
    robust = {e.name: e for e in suite.robustness_suite()}
    for e in mf[1:]:
        assert e.condition.params == (MODEL_FORM[e.name],) and robust[e.name] == e
    assert "model-form" in suite.SUITES
    quick = [e for e in suite.quick_suite() if e.name in MODEL_FORM]
    assert quick and all(e.condition.params for e in quick)
    assert evaluate.parse_args(["--suite", "model-form"]).out.as_posix() == (
        "runs/evaluate/model-form"
    )


@pytest.mark.parametrize("name", list(MODEL_FORM))
def test_model_form_condition_builds_and_changes_exactly_its_field(name) -> None:
    import dataclasses

    from vivenv.envs.beam_tmd import BeamTMDEnv
    from vivenv.physics.tmd import tuned_device

    entry = next(e for e in suite.robustness_suite() if e.name == name)
    field, op, value = MODEL_FORM[name]
    design = tuned_device()
    kwargs = {"params": design, "control": "semi-active", **suite.DESIGN.env_kwargs}
    before = dict(kwargs)
    env = BeamTMDEnv(**entry.condition.env_kwargs(kwargs))
    env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample() * 0)
    assert np.all(np.isfinite(obs))
    changed = {f.name for f in dataclasses.fields(design)
               if getattr(env.params, f.name) != getattr(design, f.name)}  # fmt: skip
    assert changed == {field}
    want = value * getattr(design, field) if op == "x" else value
    assert getattr(env.params, field) == want
    assert kwargs == before and kwargs["params"] == tuned_device()  # the design untouched
    # The suite's design (what every controller is tuned on) carries no condition.
    assert entry.settings(suite.DESIGN).condition == entry.condition
    assert suite.DESIGN.condition.nominal


def test_string_plant_changes_are_checked() -> None:
    from agents.evaluation.conditions import Condition, parse_set

    assert parse_set("wake=uniform") == ("wake", "=", "uniform")
    assert parse_set("nonlinearity = stretching") == ("nonlinearity", "=", "stretching")
    for text, match in (
        ("wake=x2", "wake: must be one of distributed, uniform"),
        ("nonlinearity=midplane", "must be one of local, stretching, none"),
    ):
        with pytest.raises(ValueError, match=match):
            parse_set(text)
    for bad in (("wake", "x", 2.0), ("wake", "=", "foo"), ("k", "=", "uniform")):
        with pytest.raises(ValueError, match="plant change"):
            Condition(params=(bad,))
    assert Condition(params=(("wake", "=", "uniform"),)).describe() == "wake=uniform"
    with pytest.raises(UsageError, match="argument --set: wake: must be one of"):
        evaluate.parse_args(["--set", "wake=twin", "--out", "/nonexistent/never"])
