"""Wrappers for ``BeamTMDEnv``: flow-speed randomisation, schedules and turbulence, sensor
noise, actuator lag, randomised plant parameters.

They reach the base environment only through Gymnasium 1.x means
(``env.unwrapped``, ``get_wrapper_attr``), validate their arguments in
``__init__`` (ValueError quoting the value) and draw random numbers from
seeded generators, so ``reset(seed=...)`` makes a wrapped episode
reproducible. They compose with gymnasium's own wrappers
(``FrameStackObservation``, ``NormalizeObservation`` ...) and, like them,
record their constructor arguments (``gymnasium.utils.RecordConstructorArgs``),
so ``env.spec`` describes the wrapped env and ``gym.make(env.spec)`` rebuilds it.

Flow wrappers stack: a ``FlowSchedule`` (at most one) sets the level of each
step and every ``FlowTurbulence`` multiplies it, in whichever order they are
applied; the outermost of them sets the speed before each step.
``agents.conditions.BatchConditions`` applies the same arithmetic to a
``BeamTMDVecEnv`` (bit for bit).

The wrappers live in one module per family (``flow``, ``sensing``,
``actuation``, ``randomisation``); every public name is importable from
here, ``from vivenv.wrappers import FlowSchedule``, as before the split.
"""

from .actuation import ActuatorLag
from .flow import (
    RESET_FLOW_OPTIONS,
    SCHEDULE_MODES,
    FlowSchedule,
    FlowTurbulence,
    RandomFlowSpeed,
    SpeedProfile,
    turbulence_rng,
)
from .randomisation import ParamRanges, RandomParams, params_rng
from .sensing import MAX_NOISE_STD, NOISELESS, SensorNoise, noise_rng

__all__ = [
    "MAX_NOISE_STD",
    "NOISELESS",
    "RESET_FLOW_OPTIONS",
    "SCHEDULE_MODES",
    "ActuatorLag",
    "FlowSchedule",
    "FlowTurbulence",
    "ParamRanges",
    "RandomFlowSpeed",
    "RandomParams",
    "SensorNoise",
    "SpeedProfile",
    "noise_rng",
    "params_rng",
    "turbulence_rng",
]
