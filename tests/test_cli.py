"""The command line: JSON outputs against the library, and clear errors."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from vivenv import SystemParams, exact_frequencies, natural_frequencies
from vivenv.cli import main, parse_sets


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_json_matches_library(capsys):
    out = run_json(
        capsys, "modes", "--count", "4", "--set", "k=1000", "--set", "beta=0.2", "--json"
    )
    p = SystemParams(k=1000.0, beta=0.2)
    np.testing.assert_allclose(out["omega"], natural_frequencies(p, 4))
    exact = run_json(capsys, "modes", "--exact", "--count", "3", "--set", "m_a=0", "--json")
    np.testing.assert_allclose(exact["omega"], exact_frequencies(100.0, 0.3, 0.5, 3))
    # the antisymmetric mode is untouched by the midspan absorber
    assert min(abs(w - 4 * math.pi**2) for w in exact["omega"]) < 1e-9


def test_simulate_json_has_the_documented_fields(capsys):
    out = run_json(capsys, "simulate", "--u", "0.5", "--absorber", "none", "--duration", "80",
                   "--set", "n_modes=4", "--json")  # fmt: skip
    assert {"amplitude", "frequency", "stroke", "rms"} <= out.keys()
    assert out["stroke"] == 0.0 and 0 < out["rms"] < out["amplitude"]
    # below the lock-in band the beam follows the shedding frequency Omega_0s u
    # (4.40), far from its own first frequency (8.79)
    assert out["frequency"] == pytest.approx(SystemParams().Omega_0s * 0.5, rel=0.02)


def test_cylinder_json_reports_amplitude_and_theory(capsys):
    out = run_json(capsys, "cylinder", "--ur", "5", "--duration", "800", "--set", "mu=2", "--json")
    assert out["amplitude"] == pytest.approx(out["harmonic_balance_amplitude_at_lock_in"], rel=0.05)
    assert out["wake_amplitude"] > 2.0


def test_stability_json_bands(capsys):
    out = run_json(capsys, "stability", "--speeds", "0.4:2.0:33", "--set", "absorber=none",
                   "--set", "n_wake=8", "--json")  # fmt: skip
    bands = out["coupled_mode_flutter"]["bands"]
    assert len(bands) >= 1
    lo, hi = bands[0]
    assert lo < SystemParams().lock_in_speed < hi


def test_bad_input_is_a_clear_error(capsys):
    assert main(["simulate", "--set", "xi_tmd=1.5"]) == 2
    assert "xi_tmd must lie in (0, 1), got 1.5" in capsys.readouterr().err
    assert main(["simulate", "--set", "nope=1"]) == 2
    assert "unknown parameter 'nope'" in capsys.readouterr().err


def test_parsers():
    assert parse_sets(SystemParams, ["n_modes=4", "wake=uniform", "k=2"]) == {
        "n_modes": 4,
        "wake": "uniform",
        "k": 2.0,
    }
    with pytest.raises(ValueError, match="NAME=VALUE, got 'k'"):
        parse_sets(SystemParams, ["k"])


def test_console_entry_point_runs():
    out = subprocess.run([sys.executable, "-m", "vivenv", "modes", "--json", "--count", "2"],
                         capture_output=True, text=True, check=True)  # fmt: skip
    assert len(json.loads(out.stdout)["omega"]) == 2


def test_optional_gamma_and_no_flow_and_divergence(capsys):
    out = run_json(capsys, "modes", "--set", "gamma=0", "--count", "1", "--json")
    assert len(out["omega"]) == 1
    res = run_json(capsys, "compare", "--speeds", "0,1.2", "--duration", "40",
                   "--set", "n_modes=3", "--json")  # fmt: skip
    assert res["rows"][0]["arr_percent"] is None  # no flow, nothing moves: no ratio
    assert res["rows"][1]["arr_percent"] is not None
    assert main(["simulate", "--dt", "10"]) == 1  # a runtime failure, not a usage error
    assert "simulation diverged" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["simulate", "--duration", "1e12"], 2, "duration must be <= 1e+06, got 1000000000000.0"),
        (["simulate", "--duration", "0.01"], 2, "holds no record of sample_dt=0.025"),
        (["simulate", "--duration", "0.001"], 2, "duration must be at least one step dt=0.005"),
        (["compare", "--speeds", "0.5:1.6:100000000"], 2, "the count n must be <= 10000"),
        (["compare", "--speeds", "nan,1"], 2, "speeds must be finite and in [0, 100]"),
        (["compare", "--speeds=-1,1"], 2, "speeds must be finite and in [0, 100]"),
        (["simulate", "--set", "n_modes=1000000"], 2, "n_modes must be <= 256, got 1000000"),
        (["simulate", "--u", "abc"], 2, "argument --u: invalid float value: 'abc'"),
        (["nosuch"], 2, "invalid choice: 'nosuch'"),
    ],
)
def test_bad_input_is_one_line_and_exit_code(capsys, argv, code, message):
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse's own errors
        got = exc.code
    err = capsys.readouterr().err
    assert got == code
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_debug_shows_the_traceback(capsys):
    assert main(["simulate", "--duration", "0.001", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("vivenv simulate: error")
