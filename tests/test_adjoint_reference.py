"""``optimal-adjoint`` (``agents.references.adjoint``) through its experiment's quick run.

Toy episodes (two speeds, 40 steps, the last 20 scored): every start is
searched, the best continues, the result is never worse than its best start,
what the twin says it costs is what the numba env's replay scores, the
convergence test stops the continuing search, the history lands in the cache
file and a second evaluation replays it; bad settings are one line.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

pytest.importorskip("jax")

from agents.evaluation.rollout import rollout  # noqa: E402
from agents.references.adjoint import AdjointSettings, bang_bang  # noqa: E402
from agents.references.cache import ReferenceCache  # noqa: E402
from experiments import adjoint_convergence as ac  # noqa: E402


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("adjoint") / "q"
    run = ac.main(["--quick", "--out", str(out)])
    return out, run


def test_never_worse_than_a_start_and_the_replay_is_the_twins_cost(quick) -> None:
    out, run = quick
    with open(out / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2
    starts = run.params["starts"]
    assert starts[:3] == ["law", "optimal", "mpc"] and len(starts) >= 5
    for r in rows:
        best_start = min(float(r[f"start_{s}"]) for s in starts)
        assert float(r["rms"]) <= best_start
        assert float(r["rms"]) == pytest.approx(float(r["rms_twin"]), rel=1e-9)
        searched = [float(r[f"search_{s}"]) for s in starts]
        assert float(r["rms"]) == pytest.approx(min(searched), rel=1e-12)
    assert any(float(r["rms"]) < 0.999 * min(float(r[f"start_{s}"]) for s in starts)
               for r in rows)  # fmt: skip
    res = run.results
    assert res["twin_vs_numba_rms"] < 1e-9 and res["interrupted"] == 0
    for entry in res["per_speed"].values():
        assert entry["evaluations"][0] <= ac.Args.QUICK["evaluations"]
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_trail_never_rises_and_the_history_is_cached(quick) -> None:
    out, run = quick
    with open(out / "trail.csv", newline="") as fh:
        trail = list(csv.DictReader(fh))
    for u in {r["u"] for r in trail}:
        rms = [float(r["rms"]) for r in trail if r["u"] == u]
        assert np.all(np.diff(rms) <= 0)
    entries = json.loads((out / "histories.json").read_text())["entries"]
    (entry,) = [e for e in entries if e["key"]["reference"] == "optimal-adjoint"]
    window = 20
    got = [math.sqrt(c / window) for c in entry["window_cost"]]
    replayed = [v["rms"] for v in run.results["per_speed"].values()]  # one episode per speed
    np.testing.assert_allclose(got, replayed, rtol=1e-9)
    assert not list(out.glob("optimal-adjoint-journal-*"))  # removed once cached


def test_a_second_evaluation_replays_the_cache(quick) -> None:
    out, run = quick
    from agents.evaluation.rollout import EvalSettings
    from agents.evaluation.tuning import lookup

    tuned = lookup(EvalSettings(), log=lambda _: None)
    from agents.registry import make_controller

    c = make_controller("optimal-adjoint", tuned)
    c.options = AdjointSettings(screen=3, evaluations=30)
    c.cache = ReferenceCache(out / "histories.json", read_only=())
    c.log = None
    for r in (c.optimal, c.mpc, c.gradient):
        r.cache = None
    c.gradient = None
    rows = rollout(c, ac.settings_of(True))
    assert c.result is None and c.cache.hits == 1  # replayed, not searched
    want = [v["rms"] for v in run.results["per_speed"].values()]
    assert [r["rms"] for r in rows] == want  # the same replay, bit for bit


def test_bang_bang_starts_are_seeded_and_at_the_bounds() -> None:
    a = bang_bang(200, 20, np.random.default_rng([0, 1, 2]))
    b = bang_bang(200, 20, np.random.default_rng([0, 1, 2]))
    assert np.array_equal(a, b) and set(np.unique(a)) == {-1.0, 1.0}
    assert 3 <= np.count_nonzero(np.diff(a)) <= 40


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"screen": 0}, "screen must be an int >= 1, got 0"),
        ({"screen": 9, "evaluations": 8}, r"screen must be <= evaluations \(8\), got 9"),
        ({"rtol": 0.0}, "rtol must be a positive number, got 0.0"),
        ({"random_starts": -1}, "random_starts must be an int >= 0, got -1"),
    ],
)
def test_bad_settings(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        AdjointSettings(**kwargs)
