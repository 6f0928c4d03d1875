"""``experiments.training_cost``: throughput and learning of training configurations."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments import training_cost


def fake_run(root, name, returns, per_cpu, per_wall, reached=None):
    run = root / name
    (run / "eval").mkdir(parents=True)
    steps = np.arange(1, len(returns) + 1) * 1000
    results = np.repeat(np.asarray(returns, float)[:, None], 3, axis=1)  # 3 eval episodes
    np.savez(run / "eval" / "evaluations.npz", timesteps=steps, results=results,
             ep_lengths=np.full_like(results, 1000))  # fmt: skip
    stats = {"env_steps": int(steps[-1]), "wall_s": steps[-1] / per_wall,
             "cpu_s": steps[-1] / per_cpu, "env_steps_per_s": per_wall,
             "env_steps_per_cpu_s": per_cpu, "law_eval_return": -90.0,
             "reached_law": reached}  # fmt: skip
    (run / "train_stats.json").write_text(json.dumps(stats))
    return run


def test_figures_over_seeds_and_ratios_to_the_first_config(tmp_path):
    fake_run(tmp_path, "a_s0", [-200, -120, -100], 5000, 2000)
    fake_run(tmp_path, "a_s1", [-190, -130, -110], 7000, 3000, reached={"cpu_s": 1.0})
    fake_run(tmp_path, "b_s0", [-200, -180], 15000, 9000)
    fake_run(tmp_path, "b_s1", [-210, -170], 15000, 9000)
    out = tmp_path / "out"
    argv = ["--runs", f"a={tmp_path}/a_s*", f"b={tmp_path}/b_s*", "--out", str(out)]
    assert training_cost.main(argv) == 0
    rec = json.loads((out / "training_cost.json").read_text())
    a, b = rec["configs"]["a"], rec["configs"]["b"]
    assert a["env_steps_per_cpu_s"] == 6000 and a["ratio_cpu"] == 1.0  # median of two seeds
    assert b["ratio_cpu"] == pytest.approx(15000 / 6000) and b["ratio_wall"] == pytest.approx(3.6)
    assert a["final_return_mean"] == pytest.approx(-105) and a["final_return_std"] > 0
    assert b["eval_return_mean"] == pytest.approx([-205, -175])
    assert a["reached_law"] == 1 and b["reached_law"] == 0
    assert rec["law_eval_return"] == -90.0
    assert (out / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"


def test_a_run_without_evaluations_is_a_usage_error(tmp_path, capsys):
    (tmp_path / "r_s0").mkdir()
    with pytest.raises(SystemExit) as err:
        training_cost.main(["--runs", f"r={tmp_path}/r_s*", "--out", str(tmp_path / "o")])
    assert err.value.code == 2
    assert "has no eval/evaluations.npz" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # nothing written
    with pytest.raises(SystemExit):
        training_cost.main(["--runs", "no-equals-sign"])


def test_suite_change_against_the_law_and_the_better_law_per_condition(tmp_path):
    from experiments.learning_summary import suite_vs_law

    rows = ["condition,description,controller,mean_rms,worst_rms,change_vs_best_passive_pct,"
            "n_worse_than_none,failed"]  # fmt: skip
    table = {"a": (1.0, 2.0, 0.9), "b": (1.0, 0.5, 1.1)}  # law, other law, policy
    for c, (law, other, pol) in table.items():
        for name, v in (("law", law), ("other", other), ("pol", pol)):
            rows.append(f"{c},{c},{name},{v},{v},0,0,0")
    path = tmp_path / "suite.csv"
    path.write_text("\n".join(rows) + "\n")
    out = suite_vs_law(path, "pol", ("law", "other"))
    vs_law, vs_better = out["vs law"], out["vs the better of law / other"]
    assert vs_law["per_condition_pct"] == pytest.approx({"a": -10.0, "b": 10.0})
    assert vs_better["per_condition_pct"] == pytest.approx({"a": -10.0, "b": 120.0})
    assert vs_law["mean_pct"] == pytest.approx(0.0) and vs_better["worst"] == "b"
    assert vs_law["better_in"] == 1 and vs_law["ci_pct"][0] <= 0 <= vs_law["ci_pct"][1]
