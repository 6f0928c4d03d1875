"""Replay of a measured MR-damper record (``vivenv.physics.mr_replay``).

The replay is checked against an independent integration of the same
equations (the modified Bouc-Wen model written out again here, from
``docs/model.md`` 9.1, and integrated by ``scipy.integrate.solve_ivp``, LSODA
at rtol 1e-10) along the same stroke (the cubic Hermite interpolant of the
samples) and command (held, or held and switched inside an interval when it
acts late), on the 600-sample excerpt of the shared record that ships with
the tests. The full record is used where present (``../shared``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vivenv.physics import mr_replay as R
from vivenv.physics.mr_params import SPENCER_1997

HERE = Path(__file__).resolve().parent
EXCERPT = HERE / "data" / "mr_excerpt.csv"
ASYM = SPENCER_1997.replace(eta_fall=60.0, eta=300.0, beta=0.4 * SPENCER_1997.gamma)


def rates(s, x, xd, v, p):
    """The modified Bouc-Wen equations (Spencer et al. 1997), written out independently."""
    z, y, u = s
    alpha, c0, c1 = p.alpha_a + p.alpha_b * u, p.c0a + p.c0b * u, p.c1a + p.c1b * u
    yd = (alpha * z + c0 * xd + p.k0 * (x - y)) / (c0 + c1)
    d = xd - yd
    zd = -p.gamma * abs(d) * z * abs(z) ** (p.n - 1) - p.beta * d * abs(z) ** p.n + p.A * d
    eta = p.eta if (p.eta_fall is None or v >= u) else p.eta_fall
    return [zd, yd, -eta * (u - v)], c1 * yd + p.k1 * (x - p.x0)


def cubic(t0, t1, x0, d0, x1, d1):
    """The Hermite cubic through ``(x0, d0)``, ``(x1, d1)`` as a numpy polynomial in time."""
    h = t1 - t0
    a = np.linalg.solve([[1, 0, 0, 0], [0, 1, 0, 0], [1, h, h * h, h**3], [0, 1, 2 * h, 3 * h * h]],
                        [x0, d0, x1, d1])  # fmt: skip
    poly = np.polynomial.Polynomial(a)
    return lambda t: (poly(t - t0), poly.deriv()(t - t0))


def reference(rec, p, delay=0.0):
    """Force at the samples by solve_ivp, interval by interval (command acting ``delay`` late)."""
    s = [0.0, rec.x[0], rec.v[0]]
    force = [rates(s, rec.x[0], rec.xd[0], rec.v[0], p)[1]]
    changes = rec.t[1:] + delay  # the command's value v[k] acts from t[k] + delay
    for i in range(rec.t.size - 1):
        path = cubic(rec.t[i], rec.t[i + 1], rec.x[i], rec.xd[i], rec.x[i + 1], rec.xd[i + 1])
        cuts = [rec.t[i], *[c for c in changes if rec.t[i] < c < rec.t[i + 1]], rec.t[i + 1]]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            k = max(np.searchsorted(rec.t, a - delay + 1e-12, side="right") - 1, 0)

            def rhs(t, st, k=k, path=path):
                x, xd = path(t)
                return rates(st, x, xd, rec.v[k], p)[0]

            sol = solve_ivp(rhs, (a, b), s, method="LSODA", rtol=1e-10,
                            atol=[1e-12, 1e-13, 1e-12])  # fmt: skip
            assert sol.success
            s = sol.y[:, -1]
        force.append(rates(s, rec.x[i + 1], rec.xd[i + 1], rec.v[i + 1], p)[1])
    return np.array(force)


@pytest.fixture(scope="module")
def excerpt():
    return R.read_record(EXCERPT).rows(0, 320)  # 0.106 s


@pytest.mark.parametrize("params", [SPENCER_1997, ASYM], ids=["bouc-wen", "bouc-wen-asym"])
def test_replay_matches_an_independent_integration(excerpt, params):
    got = R.replay(params, excerpt)
    want = reference(excerpt, params)
    rms = math.sqrt(np.mean(want**2))
    # RK4 at the replay's sub-steps: within 0.15-0.3 % of the RMS force at a
    # velocity reversal under full command, 2-3e-4 in RMS (mr_replay's docstring)
    assert np.max(np.abs(got - want)) < 4e-3 * rms
    assert math.sqrt(np.mean((got - want) ** 2)) < 5e-4 * rms
    # and it converges: four times the sub-steps, ten times closer
    counts = 4 * R.substep_counts(params, excerpt.t, excerpt.xd)
    finer = R.replay(params, excerpt, counts=counts)
    assert np.max(np.abs(finer - want)) < 0.1 * np.max(np.abs(got - want))
    # and the force is the record's kind of force (not a trivially small one)
    assert 200.0 < rms < 2000.0


def test_a_late_command_matches_the_reference_with_the_switch_inside_intervals(excerpt):
    delay = 0.37 * float(np.mean(np.diff(excerpt.t)))  # inside every interval
    got = R.replay(SPENCER_1997, excerpt, command_lag=delay)
    want = reference(excerpt, SPENCER_1997, delay)
    assert np.max(np.abs(got - want)) < 4e-3 * math.sqrt(np.mean(want**2))
    assert np.max(np.abs(got - R.replay(SPENCER_1997, excerpt))) > 10.0  # the delay matters


def test_command_schedule_is_the_zero_order_hold_without_delay():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    v = np.array([0.0, 2.0, 2.0, 0.0])
    va, vb, split = R.command_schedule(t, v)
    assert va.tolist() == [0.0, 2.0, 2.0] and split.tolist() == [1.0, 1.0, 1.0]
    va, vb, split = R.command_schedule(t, v, 0.0025)
    # interval 1 switches to 2 V 0.0025 in; interval 2 "switches" to the 2 V of sample 2
    assert va.tolist() == [0.0, 0.0, 2.0] and vb.tolist() == [0.0, 2.0, 2.0]
    np.testing.assert_allclose(split, [1.0, 0.0025, 0.0025], rtol=1e-12)


def test_shifted_reads_the_stroke_later_by_interpolation(excerpt):
    lag = 0.5 * (excerpt.t[1] - excerpt.t[0])
    moved = R.shifted(excerpt, lag)
    assert moved.t[0] >= excerpt.t[0] + lag and moved.t[-1] <= excerpt.t[-1] - lag
    np.testing.assert_allclose(moved.x, np.interp(moved.t + lag, excerpt.t, excerpt.x))
    np.testing.assert_array_equal(moved.f, excerpt.f[np.isin(excerpt.t, moved.t)])
    assert R.shifted(excerpt, 0.0) is excerpt


def test_score_of_a_scaled_force():
    f = np.sin(np.linspace(0.0, 20.0, 1001)) * 100.0
    s = R.score(1.1 * f, f)
    assert s["nrmse"] == pytest.approx(0.1) and s["correlation"] == pytest.approx(1.0)
    assert s["peak_error_N"] == pytest.approx(10.0, rel=1e-4) and s["samples"] == 1001


def test_rounded_time_stamps_go_on_the_even_grid(excerpt):
    stamps = np.round(excerpt.t, 4)  # written with 0.1 ms resolution: 0.3 / 0.4 ms steps
    rec = dataclasses.replace(excerpt, t=stamps, time_source="stamps")
    even = R.uniform_time(rec)
    assert even.time_source == "uniform" and np.ptp(np.diff(even.t)) < 1e-12
    assert even.t[0] == stamps[0] and even.t[-1] == stamps[-1]
    assert R.uniform_time(rec, "stamps") is rec
    jitter = stamps.copy()
    jitter[5] += 0.6 * (stamps[6] - stamps[5])  # far off the grid: a real irregular record
    assert R.uniform_time(dataclasses.replace(rec, t=jitter)).time_source == "stamps"


def test_velocity_from_the_displacement_when_the_record_has_none(tmp_path):
    path = tmp_path / "novel.csv"
    t = np.linspace(0.0, 0.2, 401)
    x = 0.5 * np.sin(40.0 * t)  # cm
    np.savetxt(path, np.column_stack([t, x, np.full_like(t, 1.0), 10.0 * x]), delimiter=",",
               header="time_s,displacement_cm,command_V,force_N", comments="")  # fmt: skip
    rec = R.read_record(path, columns={"velocity": None})
    assert rec.velocity_source == "gradient"
    np.testing.assert_allclose(rec.xd[1:-1], 0.2 * np.cos(40.0 * t[1:-1]), rtol=2e-3, atol=1e-5)


def test_the_published_damper_on_the_full_record():
    """The issue's independent check: NRMSE about 0.25 (correlation about 0.97)."""
    from experiments.mr_replay import find_record

    full = find_record()
    if full is None:
        pytest.skip("the shared record is not beside the repository (../shared) nor in "
                    "$VIVENV_MR_RECORD")  # fmt: skip
    rec = R.read_record(full)
    assert rec.t.size == 74068 and rec.time_source == "uniform"
    f = R.replay(SPENCER_1997, rec)
    s = R.score(f[rec.t >= 0.5], rec.f[rec.t >= 0.5])
    assert 0.23 < s["nrmse"] < 0.26 and s["correlation"] == pytest.approx(0.97, abs=0.01)
