"""Controllers, training and evaluation for the ``vivenv`` environments.

``agents`` may import stable-baselines3 and torch (lazily); ``vivenv`` never
does. Every controller shares SB3's ``predict(obs, deterministic=True) ->
(action, state)``, so the evaluation loop treats classical laws and trained
policies alike.

Rooms (``docs/design.md``): ``common`` (command-line and file helpers, the
cache folder, the physics fingerprints), ``control`` (the classical laws),
``references`` (control on the true model), ``evaluation`` (rollouts,
conditions, statistics, tuned baselines, the evaluate command), ``training``
(the train command and its machinery), ``tune`` (Ray Tune trials).
``registry`` is the controller table; the two packages that fill it
(``control``, ``references``) are imported here, so the table is complete
whatever module of ``agents`` a program imports first.
"""

from vivenv.physics.tmd import DenHartog, den_hartog, tuned_device

from . import control, references  # noqa: F401  (they register the controller table)
from .control.base import Controller, no_absorber, passive
from .control.groundhook import Groundhook, VelocityFeedback
from .evaluation.rollout import DEFAULT_SPEEDS, EvalSettings, rollout
from .registry import CLASSICAL, make_controller

__all__ = [
    "CLASSICAL",
    "DEFAULT_SPEEDS",
    "Controller",
    "DenHartog",
    "EvalSettings",
    "Groundhook",
    "VelocityFeedback",
    "den_hartog",
    "make_controller",
    "no_absorber",
    "passive",
    "rollout",
    "tuned_device",
]
