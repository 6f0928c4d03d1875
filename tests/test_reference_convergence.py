"""``experiments.reference_convergence``: the quick run, its trail and its checks."""

from __future__ import annotations

import csv
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from experiments import reference_convergence as rc


def read(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("refconv") / "q"
    rc.main(["--quick", "--out", str(out)])
    return out


def test_quick_run_writes_finite_outputs(quick) -> None:
    assert (quick / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("convergence.csv", "episodes.csv", "starts.csv"):
        rows = read(quick / name)
        assert rows, name
        for row in rows:
            for col, cell in row.items():
                try:
                    value = float(cell)
                except ValueError:  # a label (a start's name)
                    assert col in ("picked", "winner", "runner_up"), (name, col, cell)
                    continue
                assert math.isfinite(value), (name, col, cell)
    meta = json.loads((quick / "params.json").read_text())
    table = meta["results"]["per_speed"]
    assert set(table) == {"u=0.8", "u=1.2"}
    assert meta["params"]["starts"] == ["law", "optimal", "mpc"]
    assert meta["params"]["default_evaluations_per_episode"] == 4 + 2 * 3


def test_trail_is_monotone_and_never_worse_than_a_start(quick) -> None:
    trail, summary = read(quick / "convergence.csv"), read(quick / "episodes.csv")
    for row in summary:
        mine = [r for r in trail if (r["u"], r["episode"]) == (row["u"], row["episode"])]
        k = [int(r["evaluations"]) for r in mine]
        rms = np.array([float(r["rms"]) for r in mine])
        assert k == list(range(int(row["evaluations"]) + 1))
        assert np.all(np.diff(rms) <= 0)  # the best so far never rises
        starts = [float(row[f"rms_{n}"]) for n in ("law", "optimal", "mpc")]
        # Before any evaluation: the best start; at the end: no start is better.
        assert rms[0] == pytest.approx(min(starts), rel=1e-7)
        assert float(row["rms_end"]) <= min(starts)
        assert float(row["rms_end"]) == pytest.approx(rms[-1], rel=1e-7)
        assert float(row["rms_end"]) < min(starts)  # the search finds something
        ratio = float(row["rms_end"]) / float(row["rms_optimal"])
        assert float(row["end_vs_optimal_pct"]) == pytest.approx(100 * (ratio - 1), abs=1e-5)


def test_runner_up_alone_repeats_its_screening(quick) -> None:
    """The runner-up's search alone asks the screened search's points: same first costs."""
    (row,) = read(quick / "starts.csv")
    assert row["screen_identical"] == "1"
    assert row["runner_up"] != row["winner"]
    assert int(row["evaluations"]) == 4


def test_best_after_counts_evaluations_per_episode() -> None:
    """Screening batches take several evaluations at once; the best is taken after them."""
    res = SimpleNamespace(
        trail_cost=np.array([[5.0, 9.0], [4.0, 9.0], [4.0, 7.0]]),
        trail_evals=np.array([[3, 3], [4, 6], [5, 7]]),
    )
    out = rc.best_after(res, np.array([6.0, 10.0]), 7)
    np.testing.assert_array_equal(out[0], [6, 6, 6, 5, 4, 4, 4, 4])
    np.testing.assert_array_equal(out[1], [10, 10, 10, 9, 9, 9, 9, 7])


def test_rate_over_the_last_evaluations() -> None:
    trail = np.array([1.0] * 5 + [1.0 - 0.01 * k for k in range(1, 11)])
    a, b = trail[4], trail[14]
    assert rc.rate_last(trail, 14) == pytest.approx(100 * (a - b) / a / 10)


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--speeds", "0.55"], "speeds"),
        (["--starts-speeds", "0.9"], "starts_speeds"),
        (["--default-evaluations", "80"], "default_evaluations"),
        (["--starts-evaluations", "99"], "starts_evaluations"),
    ],
)
def test_bad_arguments_exit_2_before_writing(argv, word, tmp_path, capsys) -> None:
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        rc.main([*argv, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0] and "Traceback" not in err[0]
    assert not out.exists()
