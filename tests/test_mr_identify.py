"""Identification of the MR damper (``vivenv.physics.mr_identify``) and its parameter files.

The fit must recover known parameters from a synthetic record that the model
itself produced (a seeded random stroke and switched command, noise free):
within 1 % from the published values as the start. Parameter files round-trip
bit for bit and refuse unknown or unphysical fields with one line.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vivenv.physics import mr_identify as I
from vivenv.physics import mr_replay as R
from vivenv.physics.mr_params import (
    PACKAGED,
    SPENCER_1997,
    MRDamperParams,
    load_params,
    params_from_dict,
    read_params,
    write_params,
)


def synthetic(params: MRDamperParams, seconds: float = 1.0, seed: int = 3) -> R.Record:
    """A record made by the model: band-limited random stroke (cm scale), random switching."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / 3000.0)
    freq = rng.uniform(1.0, 30.0, 12)
    amp, phase = rng.uniform(0.5e-3, 2e-3, 12), rng.uniform(0.0, 2 * math.pi, 12)
    x = (amp * np.sin(2 * math.pi * freq * t[:, None] + phase)).sum(axis=1)
    xd = (amp * 2 * math.pi * freq * np.cos(2 * math.pi * freq * t[:, None] + phase)).sum(axis=1)
    switches = np.sort(rng.uniform(0.0, seconds, int(40 * seconds)))
    v = 2.25 * (np.searchsorted(switches, t) % 2)
    rec = R.record_from_arrays(t, x, v, np.zeros_like(t), xd)
    return R.Record(rec.t, rec.x, rec.xd, rec.v, R.replay(params, rec))


TRUE = SPENCER_1997.replace(c0a=1800.0, c0b=500.0, k0=3000.0, c1a=30000.0, c1b=1000.0,
                            k1=800.0, x0=0.05, alpha_a=12000.0, alpha_b=60000.0,
                            gamma=3.0e6, beta=1.5e6, eta=150.0)  # fmt: skip


def test_fit_recovers_the_parameters_of_a_synthetic_record():
    res = I.fit(synthetic(TRUE, 0.5), "bouc-wen", skip=0.05, tol=1e-12, max_nfev=100)
    assert res.nrmse < 1e-5 < res.nrmse_start
    for name in I.FREE["bouc-wen"]:
        assert getattr(res.params, name) == pytest.approx(getattr(TRUE, name), rel=0.01), name
    assert (res.params.A, res.params.n) == (SPENCER_1997.A, SPENCER_1997.n)  # held


def test_fit_recovers_the_asym_model_and_a_dead_time():
    true = TRUE.replace(eta=300.0, eta_fall=80.0)
    rec = synthetic(true, seconds=0.4, seed=5)
    va, vb, split = R.command_schedule(rec.t, rec.v, 4e-4)
    # the record of a damper that responds 0.4 ms after its command
    late = R.Record(rec.t, rec.x, rec.xd, rec.v, R.replay(true, rec, command_lag=4e-4))
    start = true.replace(eta=200.0, eta_fall=120.0, alpha_b=50000.0)  # the new parts off
    res = I.fit(late, "bouc-wen-asym", start=start, skip=0.05, fit_lags=True,
                command_lag=1e-4, tol=1e-12, max_nfev=100)  # fmt: skip
    assert res.nrmse < 1e-4 and res.command_lag == pytest.approx(4e-4, rel=0.01)
    assert abs(res.lag) < 1e-6
    for name in ("eta", "eta_fall", "alpha_b", "c0a"):
        assert getattr(res.params, name) == pytest.approx(getattr(true, name), rel=0.01), name
    assert np.any(split < 1.0)  # the dead time did move switches inside intervals


def test_fit_keeps_gamma_at_least_beta():
    prob = I._Problem(synthetic(TRUE, 0.3), "bouc-wen", SPENCER_1997, 0.05,
                      {"lag": 0.0, "command_lag": 0.0}, False)  # fmt: skip
    lo, hi = prob.bounds()
    i = prob.names.index("beta")
    for rho in (lo[i], hi[i], 0.3):
        theta = prob.theta0()
        theta[i] = rho
        p, _ = prob.decode(theta)
        assert p.gamma >= abs(p.beta) - 1e-9 * p.gamma


def test_parameter_file_round_trips_bit_for_bit(tmp_path):
    odd = TRUE.replace(c0a=1800.0000000000002, x0=-0.1 / 3, eta_fall=math.pi * 30)
    for params in (SPENCER_1997, odd):
        write_params(tmp_path / "p.json", params, {"nrmse": 0.1234567890123456})
        back, fit = read_params(tmp_path / "p.json")
        assert back == params and back.model == params.model
        for name in ("c0a", "x0", "gamma", "beta", "eta"):
            assert getattr(back, name).hex() == float(getattr(params, name)).hex()
        assert fit["nrmse"] == 0.1234567890123456


@pytest.mark.parametrize(
    "change, match",
    [
        ({"c0x": 1.0}, r"unknown damper parameter\(s\) \['c0x'\]"),
        ({"c0a": -1.0}, "c0a must be >= 0"),
        ({"beta": 4e6}, r"gamma=3630000.0 must be >= \|beta\|"),
        ({"eta": 0.0}, "eta must be > 0"),
        ({"n": "two"}, "damper parameter n must be a number"),
        ({"eta_fall": 50.0}, "model 'bouc-wen' has no parameter eta_fall"),
    ],
)
def test_parameter_file_refuses_unknown_or_unphysical_fields(tmp_path, change, match):
    path = tmp_path / "p.json"
    write_params(path, SPENCER_1997)
    doc = json.loads(path.read_text())
    doc["params"].update(change)
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=match) as err:
        read_params(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_parameter_file_refuses_other_documents(tmp_path):
    path = tmp_path / "p.json"
    for text, match in (
        ("[1, 2]", "expected a JSON object"),
        ("{", "is not JSON"),
        ('{"format": "x", "params": {}}', "format must be"),
        ('{"format": "vivenv-mr-damper-params/1", "extra": 1}', "unknown entr"),
    ):
        path.write_text(text)
        with pytest.raises(ValueError, match=match):
            read_params(path)
    with pytest.raises(ValueError, match="cannot read parameter file"):
        read_params(tmp_path / "absent.json")
    with pytest.raises(ValueError, match="missing damper parameter"):
        params_from_dict({"c0a": 1.0})


def test_packaged_sets_load_and_are_physical():
    for name in PACKAGED:
        params, fit = load_params(name)
        assert params.units == "SI" and params.gamma >= abs(params.beta)
        if PACKAGED[name] is not None:
            assert params.model == name.removeprefix("identified-")
            assert fit["record_sha256"] and fit["command"].startswith("vivenv damper fit")
            assert fit["nrmse"] < 0.2
