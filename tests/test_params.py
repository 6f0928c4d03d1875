"""Validation and derived groups of SystemParams."""

import math

import pytest

from vivenv import SystemParams, preset
from vivenv.physics.params import default_params


def test_default_preset_locks_in_near_unit_speed():
    p = default_params()
    # Omega_s = Omega_0s u meets the bare beam's first frequency (with added mass) at u ~ 1.
    assert p.lock_in_speed == pytest.approx(1.0, abs=0.01)
    assert p.gamma_value == pytest.approx(p.mu * p.r)


def test_gamma_follows_mu_unless_set():
    p = SystemParams()
    assert p.replace(mu=1e-3).gamma_value == pytest.approx(1e-3 * p.r)
    assert p.replace(mu=1e-3, gamma=0.0).gamma_value == 0.0
    with pytest.raises(ValueError, match=r"gamma must be >= 0, got -1.0"):
        SystemParams(gamma=-1.0)


def test_from_physical_matches_from_ratios_for_a_solid_circle():
    D, l, rho_f, m_star = 0.02, 0.14, 1000.0, 3.0
    A = math.pi * D**2 / 4
    I = math.pi * D**4 / 64
    rho = m_star * rho_f * D**2 / A
    E = 70e9
    T = l**2 * math.sqrt(rho * A / (E * I))
    mass = 0.3 * rho * A * l
    K = 100 * E * I / l**3
    C = 0.5 * math.sqrt(E * I * rho * A) / l
    p = SystemParams.from_physical(
        E=E, I=I, A=A, rho=rho, l=l, D=D, rho_f=rho_f, eta_star=5e-3 * E * T, m=mass, K=K, C=C
    )
    q = SystemParams.from_ratios(l_over_D=l / D, mass_ratio=m_star)
    for name in ("mu", "r", "gamma_value", "c_L", "c_D", "Omega_0s", "delta_w", "m_a"):
        assert getattr(p, name) == pytest.approx(getattr(q, name), rel=1e-12), name
    assert (p.beta, p.k, p.c, p.xi_tmd) == pytest.approx((0.3, 100.0, 0.5, 0.5), rel=1e-12)
    # c_L and c_D are not independent of Omega_0s and delta_w once l/D, m* are fixed
    assert p.c_D / p.c_L == pytest.approx(2 * 2.0 / 0.3)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("beta", 0.0, r"beta must be > 0, got 0.0"),
        ("beta", -1.0, r"beta must be > 0, got -1.0"),
        ("k", -5.0, r"k must be >= 0, got -5.0"),
        ("c", float("nan"), r"c must be finite, got nan"),
        ("mu", float("inf"), r"mu must be finite, got inf"),
        ("xi_tmd", 0.0, r"xi_tmd must lie in \(0, 1\), got 0.0"),
        ("xi_tmd", 1.2, r"xi_tmd must lie in \(0, 1\), got 1.2"),
        ("n_modes", 0, r"n_modes must be >= 1, got 0"),
        ("n_wake", -3, r"n_wake must be >= 1, got -3"),
        ("Omega_0s", 0.0, r"Omega_0s must be > 0, got 0.0"),
        ("wake", "modal", r"wake must be one of .*got 'modal'"),
        ("nonlinearity", "cubic", r"nonlinearity must be one of .*got 'cubic'"),
        ("absorber", "atmd", r"absorber must be one of .*got 'atmd'"),
    ],
)
def test_invalid_values_raise_value_error_naming_field_and_value(field, value, message):
    with pytest.raises(ValueError, match=message):
        SystemParams(**{field: value})


@pytest.mark.parametrize("field, value", [("n_modes", 2.5), ("n_modes", True), ("k", "10")])
def test_wrong_types_raise_type_error(field, value):
    with pytest.raises(TypeError, match=field):
        SystemParams(**{field: value})


def test_replace_rejects_unknown_fields_and_revalidates():
    p = SystemParams()
    with pytest.raises(ValueError, match=r"unknown SystemParams field\(s\): \['kk'\]"):
        p.replace(kk=1.0)
    with pytest.raises(ValueError, match="beta must be > 0"):
        p.replace(beta=0.0)


def test_from_physical_rejects_nonpositive_inputs():
    with pytest.raises(ValueError, match=r"E must be > 0, got -1"):
        SystemParams.from_physical(
            E=-1, I=1, A=1, rho=1, l=1, D=1, rho_f=1, eta_star=0, m=1, K=1, C=0
        )


def test_presets():
    assert preset("in-vacuo").m_a == 0.0
    with pytest.raises(ValueError, match="unknown preset 'water'"):
        preset("water")


def test_tuned_preset_is_den_hartog():
    from vivenv.physics.tmd import den_hartog

    p = preset("tuned")
    dh = den_hartog(SystemParams())
    m = 2 * p.beta / (1 + p.m_a)
    assert math.sqrt(p.k / p.beta) == pytest.approx(p.omega_1 / (1 + m), rel=1e-12)
    assert (p.k, p.c) == pytest.approx((dh.k, dh.c), rel=1e-12)
    assert p.replace(k=100.0, c=0.5) == SystemParams()


def test_numpy_scalars_are_accepted_and_normalised():
    import numpy as np

    p = SystemParams(n_modes=np.int64(12), k=np.float32(10.0))
    assert type(p.n_modes) is int and type(p.k) is float and p.n_modes == 12


_PHYS = dict(E=1.0, I=1.0, A=1.0, rho=1.0, l=1.0, D=0.1, rho_f=1.0, eta_star=0.0, m=0.3, K=1.0,
             C=0.0)  # fmt: skip


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(St=-0.2), r"St must be > 0, got -0.2"),
        (dict(C_D=-1.0), r"C_D must be >= 0, got -1.0"),
        (dict(d=2.0), r"d must lie in \(0, l\) = \(0, 1.0\), got 2.0"),
        (dict(mu=0.1), r"options may only be .*got \['mu'\]"),
    ],
)
def test_from_physical_names_the_physical_input(change, message):
    with pytest.raises(ValueError, match=message):
        SystemParams.from_physical(**{**_PHYS, **change})
