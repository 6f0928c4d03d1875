"""Behaviour cloning and DAgger (``agents.training.imitation``, ``python -m agents.imitate``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents import imitate
from agents.control.base import Controller
from agents.control.groundhook import SCHEDULED_ENV
from agents.control.policy import MODEL_FILE, PolicyController
from agents.training.imitation import ImitationSettings, stack, train
from vivenv.physics.tmd import tuned_device
from vivenv.vector import BeamTMDVecEnv

RUN_FILES = ("model.zip", "vecnormalize.pkl", "config.yaml", "command.txt", "seed.txt",
             "versions.json", "imitation.json")  # fmt: skip


class SmoothFeedback(Controller):
    """A synthetic memoryless teacher: ``tanh`` of the scaled beam velocity (continuous)."""

    name = "smooth-feedback"

    def __init__(self) -> None:
        super().__init__({"params": tuned_device(), **SCHEDULED_ENV})

    def _act(self, phys: np.ndarray) -> np.ndarray:
        return np.tanh(4.0 * phys[:, self.info.index("eta_dot")] / 0.2)


def _finite_actions(run_dir: Path) -> None:
    policy = PolicyController.load(run_dir)
    env = BeamTMDVecEnv(2, seed=5, flow_speed=[0.8, 1.3], warmup=2.0, **policy.env_kwargs)
    policy.bind(env)
    obs = env.reset()
    for _ in range(10):
        a, _ = policy.predict(obs, deterministic=True)
        assert a.shape == (2, 1) and np.all(np.isfinite(a))
        obs, _, _, _ = env.step(a)
    env.close()


def test_dagger_from_mpc_tiny_budget(tmp_path: Path) -> None:
    out = tmp_path / "dagger"
    code = imitate.main(["--method", "dagger", "--teacher", "mpc", "--iterations", "2",
                         "--copies", "2", "--steps", "60", "--warmup", "2", "--epochs", "3",
                         "--out", str(out)])  # fmt: skip
    assert code == 0
    assert all((out / f).is_file() for f in RUN_FILES)
    _finite_actions(out)
    summary = (out / "imitation.json").read_text()
    assert '"teacher_share": 0.5' in summary and '"samples": 240' in summary


def test_bc_reaches_a_smooth_teacher(tmp_path: Path) -> None:
    """BC of a continuous law: the student's mean action within 0.01 mean squared error."""
    s = ImitationSettings(method="bc", teacher="smooth-feedback", iterations=1, copies=4,
                          steps=150, warmup=5.0, frame_stack=1, epochs=150, batch_size=64,
                          learning_rate=3e-3)  # fmt: skip
    summary = train(s, SmoothFeedback(), tmp_path, log=lambda _: None)
    mse = summary["rounds"][-1]["imitation_mse"]
    assert mse < 0.01, mse
    assert (tmp_path / MODEL_FILE).is_file()


def test_frame_stack_is_the_evaluations() -> None:
    """Training stacks observations exactly as ``PolicyController`` does at evaluation."""
    rng = np.random.default_rng(0)
    pc = PolicyController(None, None, {}, "x", n_stack=3)
    frames = None
    for _ in range(5):
        obs = rng.standard_normal((2, 4)).astype(np.float32)
        frames = stack(frames, obs, 3)
        np.testing.assert_array_equal(frames, pc._stacked(obs, None))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--method", "gail"], "argument --method: method must be one of bc, dagger, got 'gail'"),
        (["--teacher", "mpc", "--device", "mr"], "'mpc' drives the viscous damper, not the mr"),
        (["--teacher", "nope"], "argument --teacher: unknown controller 'nope'"),
        (["--teacher", "lqg-scheduled"], "keeps a filter state"),
        (["--speed-range", "1.6:0.5"], "argument --speed-range: speed_range must be lo:hi"),
        (["--copies", "0"], "argument --copies: must be >= 1"),
    ],
)
def test_bad_input_exits_2_before_writing(tmp_path: Path, capsys, args, match) -> None:
    out = tmp_path / "run"
    assert imitate.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err
    assert not out.exists()


def test_config_file_gives_the_defaults(tmp_path: Path, capsys) -> None:
    cfg = Path(imitate.__file__).parent / "configs" / "dagger-mpc.yaml"
    args = imitate.parse(["--config", str(cfg), "--out", "x", "--copies", "2"])
    s = imitate.settings_of(args)
    assert (s.method, s.teacher, s.steps, s.iterations, s.copies) == ("dagger", "mpc", 200, 3, 2)
    bad = tmp_path / "bad.yaml"
    bad.write_text("copies: 3\nfoo: 1\n")
    assert imitate.main(["--config", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "unknown entries ['foo']" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_no_condition_is_the_design_condition_for_a_reference() -> None:
    # training may not import evaluation, so the teacher attaches a reference with no
    # condition; the planner must read that as the design condition, as it reads Condition()
    from agents.evaluation.conditions import Condition
    from agents.references.planning import plant_only

    assert plant_only(None) and plant_only(Condition())
    assert not plant_only(Condition(noise=0.1)) and not plant_only(Condition(lag=0.05))
