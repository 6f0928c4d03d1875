"""Who is compared: the default controller lists of the evaluation, read from the table.

``default_controllers``: every viscous law and reference of the controller
table (``agents.registry``) and the committed policies; with
``device="mr"`` (``mr_controllers``) every MR law beside its viscous
counterpart (``ControllerSpec.counterpart``) and the committed MR policies.
``wanted`` puts the two references of the ARR columns first.
"""

from __future__ import annotations

from .. import registry
from ..control.policy import MODEL_FILE

POLICY_DIR = registry.POLICY_DIR
#: The committed trained policy that the main comparison includes.
DEFAULT_POLICY = POLICY_DIR / "ppo-semi-active"
#: The best semi-active policy (issue 17: residual PPO around groundhook-hybrid-scheduled).
BEST_POLICY = POLICY_DIR / "best-semi-active"
#: Every committed policy the default evaluation includes (semi-active, active, variable k).
COMMITTED_POLICIES = (
    BEST_POLICY,
    DEFAULT_POLICY,
    POLICY_DIR / "ppo-active",
    POLICY_DIR / "ppo-kc",
    POLICY_DIR / "ppo-kc-passive",  # the energy-feasible spring (stiffness_passive=True)
    POLICY_DIR / "ppo-kc-passive-eta05",  # the same with a lossy store (stiffness_recovery=0.5)
)
#: The committed policies trained on the MR damper (``--device mr``), and the viscous
#: policy each is the counterpart of in the two-device table.
MR_POLICIES = {POLICY_DIR / "ppo-mr": DEFAULT_POLICY, POLICY_DIR / "sac-mr": None}
#: The references of the ARR columns.
REF_NONE, REF_BEST = "none", "best-passive"


def default_controllers(references: bool = True, device: str = "viscous") -> list[str]:
    """Every classical law (and reference, unless told not) and the committed policies;
    with ``device="mr"``, ``mr_controllers()``."""
    if device == "mr":
        return mr_controllers()
    names = [
        s.name
        for s in registry.specs("viscous")
        if s.in_default and (references or not s.reference)
    ]
    for policy in COMMITTED_POLICIES:
        if (policy / "model.zip").is_file():
            names.append(str(policy))
        else:
            print(f"note: no committed policy at {policy}; left out")
    return names


def mr_controllers() -> list[str]:
    """``--device mr``'s default: the references, every MR law with its viscous
    counterpart, and the committed MR policies with theirs."""
    names = ["none", "den-hartog", "mr-passive-off", "mr-passive-on"]
    for spec in registry.specs("mr"):
        if spec.counterpart is not None:
            names.append(spec.counterpart)
        names.append(spec.name)
    for policy, counterpart in MR_POLICIES.items():
        if (policy / MODEL_FILE).is_file():
            names += [str(counterpart)] if counterpart is not None else []
            names.append(str(policy))
        else:
            print(f"note: no committed policy at {policy}; left out")
    return list(dict.fromkeys(names))


def wanted(names: list[str]) -> list[str]:
    """``names`` without repeats, after the ARR references they lack."""
    unique = list(dict.fromkeys(names))
    return [r for r in (REF_NONE, REF_BEST) if r not in unique] + unique
