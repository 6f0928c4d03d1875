"""The fast integrator against solve_ivp, its order, energy, and failure handling."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vivenv import SimulationDiverged, Simulator, SystemParams, reference_solve
from vivenv.physics import kernels as K
from vivenv.physics.model import assemble, mechanical_energy, wake_rate


def _rel_err(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("absorber, tol", [("tmd", 5e-5), ("none", 5e-5)])
def test_default_step_matches_solve_ivp(absorber, tol):
    """Default system, default step: the midspan response tracks DOP853 at rtol 1e-10."""
    p = SystemParams(absorber=absorber)
    fast = Simulator(p).simulate(20.0, 1.0, sample_dt=0.1)
    ref = reference_solve(p, 20.0, 1.0, fast.states[0], fast.t)
    assert _rel_err(fast.midspan, ref.midspan) < tol
    assert _rel_err(fast.stroke + fast.midspan, ref.stroke + ref.midspan) < 10 * tol


def _order(p, u, dts, duration, observable):
    ref = Simulator(p, dts[-1] / 8).simulate(duration, u, sample_dt=duration / 40)
    errs = []
    for dt in dts:
        tr = Simulator(p, dt).simulate(duration, u, sample_dt=duration / 40)
        errs.append(_rel_err(observable(tr), observable(ref)))
    return np.log2(np.array(errs[:-1]) / np.array(errs[1:])), errs


def test_fourth_order_on_a_nonstiff_system():
    """Few, lightly damped modes with wake and absorber: the classical order 4."""
    p = SystemParams(n_modes=3, n_wake=4, mu=1e-4, gamma=1e-4 * 784)
    orders, _ = _order(p, 1.0, [0.05, 0.025, 0.0125], 4.0, lambda tr: tr.states)
    assert np.all(orders > 3.7), orders


@pytest.mark.parametrize("n_modes", [10, 20])
def test_order_on_the_stiff_system(n_modes):
    """Kelvin-Voigt makes the high modes stiff (mu Omega_20**2 = 7.8e4): the exponential
    scheme keeps order ~4 on the midspan response at any n_modes (a Lawson scheme
    dropped to order 1.4 at n_modes = 20)."""
    p = SystemParams(n_modes=n_modes)
    orders, errs = _order(p, 1.0, [0.02, 0.01, 0.005], 8.0, lambda tr: tr.midspan)
    assert np.all(orders > 3.5), (orders, errs)


@pytest.mark.parametrize("n_modes, tol", [(10, 1e-6), (20, 2e-6)])
def test_error_below_the_default_step(n_modes, tol):
    """Below dt = 5e-3 the explicit absorber costs ETDRK4 its stiff order (docs/model.md
    5.3); the error still falls monotonically and stays below 1e-6 of the amplitude."""
    p = SystemParams(n_modes=n_modes)
    ref = Simulator(p, 1e-4).simulate(4.0, 1.0, sample_dt=0.02)
    errs = [_rel_err(Simulator(p, dt).simulate(4.0, 1.0, sample_dt=0.02).midspan, ref.midspan)
            for dt in (0.005, 0.0025, 0.00125)]  # fmt: skip
    assert errs[0] < tol and errs[0] > errs[1] > errs[2], errs


@pytest.mark.parametrize("nonlinearity", ["local", "stretching"])
def test_energy_is_conserved_without_damping_and_forcing(nonlinearity):
    p = SystemParams(mu=0.0, gamma=0.0, c=0.0, c_D=0.0, c_L=0.0, nonlinearity=nonlinearity)
    # Undamped, the highest mode (Omega_10 = 987) must be resolved: dt well below 1/Omega_10.
    drifts = []
    for dt in (1e-3, 5e-4):
        sim = Simulator(p, dt)
        x = sim.initial_state()
        x[0], x[1], x[2], x[sim.asm.i_z] = 0.05, 0.02, -0.01, 0.03
        e0 = mechanical_energy(sim.asm, x)
        tr = sim.simulate(10.0, 1.0, x0=x, sample_dt=0.1)
        e = np.array([mechanical_energy(sim.asm, s) for s in tr.states])
        drifts.append(np.max(np.abs(e - e0)) / e0)
    # The nonlinear energy is a large share at this amplitude: the check is not vacuous.
    lin = p.replace(nonlinearity="none")
    assert mechanical_energy(sim.asm, x) > 1.2 * mechanical_energy(assemble(lin), x)
    assert drifts[0] < 1e-4 and drifts[1] < drifts[0] / 8, drifts


def test_damped_energy_decreases_monotonically():
    p = SystemParams(c_L=0.0)
    sim = Simulator(p)
    x = sim.initial_state(q0=0.0)
    x[0] = 0.05
    tr = sim.simulate(5.0, 1.0, x0=x, sample_dt=0.02)
    e = np.array([mechanical_energy(sim.asm, s) for s in tr.states])
    assert np.all(np.diff(e) < 1e-12) and e[-1] < 0.5 * e[0]


def _phi_reference(Z):
    """exp(Z), phi_1, phi_2, phi_3 of a 2x2 matrix from one 8x8 exponential (Sidje 1998)."""
    from scipy.linalg import expm

    W = np.zeros((8, 8))
    W[:2, :2] = Z
    W[:2, 2:4] = W[2:4, 4:6] = W[4:6, 6:8] = np.eye(2)
    top = expm(W)[:2]
    return [top[:, 2 * k : 2 * k + 2] for k in range(4)]


@pytest.mark.parametrize(
    "a21, a22",
    [(-97.4, -0.5), (-9.7e5, -4.9e3), (-6e9, -3e7), (-4.0, -4.0), (-1.0, 0.3), (-1e-8, -2e-4)],
)
@pytest.mark.parametrize("h", [1e-3, 5e-3, 1e-1])
def test_etd_block_functions_match_scipy(a21, a22, h):
    """Oscillatory, overdamped, critically damped (-4, -4) and tiny blocks."""
    A = np.array([[0.0, 1.0], [a21, a22]])
    C = np.zeros((12, 1))
    K.etd_block(a21, a22, h, C, 0)
    e, p1, p2, p3 = _phi_reference(h * A)
    eh, q1, _, _ = _phi_reference(0.5 * h * A)
    expected = [e, eh, 0.5 * h * q1, h * (p1 - 3 * p2 + 4 * p3), h * (p2 - 2 * p3),
                h * (-p2 + 4 * p3)]  # fmt: skip
    for i, ref in enumerate(expected):
        got = C[2 * i, 0] * np.eye(2) + C[2 * i + 1, 0] * A
        scale = np.abs(ref).max()
        assert np.allclose(got, ref, rtol=1e-7, atol=1e-9 * scale), (i, got, ref)


_PYFUNC_SCRIPT = """
import json, sys, numpy as np
from vivenv import Simulator, SystemParams
p = SystemParams(n_modes=3, n_wake=3)
sim = Simulator(p)
x = sim.initial_state()
x[0] = 0.03
stats = sim.advance(x, 25, 1.0, c=0.7, Fa=0.01)
print(json.dumps({"x": x.tolist(), "stats": stats.tolist()}))
"""


def test_compiled_kernel_equals_pure_python():
    """The same 25 steps with NUMBA_DISABLE_JIT=1 (the kernels' .py_func) agree to rounding."""
    runs = []
    for disable in ("0", "1"):
        env = dict(os.environ, NUMBA_DISABLE_JIT=disable)
        out = subprocess.run(
            [sys.executable, "-c", _PYFUNC_SCRIPT],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        runs.append(json.loads(out.stdout))
    np.testing.assert_allclose(runs[0]["x"], runs[1]["x"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(runs[0]["stats"], runs[1]["stats"], rtol=1e-12, atol=1e-15)


def test_full_rhs_py_func_matches_compiled():
    p = SystemParams(n_modes=4, n_wake=5)
    sim = Simulator(p)
    a = sim.asm
    x = np.random.default_rng(0).normal(scale=0.02, size=sim.n_state)
    dx = np.empty_like(x)
    dx_py = np.empty_like(x)
    args = (a.kernel, 1.1, 0.8, 0.05, sim._ws)
    K.full_rhs(x, dx, *args)
    K.full_rhs.py_func(x, dx_py, *args)
    np.testing.assert_allclose(dx, dx_py, rtol=1e-12, atol=1e-14)


def test_wake_momentum_is_consistent_with_wake_rate():
    """q' from the momentum variable equals the time derivative of q."""
    sim = Simulator(SystemParams(), dt=1e-3)
    tr = sim.simulate(5.0, 1.0, sample_dt=1e-3)
    q = tr.wake
    dq = np.gradient(q, tr.t, axis=0)[5:-5]
    # np.gradient is second order: (omega dt)**2 / 6 ~ 5e-5; a missing coupling term would be O(1)
    assert _rel_err(wake_rate(sim.asm, tr.states)[5:-5], dq) < 1e-3


def test_divergence_is_reported_not_returned():
    sim = Simulator(SystemParams(), dt=0.5)
    x = sim.initial_state()
    x[0] = 0.05
    with pytest.raises(SimulationDiverged, match="non-finite after step"):
        sim.advance(x, 2000, 1.0, c=50.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(u=float("nan")), r"flow speed u must be finite and >= 0, got nan"),
        (dict(u=-1.0), r"flow speed u must be finite and >= 0, got -1.0"),
        (dict(u=1.0, c=-0.1), r"damping c must be finite and >= 0, got -0.1"),
        (dict(u=1.0, Fa=float("inf")), r"actuator force Fa must be finite, got inf"),
    ],
)
def test_advance_validates_inputs(kwargs, message):
    sim = Simulator(SystemParams())
    with pytest.raises(ValueError, match=message):
        sim.advance(sim.initial_state(), 10, **kwargs)


def test_simulator_rejects_bad_step_and_params():
    with pytest.raises(ValueError, match=r"dt must be > 0, got -0.1"):
        Simulator(SystemParams(), dt=-0.1)
    with pytest.raises(ValueError, match=r"dt must be finite, got nan"):
        Simulator(SystemParams(), dt=float("nan"))
    with pytest.raises(TypeError, match="params must be a SystemParams"):
        Simulator({"k": 1.0})


def test_a_step_depends_on_its_state_only():
    """Splitting a run into calls, or a fresh workspace, changes nothing, bit for bit."""
    p = SystemParams()
    a = Simulator(p)
    x = a.initial_state()
    a.advance(x, 400, 1.1)  # developed enough for the frozen axial terms to change level
    y1 = x.copy()
    a.advance(y1, 30, 1.1, c=2.0)
    y2 = x.copy()
    for _ in range(6):
        a.advance(y2, 5, 1.1, c=2.0)
    y3 = x.copy()
    Simulator(p).advance(y3, 30, 1.1, c=2.0)
    assert np.array_equal(y1, y2) and np.array_equal(y1, y3)


def test_full_rhs_leaves_the_block_cache_alone():
    sim = Simulator(SystemParams())
    x = sim.initial_state()
    sim.advance(x, 200, 1.0)
    y = x.copy()
    z = x.copy()
    sim.advance(y, 20, 1.0)
    sim.rhs(z, 1.0)
    sim.advance(z, 20, 1.0)
    assert np.array_equal(y, z)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(x0=np.zeros(3)), r"x0 must have shape \(56,\)|x0 must have shape"),
        (dict(x0=np.full(86, np.nan)), r"x0 must be finite"),
        (dict(sample_dt=0.0), r"sample_dt must be > 0, got 0.0"),
        (dict(sample_dt=float("inf")), r"sample_dt must be finite, got inf"),
        (dict(duration=1e12), r"duration must be <= 1e\+06, got 1000000000000.0"),
        (dict(duration=1e5, sample_dt=0.005), r"records 20000001 states of 86 \(more than 2e\+08"),
        (dict(sample_dt=0.0123), r"sample_dt must be a whole number of steps"),
    ],
)
def test_simulate_validates_inputs(kwargs, message):
    sim = Simulator(SystemParams())
    with pytest.raises(ValueError, match=message):
        sim.simulate(**{"duration": 1.0, "u": 1.0, **kwargs})
