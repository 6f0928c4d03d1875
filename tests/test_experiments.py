"""Experiment scripts: each runs headless with --quick and writes finite outputs.

Plus the shared pieces they rely on (argument parsing, sweeps, the
Poincare / Lyapunov classification), checked against closed forms and
invariants.
"""

from __future__ import annotations

import csv
import importlib
import json
import math

import numpy as np
import pytest

from experiments import _common, run_all
from experiments._dynamics import distinct_points, largest_lyapunov, poincare_section, spectrum
from vivenv import Simulator, SystemParams
from vivenv.sweep import continuation, parallel_map, steady_batch, up_down

EXPERIMENTS = run_all.EXPERIMENTS


def _numeric_cells(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows, f"{path} has no rows"
    values = []
    for row in rows:
        for cell in row.values():
            try:
                values.append(float(cell))
            except (TypeError, ValueError):
                pass  # labels and empty cells (missing seed values)
    return np.array(values)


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
    for path in csvs:
        values = _numeric_cells(path)
        assert values.size and np.all(np.isfinite(values)), path
    meta = json.loads((out / "params.json").read_text())
    assert meta["args"]["quick"] is True
    assert meta["wall_time_s"] >= 0 and meta["results"]
    assert set(meta["files"]) <= {p.name for p in out.iterdir()}


# ------------------------------------------------------------ argument parsing
def test_quick_overrides_apply_but_explicit_options_win():
    from experiments.fig6_frequency_response import Args

    a = _common.parse_args(Args, ["--quick"])
    assert a.n_points == Args.QUICK["n_points"] and a.quick
    b = _common.parse_args(Args, ["--quick", "--n-points", "7", "--betas", "0", "0.5"])
    assert b.n_points == 7 and b.betas == (0.0, 0.5)
    assert _common.parse_args(Args, []).n_points == Args().n_points


def test_default_output_folders(tmp_path, monkeypatch):
    from experiments.fig6_frequency_response import Args

    monkeypatch.setattr(_common, "RESULTS", tmp_path / "results")
    assert _common.Run("x", Args()).out == tmp_path / "results" / "x"
    assert _common.Run("x", Args(quick=True)).out == tmp_path / "results" / "quick" / "x"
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


def test_classify_rule():
    from experiments.fig7_9_dynamics import LLE_CHAOS, MAX_PERIOD, classify

    assert classify(0.0, 1) == "periodic (period 1)"
    assert classify(0.0, MAX_PERIOD + 1) == "quasi-periodic"
    assert classify(2 * LLE_CHAOS, 1) == "chaotic"


def test_symmetric_frequencies_drop_antisymmetric_modes():
    from experiments.table1_frequencies import exact, galerkin, symmetric

    bare = np.array([math.pi**2, 4 * math.pi**2, 9 * math.pi**2])
    assert np.allclose(symmetric(bare, 2), [math.pi**2, 9 * math.pi**2])
    # The Galerkin frequencies converge to the exact characteristic roots.
    assert np.allclose(galerkin(100.0, 0.2, 30), exact(100.0, 0.2), rtol=1e-4)


def test_run_all_passes_options_through(tmp_path):
    walls = run_all.main(["--only", "table1_frequencies", "--quick", "--out", str(tmp_path)])
    assert set(walls) == {"table1_frequencies"}
    assert (tmp_path / "table1.csv").is_file()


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
    with pytest.raises(ValueError, match="json: no such file 'missing.json'"):
        passive_vs_adaptive.main(["--json", "missing.json", "--out", str(tmp_path / "p")])
