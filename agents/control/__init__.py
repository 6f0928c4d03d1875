"""The classical control laws, and their entries in the controller table.

Modules: ``base`` (the controller interface, passive absorbers),
``groundhook`` (the groundhook family, velocity feedback, the speed-scheduled
laws), ``lqg`` (LQG and clipped-optimal on the linearised model; its design
and Kalman filter in ``lqg_design``), ``stiffness`` (the variable-stiffness
absorber's laws), ``mr`` (the MR damper's laws), ``policy`` (a trained policy
as a controller).

Below: each family's ``register`` lines (``agents.registry``). The builders
are named by strings and imported only when a controller is built, so
importing this package imports nothing but the registry. The order is the
table's (and the evaluation's columns').
"""

from ..registry import ControllerSpec, register

_BASE = "agents.control.base:"
_GH = "agents.control.groundhook:"
_KC = "agents.control.stiffness:"
_MR = "agents.control.mr:"
_TUNERS = "agents.evaluation.tuners:"

# --- passive absorbers (agents.control.base)
for spec in (
    ControllerSpec("none", _BASE + "build_none", control_class="passive"),
    ControllerSpec("passive", _BASE + "build_passive", control_class="passive"),
    ControllerSpec("den-hartog", _BASE + "build_passive", {"design": True},
                   control_class="passive"),
    ControllerSpec("best-passive", _BASE + "build_passive", {"design": True, "tuned": ("c",)},
                   needs_tuning=True, tuner=_TUNERS + "best_c", control_class="passive"),
    ControllerSpec("best-passive-kc", _BASE + "build_passive",
                   {"design": True, "tuned": ("k", "c")}, needs_tuning=True,
                   tuner=_TUNERS + "best_kc", control_class="passive"),
):  # fmt: skip
    register(spec)

# --- groundhook family, velocity feedback, scheduled laws (agents.control.groundhook)
for spec in (
    ControllerSpec("groundhook-velocity", _GH + "build_groundhook", {"signal": "velocity"}),
    ControllerSpec("groundhook-displacement", _GH + "build_groundhook",
                   {"signal": "displacement"}),
    ControllerSpec("groundhook-velocity-continuous", _GH + "build_groundhook",
                   {"signal": "velocity", "continuous": True, "tuned": ("gain",)},
                   needs_tuning=True, tuner=_TUNERS + "groundhook_velocity_gain"),
    ControllerSpec("groundhook-displacement-continuous", _GH + "build_groundhook",
                   {"signal": "displacement", "continuous": True, "tuned": ("gain",)},
                   needs_tuning=True, tuner=_TUNERS + "groundhook_displacement_gain"),
    ControllerSpec("groundhook-hybrid", _GH + "build_groundhook",
                   {"signal": "hybrid", "tuned": ("angle",)}, needs_tuning=True,
                   tuner=_TUNERS + "hybrid_angle"),
    ControllerSpec("velocity-feedback", _GH + "build_velocity_feedback", needs_tuning=True,
                   tuner=_TUNERS + "velocity_feedback_gain", control_class="active"),
    ControllerSpec("passive-scheduled", _GH + "build_scheduled_damping", needs_tuning=True,
                   tuner=_TUNERS + "scheduled_c"),
    ControllerSpec("groundhook-hybrid-scheduled", _GH + "build_scheduled_groundhook",
                   needs_tuning=True, tuner=_TUNERS + "scheduled_angle"),
):  # fmt: skip
    register(spec)

# --- the variable-stiffness absorber (agents.control.stiffness, control="semi-active-kc")
for spec in (
    ControllerSpec("passive-kc-scheduled", _KC + "build_scheduled", needs_tuning=True,
                   tuner=_TUNERS + "scheduled_kc", control_class="semi-active-kc"),
    ControllerSpec("kc-retuning", _KC + "build_retuning", needs_tuning=True,
                   tuner=_TUNERS + "retuning_kc", control_class="semi-active-kc"),
):  # fmt: skip
    register(spec)

# --- LQG and clipped-optimal on the linearised model (agents.control.lqg), designed at
# u = 1 or scheduled on the observed flow speed; no tuned constants.
for name, mode, scheduled in (
    ("lqg", "active", False),
    ("lqg-scheduled", "active", True),
    ("clipped-optimal", "clipped", False),
    ("clipped-optimal-continuous", "continuous", False),
    ("clipped-optimal-scheduled", "clipped", True),
    ("clipped-optimal-continuous-scheduled", "continuous", True),
):
    cls = "active" if mode == "active" else "semi-active"
    register(ControllerSpec(name, "agents.control.lqg:build",
                            {"mode": mode, "scheduled": scheduled}, control_class=cls))  # fmt: skip

# --- the MR damper's laws (agents.control.mr, device="mr"); counterpart: the viscous law
# each is compared with (``agents.evaluate --device mr``).
for spec in (
    ControllerSpec("mr-passive-off", _MR + "build_constant", {"command": "off"}, device="mr"),
    ControllerSpec("mr-passive-on", _MR + "build_constant", {"command": "on"}, device="mr"),
    ControllerSpec("mr-best-constant", _MR + "build_constant", needs_tuning=True,
                   tuner=_TUNERS + "mr_constant", device="mr", counterpart="best-passive"),
    ControllerSpec("mr-groundhook-velocity", _MR + "build_groundhook", {"signal": "velocity"},
                   device="mr", counterpart="groundhook-velocity"),
    ControllerSpec("mr-groundhook-displacement", _MR + "build_groundhook",
                   {"signal": "displacement"}, device="mr",
                   counterpart="groundhook-displacement"),
    ControllerSpec("mr-groundhook-velocity-continuous", _MR + "build_groundhook",
                   {"signal": "velocity", "continuous": True}, needs_tuning=True,
                   tuner=_TUNERS + "mr_groundhook_velocity_gain", device="mr",
                   counterpart="groundhook-velocity-continuous"),
    ControllerSpec("mr-groundhook-displacement-continuous", _MR + "build_groundhook",
                   {"signal": "displacement", "continuous": True}, needs_tuning=True,
                   tuner=_TUNERS + "mr_groundhook_displacement_gain", device="mr",
                   counterpart="groundhook-displacement-continuous"),
    ControllerSpec("mr-energy", _MR + "build_max_dissipation", device="mr"),
    ControllerSpec("mr-clipped-optimal", _MR + "build_clipped_optimal", {"mode": "clipped"},
                   device="mr", counterpart="clipped-optimal"),
    ControllerSpec("mr-clipped-optimal-continuous", _MR + "build_clipped_optimal",
                   {"mode": "continuous"}, device="mr",
                   counterpart="clipped-optimal-continuous"),
    ControllerSpec("mr-lyapunov", _MR + "build_clipped_optimal", {"mode": "lyapunov"},
                   device="mr"),
):  # fmt: skip
    register(spec)

del spec, name, mode, scheduled, cls
