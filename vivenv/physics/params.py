"""Dimensionless parameters of the beam-wake-absorber model.

Every field is a dimensionless group of ``docs/model.md`` (section 2). The
dataclass is frozen and validated on construction, so an invalid system can
never reach the numerical kernels.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any

from .. import validation as V

WAKE_MODELS = ("distributed", "uniform")
NONLINEARITIES = ("local", "stretching", "none")
ABSORBERS = ("tmd", "none")

# Physical inputs of the default preset (see ``default_params`` for the reasoning).
DEFAULT_L_OVER_D = 7.0
DEFAULT_MASS_RATIO = 3.0


@dataclass(frozen=True)
class SystemParams:
    """Dimensionless parameters of the beam + van der Pol wake + TMD model.

    Time is scaled by ``T = l**2 sqrt(rho A / E I)``, lengths by the span ``l``.
    All fields are dimensionless.

    Attributes
    ----------
    mu : float
        Kelvin-Voigt coefficient ``eta* / (E T)`` (the seed's "eps alpha").
    r : float
        Slenderness squared ``A l**2 / I`` (``16 (l/D)**2`` for a solid circle).
    gamma : float or None
        Viscoelastic part of the nonlinear axial force. ``None`` (default)
        means the consistent value ``mu * r``, which follows ``mu`` and ``r``
        through ``replace``; a number decouples it (e.g. 0 for an elastic
        axial force). Read the value in force from ``gamma_value``.
    c_L : float
        Lift group ``C_L0 rho_f D l / (4 rho A)``.
    c_D : float
        Fluid-damping group ``C_D rho_f D l / (2 rho A)``.
    Omega_0s : float
        Shedding-frequency group ``2 pi St l / D``; the shedding frequency is
        ``Omega_s = Omega_0s * u``.
    lam : float
        Van der Pol wake damping ``lambda`` (the seed's delta in its Eq. 13).
    delta_w : float
        Wake acceleration coupling ``A_w l / D`` (the seed's delta in Eq. 19).
    beta : float
        Absorber mass ratio ``m / (rho A l)``, > 0.
    k : float
        Absorber stiffness ``K l**3 / (E I)``, >= 0.
    c : float
        Absorber (nominal, passive) damping ``C l / sqrt(E I rho A)``, >= 0.
    xi_tmd : float
        Absorber position ``d / l`` in (0, 1).
    m_a : float
        Fluid added mass per unit length over the structural mass,
        ``C_M rho_f pi D**2 / (4 rho A)``; the beam's inertia is ``1 + m_a``.
    n_modes : int
        Number of Galerkin sine modes ``N`` (>= 1).
    n_wake : int
        Number of wake collocation points (``wake="distributed"``); ignored
        for ``wake="uniform"``, which has one spatially uniform wake variable.
    wake : str
        ``"distributed"`` (one van der Pol oscillator per span point, default)
        or ``"uniform"`` (one wake variable for the whole span).
    nonlinearity : str
        ``"local"`` (the seed's von Karman form, ``N = EA w_x**2/2 + ...``,
        default), ``"stretching"`` (mid-plane stretching of a beam with
        immovable ends) or ``"none"``.
    absorber : str
        ``"tmd"`` (default) or ``"none"`` (bare beam).
    """

    mu: float = 5.0e-3
    r: float = 16.0 * DEFAULT_L_OVER_D**2
    gamma: float | None = None
    c_L: float = 0.3 * DEFAULT_L_OVER_D / (4.0 * DEFAULT_MASS_RATIO)
    c_D: float = 2.0 * DEFAULT_L_OVER_D / (2.0 * DEFAULT_MASS_RATIO)
    Omega_0s: float = 2.0 * math.pi * 0.2 * DEFAULT_L_OVER_D
    lam: float = 0.3
    delta_w: float = 12.0 * DEFAULT_L_OVER_D
    beta: float = 0.3
    k: float = 100.0
    c: float = 0.5
    xi_tmd: float = 0.5
    m_a: float = math.pi / (4.0 * DEFAULT_MASS_RATIO)
    n_modes: int = 10
    n_wake: int = 32
    wake: str = "distributed"
    nonlinearity: str = "local"
    absorber: str = "tmd"

    def __post_init__(self) -> None:
        _validate(self)

    # ------------------------------------------------------------------ helpers
    def replace(self, **changes: Any) -> SystemParams:
        """Return a copy with ``changes`` applied (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown SystemParams field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary of the fields (JSON-serialisable)."""
        return dataclasses.asdict(self)

    @property
    def gamma_value(self) -> float:
        """The viscoelastic axial coefficient in force: ``gamma``, or ``mu * r`` if None."""
        return self.mu * self.r if self.gamma is None else float(self.gamma)

    @property
    def omega_1(self) -> float:
        """First natural frequency of the bare beam in fluid, ``pi**2 / sqrt(1 + m_a)``."""
        return math.pi**2 / math.sqrt(1.0 + self.m_a)

    @property
    def lock_in_speed(self) -> float:
        """Flow speed ``u`` at which ``Omega_s`` equals the bare beam's first frequency."""
        return self.omega_1 / self.Omega_0s

    @classmethod
    def from_physical(
        cls,
        *,
        E: float,
        I: float,  # noqa: E741 - the physics symbol
        A: float,
        rho: float,
        l: float,  # noqa: E741
        D: float,
        rho_f: float,
        eta_star: float,
        m: float,
        K: float,
        C: float,
        d: float | None = None,
        C_D: float = 2.0,
        C_L0: float = 0.3,
        St: float = 0.2,
        lam: float = 0.3,
        A_w: float = 12.0,
        C_M: float = 1.0,
        **options: Any,
    ) -> SystemParams:
        """Build the dimensionless groups from dimensional (SI) inputs.

        Parameters
        ----------
        E, I, A, rho : float
            Young's modulus [Pa], second moment of area [m^4], section area
            [m^2] and density [kg/m^3] of the beam.
        l, D : float
            Span and cross-flow dimension (diameter) [m].
        rho_f : float
            Fluid density [kg/m^3].
        eta_star : float
            Kelvin-Voigt viscosity [Pa s].
        m, K, C : float
            Absorber mass [kg], stiffness [N/m] and damping [N s/m].
        d : float, optional
            Absorber position [m]; midspan by default.
        C_D, C_L0, St, lam, A_w, C_M : float
            Fluid damping and lift coefficients, Strouhal number, van der Pol
            damping, wake coupling and added-mass coefficient (Facchinetti 2004).
        **options
            Other ``SystemParams`` fields (``n_modes``, ``wake`` ...).
        """
        inputs = dict(E=E, I=I, A=A, rho=rho, l=l, D=D, rho_f=rho_f, m=m, St=St)
        for name, value in inputs.items():
            V.positive(name, value)
        nonneg = dict(eta_star=eta_star, K=K, C=C, C_D=C_D, C_L0=C_L0, lam=lam, A_w=A_w, C_M=C_M)
        for name, value in nonneg.items():
            V.nonnegative(name, value)
        d = 0.5 * l if d is None else d
        if not 0.0 < V.real("d", d) < l:
            raise ValueError(f"d must lie in (0, l) = (0, {l!r}), got {d!r}")
        _check_options(options)
        T = l**2 * math.sqrt(rho * A / (E * I))
        mu = eta_star / (E * T)
        r = A * l**2 / I
        return cls(
            mu=mu,
            r=r,
            c_L=C_L0 * rho_f * D * l / (4.0 * rho * A),
            c_D=C_D * rho_f * D * l / (2.0 * rho * A),
            Omega_0s=2.0 * math.pi * St * l / D,
            lam=lam,
            delta_w=A_w * l / D,
            beta=m / (rho * A * l),
            k=K * l**3 / (E * I),
            c=C * l / math.sqrt(E * I * rho * A),
            xi_tmd=d / l,
            m_a=C_M * rho_f * math.pi * D**2 / (4.0 * rho * A),
            **options,
        )

    @classmethod
    def from_ratios(
        cls,
        *,
        l_over_D: float = DEFAULT_L_OVER_D,
        mass_ratio: float = DEFAULT_MASS_RATIO,
        mu: float = 5.0e-3,
        C_D: float = 2.0,
        C_L0: float = 0.3,
        St: float = 0.2,
        lam: float = 0.3,
        A_w: float = 12.0,
        C_M: float = 1.0,
        **fields: Any,
    ) -> SystemParams:
        """Consistent groups for a solid circular section from ``l/D`` and ``m*``.

        ``mass_ratio`` is ``m* = rho A / (rho_f D**2)``. For a solid circle
        ``r = 16 (l/D)**2``. Absorber fields (``beta``, ``k``, ``c``,
        ``xi_tmd``) and options pass through ``fields``.
        """
        V.positive("l_over_D", l_over_D)
        V.positive("mass_ratio", mass_ratio)
        V.positive("St", St)
        for name, value in dict(mu=mu, C_D=C_D, C_L0=C_L0, lam=lam, A_w=A_w, C_M=C_M).items():
            V.nonnegative(name, value)
        derived = {"r", "gamma", "c_L", "c_D", "Omega_0s", "delta_w", "m_a"} & set(fields)
        if derived:
            raise ValueError(f"from_ratios derives {sorted(derived)}; set them with replace()")
        r = 16.0 * l_over_D**2
        return cls(
            mu=mu,
            r=r,
            c_L=C_L0 * l_over_D / (4.0 * mass_ratio),
            c_D=C_D * l_over_D / (2.0 * mass_ratio),
            Omega_0s=2.0 * math.pi * St * l_over_D,
            lam=lam,
            delta_w=A_w * l_over_D,
            m_a=C_M * math.pi / (4.0 * mass_ratio),
            **fields,
        )


def default_params(**changes: Any) -> SystemParams:
    """The documented default system (``docs/model.md``, "Default preset").

    A solid circular beam with ``l/D = 7`` and mass ratio ``m* = 3`` in water
    (``C_M = 1``), Kelvin-Voigt ``mu = 5e-3`` (the seed's Fig. 5) and the
    seed's absorber ``beta = 0.3, k = 100, c = 0.5`` at midspan. With added
    mass the bare beam's first frequency is ``pi**2 / sqrt(1 + pi/12) = 8.79``
    and ``Omega_0s = 2 pi 0.2 7 = 8.80``, so lock-in sits at ``u = 1.0``.
    """
    return SystemParams(**changes)


# ---------------------------------------------------------------- validation
_OPTION_FIELDS = ("n_modes", "n_wake", "wake", "nonlinearity", "absorber")


def _check_options(options: dict[str, Any]) -> None:
    bad = set(options) - set(_OPTION_FIELDS)
    if bad:
        raise ValueError(
            f"from_physical derives every group from the physical inputs; options may only "
            f"be {_OPTION_FIELDS}, got {sorted(bad)}"
        )


def _validate(p: SystemParams) -> None:
    for name in ("mu", "r", "c_L", "c_D", "lam", "delta_w", "k", "c", "m_a"):
        V.nonnegative(name, getattr(p, name))
    if p.gamma is not None:
        V.nonnegative("gamma", p.gamma)
    for name in ("Omega_0s", "beta"):
        V.positive(name, getattr(p, name))
    xi = V.real("xi_tmd", p.xi_tmd)
    if not 0.0 < xi < 1.0:
        raise ValueError(f"xi_tmd must lie in (0, 1), got {p.xi_tmd!r}")
    for name, most in (("n_modes", V.MAX_N_MODES), ("n_wake", V.MAX_N_WAKE)):
        object.__setattr__(p, name, V.integer(name, getattr(p, name), 1, most))
    # numpy scalars become Python floats (JSON, hashing, repr stay plain)
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        if isinstance(value, numbers.Real) and not isinstance(value, (int, bool)):
            object.__setattr__(p, f.name, float(value))
    for name, allowed in (
        ("wake", WAKE_MODELS),
        ("nonlinearity", NONLINEARITIES),
        ("absorber", ABSORBERS),
    ):
        V.choice(name, getattr(p, name), allowed)
