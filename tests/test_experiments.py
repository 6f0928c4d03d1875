"""Experiment scripts: each runs headless with --quick and writes finite outputs.

Plus the shared pieces they rely on (argument parsing, sweeps, the
Poincare / Lyapunov / 0-1 classification), checked against closed forms and
invariants, and the committed results/ checked for the same properties.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib
import json
import math
import os
import shlex

import numpy as np
import pytest

from experiments import _common, run_all
from experiments._dynamics import (
    base_frequencies,
    distinct_points,
    largest_lyapunov,
    poincare_section,
    section_period,
    spectrum,
    zero_one_test,
)
from vivenv import Simulator, SystemParams
from vivenv.sweep import continuation, continuation_up_down, parallel_map, steady_batch, up_down

EXPERIMENTS = run_all.EXPERIMENTS


def csv_problems(path, allowed_empty=()) -> list[str]:
    """Non-finite cells, and empty cells outside ``allowed_empty``, of one CSV.

    Labels (cells that are not numbers) are fine. ``allowed_empty`` is an
    experiment's ``EMPTY_COLUMNS`` entry for the file: the columns that are
    legitimately empty (a number that does not exist, e.g. one the seed
    does not print). A file without rows or without any number is a problem.
    """
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return [f"{path.name}: no rows"]
    problems, numbers = [], 0
    for i, row in enumerate(rows):
        for col, cell in row.items():
            if cell is None or cell == "":  # None: a short row
                if col not in allowed_empty:
                    problems.append(f"{path.name} row {i} {col}: empty")
                continue
            try:
                value = float(cell)
            except ValueError:
                continue  # a label
            numbers += 1
            if not math.isfinite(value):
                problems.append(f"{path.name} row {i} {col}: {cell}")
    return problems + ([] if numbers else [f"{path.name}: no numbers"])


def nonfinite(value, where: str = "results") -> list[str]:
    """Where a JSON tree holds None or a non-finite number."""
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in nonfinite(v, f"{where}.{k}")]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in nonfinite(v, f"{where}[{i}]")]
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return [f"{where}: {value}"]
    return []


def absolute_paths(value) -> list[str]:
    """Strings of a JSON tree that are absolute paths."""
    if isinstance(value, dict):
        return [p for v in value.values() for p in absolute_paths(v)]
    if isinstance(value, list):
        return [p for v in value for p in absolute_paths(v)]
    return [value] if isinstance(value, str) and os.path.isabs(value) else []


def output_problems(name: str, folder) -> list[str]:
    """Every check on one experiment's output folder (CSV cells, params.json)."""
    module = importlib.import_module(f"experiments.{name}")
    empty = getattr(module, "EMPTY_COLUMNS", {})
    problems = [
        p
        for path in sorted(folder.glob("*.csv"))
        for p in csv_problems(path, empty.get(path.name, ()))
    ]
    meta = json.loads((folder / "params.json").read_text())
    problems += nonfinite(meta["results"]) + ([] if meta["results"] else ["results: empty"])
    # The recorded command reproduces the recorded arguments.
    argv = shlex.split(meta["command"])
    assert argv[:3] == ["python", "-m", f"experiments.{name}"], meta["command"]
    args = _common.parse_args(module.Args, argv[3:])
    if json.loads(json.dumps(dataclasses.asdict(args))) != meta["args"]:
        problems.append(f"command {meta['command']!r} does not give args {meta['args']}")
    return problems


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_quick_run_writes_finite_outputs(name, tmp_path):
    module = importlib.import_module(f"experiments.{name}")
    out = tmp_path / name
    run = module.main(["--quick", "--out", str(out)])
    assert run.out == out
    pngs, csvs = sorted(out.glob("*.png")), sorted(out.glob("*.csv"))
    assert pngs and csvs
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert output_problems(name, out) == []
    meta = json.loads((out / "params.json").read_text())
    assert meta["args"]["quick"] is True
    assert meta["command"] == f"python -m experiments.{name} --quick --out {shlex.quote(str(out))}"
    assert meta["wall_time_s"] >= 0
    assert set(meta["files"]) <= {p.name for p in out.iterdir()}


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_committed_results_are_finite_and_portable(name):
    folder = _common.RESULTS / name
    if not (folder / "params.json").is_file():
        pytest.skip(f"no committed results for {name}")
    assert output_problems(name, folder) == []
    meta = json.loads((folder / "params.json").read_text())
    assert absolute_paths(meta) == [], "committed params.json must not hold absolute paths"
    assert meta["args"]["quick"] is False


def test_the_checks_catch_a_planted_nan(tmp_path):
    run = _common.Run("planted", _common.ExperimentArgs(out=str(tmp_path)))
    run.csv(
        "x.csv", [{"a": 1.0, "b": float("nan"), "c": "label"}, {"a": None, "b": np.inf, "c": "x"}]
    )
    run.results = {"ok": 1.0, "deep": {"list": [0.5, float("nan")]}, "missing": None}
    run.finish()
    lines = (tmp_path / "x.csv").read_text().splitlines()
    assert lines[1:] == ["1,nan,label", ",inf,x"]  # written literally, None as an empty cell
    assert csv_problems(tmp_path / "x.csv") == [
        "x.csv row 0 b: nan",
        "x.csv row 1 a: empty",
        "x.csv row 1 b: inf",
    ]
    assert csv_problems(tmp_path / "x.csv", allowed_empty=("a",)) == [
        "x.csv row 0 b: nan",
        "x.csv row 1 b: inf",
    ]
    results = json.loads((tmp_path / "params.json").read_text())["results"]
    assert nonfinite(results) == ["results.deep.list[1]: nan", "results.missing: None"]


# ------------------------------------------------------------ argument parsing
def test_quick_overrides_apply_but_explicit_options_win():
    from experiments.fig6_frequency_response import Args

    a = _common.parse_args(Args, ["--quick"])
    assert a.n_points == Args.QUICK["n_points"] and a.quick
    b = _common.parse_args(Args, ["--quick", "--n-points", "7", "--betas", "0", "0.5"])
    assert b.n_points == 7 and b.betas == (0.0, 0.5)
    assert _common.parse_args(Args, []).n_points == Args().n_points


def test_command_is_rebuilt_from_the_parsed_arguments():
    from experiments.fig6_frequency_response import Args

    a = _common.parse_args(Args, ["--quick", "--n-points", "7", "--betas", "0", "0.5"])
    cmd = _common.command("fig6_frequency_response", a)
    assert (
        cmd == "python -m experiments.fig6_frequency_response --quick --betas 0.0 0.5 --n-points 7"
    )
    assert _common.parse_args(Args, shlex.split(cmd)[3:]) == a
    # QUICK values are implied by --quick; defaults are left out.
    assert (
        _common.command("x", _common.parse_args(Args, ["--quick"]))
        == "python -m experiments.x --quick"
    )
    assert _common.command("x", Args()) == "python -m experiments.x"


def test_system_record_stores_the_resolved_gamma():
    p = SystemParams()
    assert p.gamma is None
    assert _common.system_record(p)["gamma"] == pytest.approx(p.mu * p.r) == p.gamma_value
    assert _common.system_record(p.replace(gamma=0.25))["gamma"] == 0.25


def test_default_output_folders(tmp_path, monkeypatch):
    from experiments.fig6_frequency_response import Args

    # without --out a run goes to the untracked runs/ folder, never over the committed results
    assert _common.OUTPUTS == _common.REPO_ROOT / "runs" / "experiments"
    assert _common.OUTPUTS.relative_to(_common.REPO_ROOT).parts[0] == "runs"
    monkeypatch.setattr(_common, "OUTPUTS", tmp_path / "runs")
    assert _common.Run("x", Args()).out == tmp_path / "runs" / "x"
    assert _common.Run("x", Args(quick=True)).out == tmp_path / "runs" / "quick" / "x"
    assert _common.Run("x", Args(out=str(tmp_path / "o"))).out == tmp_path / "o"
    assert Args(quick=True).n_workers() == 1  # quick runs stay in-process
    assert Args(workers=3).n_workers() == 3


# ------------------------------------------------------------------- sweeps
def _square(x: int) -> int:
    return x * x


def test_parallel_map_keeps_order_and_checks_workers():
    assert parallel_map(_square, range(5), workers=2) == [0, 1, 4, 9, 16]
    assert parallel_map(_square, [3], workers=1) == [9]
    with pytest.raises(ValueError, match="workers must be an int >= 1, got 0"):
        parallel_map(_square, [1, 2], workers=0)


def test_up_down_sweeps_are_mirror_images():
    up, down = up_down([3.0, 1.0, 2.0])
    assert np.array_equal(up, [1.0, 2.0, 3.0]) and np.array_equal(down, [3.0, 2.0, 1.0])


def test_batched_rows_match_single_runs():
    p = SystemParams(n_modes=3, n_wake=4)
    speeds = [0.8, 1.1]
    res = steady_batch(p, speeds, duration=2.0, measure=1.0)
    for i, u in enumerate(speeds):
        sim = Simulator(p)
        x = sim.initial_state()
        sim.advance(x, int(round(1.0 / sim.dt)), u)
        stats = sim.advance(x, int(round(1.0 / sim.dt)), u)
        assert res.peak[i] == pytest.approx(stats[1], rel=1e-12)
        assert np.allclose(res.states[i], x, rtol=1e-12, atol=1e-14)


def test_steady_batch_rejects_bad_window():
    with pytest.raises(ValueError, match="measure must lie in"):
        steady_batch(SystemParams(n_modes=2, n_wake=2), [1.0], duration=1.0, measure=2.0)


def test_continuation_carries_the_state():
    # Two points at the same speed are one run split in two (to 1e-9: the
    # kernel refreshes its frozen blocks at the start of every call).
    p = SystemParams(n_modes=3, n_wake=4)
    res = continuation(p, [1.0, 1.0], settle=0.5, measure=0.5, sample_every=1)
    sim = Simulator(p)
    x = sim.initial_state()
    sim.advance(x, int(round(2.0 / sim.dt)), 1.0)
    assert np.allclose(res.states[-1], x, rtol=1e-9, atol=1e-12)


def test_down_sweep_starts_where_the_up_sweep_ended():
    # At one speed, up then down is one run split in two: the state is carried
    # through the turning point (to 1e-9, as above).
    p = SystemParams(n_modes=3, n_wake=4)
    up, down = continuation_up_down(p, [1.0], settle=0.5, measure=0.5, sample_every=1)
    sim = Simulator(p)
    x = sim.initial_state()
    sim.advance(x, int(round(1.0 / sim.dt)), 1.0)
    assert np.allclose(up.states[-1], x, rtol=1e-9, atol=1e-12)
    sim.advance(x, int(round(1.0 / sim.dt)), 1.0)
    assert np.allclose(down.states[-1], x, rtol=1e-9, atol=1e-12)
    # With several speeds the down sweep visits them in reverse.
    up, down = continuation_up_down(p, [1.2, 0.8], settle=0.2, measure=0.2)
    assert np.array_equal(up.speeds, [0.8, 1.2]) and np.array_equal(down.speeds, [1.2, 0.8])


def test_hysteresis_ranges_marks_where_branches_differ():
    from experiments.fig6_frequency_response import hysteresis_ranges

    om = np.arange(7.0)
    up = np.array([1e-4, 1.0, 2.0, 2.0, 1.0, 1.0, 1.0])
    down = np.array([3e-4, 1.0, 1.0, 1.0, 1.0, 1.0, 1.5])
    # The first point differs but is below the floor; the last one is a range of one.
    assert hysteresis_ranges(om, up, down) == [(2.0, 3.0), (6.0, 6.0)]


# ---------------------------------------------------------- classification
def test_section_of_a_harmonic_is_one_point():
    t = np.arange(0.0, 60.0, 0.01)
    w = 9.7
    eta, eta_dot, q = np.cos(w * t), -w * np.sin(w * t), 2.0 * np.cos(w * t + 1.0)
    sec = poincare_section(t, eta, eta_dot, q)
    assert len(sec.t) == pytest.approx(60.0 * w / (2 * math.pi), abs=1)
    assert np.allclose(sec.eta, 1.0, atol=1e-5)
    assert np.allclose(np.diff(sec.t), 2 * math.pi / w, atol=1e-5)
    assert distinct_points(np.c_[sec.eta, sec.q], 1e-3) == 1


def test_section_of_a_two_frequency_signal_is_not_finite():
    t = np.arange(0.0, 200.0, 0.01)
    w1, w2 = 9.7, 9.7 * (math.sqrt(5) - 1) / 2  # incommensurate
    eta = np.cos(w1 * t) + 0.3 * np.cos(w2 * t)
    eta_dot = -w1 * np.sin(w1 * t) - 0.3 * w2 * np.sin(w2 * t)
    sec = poincare_section(t, eta, eta_dot, np.sin(w2 * t))
    assert distinct_points(np.c_[sec.eta, sec.q], 1e-3) > 0.9 * len(sec.t)


def test_spectrum_peak_at_the_signal_frequency():
    t = np.arange(0.0, 100.0, 0.01)
    w = 2 * math.pi * 111 / 100  # on a frequency bin: no scalloping loss
    om, amp = spectrum(t, 0.5 * np.sin(w * t))
    assert om[np.argmax(amp)] == pytest.approx(w, abs=1e-9)
    assert amp.max() == pytest.approx(0.5, rel=1e-3)


def test_lyapunov_of_a_limit_cycle_is_zero():
    # An autonomous flow on a periodic orbit has largest exponent 0 (the
    # phase direction); at lock-in the beam-wake system settles on one.
    p = SystemParams(absorber="none", n_modes=3, n_wake=4)
    sim = Simulator(p)
    x = sim.initial_state()
    u = p.lock_in_speed
    sim.advance(x, int(round(150.0 / sim.dt)), u)
    lle, growth = largest_lyapunov(sim, x, u, duration=100.0, renorm=1.0)
    assert growth.shape == (100, 2)
    assert abs(lle) < 1e-3 * p.omega_1


def test_zero_one_test_separates_regular_from_chaotic():
    n = np.arange(3000)
    golden = (math.sqrt(5) - 1) / 2
    assert abs(zero_one_test(np.cos(0.7 * n))) < 0.1  # periodic
    assert abs(zero_one_test(np.cos(0.7 * n) + 0.5 * np.cos(0.7 * golden * n))) < 0.1  # torus
    x = np.empty(3500)
    x[0] = 0.3
    for i in range(1, len(x)):
        x[i] = 4.0 * x[i - 1] * (1.0 - x[i - 1])  # logistic map, fully chaotic
    assert zero_one_test(x[500:]) > 0.9
    with pytest.raises(ValueError, match="at least 100 values, got 99"):
        zero_one_test(np.ones(99))


def test_section_period_finds_the_repeat_and_rejects_a_torus():
    n = np.arange(400)
    cycle = np.c_[np.tile([1.0, 2.0, 3.0], 134)[:400], np.tile([5.0, 4.0, 6.0], 134)[:400]]
    assert section_period(cycle + 1e-7 * np.sin(n)[:, None], 1e-3, 8) == 3
    torus = np.c_[2.0 + np.cos(2 * math.pi * 0.0825 * n), 2.0 + np.sin(2 * math.pi * 0.0825 * n)]
    assert section_period(torus, 2e-3, 32) is None


def test_base_frequencies_of_a_two_frequency_signal():
    t = np.arange(0.0, 400.0, 0.01)
    w1, w2 = 10.05, 10.88
    f1, f2 = base_frequencies(*spectrum(t, np.cos(w1 * t) + 0.005 * np.cos(w2 * t)))
    assert f1 == pytest.approx(w1, abs=2e-3) and f2 == pytest.approx(w2, abs=2e-3)
    # Harmonics of the first are not a second frequency.
    f1, f2 = base_frequencies(*spectrum(t, np.cos(w1 * t) + 0.1 * np.cos(3 * w1 * t)))
    assert f1 == pytest.approx(w1, abs=2e-3) and f2 is None


def test_classify_rule():
    from experiments.fig7_9_dynamics import K_CHAOS, K_REGULAR, LLE_CHAOS, classify

    assert classify(0.0, None, 1) == "periodic (period 1)"
    assert classify(0.0, 0.5 * K_REGULAR, None) == "quasi-periodic"
    assert classify(2 * LLE_CHAOS, 0.5 * (1 + K_CHAOS), None) == "chaotic"
    # The exponent and the 0-1 test must agree.
    assert classify(2 * LLE_CHAOS, 0.5 * K_REGULAR, None) == "undetermined"
    assert classify(0.0, 0.5, None) == "undetermined"


def test_symmetric_frequencies_drop_antisymmetric_modes():
    from experiments.table1_frequencies import exact, galerkin, symmetric

    bare = np.array([math.pi**2, 4 * math.pi**2, 9 * math.pi**2])
    assert np.allclose(symmetric(bare, 2), [math.pi**2, 9 * math.pi**2])
    # The Galerkin frequencies converge to the exact characteristic roots.
    assert np.allclose(galerkin(100.0, 0.2, 30), exact(100.0, 0.2), rtol=1e-4)


def test_table1_markdown_has_every_column_and_gamma_is_resolved(tmp_path):
    from experiments import table1_frequencies as t1
    from vivenv import preset

    t1.main(["--quick", "--out", str(tmp_path)])
    head = (tmp_path / "table1.md").read_text().splitlines()[0]
    for col in ("N=10", "N=30", "exact", "seed Present", "seed Ref.", "err N=10 %", "err N=30 %",
                "err seed Present %", "err seed Ref. %"):  # fmt: skip
        assert f"| {col} |" in head
    system = json.loads((tmp_path / "params.json").read_text())["params"]["system"]
    assert system["gamma"] == pytest.approx(preset("in-vacuo", c=0.0).gamma_value)


def test_run_all_passes_options_through(tmp_path):
    # --out is the root: each experiment writes ROOT/<name>; the other options go to every script
    walls = run_all.main(["--only", "table1_frequencies", "--quick", "--out", str(tmp_path)])
    assert set(walls) == {"table1_frequencies"}
    out = tmp_path / "table1_frequencies"
    assert (out / "table1.csv").is_file()
    # The recorded command is the script's, not run_all's argv.
    meta = json.loads((out / "params.json").read_text())
    assert meta["args"]["quick"] is True
    assert meta["command"] == f"python -m experiments.table1_frequencies --quick --out {out}"


def test_passive_vs_adaptive_reads_the_evaluation_json(tmp_path):
    from experiments import passive_vs_adaptive

    report = {
        "controllers": {
            name: {"mean_rms": rms, "rows": [{"u": u, "rms": rms, "peak": 2 * rms, "stroke": 0.0}
                                             for u in (0.9, 1.1)]}
            for name, rms in (("none", 0.02), ("best-passive", 0.01), ("runs/ppo_s0", 0.005))
        }
    }  # fmt: skip
    path = tmp_path / "evaluation.json"
    path.write_text(json.dumps(report))
    run = passive_vs_adaptive.main(["--json", str(path), "--out", str(tmp_path / "o")])
    assert run.results["ppo_s0"]["reduction_vs_none_pct"] == pytest.approx(75.0)
    assert (tmp_path / "o" / "passive_vs_adaptive.png").is_file()
    assert run.params["source"] == str(path)  # outside the repository: as given
    with pytest.raises(ValueError, match="json: no such file 'missing.json'"):
        passive_vs_adaptive.main(["--json", "missing.json", "--out", str(tmp_path / "p")])


def test_passive_vs_adaptive_quick_rolls_out_instead_of_reading_the_committed_json(tmp_path):
    from experiments import passive_vs_adaptive

    run = passive_vs_adaptive.main(["--quick", "--out", str(tmp_path)])
    assert run.params["source"] == "own rollout (no evaluation JSON), quick smoke test"
    assert run.params["settings"]["speeds"] == [0.9, 1.1]
    assert set(run.results) >= {"none", "passive"}
    # A file inside the repository is recorded relative to its root.
    assert passive_vs_adaptive._source(_common.REPO_ROOT / "results" / "x.json") == "results/x.json"


# ------------------------------------------------------------ uncertainty
def test_uncertainty_float32_path_is_sb3s_predict_and_float64_differs_only_slightly():
    from agents.control.policy import PolicyController
    from agents.evaluation.lineup import COMMITTED_POLICIES
    from experiments.uncertainty import Float64Policy

    rng = np.random.default_rng(0)
    for run_dir in COMMITTED_POLICIES:
        pc = PolicyController.load(run_dir)
        if type(pc) is not PolicyController:  # residual policies: not measured in float64
            continue
        n = int(np.prod(pc.model.observation_space.shape))
        obs = (rng.standard_normal((64, n)) * 0.5).astype(np.float32)
        ref, _ = pc.predict(obs)
        f32, _ = Float64Policy(pc, np.float32).predict(obs)
        f64, _ = Float64Policy(pc).predict(obs)
        assert f32.dtype == np.float32 and f64.dtype == np.float64
        assert np.array_equal(f32, ref), run_dir.name  # the same arithmetic, bit for bit
        assert np.allclose(f64, ref, rtol=0, atol=1e-5) and not np.array_equal(f64, ref)


def test_uncertainty_state_perturbation_is_small_seeded_and_after_the_warmup():
    from agents import registry
    from experiments.uncertainty import Perturbed
    from vivenv.vector import BeamTMDVecEnv

    states = []
    for seed in (3, 3, 4):
        venv = BeamTMDVecEnv(2, seed=0, flow_speed=[1.0, 1.2], warmup=1.0)
        obs = venv.reset()
        before = [venv.get_state(i)["x"] for i in range(2)]
        c = Perturbed(registry.make_controller("den-hartog"), 1e-9, seed).bind(venv)
        c.predict(obs)
        after = [venv.get_state(i)["x"] for i in range(2)]
        c.predict(obs)  # once only
        assert all(np.array_equal(a, venv.get_state(i)["x"]) for i, a in enumerate(after))
        pairs = zip(after, before, strict=True)
        rel = np.concatenate([(a - b)[b != 0] / b[b != 0] for a, b in pairs])
        assert 0 < np.abs(rel).max() < 1e-8
        states.append(np.concatenate(after))
        venv.close()
    assert np.array_equal(states[0], states[1]) and not np.array_equal(states[0], states[2])


def test_uncertainty_digits_follow_the_uncertainty():
    from experiments.uncertainty import digits, round_sig

    assert digits(0.00493, 2.5e-5) == 3 and round_sig(0.0049312, 3) == 0.00493
    assert digits(0.00493, 0.0003) == 2 and digits(0.00493, 0.004) == 1
    assert digits(0.00493, 0.04) == 1  # never fewer than one digit
    assert digits(1.0, 0.0) == 15 and digits(math.inf, 1e-3) == 0
