"""Device history: stored per device and date, listed in order, drift in sigma units, in force at a date."""

from __future__ import annotations

import pytest

from calib_engine.production.history import History, default_root, parse_date
from tests.export_fixtures import make_calibration, true_theta


def _cal(created, seed, device="board-7", theta=None):
    return make_calibration("counts", seed=seed, device=device, created=created, theta=theta)


def test_calibrations_are_stored_as_json_in_a_folder_per_device(tmp_path):
    h = History(tmp_path)
    p = h.add(_cal("2026-01-05T10:00:00+00:00", 1))
    assert p.parent == tmp_path / "board-7" and p.name.startswith("20260105T100000Z-") and p.suffix == ".json"
    assert h.devices() == ["board-7"]


def test_adding_the_same_calibration_twice_keeps_one_entry(tmp_path):
    h = History(tmp_path)
    cal = _cal("2026-01-05T10:00:00+00:00", 1)
    assert h.add(cal) == h.add(cal)
    assert len(h.entries("board-7")) == 1


def test_entries_are_listed_oldest_first_with_their_dates(tmp_path):
    h = History(tmp_path)
    for created, seed in (("2026-03-01T09:00:00+00:00", 3), ("2026-01-05T10:00:00+00:00", 1), ("2026-02-01T08:00:00+01:00", 2)):
        h.add(_cal(created, seed))
    got = [e.created.isoformat() for e in h.entries("board-7")]
    assert got == ["2026-01-05T10:00:00+00:00", "2026-02-01T07:00:00+00:00", "2026-03-01T09:00:00+00:00"]


def test_devices_are_kept_apart_even_with_awkward_names(tmp_path):
    h = History(tmp_path)
    h.add(_cal("2026-01-05T10:00:00+00:00", 1, device="jig A / slot 1"))
    h.add(_cal("2026-01-05T10:00:00+00:00", 2, device="jig A / slot 2"))
    assert sorted(h.devices()) == ["jig A / slot 1", "jig A / slot 2"]
    assert len(h.entries("jig A / slot 1")) == 1


def test_in_force_is_the_latest_passed_calibration_at_or_before_the_date(tmp_path):
    h = History(tmp_path)
    h.add(_cal("2026-01-05T10:00:00+00:00", 1))
    failed = _cal("2026-02-10T10:00:00+00:00", 2)
    failed.quality["pass"] = False
    h.add(failed)
    h.add(_cal("2026-03-01T09:00:00+00:00", 3))
    assert h.in_force("board-7", "2026-01-04") is None
    assert h.in_force("board-7", "2026-01-05").created == parse_date("2026-01-05T10:00:00Z")  # a bare date = end of day
    assert h.in_force("board-7", "2026-02-20").created.month == 1  # the failed one is not in force
    assert h.in_force("board-7", "2026-02-20", passed_only=False).created.month == 2
    assert h.in_force("board-7").created.month == 3


def test_drift_of_a_stable_sensor_is_within_a_few_sigma(tmp_path):
    h = History(tmp_path)
    h.add(_cal("2026-01-05T10:00:00+00:00", 1))
    h.add(_cal("2026-02-05T10:00:00+00:00", 2))
    (d,) = h.drift("board-7")
    assert d.days == pytest.approx(31.0)
    assert d.max_abs_z < 5 and d.p_value > 1e-4


def test_drift_of_a_shifted_bias_shows_many_sigma_on_that_axis(tmp_path):
    h = History(tmp_path)
    th = true_theta("counts")
    moved = th.copy()
    moved[7] += 0.01 * 16384  # 10 mg on y
    h.add(_cal("2026-01-05T10:00:00+00:00", 1, theta=th))
    h.add(_cal("2026-02-05T10:00:00+00:00", 2, theta=moved))
    (d,) = h.drift("board-7")
    assert abs(d.z["by"]) > 50 and abs(d.z["by"]) == d.max_abs_z
    assert d.delta["by"] == pytest.approx(163.84, abs=5)
    assert d.p_value < 1e-12


def test_drift_without_covariances_gives_changes_but_no_sigma_units(tmp_path):
    h = History(tmp_path)
    for created, seed in (("2026-01-05T10:00:00+00:00", 1), ("2026-02-05T10:00:00+00:00", 2)):
        cal = _cal(created, seed)
        cal.covariance = None
        h.add(cal)
    (d,) = h.drift("board-7")
    assert d.z is None and d.mahalanobis is None and set(d.delta) == {"sx", "sy", "sz", "sxy", "sxz", "syz", "bx", "by", "bz"}


def test_default_location_follows_xdg_and_can_be_overridden(monkeypatch, tmp_path):
    monkeypatch.delenv("ACCELCAL_HISTORY", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert default_root() == tmp_path / "xdg" / "accelcal" / "history"
    monkeypatch.setenv("ACCELCAL_HISTORY", str(tmp_path / "mine"))
    assert History().root == tmp_path / "mine"


def test_bad_dates_are_refused_with_an_example():
    with pytest.raises(ValueError, match="ISO 8601"):
        parse_date("5/1/2026")
