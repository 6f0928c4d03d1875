"""``vivenv damper replay|fit`` (``vivenv.cli_damper``): outputs, and bad inputs.

Every bad input ends with exit code 2 and one line naming the problem, and
nothing is written (the output folder or file does not appear).
"""

from __future__ import annotations

import gzip
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vivenv.cli import main
from vivenv.physics.mr_params import SPENCER_1997, read_params, write_params

EXCERPT = Path(__file__).resolve().parent / "data" / "mr_excerpt.csv"
HEADER = "time_s,displacement_cm,velocity_cm_per_s,command_V,force_N"


def excerpt_rows(n: int = 600) -> list[str]:
    return EXCERPT.read_text().splitlines()[1 : n + 1]


def write(path: Path, lines: list[str], header: str = HEADER) -> Path:
    path.write_text("\n".join([header, *lines]) + "\n")
    return path


def test_replay_json_and_outputs(tmp_path, capsys):
    out = tmp_path / "replay"
    assert main(["damper", "replay", str(EXCERPT), "--skip", "0.02", "--json",
                 "--out", str(out), "--plot-window", "10.0:10.15"]) == 0  # fmt: skip
    res = json.loads(capsys.readouterr().out)
    assert {"nrmse", "peak_error_N", "correlation", "samples"} <= set(res)
    assert 0.1 < res["nrmse"] < 0.5 and 0.9 < res["correlation"] <= 1.0
    assert res["samples"] == 540 - 1 and res["model"] == "bouc-wen"  # t >= t0 + 0.02
    table = np.loadtxt(out / "replay_force.csv", delimiter=",", skiprows=1)
    assert table.shape == (600, 5)
    err = table[61:, 4] - table[61:, 3]
    assert np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(table[61:, 3] ** 2)) == pytest.approx(
        res["nrmse"], rel=1e-6)  # fmt: skip
    assert (out / "replay.png").read_bytes()[:4] == b"\x89PNG"


def test_fit_writes_a_file_that_replay_reads_back(tmp_path, capsys):
    p = tmp_path / "P.json"
    assert (
        main(
            [
                "damper",
                "fit",
                str(EXCERPT),
                "--out",
                str(p),
                "--model",
                "bouc-wen-asym",
                "--skip",
                "0.02",
                "--max-evals",
                "3",
                "--window",
                "9.99:10.18",
            ]
        )
        == 0
    )
    params, fit = read_params(p)
    assert params.model == "bouc-wen-asym" and fit["nrmse"] < fit["nrmse_start"]
    assert fit["window_s"][0] >= 9.99 and fit["window_s"][1] <= 10.18
    assert fit["record_sha256"] and "--window 9.99:10.18" in fit["command"]
    capsys.readouterr()
    assert main(["damper", "replay", str(EXCERPT), "--params", str(p), "--skip", "0.02",
                 "--window", "9.99:10.18", "--lag", "params", "--json"]) == 0  # fmt: skip
    res = json.loads(capsys.readouterr().out)
    assert res["nrmse"] == pytest.approx(fit["nrmse"], rel=1e-9)


def test_the_sinusoidal_damper_command_still_works(capsys):
    assert main(["damper", "--stroke", "0.015", "--frequency", "15.7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["peak_force"] > 0


def _bad_cases(tmp_path: Path) -> list[tuple[list[str], str]]:
    rows = excerpt_rows()
    nan = rows.copy()
    nan[7] = nan[7].replace(nan[7].split(",")[4], "nan")
    back = rows.copy()
    back[10], back[11] = back[11], back[10]
    gz = tmp_path / "broken.csv.gz"
    gz.write_bytes(gzip.compress(EXCERPT.read_bytes())[:200])
    good = tmp_path / "good.json"
    write_params(good, SPENCER_1997)
    unknown = json.loads(good.read_text())
    unknown["params"]["c9"] = 1.0
    (tmp_path / "unknown.json").write_text(json.dumps(unknown))
    negative = json.loads(good.read_text())
    negative["params"]["k0"] = -5.0
    (tmp_path / "negative.json").write_text(json.dumps(negative))
    zero = [",".join([*r.split(",")[:4], "0"]) for r in rows]  # a disconnected load cell
    offset = [",".join([*r.split(",")[:4], "12.5"]) for r in rows]
    files = {
        "zero": write(tmp_path / "zero.csv", zero),
        "offset": write(tmp_path / "offset.csv", offset),
        "missing": tmp_path / "absent.csv",
        "folder": tmp_path,
        "gzip": gz,
        "columns": write(tmp_path / "cols.csv", rows, HEADER.replace("force_N", "load_N")),
        "nan": write(tmp_path / "nan.csv", nan),
        "order": write(tmp_path / "order.csv", back),
        "short": write(tmp_path / "short.csv", rows[:200]),
    }
    constant = r"record '.*{}.csv': the force channel \(force_N\) is constant, {} N at all \d+ "
    return [
        ([str(files["zero"])], constant.format("zero", "0") + r"samples from 10.004 s"),
        ([str(files["offset"])], constant.format("offset", "12.5")),
        ([str(files["missing"])], "cannot read record .*absent.csv.*No such file"),
        ([str(files["folder"])], "cannot read record"),
        ([str(files["gzip"])], "not a readable gzip file"),
        ([str(files["columns"])], r"no column\(s\) \['force_N'\]"),
        ([str(files["nan"])], r"force has 1 non-finite value.*sample 7 \(nan\)$"),
        (
            [str(files["order"])],
            r"time must increase strictly: sample 11 \(\d+\.\d+ s\) "
            r"does not follow \d+\.\d+ s$",
        ),
        ([str(files["short"])], r"lasts 0.066\d* s, less than 0.1 s"),
        ([str(EXCERPT), "--window", "9:10.1"], "window 9:10.1 s must lie inside the record"),
        ([str(EXCERPT), "--window", "10.0:10.05"], "shorter than 0.1 s"),
        ([str(EXCERPT), "--window", "abc"], "--window must be T0:T1"),
        ([str(EXCERPT), "--params", str(tmp_path / "unknown.json")], r"unknown damper .*'c9'"),
        ([str(EXCERPT), "--params", str(tmp_path / "negative.json")], "k0 must be >= 0"),
        ([str(EXCERPT), "--params", str(good), "--model", "bouc-wen-asym"], "holds a 'bouc-wen'"),
        ([str(EXCERPT), "--skip", "-1"], "skip must be >= 0"),
        ([str(EXCERPT), "--lag", "0.1"], "lag must lie in"),
        ([str(EXCERPT), "--lag", "params"], "records no lag_s"),
        ([str(EXCERPT), "--time-col", "t"], r"no column\(s\) \['t'\]"),
    ]


def test_bad_inputs_exit_2_with_one_line_and_write_nothing(tmp_path, capsys):
    for args, message in _bad_cases(tmp_path):
        for command in ("replay", "fit"):
            if command == "fit" and args[1:2] in (["--lag"], ["--params"]):
                continue  # replay's options
            out = tmp_path / f"out_{command}"
            skip = [] if "--skip" in args else ["--skip", "0.02"]  # the excerpt is 0.2 s
            argv = ["damper", command, *args, *skip, "--out",
                    str(out / "P.json" if command == "fit" else out)]  # fmt: skip
            if command == "fit":
                out.mkdir(exist_ok=True)
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip()
            assert err.count("\n") == 0 and err.startswith("vivenv damper: error:"), err
            assert re.search(message, err), (message, err)
            assert "np." not in err  # numbers, not numpy reprs
            assert not (out / "P.json").exists() and not (out / "replay_force.csv").exists()
            if command == "replay":
                assert not out.exists()


def test_fit_refuses_an_output_in_a_missing_folder(tmp_path, capsys):
    assert main(["damper", "fit", str(EXCERPT), "--out", str(tmp_path / "no" / "P.json")]) == 2
    assert "must be a file in an existing folder" in capsys.readouterr().err


def test_a_real_subprocess_exits_2_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "vivenv", "damper", "replay",
                           str(tmp_path / "absent.csv.gz")], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])  # fmt: skip
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "cannot read record" in proc.stderr


def test_a_constant_force_is_a_value_error_naming_the_channel_in_the_library_too():
    from vivenv.physics import mr_identify, mr_replay

    rows = [[float(v) for v in r.split(",")] for r in excerpt_rows()]
    t, x, xd, v, _ = np.array(rows).T
    rec = mr_replay.record_from_arrays(t, x / 100, v, np.zeros_like(t), xd / 100)
    with pytest.raises(ValueError, match=r"^the force channel is constant, 0 N at all 600 samples "
                                         r"scored: "):  # fmt: skip
        mr_replay.score(np.ones(600), rec.f)
    with pytest.raises(ValueError, match=r"^the force channel is constant, 0 N at all \d+ "
                                         r"samples fitted"):  # fmt: skip
        mr_identify.fit(rec, skip=0.02)
    measured = np.linspace(-1.0, 1.0, 600)  # a force that varies is still scored
    moving = mr_replay.score(0.5 * measured, measured)
    assert moving["samples"] == 600 and moving["nrmse"] == pytest.approx(0.5)


def test_fit_on_a_constant_force_prints_one_line_and_no_numpy_warning(tmp_path):
    zero = write(
        tmp_path / "zero.csv", [",".join([*r.split(",")[:4], "0"]) for r in excerpt_rows()]
    )
    proc = subprocess.run([sys.executable, "-m", "vivenv", "damper", "fit", str(zero),
                           "--skip", "0.02", "--out", str(tmp_path / "P.json")],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2 and proc.stdout == "" and not (tmp_path / "P.json").exists()
    assert proc.stderr.count("\n") == 1 and "force channel (force_N) is constant" in proc.stderr
