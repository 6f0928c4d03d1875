"""References on the true model and state (not deployable): ``optimal``, ``mpc``, ...

Modules: ``base`` (the ``Reference`` interface: reading the true state,
replaying a history), ``optimal`` (the damping history optimised offline
per episode), ``mpc`` (receding-horizon sampling control), ``gradient``
(``optimal-gradient``: the history optimised by L-BFGS-B, its
finite-difference gradients batched by ``lockstep``), ``planning``
(batched exact copies of the plant), ``cache`` (the histories, replayed).
Beside them, deployable in principle: ``mpc_observer`` (``mpc`` on the state
estimate of ``estimator``, an ensemble Kalman filter on the design model).

Below: their entries in the controller table (``agents.registry``). They
start from the tuned scheduled hybrid law, so they need its tuned constants.
"""

from ..registry import ControllerSpec, register

#: The law the references start from / fall back on (a table name).
WARM_START_LAW = "groundhook-hybrid-scheduled"

for _kind in ("optimal", "mpc"):
    register(
        ControllerSpec(
            _kind,
            "agents.references.optimal:build",
            {"kind": _kind},
            needs_tuning=True,
            constants_of=WARM_START_LAW,
            reference=True,
        )
    )
del _kind
# Deployable in principle (the model, an estimate of the state): not a reference. Not in
# the main job: it filters and plans every step of every episode (about 4 CPU-min on the
# nominal grid); results/observer holds its evaluation.
register(
    ControllerSpec(
        "mpc-observer",
        "agents.references.mpc_observer:build",
        needs_tuning=True,
        constants_of=WARM_START_LAW,
        in_default=False,
    )
)
# L-BFGS-B over the whole history, started from the law, optimal and mpc (their caches).
# In the main job through its committed histories (the default budget costs about 23
# CPU-min on the nominal grid, docs/optimality.md); any other grid computes them.
register(
    ControllerSpec(
        "optimal-gradient",
        "agents.references.gradient:build",
        needs_tuning=True,
        constants_of=WARM_START_LAW,
        reference=True,
    )
)
# L-BFGS-B to convergence on the exact gradient of the JAX twin (vivenv.diff, the diff
# extra), started from the law, optimal, mpc, optimal-gradient (where cached) and random
# bang-bang histories. In the main job through its committed histories; any other grid
# computes them (docs/optimality.md gives the cost).
register(
    ControllerSpec(
        "optimal-adjoint",
        "agents.references.adjoint:build",
        needs_tuning=True,
        constants_of=WARM_START_LAW,
        reference=True,
    )
)
