"""Hostile calibration JSON and option bytes: every command that reads a calibration file exits 2
with a message naming the field (or the option), never a traceback; duplicate keys are refused."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.calibration.result import Calibration, CalibrationFileError
from calib_engine.pipeline import calibrate_poses
from tests.sim_poses import spread_directions
from tests.engine.test_quality import poses_for

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def valid_text() -> str:
    rng = np.random.default_rng(5)
    return calibrate_poses(poses_for(spread_directions(14, rng), rng)).to_json()


def _with(valid_text: str, key: str, literal: str) -> str:
    """The valid file with top-level ``key`` set to the raw JSON ``literal``."""
    d = json.loads(valid_text)
    d[key] = "@@HERE@@"
    return json.dumps(d, indent=2).replace('"@@HERE@@"', literal)


# name -> (how to make the text from a valid one, what the message must say)
HOSTILE = {
    "nested_1000_deep": (lambda v: _with(v, "extra", '{"x": ' + "[" * 1000 + "]" * 1000 + "}"),
                         "extra: line "),
    "integer_of_400_digits": (lambda v: _with(v, "gravity", "9" * 400), "gravity: expected a finite number"),
    "integer_of_5000_digits": (lambda v: _with(v, "lsb_per_g", "9" * 5000), "lsb_per_g: expected a finite number"),
    "lone_surrogate": (lambda v: _with(v, "source", '{"file": "rec\\ud800.csv"}'),
                       "source.file: expected valid Unicode text"),
    "lone_surrogate_in_a_key": (lambda v: _with(v, "extra", '{"k\\udcff": 1}'), "a key that is valid Unicode"),
    "duplicate_key": (lambda v: v.rstrip().rstrip("}") + ', "offset": [0, 0, 0]\n}\n',
                      "offset: expected each key once in its object"),
    "duplicate_nested_key": (lambda v: _with(v, "device", '{"id": "a", "id": "b"}'),
                             "device.id: expected each key once"),
}


@pytest.fixture(params=sorted(HOSTILE))
def hostile(request, valid_text, tmp_path):
    make, says = HOSTILE[request.param]
    path = tmp_path / f"{request.param}.json"
    path.write_text(make(valid_text), encoding="utf-8")
    return path, says


def test_a_hostile_file_is_one_calibration_file_error_naming_the_field(hostile):
    path, says = hostile
    with pytest.raises(CalibrationFileError, match="^" + str(path).replace(".", r"\.") + ": ") as e:
        Calibration.load(path)
    assert says in str(e.value)


def test_the_valid_file_still_loads(valid_text, tmp_path):
    p = tmp_path / "cal.json"
    p.write_text(valid_text)
    assert Calibration.load(p).matrix.shape == (3, 3)


def _session(tmp_path: Path) -> Path:
    s = tmp_path / "s.csv"
    s.write_text("t,ax,ay,az\n0,0,0,1\n0.01,0,0,1\n")
    return s


COMMANDS = {
    "export": lambda cal, tmp: ["export", str(cal), "--format", "header", "--out", str(tmp / "c.h")],
    "export_json": lambda cal, tmp: ["export", str(cal), "--format", "json", "--out", str(tmp / "c.json")],
    "apply": lambda cal, tmp: ["apply", str(cal), str(_session(tmp)), "--out", str(tmp / "out.csv")],
    "write": lambda cal, tmp: ["write", "sim://?seed=1", str(cal)],
    "verify": lambda cal, tmp: ["verify", "sim://?seed=1", "--cal", str(cal), "--store", f"sqlite:///{tmp}/s.db"],
    "history_add": lambda cal, tmp: ["history", "--store", f"sqlite:///{tmp}/s.db", "add", str(cal)],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_reading_a_hostile_file_exits_2_naming_the_field(command, hostile, tmp_path, capsys):
    path, says = hostile
    code = main(COMMANDS[command](path, tmp_path))
    err = capsys.readouterr().err
    assert code == 2, err
    assert says in err and "Traceback" not in err


def test_history_import_names_each_hostile_file_and_imports_the_good_one(valid_text, tmp_path, capsys):
    folder = tmp_path / "history"
    folder.mkdir()
    for name, (make, _) in HOSTILE.items():
        (folder / f"{name}.json").write_text(make(valid_text), encoding="utf-8")
    (folder / "zz_good.json").write_text(valid_text)
    assert main(["history", "--store", f"sqlite:///{tmp_path}/s.db", "import", str(folder)]) == 0
    captured = capsys.readouterr()
    assert "imported 1 calibration(s)" in captured.out
    for name, (_, says) in HOSTILE.items():
        line = next(ln for ln in captured.err.splitlines() if f"{name}.json" in ln)
        assert line.startswith("accelcal: warning: not imported: ") and says in line
    assert "Traceback" not in captured.err


def _cli(*argv: bytes | str, cwd: Path) -> subprocess.CompletedProcess:
    """The CLI in a child with raw bytes in its argv (as a shell passes a Latin-1 name)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONIOENCODING": "utf-8"}
    return subprocess.run([sys.executable, "-m", "app", *argv], capture_output=True, cwd=cwd, env=env, timeout=120)


@pytest.mark.parametrize("option, argv", [
    ("--device", lambda tmp, bad: ["calibrate", str(_session(tmp)), "--device", bad]),
    ("--operator", lambda tmp, bad: ["calibrate", str(_session(tmp)), "--history", str(tmp), "--operator", bad]),
    ("--station", lambda tmp, bad: ["history", "--store", f"sqlite:///{tmp}/s.db", "import", str(tmp), "--station", bad]),
    ("--device", lambda tmp, bad: ["history", "--store", f"sqlite:///{tmp}/s.db", "add", "x.json", "--device", bad]),
    ("--device", lambda tmp, bad: ["verify", "sim://?seed=1", "--device", bad]),
    ("device", lambda tmp, bad: ["history", "--store", f"sqlite:///{tmp}/s.db", "list", bad]),
])  # fmt: skip
def test_an_option_with_bytes_that_are_not_utf8_exits_2_naming_it(option, argv, tmp_path):
    proc = _cli(*argv(tmp_path, b"board-\xff7"), cwd=tmp_path)
    err = proc.stderr.decode("utf-8", "replace")
    assert proc.returncode == 2, err
    assert f"argument {option}: not valid UTF-8 text (byte 0xff at character 7)" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("variable", ["ACCELCAL_OPERATOR", "ACCELCAL_STATION"])
def test_a_store_default_from_the_environment_with_bytes_that_are_not_utf8_exits_2_naming_it(variable, valid_text,
                                                                                             tmp_path):
    """$ACCELCAL_OPERATOR / $ACCELCAL_STATION fill a record when no option gives them: bytes that
    are not UTF-8 there are named like a bad option, never a UnicodeEncodeError at the write."""
    cal = tmp_path / "cal.json"
    cal.write_text(valid_text, encoding="utf-8")
    env = {**{k.encode(): v.encode() for k, v in os.environ.items()}, b"PYTHONPATH": str(ROOT).encode(),
           b"PYTHONIOENCODING": b"utf-8", variable.encode(): b"bench-\xff2"}
    proc = subprocess.run([sys.executable, "-m", "app", "history", "--store", f"sqlite:///{tmp_path}/s.db", "add",
                           str(cal)], capture_output=True, cwd=tmp_path, env=env, timeout=120)
    err = proc.stderr.decode("utf-8", "replace")
    assert proc.returncode == 2, err
    assert f"${variable} is not valid UTF-8 text (byte 0xff at character 7)" in err and "Traceback" not in err
