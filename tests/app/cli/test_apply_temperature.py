"""`accelcal apply` never writes a non-finite temperature through: a NaN or inf temperature sample
is refused naming its line (exit 2), or its row dropped with --skip-bad-rows; a temperature column
with no finite value at all is "not measured" and left out of the output."""

from __future__ import annotations

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.pipeline import calibrate_poses
from calib_engine.sessions.reader import read_session
from tests.sim_poses import spread_directions
from tests.engine.test_quality import poses_for


@pytest.fixture
def cal(tmp_path):
    rng = np.random.default_rng(5)
    path = tmp_path / "cal.json"
    calibrate_poses(poses_for(spread_directions(14, rng), rng)).save(path)
    return path


def _session(tmp_path, temps):
    p = tmp_path / "s.csv"
    p.write_text("t,ax,ay,az,temp\n" + "".join(f"{0.01 * i:.2f},0,0,1,{v}\n" for i, v in enumerate(temps)))
    return p


@pytest.mark.parametrize("bad", ["inf", "-inf", "nan"])
def test_a_non_finite_temperature_is_refused_naming_its_line(cal, tmp_path, capsys, bad):
    out = tmp_path / "out.csv"
    assert main(["apply", str(cal), str(_session(tmp_path, [25.0, 25.1, bad, 25.2])), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"line 4: 'temp' is {float(bad)!r} (not a finite number)" in err and "--skip-bad-rows" in err
    assert not out.exists()


def test_with_skip_bad_rows_the_rows_of_non_finite_temperatures_are_dropped(cal, tmp_path, capsys):
    out = tmp_path / "out.csv"
    session = _session(tmp_path, [25.0, "inf", 25.1, "nan", 25.2])
    with pytest.warns(UserWarning, match=r"skipped 2 row\(s\) with non-finite values \(first: line 3"):
        assert main(["apply", str(cal), str(session), "--out", str(out), "--skip-bad-rows"]) == 0
    rec = read_session(out)
    np.testing.assert_array_equal(rec.temp, [25.0, 25.1, 25.2])
    np.testing.assert_allclose(rec.t, [0.0, 0.02, 0.04])


def test_a_temperature_column_that_was_never_measured_is_left_out(cal, tmp_path, capsys):
    out = tmp_path / "out.csv"
    assert main(["apply", str(cal), str(_session(tmp_path, ["nan"] * 4)), "--out", str(out)]) == 0
    assert "'temp' holds no finite temperature (not measured): left out" in capsys.readouterr().out
    rec = read_session(out)
    assert rec.temp is None and "temp" not in rec.columns and len(rec) == 4


def test_calibrate_still_reads_a_nan_temperature_as_not_measured(tmp_path):
    rec = read_session(_session(tmp_path, [25.0, "nan", 25.2]))
    assert np.isnan(rec.temp[1]) and len(rec) == 3
