"""The MR damper in the beam's units: similitude with the paper's test (``docs/model.md`` 9.4).

``dimensionless_mr`` maps a dimensional damper (``mr_damper.SPENCER_1997`` by
default) onto the beam's units (forces ``E I / l**2``, lengths ``l``, time
``T``) with three scales: the paper's 1.5 cm stroke becomes a reference
stroke of the absorber, the paper's 2.5 Hz the beam's first frequency, and
the force unit is set by the equivalent viscous damping the full command
should reach there.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

from .. import validation as V
from .mr_damper import simulate_sinusoid
from .mr_params import (
    SPENCER_1997,
    SPENCER_TEST_AMPLITUDE,
    SPENCER_TEST_FREQUENCY_HZ,
    MRDamperParams,
)

#: The environment's control interval (``vivenv.envs.config.DEFAULT_CONTROL_DT``),
#: repeated here because the physics layer does not import the environments.
CONTROL_DT = 0.025
#: Reference stroke of the scaling [span]: the Den Hartog absorber's stroke at
#: lock-in is 0.010-0.014 (u = 0.9-1.3, ``docs/model.md`` section 9.4).
REFERENCE_STROKE = 0.015
#: Equivalent viscous damping of the full command at the reference stroke and
#: frequency: the semi-active environment's default ``c_max``.
REFERENCE_C_MAX = 5.0


@dataclass(frozen=True)
class MRScaling:
    """The MR damper in the beam's units, and the scales that put it there.

    Attributes
    ----------
    params : MRDamperParams
        The dimensionless damper (``units="beam"``): forces by ``E I / l**2``,
        lengths by ``l``, time by ``T``, command in volts.
    length_unit, time_unit, force_unit : float
        The prototype's metres, seconds and newtons per beam unit: ``x_SI =
        length_unit * x``, ``t_SI = time_unit * t``, ``F_SI = force_unit * f``.
    stroke_ref, omega_ref : float
        Reference stroke amplitude [span] and angular frequency (dimensionless).
    c_eq_min, c_eq_max : float
        Equivalent viscous damping ``E / (pi omega a**2)`` at zero and full
        command at the reference stroke and frequency (dimensionless, as ``c``).
    force_capacity : float
        Peak ``|F|`` at full command in the reference test (dimensionless).
    force_ratio : float
        ``force_capacity / (c_ref omega_ref stroke_ref)``: against the force
        amplitude of the passive damping ``c_ref`` (Den Hartog's, 1.24, by default).
    time_constant, control_intervals : float
        Command time constant ``1 / eta`` (dimensionless) and in control intervals.
    """

    params: MRDamperParams
    length_unit: float
    time_unit: float
    force_unit: float
    stroke_ref: float
    omega_ref: float
    c_eq_min: float
    c_eq_max: float
    force_capacity: float
    force_ratio: float
    time_constant: float
    control_intervals: float


def _convert(p: MRDamperParams, length: float, time: float, force: float,
             preload: bool) -> MRDamperParams:  # fmt: skip
    """``p`` (SI) in units of ``length`` [m], ``time`` [s] and ``force`` [N]."""
    stiff = length / force  # N/m -> force unit per length unit
    visc = length / (time * force)  # N s/m -> force unit per velocity unit
    return dataclasses.replace(
        p, c0a=p.c0a * visc, c0b=p.c0b * visc, c1a=p.c1a * visc, c1b=p.c1b * visc,
        k0=p.k0 * stiff, k1=p.k1 * stiff, alpha_a=p.alpha_a * stiff, alpha_b=p.alpha_b * stiff,
        x0=p.x0 / length if preload else 0.0, gamma=p.gamma * length**p.n,
        beta=p.beta * length**p.n, eta=p.eta * time, units="beam",
        eta_fall=None if p.eta_fall is None else p.eta_fall * time,
    )  # fmt: skip


def dimensionless_mr(
    params: MRDamperParams = SPENCER_1997,
    *,
    stroke_ref: float = REFERENCE_STROKE,
    omega_ref: float | None = None,
    c_eq_max: float = REFERENCE_C_MAX,
    time_unit: float | None = None,
    c_ref: float | None = None,
    preload: bool = False,
    control_dt: float = CONTROL_DT,
) -> MRScaling:
    """The damper ``params`` (SI) in the beam's units, by similitude with the paper's test.

    Three scales (``docs/model.md`` section 9.4): the paper's 1.5 cm stroke
    becomes ``stroke_ref`` span (``length_unit = 0.015 / stroke_ref`` m); the
    beam's time unit is ``time_unit`` seconds, by default the one that puts
    the paper's 2.5 Hz at ``omega_ref`` (the first mode in fluid, 8.786,
    by default), so the reference test *is* the paper's test and the loop
    shapes carry over; the force unit makes the full command's equivalent
    viscous damping at the reference stroke and frequency equal ``c_eq_max``.

    ``preload=False`` drops the accumulator's static force ``-k1 x0``: in the
    beam it only shifts the absorber's static position and does no work over
    a cycle. ``c_ref`` (default Den Hartog's ``c`` for the default beam) is the
    passive damping that ``force_ratio`` compares with.
    """
    from .params import SystemParams
    from .tmd import den_hartog

    if params.units != "SI":
        raise ValueError(f"params must be in SI units, got units={params.units!r}")
    stroke_ref = V.in_range("stroke_ref", stroke_ref, 0.0, 0.5, open_low=True)
    c_eq_max = V.positive("c_eq_max", c_eq_max)
    control_dt = V.positive("control_dt", control_dt)
    dh = den_hartog(SystemParams())
    omega_ref = dh.omega_1 if omega_ref is None else V.positive("omega_ref", omega_ref)
    c_ref = dh.c if c_ref is None else V.positive("c_ref", c_ref)
    omega_test = 2.0 * math.pi * SPENCER_TEST_FREQUENCY_HZ
    time_unit = omega_ref / omega_test if time_unit is None else V.positive("time_unit", time_unit)
    length_unit = SPENCER_TEST_AMPLITUDE / stroke_ref
    # the reference test in SI: stroke length_unit * stroke_ref, frequency omega_ref / time_unit
    amp_si, omega_si = SPENCER_TEST_AMPLITUDE, omega_ref / time_unit
    on = simulate_sinusoid(params, amp_si, omega_si, params.v_max)
    off = simulate_sinusoid(params, amp_si, omega_si, 0.0)
    # E_beam = E_SI / (force_unit length_unit) = c_eq_max pi omega_ref stroke_ref**2
    force_unit = on.energy / (length_unit * c_eq_max * math.pi * omega_ref * stroke_ref**2)
    beam = _convert(params, length_unit, time_unit, force_unit, preload)
    mean = float(on.force.mean())
    capacity = max(on.force_max - mean, mean - on.force_min) / force_unit
    return MRScaling(
        params=beam, length_unit=length_unit, time_unit=time_unit, force_unit=force_unit,
        stroke_ref=stroke_ref, omega_ref=omega_ref, c_eq_min=c_eq_max * off.energy / on.energy,
        c_eq_max=c_eq_max, force_capacity=capacity,
        force_ratio=capacity / (c_ref * omega_ref * stroke_ref),
        time_constant=1.0 / beam.eta, control_intervals=1.0 / (beam.eta * control_dt),
    )  # fmt: skip


@functools.lru_cache(maxsize=1)
def default_scaling() -> MRScaling:
    """``dimensionless_mr()`` with its defaults: the damper of ``device="mr"`` environments."""
    return dimensionless_mr()


@functools.lru_cache(maxsize=16)
def _scaling_of(params: MRDamperParams) -> MRScaling:
    return dimensionless_mr(params)


def scaling_of(params: MRDamperParams | None) -> MRScaling:
    """The env's scaling of the SI damper ``params``: ``dimensionless_mr(params)``, cached.

    ``None`` and ``SPENCER_1997`` are ``default_scaling()`` (the same object):
    an identified damper is scaled exactly as the published one is.
    """
    if params is None or params == SPENCER_1997:
        return default_scaling()
    return _scaling_of(params)
