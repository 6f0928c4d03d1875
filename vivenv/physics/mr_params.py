"""Parameters of the modified Bouc-Wen MR damper (Spencer et al. 1997) and the published values.

The lowest layer of the MR damper: ``MRDamperParams`` (dimensional SI or in
the beam's units), the prototype's published values ``SPENCER_1997`` and the
paper's test settings. It imports nothing of the damper's integration
(``mr_damper``), its scaling (``mr_scaling``) or its identification
(``mr_identify``), which all build on it; ``mr_damper`` re-exports every name.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import validation as V

#: Order of the parameters after the state in ``mr_rates`` (``kernel_args``).
KERNEL_FIELDS = ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "x0", "alpha_a", "alpha_b",
                 "gamma", "beta", "A", "n", "eta", "eta_fall")  # fmt: skip
#: The damper models (``MRDamperParams.model``): Spencer et al.'s modified
#: Bouc-Wen, and the same with a command filter whose rate differs for a
#: rising and a falling command (``eta`` and ``eta_fall``; ``docs/model.md`` 9.7).
MODELS = ("bouc-wen", "bouc-wen-asym")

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
        Command-filter rate [1/s]; time constant ``1 / eta``. With ``eta_fall``
        set, the rate while the command is above the filtered one (rising).
    v_max : float
        Largest command [V] (2.25 V, the highest voltage the paper tested).
    units : str
        ``"SI"`` or ``"beam"``.
    eta_fall : float or None
        Command-filter rate while the command is below the filtered one
        (falling) [1/s]: the ``"bouc-wen-asym"`` model. ``None`` (the
        published model, ``"bouc-wen"``) is one rate ``eta`` both ways.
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
    eta_fall: float | None = None

    def __post_init__(self) -> None:
        for name in ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "alpha_a", "alpha_b", "gamma"):
            object.__setattr__(self, name, V.nonnegative(name, getattr(self, name)))
        for name in ("x0", "beta"):
            object.__setattr__(self, name, V.real(name, getattr(self, name)))
        for name in ("A", "eta", "v_max"):
            object.__setattr__(self, name, V.positive(name, getattr(self, name)))
        object.__setattr__(self, "n", V.in_range("n", self.n, 1.0, 20.0))
        V.choice("units", self.units, ("SI", "beam"))
        if self.eta_fall is not None:
            object.__setattr__(self, "eta_fall", V.positive("eta_fall", self.eta_fall))
        if self.c0a + self.c1a <= 0.0:
            raise ValueError(f"c0a + c1a must be > 0, got {self.c0a + self.c1a!r}")
        if self.gamma + self.beta <= 0.0:
            raise ValueError(f"gamma + beta must be > 0, got {self.gamma + self.beta!r}")

    def replace(self, **changes: float | str | None) -> MRDamperParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def model(self) -> str:
        """``"bouc-wen"`` (one command-filter rate) or ``"bouc-wen-asym"`` (``eta_fall`` set)."""
        return MODELS[0] if self.eta_fall is None else MODELS[1]

    def kernel_args(self) -> tuple[float, ...]:
        """The parameters in the order ``mr_rates`` takes them (``KERNEL_FIELDS``).

        ``eta_fall`` is ``eta`` for the one-rate model: the kernel's falling
        branch then computes exactly what its rising branch does.
        """
        eta_fall = self.eta if self.eta_fall is None else self.eta_fall
        return tuple(float(getattr(self, name)) for name in KERNEL_FIELDS[:-1]) + (float(eta_fall),)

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
        """``1 / eta``: the command filter's time constant (of a rising command)."""
        return 1.0 / self.eta

    @property
    def filter_rate(self) -> float:
        """The command filter's larger rate, ``max(eta, eta_fall)``."""
        return self.eta if self.eta_fall is None else max(self.eta, self.eta_fall)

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

# --- Parameter files: the damper's fields in SI, written with repr (exact round trip).

#: The ``format`` entry of a parameter file (``write_params`` / ``read_params``).
PARAMS_FORMAT = "vivenv-mr-damper-params/1"
#: Top-level entries of a parameter file; ``fit`` (what made it) is optional.
FILE_KEYS = ("format", "model", "params", "fit")
#: Parameter sets shipped with the package (``resolve_params``): the published
#: values, and the sets identified on the shared record (``docs/model.md`` 9.7).
PACKAGED = {
    "spencer-1997": None,
    "identified-bouc-wen": "mr_identified_bouc-wen.json",
    "identified-bouc-wen-asym": "mr_identified_bouc-wen-asym.json",
}
_FLOAT_FIELDS = KERNEL_FIELDS + ("v_max",)


def params_to_dict(params: MRDamperParams) -> dict[str, float]:
    """The SI fields of ``params`` (``eta_fall`` only when set), as Python floats."""
    if params.units != "SI":
        raise ValueError(f"parameter files hold SI values, got units={params.units!r}")
    return {k: float(getattr(params, k)) for k in _FLOAT_FIELDS if getattr(params, k) is not None}


def params_from_dict(fields: Any, model: str | None = None) -> MRDamperParams:
    """``MRDamperParams`` (SI) from a mapping of field -> number; ValueError naming a bad entry.

    Every field but ``eta_fall`` (the ``"bouc-wen-asym"`` model only) and
    ``v_max`` (default 2.25) is required; ``gamma >= |beta|`` is required too
    (otherwise the Bouc-Wen element can return energy, ``docs/model.md`` 9.3).
    """
    if not isinstance(fields, dict):
        raise ValueError(f"params must be an object of field: number, got {fields!r}")
    unknown = sorted(set(fields) - set(_FLOAT_FIELDS))
    if unknown:
        raise ValueError(f"unknown damper parameter(s) {unknown}; allowed: {list(_FLOAT_FIELDS)}")
    missing = [k for k in KERNEL_FIELDS[:-1] if k not in fields]
    if missing:
        raise ValueError(f"missing damper parameter(s) {missing}")
    for k, val in fields.items():
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ValueError(f"damper parameter {k} must be a number, got {val!r}")
    if model is not None:
        V.choice("model", model, MODELS)
        if (model == MODELS[1]) != ("eta_fall" in fields):
            raise ValueError(f"model {model!r} {'needs' if model == MODELS[1] else 'has no'} "
                             f"parameter eta_fall")  # fmt: skip
    params = MRDamperParams(**{k: float(v) for k, v in fields.items()}, units="SI")
    if params.gamma < abs(params.beta):
        raise ValueError(f"gamma={params.gamma!r} must be >= |beta|={abs(params.beta)!r} "
                         f"(a dissipative Bouc-Wen element)")  # fmt: skip
    return params


def write_params(
    path: str | Path, params: MRDamperParams, fit: dict[str, Any] | None = None
) -> None:
    """Write ``params`` (SI) and what made them (``fit``) as JSON; floats by repr, exact."""
    doc: dict[str, Any] = {"format": PARAMS_FORMAT, "model": params.model,
                           "params": params_to_dict(params)}  # fmt: skip
    if fit is not None:
        doc["fit"] = fit
    Path(path).write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")


def read_params(path: str | Path) -> tuple[MRDamperParams, dict[str, Any]]:
    """``(params, fit)`` of a parameter file; ValueError with one line naming the problem."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as err:
        reason = err.strerror or err
        raise ValueError(f"cannot read parameter file {str(path)!r}: {reason}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"parameter file {str(path)!r} is not JSON: {err}") from None
    try:
        return _from_doc(doc)
    except ValueError as err:
        raise ValueError(f"parameter file {str(path)!r}: {err}") from None


def _from_doc(doc: Any) -> tuple[MRDamperParams, dict[str, Any]]:
    if not isinstance(doc, dict):
        raise ValueError("expected a JSON object")
    unknown = sorted(set(doc) - set(FILE_KEYS))
    if unknown:
        raise ValueError(f"unknown entr(y/ies) {unknown}; allowed: {list(FILE_KEYS)}")
    if doc.get("format") != PARAMS_FORMAT:
        raise ValueError(f"format must be {PARAMS_FORMAT!r}, got {doc.get('format')!r}")
    if "params" not in doc:
        raise ValueError("no 'params' entry")
    fit = doc.get("fit", {})
    if not isinstance(fit, dict):
        raise ValueError(f"'fit' must be an object, got {fit!r}")
    return params_from_dict(doc["params"], doc.get("model", MODELS[0])), fit


def load_params(spec: MRDamperParams | str | Path | None) -> tuple[MRDamperParams, dict[str, Any]]:
    """``(params, fit)`` of ``spec``: None (``SPENCER_1997``), a ``PACKAGED`` name, a file, or
    an SI ``MRDamperParams``; ``fit`` is the file's record of what made it (else empty)."""
    if spec is None:
        return SPENCER_1997, {}
    if isinstance(spec, MRDamperParams):
        if spec.units != "SI":
            raise ValueError(f"mr_params must be in SI units, got units={spec.units!r}")
        return spec, {}
    if not isinstance(spec, (str, Path)):
        raise TypeError(f"mr_params must be None, a name {sorted(PACKAGED)}, a parameter "
                        f"file or an MRDamperParams, got {spec!r}")  # fmt: skip
    if str(spec) in PACKAGED:
        name = PACKAGED[str(spec)]
        if name is None:
            return SPENCER_1997, {}
        return read_params(Path(__file__).parent / "data" / name)
    return read_params(spec)


def resolve_params(spec: MRDamperParams | str | Path | None) -> MRDamperParams:
    """The SI damper of ``spec`` (``load_params``)."""
    return load_params(spec)[0]
