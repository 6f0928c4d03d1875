"""The MR damper (modified Bouc-Wen, Spencer et al. 1997): model, integrator, scaling, CLI.

References are the paper's table (units converted), an independent
high-accuracy integration (``solve_ivp``), closed forms (the command filter,
the model's odd symmetry) and invariants (passivity, monotone energy, the
similitude of the scaling), never a stored output of this code. Public
copies of the paper's figures could not be read for the peak forces, so the
loops are checked against the independent integration, not against
digitised experimental loops (``docs/model.md`` section 9.2).
"""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest

from vivenv.cli import main
from vivenv.physics import mr_damper as mr
from vivenv.physics.mr_damper import (
    SPENCER_1997,
    SPENCER_TEST_AMPLITUDE,
    SPENCER_TEST_VOLTAGES,
    MRDamperParams,
    mr_rates,
    simulate_sinusoid,
)
from vivenv.physics.mr_scaling import dimensionless_mr

P = SPENCER_1997
X_TEST = SPENCER_TEST_AMPLITUDE
W_TEST = 2.0 * math.pi * mr.SPENCER_TEST_FREQUENCY_HZ


def reference(params, amplitude, omega, v, **kw):
    """LSODA at rtol 1e-10: agrees with Radau at 1e-11 to 2e-9 of the peak force."""
    return simulate_sinusoid(params, amplitude, omega, v, method="LSODA", rtol=1e-10, **kw)


def test_published_table_converted_to_si():
    # Spencer et al. (1997), Table 1, in N, cm, s, V
    table_cm = dict(c0a=21.0, c0b=3.50, k0=46.9, c1a=283.0, c1b=2.95, k1=5.00,
                    alpha_a=140.0, alpha_b=695.0)  # fmt: skip
    for name, value in table_cm.items():
        assert getattr(P, name) == pytest.approx(value * 100.0)  # per cm -> per m
    assert P.x0 == pytest.approx(0.143)
    assert P.gamma == pytest.approx(363.0e4) and P.beta == pytest.approx(363.0e4)
    assert (P.A, P.n, P.eta, P.v_max) == (301.0, 2.0, 190.0, 2.25)
    assert P.time_constant == pytest.approx(1 / 190.0)
    assert P.kernel_args() == tuple(getattr(P, f) for f in mr.KERNEL_FIELDS[:-1]) + (P.eta,)


@pytest.mark.parametrize(
    "change, match",
    [(dict(c0a=-1.0), "c0a must be >= 0"), (dict(A=0.0), "A must be > 0"),
     (dict(n=0.5), r"n must lie in \[1, 20\]"), (dict(units="cgs"), "units must be one of"),
     (dict(eta=float("nan")), "eta must be finite"), (dict(c0a=0.0, c1a=0.0), "c0a \\+ c1a")],
)  # fmt: skip
def test_params_reject_bad_values(change, match):
    with pytest.raises(ValueError, match=match):
        P.replace(**change)


def test_kernel_matches_py_func_and_the_force_identity():
    rng = np.random.default_rng(0)
    for n in (2.0, 1.0, 1.7):
        args = P.replace(n=n).kernel_args()
        for _ in range(50):
            z, y, u, x, xd, v = rng.normal(0, [5e-3, 1e-2, 1.0, 1e-2, 0.3, 1.0])
            got = mr_rates(z, y, u, x, xd, v, *args)
            want = mr_rates.py_func(z, y, u, x, xd, v, *args)
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
            # F = c1 y' + k1 (x - x0) = alpha z + c0 (x' - y') + k0 (x - y) + k1 (x - x0)
            alpha, c0, _ = P.replace(n=n).coefficients(u)
            other = alpha * z + c0 * (xd - got[1]) + P.k0 * (x - y) + P.k1 * (x - P.x0)
            assert got[3] == pytest.approx(other, rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("v", SPENCER_TEST_VOLTAGES)
def test_paper_loops_match_independent_integration(v):
    """The paper's test, 1.5 cm at 2.5 Hz: RK4 at the default step against LSODA."""
    loop = simulate_sinusoid(P, X_TEST, W_TEST, v)
    ref = reference(P, X_TEST, W_TEST, v)
    assert np.max(np.abs(loop.force - ref.force)) < 1e-4 * ref.peak_force
    assert loop.energy == pytest.approx(ref.energy, rel=1e-6)
    # the published prototype: roughly 0.5-1.7 kN, growing with the voltage
    assert 400.0 < loop.peak_force < 1800.0


def test_loops_have_the_models_odd_symmetry_about_the_preload():
    """x -> -x, y -> -y, z -> -z maps the model onto itself but for k1 (x - x0).

    Half a period later the steady loop is therefore mirrored about the
    accumulator's preload ``-k1 x0``; the slow relaxation of ``y`` (rate
    ``k0 / (c0 + c1)``, 0.15 1/s) leaves a residue of about 1 N (1e-3 of the
    peak force) after 3 cycles, which decays with more cycles.
    """

    def residue(v, cycles):
        loop = simulate_sinusoid(P, X_TEST, W_TEST, v, samples=400, cycles=cycles)
        f = loop.force[:-1] + P.k1 * P.x0  # the last sample closes the loop
        assert abs(np.mean(f)) < 1.0
        return np.max(np.abs(f + np.roll(f, 200)))

    for v in (0.0, 2.25):
        r3, r20 = residue(v, 3), residue(v, 20)
        assert r3 < 2.0 and r20 < 0.5 * r3, (v, r3, r20)


def test_energy_per_cycle_grows_with_the_command():
    voltages = np.linspace(0.0, P.v_max, 7)
    for amplitude, hz in ((0.005, 2.5), (0.015, 2.5), (0.015, 1.0), (0.03, 4.0)):
        e = [simulate_sinusoid(P, amplitude, 2 * math.pi * hz, v, samples=200).energy
             for v in voltages]  # fmt: skip
        assert np.all(np.diff(e) > 0), (amplitude, hz, e)


@pytest.mark.parametrize("params", [P, dimensionless_mr().params], ids=["SI", "beam"])
def test_never_injects_energy_over_a_cycle(params):
    scale = 1.0 if params.units == "SI" else 1.0 / dimensionless_mr().length_unit
    tscale = 1.0 if params.units == "SI" else dimensionless_mr().time_unit
    for amplitude in (1e-4, 2e-3, 0.015, 0.04):
        for hz in (0.2, 2.5, 10.0):
            for v in (0.0, 0.75, 2.25):
                loop = simulate_sinusoid(params, amplitude * scale, 2 * math.pi * hz * tscale, v,
                                         samples=128)  # fmt: skip
                assert loop.energy > 0.0, (amplitude, hz, v, loop.energy)


@pytest.mark.parametrize("beta", [363.0e4, 0.0, -200.0e4, 726.0e4])
def test_power_exceeds_the_rate_of_stored_energy(beta):
    """Pointwise passivity at constant command (docs/model.md 9.3).

    ``F x' = dS/dt + D`` with ``S = k0 (x-y)**2/2 + k1 (x-x0)**2/2 + alpha z**2/(2A)``
    and ``D >= 0`` whenever ``gamma >= |beta|``: so no cycle gains energy.
    ``beta = 2 gamma`` breaks the condition and the bound.
    """
    p = P.replace(beta=beta)
    rng = np.random.default_rng(1)
    slack = []
    for _ in range(2000):
        z, y, x = rng.normal(0, [1.5 * p.z_saturation, 1e-2, 1e-2])
        xd, u = rng.normal(0, 0.3), rng.uniform(0, p.v_max)
        zd, yd, _, force = mr_rates(z, y, u, x, xd, u, *p.kernel_args())
        alpha = p.coefficients(u)[0]
        stored = p.k0 * (x - y) * (xd - yd) + p.k1 * (x - p.x0) * xd + alpha * z * zd / p.A
        slack.append((force * xd - stored) / (abs(force * xd) + abs(stored) + 1e-12))
    if p.gamma >= abs(p.beta):
        assert min(slack) >= -1e-9
    else:
        assert min(slack) < -1e-3


def test_command_filter_step_response():
    """From u = 0 to a constant v: u(t) = v (1 - exp(-eta t))."""
    loop = simulate_sinusoid(P, X_TEST, W_TEST, 2.25, cycles=1, u0=0.0, samples=400)
    np.testing.assert_allclose(loop.u, 2.25 * (1 - np.exp(-P.eta * loop.t)), rtol=0, atol=1e-9)
    ref = reference(P, X_TEST, W_TEST, 2.25, cycles=1, u0=0.0, samples=400)
    np.testing.assert_allclose(loop.u, ref.u, atol=1e-8)


def test_rk4_converges_to_the_reference_and_is_stiffness_limited():
    ref = reference(P, X_TEST, W_TEST, 2.25)
    h0 = mr.default_step(P, X_TEST, W_TEST, 2.25)

    def err(h):
        loop = simulate_sinusoid(P, X_TEST, W_TEST, 2.25, h=h)
        return np.max(np.abs(loop.force - ref.force)) / ref.peak_force

    errors = [err(h0 * f) for f in (1.0, 0.5, 0.25, 0.125)]
    assert errors[0] < 1e-5 and errors[-1] < errors[0] / 20
    assert np.all(np.diff(errors) < 0)
    # past RK4's stability limit for the Jacobian's largest eigenvalue it fails
    assert err(4.0 * h0) > 0.05


def test_host_step_advance_reproduces_the_reference_cycle():
    """``mr_advance`` at the env's step (5e-3, beam units) with ``substeps`` sub-steps."""
    s = dimensionless_mr()
    p, a, w = s.params, s.stroke_ref, s.omega_ref
    m = round(2 * math.pi / w / 5e-3)
    h, n_sub, args = 2 * math.pi / w / m, mr.substeps(s.params, 5e-3, a * w), p.kernel_args()
    assert 17 <= n_sub <= 100  # the stability limit needs 17 (docs/model.md 9.5)
    for v in (0.0, 2.25):
        ref = reference(p, a, w, v)
        z = y = 0.0
        u = v
        for cycle in range(3):
            work = impulse = 0.0
            for k in range(m):
                t0, t1 = (cycle * m + k) * h, (cycle * m + k + 1) * h
                ends = (a * math.sin(w * t0), a * w * math.cos(w * t0),
                        a * math.sin(w * t1), a * w * math.cos(w * t1))  # fmt: skip
                z, y, u, f_mean, dw = mr.mr_advance(z, y, u, *ends, v, h, n_sub, *args)
                work, impulse = work + dw, impulse + h * f_mean
        assert work == pytest.approx(ref.energy, rel=1e-5)
        assert impulse == pytest.approx(np.trapezoid(ref.force, ref.t), abs=1e-4 * ref.peak_force)
        # the Hermite stroke is within (w h)**4 / 384 of the sinusoid: y to 3e-7 of a
        assert (z, y, u) == pytest.approx((ref.z[-1], ref.y[-1], ref.u[-1]), abs=1e-6 * a)
    got = mr.mr_advance(1e-3, 2e-3, 1.0, 0.01, 0.1, 0.011, 0.09, 2.0, 5e-3, 30, *args)
    want = mr.mr_advance.py_func(1e-3, 2e-3, 1.0, 0.01, 0.1, 0.011, 0.09, 2.0, 5e-3, 30, *args)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_stiffness_estimate_bounds_the_jacobian():
    loop = reference(P, X_TEST, W_TEST, 2.25, samples=100)
    args, largest = P.kernel_args(), 0.0
    for i in range(100):
        s = np.array([loop.z[i], loop.y[i]])
        jac = np.empty((2, 2))
        for j in range(2):
            e = np.zeros(2)
            e[j] = 1e-7 * max(abs(s[j]), 1e-5)
            hi = mr_rates(*(s + e), loop.u[i], loop.x[i], loop.velocity[i], 2.25, *args)
            lo = mr_rates(*(s - e), loop.u[i], loop.x[i], loop.velocity[i], 2.25, *args)
            jac[:, j] = (np.array(hi[:2]) - np.array(lo[:2])) / (2 * e[j])
        largest = max(largest, np.max(np.abs(np.linalg.eigvals(jac))))
    bound = P.stiffness_rate(X_TEST * W_TEST, 2.25)
    assert largest <= bound < 2.0 * largest


def test_scaling_is_a_similitude_of_the_paper_test():
    s = dimensionless_mr(preload=True)
    assert s.params.units == "beam" and s.length_unit == pytest.approx(1.0)
    assert s.time_unit * W_TEST == pytest.approx(s.omega_ref)
    for v in (0.0, 1.5, 2.25):
        beam = simulate_sinusoid(s.params, s.stroke_ref, s.omega_ref, v)
        si = simulate_sinusoid(P, X_TEST, W_TEST, v)
        np.testing.assert_allclose(beam.force * s.force_unit, si.force, atol=1e-6 * si.peak_force)
    on = simulate_sinusoid(s.params, s.stroke_ref, s.omega_ref, 2.25)
    off = simulate_sinusoid(s.params, s.stroke_ref, s.omega_ref, 0.0)
    assert on.equivalent_damping == pytest.approx(s.c_eq_max, rel=1e-9)
    assert off.equivalent_damping == pytest.approx(s.c_eq_min, rel=1e-9)
    assert s.control_intervals == pytest.approx(1.0 / (P.eta * s.time_unit * 0.025))
    # the preload only shifts the force: same energy without it
    free = dimensionless_mr()
    assert free.params.x0 == 0.0 and free.force_unit == pytest.approx(s.force_unit)
    bare = simulate_sinusoid(free.params, s.stroke_ref, s.omega_ref, 2.25)
    assert bare.energy == pytest.approx(on.energy, rel=1e-9)
    # force capacity against Den Hartog's damping force at the reference stroke
    m = 2 * 0.3 / (1 + math.pi / 12)  # Den Hartog, midspan, default beam (model.md 7)
    c_dh = 2 * 0.3 * s.omega_ref * math.sqrt(3 * m / (8 * (1 + m) ** 3))
    assert s.force_ratio == pytest.approx(s.force_capacity / (c_dh * s.omega_ref * s.stroke_ref))
    doubled = dimensionless_mr(P, c_eq_max=10.0).params
    assert doubled.alpha_b == pytest.approx(2 * free.params.alpha_b)


def test_scaling_rejects_bad_values():
    with pytest.raises(ValueError, match="stroke_ref must lie in"):
        dimensionless_mr(stroke_ref=0.0)
    with pytest.raises(ValueError, match="params must be in SI"):
        dimensionless_mr(dimensionless_mr().params)


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_damper_matches_the_library(capsys):
    out = run_json(capsys, "damper", "--device", "mr", "--stroke", "0.015", "--frequency",
                   str(W_TEST), "--command", "1.5", "--json")  # fmt: skip
    loop = simulate_sinusoid(P, X_TEST, W_TEST, 1.5)
    assert out["peak_force"] == pytest.approx(loop.peak_force, rel=1e-9)
    assert out["energy_per_cycle"] == pytest.approx(loop.energy, rel=1e-9)
    assert len(out["displacement"]) == len(out["velocity"]) == len(out["force"]) == 401
    s = dimensionless_mr()
    dim = run_json(capsys, "damper", "--stroke", "0.015", "--frequency", "8.786",
                   "--command", "2.25", "--dimensionless", "--json")  # fmt: skip
    assert dim["equivalent_damping"] == pytest.approx(s.c_eq_max, rel=1e-3)
    visc = run_json(capsys, "damper", "--device", "viscous", "--damping", "2.0", "--stroke",
                    "0.01", "--frequency", "8.0", "--dimensionless", "--json")  # fmt: skip
    assert visc["energy_per_cycle"] == pytest.approx(math.pi * 2.0 * 8.0 * 0.01**2, rel=1e-9)
    assert main(["damper", "--stroke", "0.015", "--frequency", "15.7", "--command", "0"]) == 0
    assert "energy per cycle" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [(["--stroke", "-1", "--frequency", "10", "--command", "1"], "stroke must be > 0"),
     (["--stroke", "0.01", "--frequency", "0", "--command", "1"], "frequency must be > 0"),
     (["--stroke", "0.01", "--frequency", "10", "--command", "3"], r"command must lie in"),
     (["--stroke", "0.01", "--frequency", "10", "--command", "nan"], "command must be finite"),
     (["--stroke", "0.01", "--frequency", "10", "--cycles", "0"], "cycles must be >= 1")],
)  # fmt: skip
def test_cli_damper_bad_values_exit_2_with_one_line(capsys, argv, message):
    assert main(["damper", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("vivenv damper: error:")
    assert re.search(message, err)


def test_experiment_quick_run(tmp_path):
    from experiments import mr_damper_loops

    mr_damper_loops.main(["--quick", "--out", str(tmp_path)])
    meta = json.loads((tmp_path / "params.json").read_text())
    for name in meta["files"]:
        assert (tmp_path / name).stat().st_size > 0
        if name.endswith(".csv"):
            with open(tmp_path / name, newline="") as fh:
                rows = list(csv.DictReader(fh))
            assert rows and all(math.isfinite(float(c)) for r in rows for c in r.values())
    peaks = meta["results"]["peaks"]
    assert [p["command"] for p in peaks] == list(SPENCER_TEST_VOLTAGES)
    assert np.all(np.diff([p["energy"] for p in peaks]) > 0)


def test_committed_results_agree_with_the_model():
    from experiments._common import RESULTS

    folder = RESULTS / "mr_damper_loops"
    if not (folder / "params.json").is_file():
        pytest.skip("results/mr_damper_loops not generated")
    meta = json.loads((folder / "params.json").read_text())
    assert not meta["args"]["quick"]
    for row in meta["results"]["peaks"]:
        loop = simulate_sinusoid(P, X_TEST, W_TEST, row["command"], samples=200)
        assert row["force_max"] == pytest.approx(loop.force_max, rel=1e-3)
        assert row["energy"] == pytest.approx(loop.energy, rel=1e-4)


def test_import_vivenv_stays_light():
    import subprocess
    import sys

    heavy = "('matplotlib', 'torch', 'optuna', 'ray')"
    code = ("import sys, vivenv, vivenv.physics.mr_damper, vivenv.cli; "
            f"print(sorted(m for m in {heavy} if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_mrdamperparams_is_frozen():
    with pytest.raises(AttributeError):
        P.c0a = 1.0  # type: ignore[misc]
    assert isinstance(P.replace(v_max=5.0), MRDamperParams)
