"""Controllers on the energy-feasible spring: laws, committed policy, --stiffness-passive."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agents import registry
from agents.control.resetting import FeasibleRetuningKC, ResettingKC
from agents.evaluation.rollout import EvalSettings
from agents.evaluation.tuning import lookup, tuned_device
from vivenv.envs.stiffness import action_to_stiffness
from vivenv.vector import BeamTMDVecEnv

DEV = tuned_device()
POLICY = Path(__file__).resolve().parents[1] / "agents" / "policies" / "ppo-kc-passive"
TUNED = lookup(EvalSettings(), files=None)


def _work_totals(controller, speeds=(0.6, 1.0, 1.5), n_steps=300):
    """Run ``controller`` on its env; every step's ``stiffness_work_total`` per copy."""
    venv = BeamTMDVecEnv(len(speeds), seed=3, flow_speed=list(speeds), warmup=5.0,
                         max_episode_steps=n_steps + 1, **controller.env_kwargs)  # fmt: skip
    controller.bind(venv)
    obs, totals, ks = venv.reset(), [], []
    for _ in range(n_steps):
        obs, _, dones, infos = venv.step(controller.predict(obs, deterministic=True)[0])
        assert not dones.any()
        totals.append([i["stiffness_work_total"] for i in infos])
        ks.append([i["stiffness"] for i in infos])
    venv.close()
    return np.array(totals), np.array(ks)


@pytest.mark.parametrize("name", ["kc-resetting", "kc-retuning-feasible"])
def test_feasible_laws_never_supply_net_energy(name):
    law = registry.make_controller(name, TUNED)
    assert law.env_kwargs["stiffness_passive"] is True
    assert registry.spec(name).control_class == "semi-active-kc"
    totals, ks = _work_totals(law)
    assert totals.max() <= 0.0
    assert totals[-1].max() < 0.0  # they take energy out ...
    assert np.ptp(ks, axis=0).min() > 1.0  # ... with a spring that moves at every speed


def test_resetting_law_switches_on_the_stroke():
    law = ResettingKC(DEV, 20.0, 0.5, 1.0)
    law.bind(BeamTMDVecEnv(1, **law.env_kwargs))
    names = law.info.obs_names
    obs = np.zeros((2, len(names)), np.float32)
    obs[:, names.index("stroke")] = [0.5, 0.5]
    obs[:, names.index("stroke_rate")] = [0.2, -0.2]  # moving out, returning
    a = law.predict(obs)[0]
    k = action_to_stiffness(law.info.config, a[:, 1])
    assert k == pytest.approx([30.0, 10.0], rel=1e-5)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ResettingKC(DEV, 0.0, 0.5, 1.0), "k0 must be in"),
        (lambda: ResettingKC(DEV, 20.0, 1.0, 1.0), "depth must be in"),
        (lambda: ResettingKC(DEV, 20.0, 0.5, math.nan), "c must be in"),
        (lambda: FeasibleRetuningKC(DEV, 0.8, 80.0, 0.6), "depth must be in"),
        (lambda: FeasibleRetuningKC(DEV, 0.8, 80.0, 0.1, gate=0.0), "gate must be in"),
    ],
)
def test_bad_constants(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_committed_feasible_policy_never_supplies_net_energy():
    policy = registry.make_controller(str(POLICY))
    assert policy.env_kwargs["stiffness_passive"] is True
    totals, _ = _work_totals(policy)
    assert totals.max() <= 0.0


def test_stiffness_passive_flag_moves_only_the_variable_springs():
    from agents.evaluation.comparison import run_all

    s = EvalSettings(speeds=(1.5,), episodes=1, warmup=2.0, n_steps=120, skip=60)
    names = ["passive-kc-scheduled"]
    ideal = run_all(names, s, tuned=TUNED)["controllers"]
    feas = run_all(names, s, tuned=TUNED, stiffness_passive=True)["controllers"]
    for ref in ("none", "best-passive"):  # no spring to change: the same bits
        assert feas[ref]["rows"] == ideal[ref]["rows"]
    # from params.k = 10.6 the schedule's spring (55.6 at u = 1.5) is a stiffening the
    # feasible spring cannot pay for before it has softened: it stays near 10.6
    assert feas[names[0]]["mean_rms"] != ideal[names[0]]["mean_rms"]
    assert feas[names[0]]["mean_supplied_energy"] <= 0.0


def test_stiffness_passive_flag_is_not_a_suite_option(tmp_path):
    from agents.common.cli import UsageError
    from agents.evaluation.command import parse_args

    args = parse_args(["--stiffness-passive", "--out", str(tmp_path / "out")])
    assert args.stiffness_passive is True
    with pytest.raises(UsageError, match="fixes its conditions; drop --stiffness-passive"):
        parse_args(["--suite", "robustness", "--stiffness-passive"])
