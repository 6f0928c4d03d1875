"""The controller table: every controller name, who builds it, what it needs.

One ``ControllerSpec`` per name, in the spirit of Gymnasium's
``register(id, entry_point="package.module:attr", kwargs=...)``: the builder
is named by a string and imported only when a controller is built
(``resolve``), so the table itself imports nothing heavy. Each family of
laws declares its own entries where it lives (``agents/control/__init__.py``,
``agents/references/__init__.py``); ``import agents`` loads both packages, so
the table is complete before any lookup (``docs/design.md``).

This module is the bottom floor of the agents wing: it imports nothing
from ``agents``. A builder is ``build(b: Build, **spec.kwargs) ->
Controller``; ``make_controller`` checks the tuned constants, resolves the
entry point, builds and names the controller. A name that is not in the
table is a committed policy (a folder of ``POLICY_DIR``, ``policy_names()``)
or a path to a run directory (a trained policy, loaded by ``POLICY_LOADER``).

Derived views, computed from the table when read: ``CLASSICAL`` (the viscous
names: laws and references, table order), ``NEEDS_TUNING``, ``REFERENCES``,
``OPTIMAL`` (the LQG family: name -> (mode, scheduled)), ``MR_CONTROLLERS``,
``MR_NEEDS_TUNING``, ``KNOWN`` (every name) and ``VISCOUS_COUNTERPART``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from vivenv import SystemParams
from vivenv.physics.tmd import tuned_device

#: What a controller drives (``ControllerSpec.control_class``).
CONTROL_CLASSES = ("passive", "semi-active", "semi-active-kc", "active")
DEVICES = ("viscous", "mr")
#: Builds the trained policy of a run directory (``config.yaml`` and ``model.zip``).
POLICY_LOADER = "agents.control.policy:PolicyController.load"
#: The committed trained policies: run directories named by their folder
#: (``best-semi-active``...), shipped as package data, so a name finds its
#: policy from any working directory and from an installed wheel.
POLICY_DIR = Path(__file__).resolve().with_name("policies")
#: What makes a folder of ``POLICY_DIR`` a policy (``agents.control.policy.MODEL_FILE``).
_POLICY_MODEL = "model.zip"


@dataclass(frozen=True)
class ControllerSpec:
    """One entry of the controller table.

    Attributes
    ----------
    name : str
        The name the command line and ``make_controller`` accept.
    entry_point : str
        ``"package.module:attr"`` of the builder, ``build(b: Build, **kwargs)``.
    kwargs : mapping
        Fixed keyword arguments of the builder.
    needs_tuning : bool
        Whether the builder needs tuned constants (``agents.evaluation.tuning``).
    constants_of : str or None
        Whose tuned constants it needs, if not its own (the references start from
        a tuned law's).
    tuner : str or None
        Entry point of the tuner of its constants (``agents.evaluation.tuners``):
        ``tuner(device, settings, done) -> constants``; implies ``needs_tuning``.
    control_class : str
        What it drives: "passive" (a fixed absorber), "semi-active" (the damping),
        "semi-active-kc" (spring and damping) or "active" (a force).
    device : str
        The damper: "viscous" or "mr" (the magnetorheological damper).
    reference : bool
        A reference on the true model and state (not deployable).
    counterpart : str or None
        For an MR law, the viscous law it is compared with (the two-device table).
    in_default : bool
        Whether the default evaluation (``agents.evaluation.lineup``) includes it;
        False for controllers too slow for the main job (run them by name).
    """

    name: str
    entry_point: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    needs_tuning: bool = False
    constants_of: str | None = None
    tuner: str | None = None
    control_class: str = "semi-active"
    device: str = "viscous"
    reference: bool = False
    counterpart: str | None = None
    in_default: bool = True

    def __post_init__(self) -> None:
        if not self.name or any(ch.isspace() for ch in self.name) or "/" in self.name:
            raise ValueError(f"name must be a non-empty word without '/', got {self.name!r}")
        for what, point in (("entry_point", self.entry_point), ("tuner", self.tuner)):
            if point is not None and (point.count(":") != 1 or not all(point.split(":"))):
                raise ValueError(f"{self.name}: {what} must be 'package.module:attr', "
                                 f"got {point!r}")  # fmt: skip
        if self.control_class not in CONTROL_CLASSES:
            raise ValueError(f"{self.name}: control_class must be one of {CONTROL_CLASSES}, "
                             f"got {self.control_class!r}")  # fmt: skip
        if self.device not in DEVICES:
            raise ValueError(f"{self.name}: device must be one of {DEVICES}, got {self.device!r}")
        if (self.tuner or self.constants_of) and not self.needs_tuning:
            raise ValueError(f"{self.name}: a tuner or constants_of implies needs_tuning=True")
        object.__setattr__(self, "kwargs", MappingProxyType(dict(self.kwargs)))

    @property
    def tuned_name(self) -> str:
        """The entry of the tuned constants the builder reads."""
        return self.constants_of or self.name


@dataclass(frozen=True)
class Build:
    """What a builder gets besides its spec's ``kwargs``.

    Attributes
    ----------
    name : str
        The controller's name.
    base : SystemParams
        The beam and flow (the plant; its absorber is the seed's).
    device : SystemParams
        The design device the laws drive: ``tuned_device(base)``.
    constants : mapping
        The tuned constants of ``spec.tuned_name`` ({} if it needs none).
    tuned : mapping
        Every tuned constant (a reference builds its warm-start law from them).
    """

    name: str
    base: SystemParams
    device: SystemParams
    constants: Mapping[str, Any]
    tuned: Mapping[str, Any]


#: The table: name -> spec, in registration order.
_TABLE: dict[str, ControllerSpec] = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add ``spec`` to the table; a name already there is refused (ValueError)."""
    if spec.name in _TABLE:
        raise ValueError(f"controller {spec.name!r} is already registered "
                         f"(by {_TABLE[spec.name].entry_point})")  # fmt: skip
    _TABLE[spec.name] = spec
    return spec


def unregister(name: str) -> ControllerSpec:
    """Remove ``name`` from the table (tests that add a toy law); its spec."""
    if name not in _TABLE:
        raise ValueError(unknown_message(name))
    return _TABLE.pop(name)


def names(device: str | None = None) -> tuple[str, ...]:
    """The names in the table (of ``device`` only, if given), in table order."""
    return tuple(s.name for s in specs(device))


def specs(device: str | None = None) -> tuple[ControllerSpec, ...]:
    """The specs in table order (of ``device`` only, if given)."""
    return tuple(s for s in _TABLE.values() if device is None or s.device == device)


def known(name: str) -> bool:
    """Whether ``name`` is in the table."""
    return name in _TABLE


def spec(name: str) -> ControllerSpec:
    """The spec of ``name``; ValueError listing the table if it is not there."""
    try:
        return _TABLE[name]
    except KeyError:
        raise ValueError(unknown_message(name)) from None


def policy_names() -> tuple[str, ...]:
    """The committed policies' names: the folders of ``POLICY_DIR`` that hold a model."""
    if not POLICY_DIR.is_dir():
        return ()
    return tuple(sorted(p.name for p in POLICY_DIR.iterdir() if (p / _POLICY_MODEL).is_file()))


def committed_policy(name: str) -> Path | None:
    """The run directory of committed policy ``name`` (not a table name), or None."""
    if name in _TABLE or name not in policy_names():
        return None
    return POLICY_DIR / name


def unknown_message(name: str) -> str:
    """The one-line error of an unknown controller name: the table and the committed policies."""
    policies = ", ".join(policy_names())
    return (f"unknown controller {name!r}: not one of {', '.join(_TABLE)}, "
            f"nor a committed policy ({policies}), nor a run directory")  # fmt: skip


def resolve(entry_point: str) -> Any:
    """The object ``"package.module:attr.attr"`` names (the module imported now)."""
    module, _, attr = entry_point.partition(":")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def make_controller(
    name: str, tuned: Mapping[str, Any] | None = None, base: SystemParams | None = None
) -> Any:
    """The controller called ``name``, or the trained policy in run directory ``name``.

    Parameters
    ----------
    name : str
        A name of the table (``names()``), of a committed policy
        (``policy_names()``) or a path to a run directory (``config.yaml`` and
        ``model.zip`` inside).
    tuned : mapping, optional
        Output of ``agents.evaluation.tuning.load_or_optimise``; required for
        the specs with ``needs_tuning``.
    base : SystemParams, optional
        The beam and flow (default ``SystemParams()``, the seed's absorber).
    """
    if name not in _TABLE:
        committed = committed_policy(name)
        if committed is not None:
            return resolve(POLICY_LOADER)(str(committed))
        if Path(name).is_dir():
            return resolve(POLICY_LOADER)(name)
        raise ValueError(unknown_message(name))
    s = _TABLE[name]
    if s.needs_tuning and (tuned is None or s.tuned_name not in tuned):
        where = "" if s.device == "viscous" else f", device={s.device!r}"
        raise ValueError(f"controller {name!r} needs tuned constants "
                         f"(agents.evaluation.tuning{where})")  # fmt: skip
    base = base or SystemParams()
    tuned = tuned or {}
    b = Build(name, base, tuned_device(base), tuned.get(s.tuned_name, {}), tuned)
    controller = resolve(s.entry_point)(b, **s.kwargs)
    controller.name = name
    return controller


def _views() -> dict[str, Any]:
    viscous, mr = specs("viscous"), specs("mr")
    return {
        "CLASSICAL": tuple(s.name for s in viscous),
        "NEEDS_TUNING": frozenset(s.name for s in viscous if s.needs_tuning),
        "REFERENCES": tuple(s.name for s in viscous if s.reference),
        "OPTIMAL": {
            s.name: (s.kwargs["mode"], s.kwargs["scheduled"])
            for s in viscous
            if s.entry_point == "agents.control.lqg:build"
        },  # fmt: skip
        "MR_CONTROLLERS": tuple(s.name for s in mr),
        "MR_NEEDS_TUNING": frozenset(s.name for s in mr if s.needs_tuning),
        "KNOWN": names("viscous") + names("mr"),
        "VISCOUS_COUNTERPART": {s.name: s.counterpart for s in mr if s.counterpart},
    }


_VIEWS = ("CLASSICAL", "NEEDS_TUNING", "REFERENCES", "OPTIMAL", "MR_CONTROLLERS",
          "MR_NEEDS_TUNING", "KNOWN", "VISCOUS_COUNTERPART")  # fmt: skip


def __getattr__(attr: str) -> Any:
    # The views are read from the table when asked for, so a family that registers
    # later (or a test's toy law) is in them.
    if attr in _VIEWS:
        return _views()[attr]
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")
