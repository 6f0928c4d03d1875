"""Parameters of the modified Bouc-Wen MR damper (Spencer et al. 1997) and the published values.

The lowest layer of the MR damper: ``MRDamperParams`` (dimensional SI or in
the beam's units), the prototype's published values ``SPENCER_1997`` and the
paper's test settings. It imports nothing of the damper's integration
(``mr_damper``), its scaling (``mr_scaling``) or its identification
(``mr_identify``), which all build on it; ``mr_damper`` re-exports every name.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .. import validation as V

#: Order of the parameters after the state in ``mr_rates`` (``kernel_args``).
KERNEL_FIELDS = ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "x0", "alpha_a", "alpha_b",
                 "gamma", "beta", "A", "n", "eta")  # fmt: skip

# Units of Spencer et al.'s table: N, cm, s, V. To SI:
_PER_CM = 100.0  # N/cm -> N/m, N s/cm -> N s/m
_CM = 0.01  # cm -> m
_PER_CM2 = 1.0e4  # cm^-2 -> m^-2


@dataclass(frozen=True)
class MRDamperParams:
    """Parameters of the modified Bouc-Wen MR damper.

    In SI (``units="SI"``: N, m, s, V) or in the beam's dimensionless units
    (``units="beam"``: forces by ``E I / l**2``, lengths by ``l``, time by
    ``T``; ``docs/model.md`` section 9). The command is in volts in both.

    Attributes
    ----------
    c0a, c0b : float
        Viscous damping at large velocity, ``c0 = c0a + c0b u`` [N s/m], [N s/(m V)].
    k0 : float
        Stiffness in series with the Bouc-Wen element [N/m].
    c1a, c1b : float
        Dashpot that produces the roll-off at low velocity, ``c1 = c1a + c1b u``.
    k1 : float
        Accumulator stiffness [N/m].
    x0 : float
        Initial displacement of the accumulator spring ``k1`` [m].
    alpha_a, alpha_b : float
        Bouc-Wen gain, ``alpha = alpha_a + alpha_b u`` [N/m], [N/(m V)].
    gamma, beta : float
        Bouc-Wen shape parameters [m^-n]. ``gamma >= |beta|`` keeps the
        element dissipative (``docs/model.md`` section 9.3).
    A : float
        Bouc-Wen scale (dimensionless).
    n : float
        Bouc-Wen exponent (dimensionless, >= 1).
    eta : float
        Command-filter rate [1/s]; time constant ``1 / eta``.
    v_max : float
        Largest command [V] (2.25 V, the highest voltage the paper tested).
    units : str
        ``"SI"`` or ``"beam"``.
    """

    c0a: float
    c0b: float
    k0: float
    c1a: float
    c1b: float
    k1: float
    x0: float
    alpha_a: float
    alpha_b: float
    gamma: float
    beta: float
    A: float
    n: float
    eta: float
    v_max: float = 2.25
    units: str = "SI"

    def __post_init__(self) -> None:
        for name in ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "alpha_a", "alpha_b", "gamma"):
            object.__setattr__(self, name, V.nonnegative(name, getattr(self, name)))
        for name in ("x0", "beta"):
            object.__setattr__(self, name, V.real(name, getattr(self, name)))
        for name in ("A", "eta", "v_max"):
            object.__setattr__(self, name, V.positive(name, getattr(self, name)))
        object.__setattr__(self, "n", V.in_range("n", self.n, 1.0, 20.0))
        V.choice("units", self.units, ("SI", "beam"))
        if self.c0a + self.c1a <= 0.0:
            raise ValueError(f"c0a + c1a must be > 0, got {self.c0a + self.c1a!r}")
        if self.gamma + self.beta <= 0.0:
            raise ValueError(f"gamma + beta must be > 0, got {self.gamma + self.beta!r}")

    def replace(self, **changes: float | str) -> MRDamperParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def kernel_args(self) -> tuple[float, ...]:
        """The parameters in the order ``mr_rates`` takes them (``KERNEL_FIELDS``)."""
        return tuple(float(getattr(self, name)) for name in KERNEL_FIELDS)

    def coefficients(self, u: float) -> tuple[float, float, float]:
        """``(alpha, c0, c1)`` at filtered command ``u``."""
        return (self.alpha_a + self.alpha_b * u, self.c0a + self.c0b * u,
                self.c1a + self.c1b * u)  # fmt: skip

    @property
    def z_saturation(self) -> float:
        """``(A / (gamma + beta))**(1/n)``: where ``|z|`` tends while ``x' - y'`` keeps its sign."""
        return (self.A / (self.gamma + self.beta)) ** (1.0 / self.n)

    @property
    def time_constant(self) -> float:
        """``1 / eta``: the command filter's time constant."""
        return 1.0 / self.eta

    def stiffness_rate(self, velocity: float, v: float | None = None) -> float:
        """Estimated largest decay rate of the (z, y) subsystem [1/time].

        The sum of the Bouc-Wen relaxation ``n (gamma + |beta|) |x'| z_sat**(n-1)``
        (post-yield, ``|x' - y'| <= |x'|``) and the yield coupling
        ``alpha A / (c0 + c1)`` at command ``v`` (default ``v_max``); an explicit
        step needs ``h * rate`` inside its stability interval. Meant as an
        upper bound at the given piston speed; the tests check it against the
        Jacobian's eigenvalues along the paper's test (1.4 times the largest).
        """
        v = self.v_max if v is None else v
        alpha, c0, c1 = self.coefficients(v)
        zs = self.z_saturation
        relax = self.n * (self.gamma + abs(self.beta)) * abs(velocity) * zs ** (self.n - 1.0)
        return relax + alpha * self.A / (c0 + c1)


#: Spencer et al. (1997), Table 1: the prototype damper (Lord Corporation),
#: converted to SI. The paper's units: c0a 21.0 N s/cm, c0b 3.50 N s/(cm V),
#: k0 46.9 N/cm, c1a 283 N s/cm, c1b 2.95 N s/(cm V), k1 5.00 N/cm,
#: x0 14.3 cm, alpha_a 140 N/cm, alpha_b 695 N/(cm V), gamma = beta = 363 cm^-2,
#: A = 301, n = 2, eta = 190 s^-1.
SPENCER_1997 = MRDamperParams(
    c0a=21.0 * _PER_CM, c0b=3.50 * _PER_CM, k0=46.9 * _PER_CM,
    c1a=283.0 * _PER_CM, c1b=2.95 * _PER_CM, k1=5.00 * _PER_CM, x0=14.3 * _CM,
    alpha_a=140.0 * _PER_CM, alpha_b=695.0 * _PER_CM,
    gamma=363.0 * _PER_CM2, beta=363.0 * _PER_CM2, A=301.0, n=2.0, eta=190.0,
    v_max=2.25, units="SI",
)  # fmt: skip
#: The paper's sinusoidal test: 2.5 Hz, 1.5 cm amplitude, constant voltages.
SPENCER_TEST_AMPLITUDE = 0.015
SPENCER_TEST_FREQUENCY_HZ = 2.5
SPENCER_TEST_VOLTAGES = (0.0, 0.75, 1.5, 2.25)
