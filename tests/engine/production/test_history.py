"""Device history over the record store (both back ends): listed in order, in force at a date,
drift and Mahalanobis distance in sigma units, which record superseded which."""

from __future__ import annotations

import pytest

from calib_engine.production.history import parse_date
from tests.export_fixtures import make_calibration, true_theta
from tests.store_fixtures import store, store_url  # noqa: F401


def _cal(created, seed, device="board-7", theta=None):
    return make_calibration("counts", seed=seed, device=device, created=created, theta=theta)


def test_adding_the_same_calibration_twice_keeps_one_record(store):
    cal = _cal("2026-01-05T10:00:00+00:00", 1)
    assert store.add(cal).id == store.add(cal).id
    assert len(store.entries("board-7")) == 1 and store.devices() == ["board-7"]


def test_entries_are_listed_oldest_first_with_their_dates(store):
    for created, seed in (("2026-03-01T09:00:00+00:00", 3), ("2026-01-05T10:00:00+00:00", 1), ("2026-02-01T08:00:00+01:00", 2)):
        store.add(_cal(created, seed))
    got = [e.created.isoformat() for e in store.entries("board-7")]
    assert got == ["2026-01-05T10:00:00+00:00", "2026-02-01T07:00:00+00:00", "2026-03-01T09:00:00+00:00"]


def test_devices_are_kept_apart_even_with_awkward_names(store):
    store.add(_cal("2026-01-05T10:00:00+00:00", 1, device="jig A / slot 1"))
    store.add(_cal("2026-01-05T10:00:00+00:00", 2, device="jig A / slot 2'; DROP TABLE x; --"))
    assert sorted(store.devices()) == ["jig A / slot 1", "jig A / slot 2'; DROP TABLE x; --"]
    assert len(store.entries("jig A / slot 1")) == 1


def test_in_force_is_the_latest_passed_calibration_at_or_before_the_date(store):
    store.add(_cal("2026-01-05T10:00:00+00:00", 1))
    failed = _cal("2026-02-10T10:00:00+00:00", 2)
    failed.quality["pass"] = False
    store.add(failed)
    store.add(_cal("2026-03-01T09:00:00+00:00", 3))
    assert store.in_force("board-7", "2026-01-04") is None
    assert store.in_force("board-7", "2026-01-05").created == parse_date("2026-01-05T10:00:00Z")  # a bare date = end of day
    assert store.in_force("board-7", "2026-02-20").created.month == 1  # the failed one is not in force
    assert store.in_force("board-7", "2026-02-20", passed_only=False).created.month == 2
    assert store.in_force("board-7").created.month == 3


def test_a_passed_calibration_supersedes_the_previous_passed_one_and_a_failed_one_supersedes_nothing(store):
    first = store.add(_cal("2026-01-05T10:00:00+00:00", 1))
    failed = _cal("2026-02-10T10:00:00+00:00", 2)
    failed.quality["pass"] = False
    bad = store.add(failed)
    second = store.add(_cal("2026-03-01T09:00:00+00:00", 3))
    assert (first.supersedes, bad.supersedes, second.supersedes) == (None, None, first.id)
    assert store.superseded_by(first.id).id == second.id and store.superseded_by(second.id) is None


def test_drift_of_a_stable_sensor_is_within_a_few_sigma(store):
    store.add(_cal("2026-01-05T10:00:00+00:00", 1))
    store.add(_cal("2026-02-05T10:00:00+00:00", 2))
    (d,) = store.drift("board-7")
    assert d.days == pytest.approx(31.0)
    assert d.max_abs_z < 5 and d.p_value > 1e-4


def test_drift_of_a_shifted_bias_shows_many_sigma_on_that_axis_and_a_large_mahalanobis_distance(store):
    th = true_theta("counts")
    moved = th.copy()
    moved[7] += 0.01 * 16384  # 10 mg on y
    store.add(_cal("2026-01-05T10:00:00+00:00", 1, theta=th))
    store.add(_cal("2026-02-05T10:00:00+00:00", 2, theta=moved))
    (d,) = store.drift("board-7")
    assert abs(d.z["by"]) > 50 and abs(d.z["by"]) == d.max_abs_z
    assert d.delta["by"] == pytest.approx(163.84, abs=5)
    assert d.mahalanobis > d.z["by"] ** 2 * 0.5 and d.p_value < 1e-12


def test_drift_without_covariances_gives_changes_but_no_sigma_units(store):
    for created, seed in (("2026-01-05T10:00:00+00:00", 1), ("2026-02-05T10:00:00+00:00", 2)):
        cal = _cal(created, seed)
        cal.covariance = None
        store.add(cal)
    (d,) = store.drift("board-7")
    assert d.z is None and d.mahalanobis is None and set(d.delta) == {"sx", "sy", "sz", "sxy", "sxz", "syz", "bx", "by", "bz"}


def test_bad_dates_are_refused_with_an_example():
    with pytest.raises(ValueError, match="ISO 8601"):
        parse_date("5/1/2026")
