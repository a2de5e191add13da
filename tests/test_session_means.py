"""Pose-means tables (`accelcal calibrate --means`): units are decided like a sample file's, and
without per-rest noise sigma comes from the fit's own scatter (chi2/dof = 1 by construction)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli import main
from calib_engine.pipeline import calibrate_poses
from calib_engine.poses import poses_from_means
from calib_engine.session_io import read_pose_table
from tests.sim_poses import draw_means, spread_directions


def _counts_table(tmp_path, k: int = 18, lsb: float = 16384.0):
    """An MPU-6050 pose table as a lab writes it: pose number, then the mean raw counts."""
    rng = np.random.default_rng(5)
    means_g = draw_means(spread_directions(k, rng), np.tile(np.eye(3) * 1e-8, (k, 1, 1)), rng)
    p = tmp_path / "mpu6050_pose_means.csv"
    p.write_text("pose,ax,ay,az\n" + "".join(f"{i},{m[0]:.1f},{m[1]:.1f},{m[2]:.1f}\n"
                                             for i, m in enumerate(means_g * lsb)))  # fmt: skip
    return p


def test_a_means_table_in_counts_is_refused_as_g_saying_it_looks_like_counts(tmp_path, capsys):
    assert main(["calibrate", str(_counts_table(tmp_path)), "--means"]) == 2
    err = capsys.readouterr().err
    assert "looks like counts: pass --units counts, with --lsb-per-g if known" in err


def test_a_means_table_in_counts_calibrates_with_its_units(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(_counts_table(tmp_path)), "--means", "--units", "counts", "--lsb-per-g", "16384",
                 "--out", str(out)]) in (0, 3)  # fmt: skip
    assert json.loads(out.read_text())["input_units"] == "counts"
    assert "pose means in counts (option)" in capsys.readouterr().out


def test_units_in_the_header_brackets_of_a_means_table_are_used(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("x_mean (m/s^2),y_mean (m/s^2),z_mean (m/s^2)\n0,0,9.8\n0,9.8,0\n9.8,0,0\n0,0,-9.8\n")
    table = read_pose_table(p)
    assert table.units == "m/s^2" and table.units_source == "header (line 1)"


@pytest.mark.realdata
def test_hassan_means_sigma_comes_from_the_scatter_and_s_b_do_not_move(realdata, tmp_path, capsys):
    path = realdata / "hassan2020/innalabs_24pose_means_g.csv"
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(path), "--means", "--solver", "lm", "--min-poses", "12", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "from the fit's own scatter: chi2/dof = 1 by construction" in text
    cal = json.loads(out.read_text())
    assert cal["quality"]["chi2_dof"] == pytest.approx(1.0, abs=1e-9)
    # S and b of the assumed-sigma fit, to the last digit
    from calib_engine.pipeline import CalibrateOptions

    means = read_pose_table(path).means
    ref = calibrate_poses(poses_from_means(means), opts=CalibrateOptions(solver="lm"))
    np.testing.assert_allclose(cal["matrix"], ref.matrix, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cal["offset"], ref.offset, rtol=0, atol=1e-12)
    # and the published LM result (hassan2020/PROVENANCE.md)
    np.testing.assert_allclose(cal["offset"], [8.532240217593794e-04, -5.181945094812548e-03, 1.355429934560954e-02],
                               atol=1e-9)  # fmt: skip
