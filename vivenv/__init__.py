"""vivenv: vortex-induced vibration of a viscoelastic beam with a tuned mass damper.

The physics layer's public names (``SystemParams``, ``Simulator``,
``linear_stability`` ...) are importable from here; the environment is
registered as ``vivenv/BeamTMD-v0`` and the wide damper as
``vivenv/BeamTMDWide-v0`` (alias ``vivenv/BeamTMD-v1``); wrappers and the batched SB3 env live
in ``vivenv.wrappers`` and ``vivenv.vector`` (see ``docs/design.md``).
"""

from . import physics
from .physics import *  # noqa: F403  (the physics layer's public names)

__all__ = list(physics.__all__)
__version__ = "0.1.0"

# Registered on import (gymnasium only; the env module itself loads on gym.make).
import gymnasium as _gym  # noqa: E402

from .envs.config import ENV_IDS as _IDS  # noqa: E402

if _IDS.default not in _gym.registry:
    _gym.register(_IDS.default, entry_point="vivenv.envs.beam_tmd:BeamTMDEnv",
                  max_episode_steps=1000)  # fmt: skip
if _IDS.wide not in _gym.registry:
    from .envs.config import V1_KWARGS as _V1

    _gym.register(_IDS.wide, entry_point="vivenv.envs.beam_tmd:BeamTMDEnv",
                  max_episode_steps=1000, kwargs=dict(_V1))  # fmt: skip
# The wide damper's former id, kept working as an alias of the same spec. Not
# registered as its own spec: Gymnasium reads "-v0" and "-v1" of one name as
# versions and warns "out of date" on every make of v0 (registration.py,
# find_highest_version looks at the specs' own ids, not at the registry's keys).
_gym.registry.setdefault(_IDS.wide_alias, _gym.registry[_IDS.wide])
