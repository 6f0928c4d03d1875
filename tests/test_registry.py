"""The controller table (agents.registry): one spec per name, every entry builds."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from agents import registry
from agents.control.base import ZeroAction, passive
from agents.evaluation import command as evaluate
from agents.evaluation import lineup, tuning
from agents.evaluation.report import control_class
from agents.evaluation.rollout import EvalSettings
from agents.registry import ControllerSpec, make_controller, register, unregister
from vivenv.physics.mr_scaling import default_scaling

#: Constants for the MR laws that need tuning: the committed cache holds only the
#: viscous entries (the MR ones are tuned into the user's cache on first use).
FAKE_MR = {
    "mr-best-constant": {"v": 0.5 * default_scaling().params.v_max},
    "mr-groundhook-velocity-continuous": {"gain": 3.0},
    "mr-groundhook-displacement-continuous": {"gain": 3.0},
}


@pytest.fixture(scope="module")
def committed() -> dict:
    """The committed tuned constants of the default evaluation (read, never retuned)."""
    values = tuning.lookup(EvalSettings(), files=(tuning.DEFAULT_CACHE,), log=lambda s: None)
    assert values, "agents/evaluation/tuned_baselines.json lacks the default evaluation"
    return values


def test_the_table_holds_every_family_once() -> None:
    names = registry.names()
    assert len(names) == len(set(names)) == len(registry.specs())
    assert registry.names("viscous") + registry.names("mr") == registry.KNOWN
    assert set(registry.CLASSICAL) == set(registry.names("viscous"))
    # one entry per family at least: passive, groundhook, kc, lqg, references, MR
    for name in ("best-passive", "groundhook-hybrid", "kc-retuning", "lqg", "optimal",
                 "mr-lyapunov"):  # fmt: skip
        assert registry.known(name)
    assert registry.REFERENCES == ("optimal", "mpc", "optimal-gradient", "optimal-adjoint")
    for spec in registry.specs():
        assert spec.device in registry.DEVICES
        assert spec.control_class in registry.CONTROL_CLASSES
        if spec.counterpart is not None:  # an MR law's viscous counterpart is a viscous name
            assert spec.device == "mr" and registry.spec(spec.counterpart).device == "viscous"
        if spec.constants_of is not None:
            assert registry.spec(spec.constants_of).tuner is not None


def test_every_entry_point_and_tuner_resolves() -> None:
    for spec in registry.specs():
        build = registry.resolve(spec.entry_point)
        assert callable(build), spec.name
        # the spec's kwargs are arguments of its builder (after the Build)
        params = inspect.signature(build).parameters
        assert set(spec.kwargs) <= set(params), (spec.name, spec.kwargs)
        if spec.tuner is not None:
            assert callable(registry.resolve(spec.tuner)), spec.name
    assert callable(registry.resolve(registry.POLICY_LOADER))
    with pytest.raises(AttributeError):
        registry.resolve("agents.control.base:no_such_builder")


def test_the_tuners_are_the_table_s(committed) -> None:
    viscous = [s.name for s in registry.specs("viscous") if s.tuner is not None]
    assert list(tuning.TUNERS) == viscous and set(viscous) <= set(committed)
    assert list(tuning.tuners("mr")) == [s.name for s in registry.specs("mr") if s.tuner]
    assert set(tuning.tuners("mr")) == registry.MR_NEEDS_TUNING
    assert tuning.TUNERS["best-passive"] is registry.resolve("agents.evaluation.tuners:best_c")
    with pytest.raises(KeyError):
        tuning.TUNERS["mr-best-constant"]  # another device's


def test_every_name_builds_with_the_committed_constants(committed) -> None:
    tuned = {**committed, **FAKE_MR}
    for spec in registry.specs():
        c = make_controller(spec.name, tuned)
        assert c.name == spec.name and c.describe()["name"] == spec.name
        kw = c.env_kwargs
        assert kw.get("device", "viscous") == spec.device, spec.name
        # the table's class is what the evaluation reads off the built controller
        want = {"passive": "semi-active"}.get(spec.control_class, spec.control_class)
        assert control_class(c) == ("mr" if spec.device == "mr" else want), spec.name
        assert bool(getattr(c, "reference", False)) == spec.reference, spec.name
        if spec.needs_tuning:
            with pytest.raises(ValueError, match=f"controller '{spec.name}' needs tuned"):
                make_controller(spec.name)
        else:
            make_controller(spec.name)  # builds without constants
    # the tuned constants are used as they are: best-passive's damping is the cached one
    p = make_controller("best-passive", committed).env_kwargs["params"]
    assert p.c == committed["best-passive"]["c"]


def test_registering_a_duplicate_or_a_malformed_spec_raises() -> None:
    n = len(registry.names())
    with pytest.raises(ValueError, match="'passive' is already registered"):
        register(ControllerSpec("passive", "agents.control.base:build_passive"))
    with pytest.raises(ValueError, match="entry_point must be 'package.module:attr'"):
        ControllerSpec("toy", "agents.control.base.build_passive")
    with pytest.raises(ValueError, match="control_class must be one of"):
        ControllerSpec("toy", "m:f", control_class="hydraulic")
    with pytest.raises(ValueError, match="implies needs_tuning"):
        ControllerSpec("toy", "m:f", tuner="m:t")
    assert len(registry.names()) == n


def test_an_unknown_name_lists_the_table() -> None:
    with pytest.raises(ValueError) as err:
        make_controller("nope")
    msg = str(err.value)
    assert msg.startswith("unknown controller 'nope': not one of ")
    assert "\n" not in msg and all(name in msg for name in registry.names())
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        unregister("nope")


def test_the_evaluate_cli_refuses_an_unknown_name_in_one_line(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    assert evaluate.main(["-c", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown controller 'nope'" in err
    assert all(name in err for name in registry.names())
    assert not out.exists()  # nothing written


def test_help_lists_the_table(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        evaluate.parse_args(["--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps (and may hyphen-break)
    text = text.replace("- ", "-")
    assert all(name in text for name in registry.names())


def build_toy(b, scale: float = 1.0) -> ZeroAction:
    """A toy law for the test below: a passive TMD of ``scale`` times the design damping."""
    return passive(b.name, b.device.replace(c=scale * b.device.c * b.constants.get("x", 1.0)))


def test_a_registered_toy_law_builds_and_is_listed() -> None:
    spec = ControllerSpec("toy-passive", f"{__name__}:build_toy", {"scale": 2.0},
                          needs_tuning=True, tuner=f"{__name__}:build_toy",
                          control_class="passive")  # fmt: skip
    register(spec)
    try:
        with pytest.raises(ValueError, match="needs tuned constants"):
            make_controller("toy-passive")
        c = make_controller("toy-passive", {"toy-passive": {"x": 3.0}})
        device = make_controller("den-hartog").env_kwargs["params"]
        assert c.name == "toy-passive"
        assert np.isclose(c.env_kwargs["params"].c, 6.0 * device.c)
        assert "toy-passive" in registry.CLASSICAL and "toy-passive" in tuning.TUNERS
        assert "toy-passive" in lineup.default_controllers(references=False)
    finally:
        assert unregister("toy-passive") is spec
    assert not registry.known("toy-passive") and "toy-passive" not in tuning.TUNERS


def test_in_default_false_keeps_a_known_name_out_of_the_main_job() -> None:
    assert registry.known("mpc-observer") and not registry.spec("mpc-observer").in_default
    assert "mpc-observer" not in lineup.default_controllers()
    spec = ControllerSpec("toy-slow", f"{__name__}:build_toy", control_class="passive",
                          in_default=False)  # fmt: skip
    register(spec)
    try:
        assert "toy-slow" not in lineup.default_controllers(references=False)
    finally:
        unregister("toy-slow")
