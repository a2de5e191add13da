"""The CSV export read back by a real CSV reader, column by column name, for every file model.

The writer fills the parameter columns by parameter name: a diagonal calibration (six
parameters) leaves its cross-axis columns empty (unknown, not zero) and its biases land in
bx/by/bz, in the CLI's export, the GUI's "Export anyway" path and the batch's result folder alike.
"""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from calib_engine.exporters import render
from calib_engine.pipeline import CalibrateOptions, calibrate_poses
from tests.export_fixtures import make_calibration

CROSS = {"symmetric": ("sxy", "sxz", "syz"), "upper-triangular": ("upper_txy", "upper_txz", "upper_tyz")}


def _calibration(model: str):
    cal = make_calibration()
    if model == "diagonal":
        return calibrate_poses(cal.poses, cal.input_units, cal.lsb_per_g, cal.gravity, CalibrateOptions(model="diagonal"))
    return cal.in_model(model)


def _row(text: str) -> dict[str, str]:
    (row,) = list(csv.DictReader(io.StringIO(text)))
    return row


def _assert_columns_hold_the_parameters(row: dict[str, str], cal) -> None:
    for gauge, prefix in (("symmetric", ""), ("upper-triangular", "upper_")):
        for name, value in cal.params(gauge).items():
            assert float(row[prefix + name]) == value, f"column {prefix + name}"
        for name, sigma in cal.sigma(gauge).items():
            assert float(row[f"sigma_{prefix}{name}"]) == sigma, f"column sigma_{prefix}{name}"
    for axis, b in zip("xyz", cal.offset):
        assert float(row[f"b{axis}"]) == pytest.approx(b, rel=1e-12, abs=0)
        assert float(row[f"upper_b{axis}"]) == pytest.approx(b, rel=1e-12, abs=0)


@pytest.mark.parametrize("model", ["symmetric", "upper-triangular", "diagonal"])
def test_each_parameter_is_in_the_column_of_its_name(model):
    cal = _calibration(model)
    assert cal.model == model
    _assert_columns_hold_the_parameters(_row(render(cal, "csv")[0]), cal)


def test_a_diagonal_calibration_leaves_the_cross_axis_columns_empty():
    row = _row(render(_calibration("diagonal"), "csv")[0])
    for col in (*CROSS["symmetric"], *CROSS["upper-triangular"]):
        assert row[col] == "" and row[f"sigma_{col}"] == "", f"{col} holds {row[col]!r}: the term is unknown"


def test_a_full_calibration_fills_the_cross_axis_columns():
    row = _row(render(_calibration("symmetric"), "csv")[0])
    assert all(row[c] != "" for c in (*CROSS["symmetric"], *CROSS["upper-triangular"]))


def test_the_guis_failed_export_of_a_diagonal_calibration_has_its_biases_in_bx_by_bz(tmp_path):
    from app.model.export_files import write_export

    cal = _calibration("diagonal")
    write_export(cal, "csv", tmp_path / "board-FAILED.csv", tag="FAILED")
    row = _row((tmp_path / "board-FAILED.csv").read_text())
    _assert_columns_hold_the_parameters(row, cal)
    assert row["sxy"] == ""


def test_the_batch_csv_of_a_diagonal_calibration_has_its_biases_in_bx_by_bz(tmp_path):
    from calib_engine.production.batch import BatchJob, run_job
    from calib_engine.sessions.writer import write_session
    from calib_engine.sim.simulate import simulate_recording

    rec, _ = simulate_recording(seed=3)
    write_session(tmp_path / "board.csv", rec)
    res = run_job(BatchJob(str(tmp_path / "board.csv"), CalibrateOptions(model="diagonal"), exports=("csv",)))
    from calib_engine.calibration.result import Calibration

    cal = Calibration.from_dict(res.calibration)
    assert cal.model == "diagonal"
    row = _row(res.files["calibration.csv"])
    _assert_columns_hold_the_parameters(row, cal)
    assert row["sxy"] == ""
