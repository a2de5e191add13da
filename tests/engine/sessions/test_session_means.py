"""Pose-means tables (`accelcal calibrate --means`): units are decided like a sample file's, and
without per-rest noise sigma comes from the fit's own scatter (chi2/dof = 1 by construction)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.pipeline import calibrate_poses
from calib_engine.poses import poses_from_means
from calib_engine.sessions.pose_tables import read_pose_table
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


def _g_table(tmp_path, k: int, sd: float, seed: int = 5):
    """A table of k pose means in g whose rests scatter by ``sd`` g about the truth."""
    rng = np.random.default_rng(seed)
    means = draw_means(spread_directions(k, rng), np.tile(np.eye(3) * sd**2, (k, 1, 1)), rng)
    p = tmp_path / f"means_{k}.csv"
    p.write_text("ax,ay,az\n" + "".join(f"{m[0]:.7f},{m[1]:.7f},{m[2]:.7f}\n" for m in means))
    return p


def test_ten_rests_say_their_one_degree_of_freedom_and_do_not_gate_on_its_sigmas(tmp_path, capsys):
    out = tmp_path / "cal.json"
    # 20 mg of scatter: the scatter's sigmas are above their limits, yet rest on 1 dof
    code = main(["calibrate", str(_g_table(tmp_path, 10, 2e-2)), "--means", "--min-poses", "6", "--out", str(out)])
    text = capsys.readouterr().out
    assert "1 degree(s) of freedom (10 rests - 9 parameters)" in text
    skipped = [ln for ln in text.splitlines() if ln.startswith("  [skip] sigma_")]
    assert len(skipped) == 2
    assert all("1 degree(s) of freedom, fewer than 5; give the rests' noise with --noise" in ln for ln in skipped)
    assert code == 0  # every gate that is judged passes
    checks = {c["name"]: c for c in json.loads(out.read_text())["quality"]["checks"]}
    assert checks["sigma_bias"]["skipped"] and checks["sigma_bias"]["value"] > checks["sigma_bias"]["limit"]


def test_fifteen_rests_have_enough_degrees_of_freedom_to_gate_on_the_scatter(tmp_path, capsys):
    code = main(["calibrate", str(_g_table(tmp_path, 24, 3e-2)), "--means", "--min-poses", "6"])
    text = capsys.readouterr().out
    assert "15 degree(s) of freedom (24 rests - 9 parameters)" in text
    assert "[FAIL] sigma_bias" in text and "[skip]" not in text and code == 3


def test_with_noise_the_sigmas_follow_the_given_noise(tmp_path, capsys):
    table = _g_table(tmp_path, 10, 1e-4)
    sigmas = []
    for noise in ("1e-3", "2e-3"):
        out = tmp_path / f"cal_{noise}.json"
        assert main(["calibrate", str(table), "--means", "--min-poses", "6", "--noise", noise, "--out", str(out)]) == 0
        sigmas.append(json.loads(out.read_text())["sigma"])
    text = capsys.readouterr().out
    assert "per-rest noise 0.002 g given by --noise; every sigma follows from it" in text
    assert "[skip]" not in text
    for name in ("sx", "sxy", "bz"):
        assert sigmas[1][name] == pytest.approx(2 * sigmas[0][name], rel=1e-6)
    # 1 mg of noise on a mean of 10 well-spread rests: scale sigmas of a few 1e-4
    assert 2e-4 < sigmas[0]["sx"] < 2e-3


def test_noise_per_axis_weights_each_axis_by_its_own_noise(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(_g_table(tmp_path, 10, 1e-4)), "--means", "--min-poses", "6",
                 "--noise", "1e-3,3e-3,1e-3", "--max-sigma-scale", "0.01", "--out", str(out)]) == 0  # fmt: skip
    sigma = json.loads(out.read_text())["sigma"]
    assert sigma["by"] > 1.3 * max(sigma["bx"], sigma["bz"]) and sigma["sy"] > 1.3 * max(sigma["sx"], sigma["sz"])
    assert "(0.001, 0.003, 0.001) g on x, y, z" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["--noise", "0"], ["--noise", "1,2"], ["--noise", "nan"], ["--noise", "x"]])
def test_a_bad_noise_is_a_usage_error_naming_the_option(tmp_path, capsys, argv):
    assert main(["calibrate", str(_g_table(tmp_path, 10, 1e-4)), "--means", *argv]) == 2
    assert "argument --noise" in capsys.readouterr().err


def test_noise_without_means_is_refused(tmp_path, capsys):
    assert main(["calibrate", str(_g_table(tmp_path, 10, 1e-4)), "--noise", "1e-3"]) == 2
    assert "--noise is the per-rest noise of a pose-means table: it goes with --means" in capsys.readouterr().err
