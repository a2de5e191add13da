"""The record store from the command line, on SQLite and a real PostgreSQL: ``calibrate --store``,
``history`` (add, import, list, drift, at), ``batch --store``, and what a user sees when the
server cannot be reached (exit 1, the calibration file kept)."""

from __future__ import annotations

import csv
import json

import pytest

from app.cli.commands import main
from calib_engine.calibration.result import Calibration
from calib_engine.support.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from calib_engine.production.store import open_store
from calib_engine.sessions.writer import write_session
from calib_engine.sim.simulate import simulate_recording
from tests.export_fixtures import make_calibration
from tests.store_fixtures import store_url  # noqa: F401


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    rec, _ = simulate_recording(rate_hz=100, n_poses=16, seed=4)
    rec.metadata["device"] = "bench-3"
    return write_session(tmp_path_factory.mktemp("cli") / "session.csv", rec)


def test_calibrate_store_records_the_calibration_with_station_operator_and_session_hash(store_url, session, tmp_path, capsys):
    args = ["calibrate", str(session), "--out", str(tmp_path / "cal.json"), "--store", store_url,
            "--station", "bench-2", "--operator", "ada"]
    assert main(args) == EXIT_OK
    assert "stored as record 1 of 'bench-3'" in capsys.readouterr().out
    with open_store(store_url) as s:
        (rec,) = s.entries("bench-3")
    assert (rec.station, rec.operator) == ("bench-2", "ada")
    assert rec.session_sha256 == Calibration.load(tmp_path / "cal.json").source["sha256"]
    assert rec.session_location == str(session)


def test_history_add_list_drift_at_on_either_back_end(store_url, tmp_path, capsys):
    for created, seed in (("2026-01-05T10:00:00+00:00", 1), ("2026-02-05T10:00:00+00:00", 2)):
        make_calibration(seed=seed, created=created).save(tmp_path / f"{seed}.json")
    h = ["history", "--store", store_url]
    assert main([*h, "add", str(tmp_path / "1.json"), str(tmp_path / "2.json"), "--station", "s1"]) == EXIT_OK
    assert main([*h, "list", "board-7"]) == EXIT_OK
    assert main([*h, "devices"]) == EXIT_OK
    assert "board-7\t2 calibration(s), latest 2026-02-05T10:00:00+00:00" in capsys.readouterr().out
    assert main([*h, "drift", "board-7"]) == EXIT_OK
    assert main([*h, "at", "board-7", "2026-01-20", "--out", str(tmp_path / "inforce.json")]) == EXIT_OK
    out = capsys.readouterr().out
    assert "Mahalanobis" in out and "record 1\ts1" in out
    assert Calibration.load(tmp_path / "inforce.json").created.startswith("2026-01-05")
    assert main([*h, "at", "board-7", "2025-12-31"]) == EXIT_USAGE
    assert main(["history", "list", "board-7", "--store", store_url]) == EXIT_OK  # --store after the action too


def test_listing_reports_a_damaged_record_and_lists_the_rest(store_url, tmp_path, capsys):
    with open_store(store_url) as s:
        s.add(make_calibration(seed=1))
        bad = s.add(make_calibration(seed=2, created="2026-02-05T10:00:00+00:00"))
        s._run(lambda c: s._q(c, "UPDATE calibration_records SET document = ? WHERE id = ?", ("{", bad.id)))
    assert main(["history", "--store", store_url, "list", "board-7"]) == EXIT_OK
    captured = capsys.readouterr()
    assert f"record {bad.id} of 'board-7' skipped" in captured.err and "2026-01-05" in captured.out


def test_history_import_moves_a_json_folder_into_the_store(store_url, tmp_path, capsys):
    for seed in (1, 2):
        make_calibration(seed=seed, created=f"2026-0{seed}-05T10:00:00+00:00").save(tmp_path / "old" / "board-7" / f"{seed}.json")
    (tmp_path / "old" / "board-7" / "broken.json").write_text("{")
    assert main(["history", "--store", store_url, "import", str(tmp_path / "old")]) == EXIT_OK
    captured = capsys.readouterr()
    assert "imported 2 calibration(s) of 1 device(s)" in captured.out and "broken.json: line 1" in captured.err
    with open_store(store_url) as s:
        assert len(s.entries("board-7")) == 2


def test_an_unreachable_server_exits_1_and_the_calibration_file_is_already_written(session, tmp_path, capsys):
    url = f"postgresql://postgres@/accelcal?host={tmp_path}"
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(session), "--out", str(out), "--store", url]) == EXIT_FAILED
    err = capsys.readouterr().err
    assert "cannot reach the PostgreSQL server" in err and f"the calibration is in {out}" in err
    assert Calibration.load(out).device["id"] == "bench-3"


def test_without_out_a_calibration_the_store_refused_is_kept_in_a_file_to_add_later(session, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ACCELCAL_UNSTORED", str(tmp_path / "unstored"))
    url = f"postgresql://postgres@/accelcal?host={tmp_path}"
    assert main(["calibrate", str(session), "--store", url]) == EXIT_FAILED
    (kept,) = (tmp_path / "unstored").iterdir()
    assert str(kept) in capsys.readouterr().err
    assert main(["history", "--store", f"sqlite:///{tmp_path}/s.db", "add", str(kept)]) == EXIT_OK


def test_batch_store_records_every_board_and_an_unreachable_store_fails_each_row_not_the_batch(store_url, session, tmp_path, capsys):
    args = ["batch", str(session), "--out", str(tmp_path / "out"), "--quiet", "--no-pdf"]
    assert main([*args, "--store", store_url, "--operator", "bob"]) == EXIT_OK
    with open_store(store_url) as s:
        assert [r.operator for r in s.entries("bench-3")] == ["bob"]
    dead = f"postgresql://postgres@/accelcal?host={tmp_path}"
    assert main([*args[:3], str(tmp_path / "out2"), *args[4:], "--store", dead]) == EXIT_FAILED
    with open(tmp_path / "out2" / "summary.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["status"] == "failed" and "cannot reach the PostgreSQL server" in row["reason"]
    assert json.loads((tmp_path / "out2" / row["folder"] / "calibration.json").read_text())["device"]["id"] == "bench-3"


def _damage_newest(store_url: str) -> int:
    """Two passed calibrations of board-7 (January, February); February's document damaged."""
    with open_store(store_url) as s:
        s.add(make_calibration(seed=1))
        bad = s.add(make_calibration(seed=2, created="2026-02-05T10:00:00+00:00"))
        s._run(lambda c: s._q(c, "UPDATE calibration_records SET document = ? WHERE id = ?", ("{", bad.id)))
    return bad.id


def test_history_at_fails_naming_a_damaged_newest_record_instead_of_serving_the_older_one(store_url, tmp_path, capsys):
    bad = _damage_newest(store_url)
    out = tmp_path / "inforce.json"
    assert main(["history", "--store", store_url, "at", "board-7", "2026-03-01", "--out", str(out)]) == EXIT_USAGE
    captured = capsys.readouterr()
    assert f"is record {bad}, and it cannot be read" in captured.err and "record 1" not in captured.out
    assert not out.exists()


def test_certificate_fails_naming_a_damaged_newest_record_instead_of_certifying_the_older_one(store_url, tmp_path,
                                                                                           capsys):
    bad = _damage_newest(store_url)
    out = tmp_path / "c.html"
    assert main(["certificate", "board-7", "--store", store_url, "--out", str(out)]) == EXIT_USAGE
    assert f"is record {bad}, and it cannot be read" in capsys.readouterr().err and not out.exists()
    assert main(["certificate", "board-7", "--store", store_url, "--at", "2026-01-31", "--out", str(out)]) == EXIT_OK


STORE_COMMANDS = [["history", "list", "board-7"], ["history", "devices"], ["history", "at", "board-7", "2026-03-01"],
                  ["history", "drift", "board-7"], ["history", "add", "{tmp}/one.json"],
                  ["certificate", "board-7", "--out", "{tmp}/c.html"]]


def _damaged_file(tmp_path, how: str):
    path = tmp_path / "accelcal.db"
    with open_store(f"sqlite:///{path}") as s:
        for k in range(1, 13):
            s.add(make_calibration(seed=k, created=f"2026-{k:02d}-05T10:00:00+00:00"))
    data = path.read_bytes()
    path.write_bytes(bytes(range(256)) * 20 if how == "garbage" else data[: len(data) // 2])
    return path


@pytest.mark.parametrize("how", ["garbage", "truncated"])
@pytest.mark.parametrize("command", STORE_COMMANDS, ids=lambda c: " ".join(c[:2]))
def test_a_damaged_sqlite_file_is_exit_2_naming_the_file_for_every_store_command(tmp_path, capsys, how, command):
    path = _damaged_file(tmp_path, how)
    make_calibration(seed=20).save(tmp_path / "one.json")
    args = [a.replace("{tmp}", str(tmp_path)) for a in command]
    assert main([args[0], "--store", f"sqlite:///{path}", *args[1:]] if args[0] == "history" else
                [*args, "--store", f"sqlite:///{path}"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert f"record store {path}: the file is damaged" in err and "Traceback" not in err


@pytest.mark.parametrize("how", ["garbage", "truncated"])
def test_calibrate_store_into_a_damaged_file_keeps_the_calibration_and_says_how_to_store_it_later(
        session, tmp_path, capsys, how):
    path = _damaged_file(tmp_path, how)
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(session), "--out", str(out), "--store", f"sqlite:///{path}"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "the file is damaged" in err and f"the calibration is in {out}; store it later" in err
    assert Calibration.load(out).device["id"] == "bench-3"


@pytest.fixture
def read_only_mount(tmp_path):
    """``run(argv)``: ``accelcal ARGV`` in a process that sees ``tmp_path/src`` read-only at
    ``tmp_path/ro`` (a bind mount in a mount namespace of its own: a real read-only mount, which
    refuses writes even to root, as a write-protected card or a network share does)."""
    import shlex
    import shutil
    import subprocess
    import sys

    src, mnt = tmp_path / "src", tmp_path / "ro"
    src.mkdir()
    mnt.mkdir()
    script = (f"mount --bind {shlex.quote(str(src))} {shlex.quote(str(mnt))} && "
              f"mount -o remount,bind,ro {shlex.quote(str(mnt))} && exec \"$@\"")
    if not shutil.which("unshare") or subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", "true"],
                                                     capture_output=True).returncode != 0:
        pytest.skip("a read-only mount needs unshare(1) and the right to mount (root, CAP_SYS_ADMIN)")

    def run(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", sys.executable, "-m", "app", *argv],
                              capture_output=True, text=True, timeout=300)
    run.src, run.mnt = src, mnt
    return run


def test_a_store_on_a_read_only_mount_is_read_and_a_write_says_it_is_read_only(read_only_mount, tmp_path):
    with open_store(f"sqlite:///{read_only_mount.src / 'accelcal.db'}") as s:
        s.add(make_calibration(seed=1))
    url = f"sqlite:///{read_only_mount.mnt / 'accelcal.db'}"
    listing = read_only_mount("history", "--store", url, "list", "board-7")
    assert listing.returncode == 0 and "2026-01-05" in listing.stdout, listing.stderr
    at = read_only_mount("history", "--store", url, "at", "board-7", "2026-03-01")
    assert at.returncode == 0 and "record 1" in at.stdout, at.stderr
    cert = read_only_mount("certificate", "board-7", "--store", url, "--out", str(tmp_path / "c.html"))
    assert cert.returncode == 0 and (tmp_path / "c.html").exists(), cert.stderr
    make_calibration(seed=2, created="2026-02-05T10:00:00+00:00").save(tmp_path / "two.json")
    add = read_only_mount("history", "--store", url, "add", str(tmp_path / "two.json"))
    assert add.returncode == EXIT_FAILED and "read-only" in add.stderr and "Traceback" not in add.stderr
    assert sorted(p.name for p in read_only_mount.src.iterdir()) == ["accelcal.db"]  # nothing written beside it


def test_verify_takes_the_calibration_in_force_from_a_read_only_store(read_only_mount):
    with open_store(f"sqlite:///{read_only_mount.src / 'accelcal.db'}") as s:
        s.add(make_calibration(seed=1))
    proc = read_only_mount("verify", "sim://?speed=max&seed=1", "--apply-on", "host", "--device", "board-7",
                           "--rests", "1", "--duration", "60", "--quiet",
                           "--store", f"sqlite:///{read_only_mount.mnt / 'accelcal.db'}")
    assert "verifying record 1 of 'board-7'" in proc.stdout, proc.stderr
    assert "read-only" in proc.stderr and "Traceback" not in proc.stderr


def test_calibrate_store_on_a_read_only_mount_keeps_the_calibration_and_says_how_to_store_it_later(
        read_only_mount, session, tmp_path):
    with open_store(f"sqlite:///{read_only_mount.src / 'accelcal.db'}") as s:
        s.add(make_calibration(seed=1))
    out = tmp_path / "cal.json"
    proc = read_only_mount("calibrate", str(session), "--out", str(out),
                           "--store", f"sqlite:///{read_only_mount.mnt / 'accelcal.db'}")
    assert proc.returncode == EXIT_FAILED and "read-only" in proc.stderr
    assert f"the calibration is in {out}; store it later" in proc.stderr and Calibration.load(out)
