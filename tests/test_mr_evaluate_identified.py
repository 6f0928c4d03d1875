"""``agents.evaluate --device mr --set mr_params=P.json``: the MR laws on an identified damper.

The damper is a device choice, not a mismatch condition: the MR laws are
tuned on it (the tuning cache key holds the damper's parameters), they read
its range and force capacity when they bind, and only the ``device="mr"``
controllers' envs get it.
"""

from __future__ import annotations

import pytest

from agents import registry
from agents.common.cli import UsageError
from agents.evaluation import command as evaluate
from agents.evaluation import tuning
from agents.evaluation.comparison import settings_of
from agents.evaluation.rollout import EvalSettings
from vivenv.physics.mr_params import SPENCER_1997, resolve_params, write_params
from vivenv.physics.mr_scaling import default_scaling, scaling_of
from vivenv.vector import BeamTMDVecEnv

ASYM = "identified-bouc-wen-asym"


def test_set_mr_params_is_the_device_not_a_plant_change(tmp_path):
    path = tmp_path / "P.json"
    write_params(path, resolve_params(ASYM))
    args = evaluate.parse_args(["--device", "mr", "--set", f"mr_params={path}", "--set", "k=x0.9",
                                "--out", str(tmp_path / "out")])  # fmt: skip
    s = settings_of(args)
    assert s.mr_params == str(path) and s.condition.params == (("k", "x", 0.9),)
    assert s.device_kwargs({"device": "mr"}) == {"mr_params": str(path)}
    assert s.device_kwargs({"device": "viscous"}) == {} and s.device_kwargs({}) == {}


def test_cache_key_holds_the_damper_not_its_file_name(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    write_params(a, resolve_params(ASYM))
    write_params(b, resolve_params(ASYM))
    key = tuning.cache_key(EvalSettings(mr_params=str(a)), device="mr")
    assert key == tuning.cache_key(EvalSettings(mr_params=str(b)), device="mr")
    assert key["settings"]["mr_damper"]["eta_fall"] == resolve_params(ASYM).eta_fall
    default = tuning.cache_key(EvalSettings(), device="mr")
    assert "mr_damper" not in default["settings"] and default != key
    # the published damper's entries, viscous and MR, keep their keys
    assert EvalSettings().to_dict() == EvalSettings(mr_params=None).to_dict()
    assert "mr_params" not in EvalSettings().to_dict()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--set", "mr_params=identified-bouc-wen"], "mr_params needs --device mr"),
        (["--device", "mr", "--set", "mr_params=absent.json"], "cannot read parameter file"),
        (["--device", "mr", "--set", "mr_params="], "needs a parameter file"),
    ],
)
def test_bad_damper_options_are_usage_errors(tmp_path, argv, match):
    with pytest.raises((UsageError, SystemExit)):
        settings_of(evaluate.parse_args([*argv, "--out", str(tmp_path / "o")]))
    code = evaluate.main([*argv, "--out", str(tmp_path / "o"), "--controllers", "none"])
    assert code == 2 and not (tmp_path / "o" / "results.json").exists()


def test_mr_laws_read_the_bound_dampers_capacity():
    law = registry.make_controller("mr-groundhook-velocity")
    assert law.f_cap == default_scaling().force_capacity
    venv = BeamTMDVecEnv(1, device="mr", mr_params=ASYM, params=law.env_kwargs["params"])
    law.bind(venv)
    assert law.f_cap == scaling_of(resolve_params(ASYM)).force_capacity != default_scaling(
    ).force_capacity  # fmt: skip
    law.bind(BeamTMDVecEnv(1, device="mr", params=law.env_kwargs["params"]))
    assert law.f_cap == scaling_of(SPENCER_1997).force_capacity == default_scaling().force_capacity
