"""Ray backends: imports stay free of Ray, ``agents.tune`` options, and a real cluster.

The cluster tests start a head and one worker node on 127.0.0.1 as separate
processes (``tests/_raycluster.py``), run a 2-trial ``agents.tune`` and a
small sweep through ``--address`` / ``address=``, and check that both nodes
ran work.
"""

from __future__ import annotations

import csv
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agents.tune import command as tune
from vivenv import SystemParams
from vivenv.sweep import code_path, parallel_map, steady_batch, steady_many

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.xdist_group("ray")  # one worker runs every Ray test: tests/conftest.py
from _raycluster import alive_nodes, local_cluster, loopback_driver, wait_for_nodes  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SYSTEM = SystemParams(absorber="none")
SPEEDS = [0.8, 1.0, 1.2, 1.4]
#: A trial of seconds: 1024 timesteps of PPO on 2 copies, scored on 2 speeds.
TINY_TRIAL = ["--total-timesteps", "1024", "--n-envs", "2", "-p", "n_steps=128",
              "batch_size=128", "--report-every", "512", "--eval-speeds", "0.9,1.3",
              "--eval-steps", "100", "--eval-warmup", "2"]  # fmt: skip


def test_import_vivenv_and_agents_stays_free_of_ray() -> None:
    code = ("import sys, vivenv, vivenv.sweep, agents, agents.tune, agents.train\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('ray', 'optuna'))\n"
            "assert not bad, bad\n")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=120)


# ------------------------------------------------------------------ options
@pytest.mark.parametrize(
    ("spec", "kind", "example"),
    [("loguniform:1e-4:1e-3", "loguniform", 1e-4), ("int:2:8", "int", 2),
     ("choice:256,512", "choice", 256), ("choice:[64, 64],[128, 128]", "choice", [64, 64])],
)  # fmt: skip
def test_space_specs_parse(spec: str, kind: str, example: object) -> None:
    dim = tune.parse_dim("x", spec)
    assert dim.kind == kind and dim.example() == example


def test_space_choices_are_plain_strings_for_optuna() -> None:
    dim = tune.parse_dim("net", [[64, 64], [128]])
    assert dim.choices == ("[64, 64]", "[128]") and dim.decode("[128]") == [128]


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--search"], "needs a space"),
     (["--space", "learning_rate=uniform:0:1"], "need --search"),
     (["--search", "--seeds", "0", "1", "--space", "gamma=uniform:0.9:0.99"], "one seed"),
     (["--search", "--space", "learning_rate=loguniform:1e-3:1e-4"], "LOW < HIGH"),
     (["--search", "--space", "learning_rate=normal:0:1"], "kind must be one of"),
     (["--search", "--space", "no_such_key=uniform:0:1"], "neither an argument"),
     (["--seeds", "0", "0"], "distinct"),
     (["--cpus-per-trial", "0"], "cpus-per-trial"),
     (["--address", "not an address"], "--address"),
     (["--address", "auto", "--num-cpus", "2"], "--num-cpus"),
     (["-p", "n_steps"], "key=value"),
     (["--n-trials", "many"], "invalid int")],
)  # fmt: skip
def test_usage_errors_exit_2_with_one_line(argv, message, tmp_path, capsys) -> None:
    assert tune.main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_search_values_route_to_algorithm_or_config(tmp_path) -> None:
    args = tune.parse_args(["--search", "--space", "learning_rate=loguniform:1e-4:1e-3",
                            "hyperparams.gamma=uniform:0.9:0.99", "target_kl=uniform:0.01:0.1",
                            "policy_kwargs.net_arch=choice:[32],[64]",
                            "--out", str(tmp_path)])  # fmt: skip
    plan = tune.make_plan(args)
    assert plan.routes == {"learning_rate": "p", "hyperparams.gamma": "p", "target_kl": "p",
                           "policy_kwargs.net_arch": "s"}  # fmt: skip
    values = {"learning_rate": 2e-4, "hyperparams.gamma": 0.95, "target_kl": 0.05,
              "policy_kwargs.net_arch": [32]}  # fmt: skip
    targs = plan.train_args(3, values, "t")
    cfg = tune.resolve(targs)
    assert cfg["seed"] == 3 and cfg["policy_kwargs"]["net_arch"] == [32]
    assert cfg["hyperparams"]["learning_rate"] == 2e-4 and cfg["hyperparams"]["gamma"] == 0.95
    assert cfg["checkpoint_freq"] == plan.report_every


# ------------------------------------------------------------------ backends
def test_sweep_backends_give_identical_numbers() -> None:
    kw = dict(duration=4.0, measure=2.0, workers=2)
    local = steady_many(SYSTEM, SPEEDS, backend="process", **kw)
    try:
        on_ray = steady_many(SYSTEM, SPEEDS, backend="ray", **kw)
    finally:
        ray.shutdown()
    for name in ("peak", "rms", "states"):
        assert np.array_equal(getattr(local, name), getattr(on_ray, name)), name
    assert np.all(np.isfinite(local.rms)) and np.all(local.rms > 0)


def test_compare_and_experiments_take_backend_ray(tmp_path, capsys) -> None:
    from experiments import fig5_stiffness
    from vivenv import cli, sweep

    argv = ["compare", "--speeds", "0.9,1.2", "--duration", "10", "--json"]
    try:
        assert cli.main(argv) == 0
        local = capsys.readouterr().out
        assert cli.main([*argv, "--backend", "ray"]) == 0
        assert capsys.readouterr().out == local
        fig5_stiffness.main(["--quick", "--out", str(tmp_path / "p")])
        fig5_stiffness.main(["--quick", "--backend", "ray", "--out", str(tmp_path / "r")])
    finally:
        sweep.configure(None, None)
        ray.shutdown()
    for name in ("fig5_arr.csv", "fig5_reduction_vs_k.csv"):
        assert (tmp_path / "p" / name).read_text() == (tmp_path / "r" / name).read_text()


def test_backend_options_are_checked() -> None:
    with pytest.raises(ValueError, match="backend must be one of"):
        parallel_map(abs, [1], backend="threads")
    with pytest.raises(ValueError, match="needs backend='ray'"):
        parallel_map(abs, [1], backend="process", address="auto")


# ------------------------------------------------------------------ a real cluster
def node_and_rms(u: float) -> tuple[str, np.ndarray]:
    """A sweep point that names the node it ran on (long enough to spread out)."""
    time.sleep(1.0)
    res = steady_batch(SYSTEM, [u], duration=4.0, measure=2.0)
    return ray.get_runtime_context().get_node_id(), res.rms


@pytest.fixture(scope="module")
def running_cluster():
    from ray import cloudpickle  # Ray's own copy, the one that pickles its tasks

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers lack this module
    with local_cluster(code_path()) as c, loopback_driver(c):
        yield c


@pytest.fixture
def cluster(running_cluster):
    """The module's cluster, with each test connecting afresh and disconnecting after.

    A connection left open would carry its options into the next test (``ray_init``
    keeps an existing connection): the sweep's forwards the workers' output to this
    process, which ``agents.tune`` keeps in Ray's logs.
    """
    yield running_cluster
    ray.shutdown()


def test_sweep_runs_on_both_nodes_with_the_same_numbers(cluster) -> None:
    out = parallel_map(node_and_rms, SPEEDS, backend="ray", address=cluster.address)
    nodes = wait_for_nodes(2)
    assert len(nodes) == 2 and {n for n, _ in out} == nodes
    local = steady_batch(SYSTEM, SPEEDS, duration=4.0, measure=2.0)
    assert np.array_equal(np.concatenate([r for _, r in out]), local.rms)


def test_tune_two_seeds_on_both_nodes(cluster, tmp_path, capsys) -> None:
    out = tmp_path / "tune"
    status = tune.main(["--seeds", "0", "1", *TINY_TRIAL, "--address", cluster.address,
                        "--out", str(out)])  # fmt: skip
    assert status == 0, capsys.readouterr().err
    with open(out / tune.SUMMARY_FILE) as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(int(r["seed"]) for r in rows) == [0, 1]
    assert all(r["status"] == "ok" and 0 < float(r["score"]) < 0.05 for r in rows)
    assert {r["node_id"] for r in rows} == alive_nodes()  # one trial per 1-CPU node
    for r in rows:
        run = Path(r["run_dir"])
        assert run.parent == out / "runs"
        assert all((run / f).is_file() for f in ("model.zip", "config.yaml", "command.txt"))
    assert (out / tune.BEST_FILE).read_text().startswith("# best trial")
    assert (out / "ray").is_dir()


def test_a_failed_trial_exits_1_with_one_line(cluster, tmp_path, capsys, monkeypatch) -> None:
    out = tmp_path / "fails"
    # Every config error is caught before Ray starts (exit 2), so the trial is
    # made to fail at run time: once the arguments are checked, the trials'
    # run root becomes a file.
    make_plan = tune.make_plan

    def blocked(args):
        plan = make_plan(args)
        plan.run_root.parent.mkdir(parents=True, exist_ok=True)
        plan.run_root.write_text("not a folder")
        return plan

    monkeypatch.setattr(tune, "make_plan", blocked)
    argv = ["--seeds", "0", *TINY_TRIAL, "--address", cluster.address, "--out", str(out)]
    assert tune.main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "runs" in err, err
    with open(out / tune.SUMMARY_FILE) as fh:
        (row,) = list(csv.DictReader(fh))
    assert row["status"] == "failed" and "runs" in row["error"]
    assert not (out / tune.BEST_FILE).exists()
