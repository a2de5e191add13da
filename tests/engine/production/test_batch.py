"""Batch calibration: every recording gets a row and a folder, failures say why, nothing stops the rest."""

from __future__ import annotations

import csv
import os
import re

import numpy as np
import pytest

from calib_engine.production.batch import BatchJob, Progress, expand_inputs, run_batch
from calib_engine.calibration.result import Calibration
from calib_engine.support.errors import EXIT_FAILED, EXIT_GATE, EXIT_OK
from calib_engine.exporters.identity import file_sha256
from calib_engine.production.store import open_store
from calib_engine.pipeline import CalibrateOptions
from calib_engine.quality import Gates
from calib_engine.sessions.reader import read_session
from calib_engine.sessions.writer import write_session
from calib_engine.sim.simulate import simulate_recording


def crash_on_marker(source, **kw):
    """A reader whose process dies on files named *crash* (as a segfaulting parser would)."""
    if "crash" in os.path.basename(source):
        os._exit(70)
    return read_session(source, **kw)


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """Simulated boards written as session files, plus recordings that must fail."""
    d = tmp_path_factory.mktemp("sessions")
    paths = {}
    for i, units in enumerate(("g", "counts", "m/s^2")):
        rec, _ = simulate_recording(seed=10 + i, units=units)
        rec.metadata["device"] = f"board-{i}"
        paths[f"board-{i}"] = write_session(d / f"board{i}.csv", rec)
    rec, _ = simulate_recording(seed=20, n_poses=5)
    rec.metadata["device"] = "few-poses"
    paths["few"] = write_session(d / "few_poses.csv", rec)
    good = paths["board-0"].read_text().splitlines()
    header_end = next(i for i, line in enumerate(good) if not line.startswith("#")) + 1
    good[header_end + 500] = good[header_end + 500].split(",")[0] + ",0.1,oops,0.9"
    broken = d / "broken.csv"
    broken.write_text("\n".join(good) + "\n")
    paths["broken"] = broken
    paths["missing"] = d / "not_there.csv"
    return d, paths


@pytest.fixture(scope="module")
def batch(sessions, tmp_path_factory):
    d, p = sessions
    out = tmp_path_factory.mktemp("out")
    order = ["board-0", "broken", "board-1", "few", "missing", "board-2"]
    jobs = [BatchJob(str(p[k])) for k in order]
    jobs.append(BatchJob(str(p["board-1"]), CalibrateOptions(gates=Gates(max_rms_residual_g=1e-7)), device="strict-board"))
    with open_store(out / "history") as history:
        return run_batch(jobs, out / "results", workers=2, history=history), order + ["strict"], out, p


def test_each_recording_gets_the_right_verdict(batch):
    summary, order, _, _ = batch
    got = {k: r.status for k, r in zip(order, summary.rows)}
    assert got == {"board-0": "passed", "broken": "failed", "board-1": "passed", "few": "failed",
                   "missing": "failed", "board-2": "passed", "strict": "gate_failed"}


def test_a_broken_file_row_names_its_line_and_the_others_are_unaffected(batch):
    summary, order, _, p = batch
    row = summary.rows[order.index("broken")]
    assert "line" in row.reason and "oops" in row.reason and str(p["broken"]) in row.reason
    assert [r.status for r in summary.rows].count("passed") == 3


def test_a_recording_that_cannot_be_calibrated_says_why_and_what_to_do(batch):
    summary, order, out, _ = batch
    row = summary.rows[order.index("few")]
    assert "direction" in row.reason and row.advice
    report = (out / "results" / row.folder / "report.html").read_text()
    assert "COULD NOT CALIBRATE" in report and row.advice.split()[0] in report


def test_a_missing_input_is_a_row_not_an_omission(batch):
    summary, order, _, _ = batch
    assert "no such file" in summary.rows[order.index("missing")].reason


def test_a_failed_gate_is_reported_with_the_gate_and_its_reason(batch):
    summary, order, _, _ = batch
    row = summary.rows[order.index("strict")]
    assert "rms_residual" in row.failed_gates and "RMS" in row.reason and row.device == "strict-board"


def test_passed_folders_hold_json_header_and_report_with_device_id_and_session_hash(batch):
    summary, order, out, p = batch
    row = summary.rows[order.index("board-1")]
    folder = out / "results" / row.folder
    assert sorted(f.name for f in folder.iterdir()) == ["board_1.h", "calibration.json", "certificate.html", "report.html"]
    cal = Calibration.load(folder / "calibration.json")
    assert cal.device["id"] == "board-1" and cal.input_units == "counts"
    assert cal.source["sha256"] == file_sha256(p["board-1"])


def test_every_row_has_its_own_folder_even_for_the_same_device(batch):
    summary, _, out, _ = batch
    folders = [r.folder for r in summary.rows]
    assert len(set(folders)) == len(folders)
    assert all((out / "results" / f / "report.html").is_file() for f in folders)


def test_summary_csv_and_page_list_every_recording_in_input_order(batch):
    summary, order, out, _ = batch
    with open(out / "results" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == [r.status for r in summary.rows]
    assert [r["source"] for r in rows] == [r.source for r in summary.rows]
    page = (out / "results" / "summary.html").read_text()
    assert "3 passed, 1 failed a quality gate, 3 could not be calibrated" in page
    assert all(f'href="{r.folder}/report.html"' in page for r in summary.rows)


def test_exit_status_is_1_when_any_recording_could_not_be_calibrated(batch):
    assert batch[0].exit_code == EXIT_FAILED


def test_exit_status_is_3_when_all_calibrated_but_a_gate_failed_and_0_when_all_passed(sessions, tmp_path):
    _, p = sessions
    strict = CalibrateOptions(gates=Gates(max_rms_residual_g=1e-7))
    gate = run_batch([BatchJob(str(p["board-0"])), BatchJob(str(p["board-2"]), strict)], tmp_path / "a")
    ok = run_batch([BatchJob(str(p["board-0"])), BatchJob(str(p["board-2"]))], tmp_path / "b")
    assert (gate.exit_code, ok.exit_code) == (EXIT_GATE, EXIT_OK)


def test_calibrations_go_into_the_record_store(batch):
    _, _, out, _ = batch
    h = open_store(out / "history")
    assert {"board-0", "board-1", "board-2", "strict-board"} <= set(h.devices())
    assert h.in_force("strict-board") is None and h.in_force("strict-board", passed_only=False) is not None


def test_a_worker_process_that_dies_takes_only_its_own_recording_down(sessions, tmp_path):
    d, p = sessions
    crash = d / "crash.csv"
    crash.write_text(p["board-0"].read_text())
    jobs = [BatchJob(str(x), reader=crash_on_marker) for x in (p["board-0"], crash, p["board-1"], p["board-2"])]
    summary = run_batch(jobs, tmp_path / "out", workers=2)
    assert [r.status for r in summary.rows] == ["passed", "failed", "passed", "passed"]
    assert "died" in summary.rows[1].reason


def test_inputs_expand_folders_recursively_and_globs_and_keep_what_matches_nothing(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    for name in ("a/x.csv", "a/b/y.txt", "a/notes.md", "z.csv"):
        (tmp_path / name).write_text("t,ax,ay,az\n")
    got = expand_inputs([str(tmp_path / "a"), str(tmp_path / "*.csv"), str(tmp_path / "z.csv"),
                         str(tmp_path / "none*.csv"), "sim://?seed=1"])
    assert got == [str(tmp_path / "a/b/y.txt"), str(tmp_path / "a/x.csv"), str(tmp_path / "z.csv"),
                   str(tmp_path / "none*.csv"), "sim://?seed=1"]


def test_progress_goes_to_its_stream_one_line_per_job_when_not_a_terminal(sessions, tmp_path):
    import io

    _, p = sessions
    buf = io.StringIO()
    run_batch([BatchJob(str(p["board-0"])), BatchJob(str(p["missing"]))], tmp_path / "o", progress=Progress(2, buf))
    lines = buf.getvalue().splitlines()
    assert len(lines) == 2 and lines[-1].startswith("[" + "#" * 28 + "] 2/2")


def test_simulated_calibrations_agree_with_the_simulator_truth(batch, sessions):
    summary, order, out, p = batch
    row = summary.rows[order.index("board-0")]
    cal = Calibration.load(out / "results" / row.folder / "calibration.json")
    _, truth = simulate_recording(seed=10, units="g")
    raw = np.array([[0.0, 0.0, 1.0], [1.0, 0.2, 0.0], [-0.5, 0.5, -0.7]])
    # gauge-free comparison: calibrated norms
    want = np.linalg.norm((raw - truth.offset) @ truth.matrix.T, axis=1)
    np.testing.assert_allclose(np.linalg.norm(cal.apply(raw), axis=1), want, atol=2e-3)


@pytest.mark.realdata
@pytest.mark.slow
def test_batch_over_real_recordings_reports_every_file_and_the_known_outcomes(realdata, tmp_path):
    r = realdata
    jobs = {
        "xsens": BatchJob(str(r / "imu_tk/xsens_acc.mat"), CalibrateOptions(nominal_offset=(32768, 32768, 32768)), {"units": "counts"}),
        "ferraris": BatchJob(str(r / "imucal/example_ferraris_session.csv"), None,
                             {"columns": ("acc_x", "acc_y", "acc_z"), "units": "m/s^2", "rate_hz": 102.4}),
    }
    for i in (1, 2, 3, 4):
        jobs[f"gom{i}"] = BatchJob(str(r / f"getovermassif_imu_tk/data{i}/acc_data.txt"), None, {"units": "m/s^2", "gravity": 9.81744})
    for i in (1, 2, 3):
        jobs[f"chk{i}"] = BatchJob(str(r / f"changhyeonkim93_staticposes/imu_good{i}.txt"), None, {"units": "m/s^2", "gravity": 9.79871})
    for f in sorted((r / "tyrex_smartphones").glob("*/accelerometer.txt")):
        jobs[f"tyrex:{f.parent.name}"] = BatchJob(str(f))
    summary = run_batch(list(jobs.values()), tmp_path / "out", workers=2)
    status = dict(zip(jobs, (row.status for row in summary.rows)))
    assert len(summary.rows) == len(jobs)  # nothing lost
    assert all((tmp_path / "out" / row.folder / "report.html").is_file() for row in summary.rows)
    assert all(row.reason for row in summary.rows if row.status != "passed")  # every non-pass says why
    assert status["xsens"] == "passed"
    assert status["ferraris"] == "failed"  # six box faces cannot identify the cross-axis terms
    assert "box faces" in summary.rows[list(jobs).index("ferraris")].reason
    assert status["gom2"] == status["gom3"] == status["gom4"] == "passed"
    # the xsens calibration agrees with imu_tk's published one on the calibrated norms (gauge-free)
    from calib_engine.exporters import read

    published = read(r / "getovermassif_imu_tk/xsens_result_test_imu_acc.calib")
    ours = Calibration.load(tmp_path / "out" / summary.rows[0].folder / "calibration.json")
    means = np.array([pose.mean for pose in ours.poses])
    np.testing.assert_allclose(np.linalg.norm(ours.apply(means), axis=1) * 9.81744,
                               np.linalg.norm(published.apply(means), axis=1), rtol=2e-3)


# -- faults: a result that cannot be written, a worker or the batch itself killed ------------------


def sleepy_reader(source, log=None, delay=0.0, **kw):
    """A reader that notes when it ran (and its pid) in ``log``; dies by SIGKILL on files named *crash*."""
    import signal
    import time

    if "crash" in os.path.basename(source):
        os.kill(os.getpid(), signal.SIGKILL)
    start = time.time()
    if log:
        with open(os.path.join(log, f"{os.getpid()}.pid"), "w") as f:
            f.write(source)
    time.sleep(delay)
    rec = read_session(source, **kw)
    if log:
        with open(os.path.join(log, os.path.basename(source) + ".span"), "w") as f:
            f.write(f"{start} {time.time()}")
    return rec


def _rows(summary):
    return [(r.device, r.status) for r in summary.rows]


def test_a_name_too_long_fails_that_board_only_and_the_summary_is_written(sessions, tmp_path):
    _, p = sessions
    rec = read_session(p["board-1"])
    rec.metadata["device"] = "board-" + "x" * 300  # its C header's file name is longer than a name may be
    long_one = write_session(tmp_path / "long.csv", rec)
    summary = run_batch([BatchJob(str(p["board-0"])), BatchJob(str(long_one)), BatchJob(str(p["board-2"]))], tmp_path / "out")
    assert [s for _, s in _rows(summary)] == ["passed", "failed", "passed"]
    assert "File name too long" in summary.rows[1].reason and summary.rows[1].advice
    assert summary.summary_error is None and (tmp_path / "out" / "summary.csv").is_file() and summary.exit_code == EXIT_FAILED


def test_a_full_disk_while_writing_one_board_fails_that_board_and_the_rest_are_written(sessions, tmp_path, monkeypatch):
    import calib_engine.production.batch as batch_module

    _, p = sessions
    real = batch_module.write_text_atomic

    def disk_full_for_board_1(path, text):
        if "board-1" in str(path):
            raise OSError(28, "No space left on device", str(path))
        return real(path, text)

    monkeypatch.setattr(batch_module, "write_text_atomic", disk_full_for_board_1)
    summary = run_batch([BatchJob(str(p[k])) for k in ("board-0", "board-1", "board-2")], tmp_path / "out")
    assert [s for _, s in _rows(summary)] == ["passed", "failed", "passed"]
    assert "No space left on device" in summary.rows[1].reason
    assert (tmp_path / "out" / summary.rows[2].folder / "calibration.json").is_file()
    with open(tmp_path / "out" / "summary.csv", newline="") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["passed", "failed", "passed"]


def _mount_tmpfs(where, options: str) -> bool:
    import subprocess

    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True).returncode == 0


def _umount(where) -> None:
    import subprocess

    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_a_really_full_disk_fails_every_row_and_the_unwritable_summary_is_the_exit_status(sessions, tmp_path):
    _, p = sessions
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "size=64k"):
        pytest.skip("cannot mount a small tmpfs here (the injected ENOSPC test covers the same path)")
    try:
        with open(disk / "filler", "wb", buffering=0) as f:  # fill it to the last block
            try:
                while True:
                    f.write(b"\0" * 4096)
            except OSError:
                pass
        summary = run_batch([BatchJob(str(p[k])) for k in ("board-0", "board-2")], disk / "out")
        assert [s for _, s in _rows(summary)] == ["failed", "failed"]
        assert all("No space left on device" in r.reason for r in summary.rows)
        assert "could not write the summary" in summary.summary_error and summary.exit_code == EXIT_FAILED
    finally:
        _umount(disk)


def test_a_read_only_folder_fails_that_board_and_the_batch_goes_on(sessions, tmp_path, monkeypatch):
    _, p = sessions
    out = tmp_path / "out"
    ro = out / "board-1"  # the folder board-1's results go to
    mounted = _mount_tmpfs(ro, "ro,size=64k")
    if not mounted and os.geteuid() != 0:
        ro.chmod(0o555)
    elif not mounted:  # root without mount: permissions do not stop root, so inject what the kernel would say
        import calib_engine.production.batch as batch_module

        real = batch_module.write_text_atomic

        def read_only(path, text):
            if str(path).startswith(str(ro)):
                raise OSError(30, "Read-only file system", str(path))
            return real(path, text)

        monkeypatch.setattr(batch_module, "write_text_atomic", read_only)
    try:
        summary = run_batch([BatchJob(str(p[k])) for k in ("board-0", "board-1", "board-2")], out)
    finally:
        if mounted:
            _umount(ro)
        else:
            ro.chmod(0o755)
    assert [s for _, s in _rows(summary)] == ["passed", "failed", "passed"]
    assert re.search("Read-only file system|Permission denied", summary.rows[1].reason)
    assert (out / "summary.csv").is_file()


def _spans(log):
    return sorted(tuple(map(float, f.read_text().split())) for f in log.glob("*.span"))


def test_a_killed_worker_fails_only_its_board_and_the_rest_still_run_in_parallel(sessions, tmp_path):
    d, p = sessions
    crash = d / "crash.csv"
    crash.write_text(p["board-0"].read_text())
    log = tmp_path / "log"
    log.mkdir()
    again = tmp_path / "board0_again.csv"
    again.write_text(p["board-0"].read_text())
    sources = [crash, p["board-0"], p["board-1"], p["board-2"], again]
    jobs = [BatchJob(str(s), read_options={"log": str(log), "delay": 0.8}, reader=sleepy_reader, device=f"d{i}")
            for i, s in enumerate(sources)]
    summary = run_batch(jobs, tmp_path / "out", workers=2)
    assert [s for _, s in _rows(summary)] == ["failed", "passed", "passed", "passed", "passed"]
    assert "killed by signal 9 (SIGKILL)" in summary.rows[0].reason
    spans = _spans(log)
    overlapping = sum(1 for a, b in zip(spans, spans[1:]) if b[0] < a[1])
    assert len(spans) == 4 and overlapping >= 2  # two at a time after the kill, not one by one


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "State:\tZ" not in f.read()  # a zombie has ended
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc to see the workers")
def test_killing_the_batch_process_leaves_no_worker_behind(sessions, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    _, p = sessions
    log = tmp_path / "log"
    log.mkdir()
    script = (
        "from calib_engine.production.batch import BatchJob, run_batch\n"
        "from tests.engine.production.test_batch import sleepy_reader\n"
        f"jobs = [BatchJob(s, read_options={{'log': {str(log)!r}, 'delay': 60}}, reader=sleepy_reader) "
        f"for s in {[str(p['board-0']), str(p['board-1']), str(p['board-2'])]!r}]\n"
        f"run_batch(jobs, {str(tmp_path / 'out')!r}, workers=2)\n"
    )
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=root, env={**os.environ, "PYTHONPATH": root})
    deadline = time.monotonic() + 30
    while len(list(log.glob("*.pid"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    workers = [int(f.stem) for f in log.glob("*.pid")]
    assert len(workers) == 2 and all(_alive(w) for w in workers)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)


def test_a_broken_symlink_in_a_folder_is_named_as_skipped_with_its_target(sessions, tmp_path, capsys):
    from app.cli.commands import main

    _, p = sessions
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "board0.csv").symlink_to(p["board-0"])
    (folder / "gone.csv").symlink_to(tmp_path / "deleted.csv")  # its target does not exist
    code = main(["batch", str(folder), "--out", str(tmp_path / "out"), "--no-pdf", "--quiet"])
    captured = capsys.readouterr()
    why = f"skipped: a broken symbolic link (to {tmp_path / 'deleted.csv'}, which does not exist)"
    assert f"accelcal: warning: {folder / 'gone.csv'}: {why}" in captured.err
    row = next(ln for ln in captured.out.splitlines() if ln.startswith("gone "))
    assert "skipped" in row and "broken symbolic link" in row
    assert "1 recordings in" in captured.out and "; 1 skipped (broken links)" in captured.out
    with open(tmp_path / "out" / "summary.csv", newline="") as f:
        rows = {r["source"]: r for r in csv.DictReader(f)}
    assert rows[str(folder / "gone.csv")]["status"] == "skipped" and rows[str(folder / "gone.csv")]["reason"] == why
    assert "1 skipped (broken links)" in (tmp_path / "out" / "summary.html").read_text()
    assert code == EXIT_OK  # the one real recording passed; the skipped link is named, not judged


def test_expand_inputs_reports_broken_links_only_when_asked(tmp_path):
    (tmp_path / "x.csv").write_text("t,ax,ay,az\n")
    (tmp_path / "dead.csv").symlink_to(tmp_path / "nowhere.csv")
    skipped: list = []
    assert expand_inputs([str(tmp_path)], skipped=skipped) == [str(tmp_path / "x.csv")]
    assert skipped == [(str(tmp_path / "dead.csv"), f"skipped: a broken symbolic link (to {tmp_path / 'nowhere.csv'}, "
                                                    "which does not exist)")]  # fmt: skip
