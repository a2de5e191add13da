"""Faults around a live recording: an output that cannot be written is refused before the
device is opened; a full disk while a session is recorded repeats or corrupts no row, the file
stays readable up to the last whole sample, and the error says how many samples were lost."""

from __future__ import annotations

import errno
import os
import subprocess

import numpy as np
import pytest

import calib_engine.sessions.reader as session_io
from calib_engine.sessions.writer import SessionWriter
from calib_engine.sessions.reader import read_session

META = {"device": "board-7", "units": "counts", "lsb_per_g": 16384}
pytestmark = pytest.mark.filterwarnings("ignore:.*truncated last line skipped")  # the row the disk cut: expected


class Disk:
    """os.write with a byte budget: the write that crosses it is cut short, the next raises ENOSPC
    (what a real file system does), until ``free()`` gives more room."""

    def __init__(self, budget: int):
        self.budget = budget
        self._write = os.write

    def write(self, fd, data):
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        n = self._write(fd, bytes(data[: self.budget]))
        self.budget -= n
        return n

    def free(self, more: int = 10**9) -> None:
        self.budget += more


def _batches(n_batches=10, rows=100):
    for k in range(n_batches):
        t = np.arange(k * rows, (k + 1) * rows) / 100.0
        yield t, np.column_stack([t, -t, t + 1.0])


def test_a_full_disk_cuts_no_row_twice_and_names_how_many_samples_were_lost(tmp_path, monkeypatch):
    disk = Disk(budget=6000)
    monkeypatch.setattr(session_io.os, "write", disk.write)
    w = SessionWriter(tmp_path / "s.csv", META, flush_interval_s=10)
    for t, acc in _batches():
        w.write(t, acc)
    with pytest.raises(OSError, match=r"No space left on device; (\d+) sample\(s\) of 1000 not written") as e:
        w.close()
    lost = int(str(e.value).split("; ")[1].split()[0])
    rec = read_session(tmp_path / "s.csv")
    assert 0 < len(rec) == 1000 - lost
    np.testing.assert_array_equal(rec.t, np.arange(len(rec)) / 100.0)  # every whole row once, in order
    np.testing.assert_array_equal(rec.acc[:, 1], -rec.t)


def test_when_space_comes_back_the_rows_continue_exactly_where_the_disk_stopped(tmp_path, monkeypatch):
    disk = Disk(budget=5000)
    monkeypatch.setattr(session_io.os, "write", disk.write)
    w = SessionWriter(tmp_path / "s.csv", META, flush_interval_s=10)
    batches = list(_batches())
    for t, acc in batches[:5]:
        w.write(t, acc)
    with pytest.raises(OSError, match="not written"):
        w.flush()
    disk.free()
    for t, acc in batches[5:]:
        w.write(t, acc)
    w.close()
    rec = read_session(tmp_path / "s.csv")
    np.testing.assert_array_equal(rec.t, np.arange(1000) / 100.0)
    assert (tmp_path / "s.csv").read_text().count("\n") == 1000 + 1 + (tmp_path / "s.csv").read_text().count("#")


def test_on_a_really_full_file_system_the_session_is_readable_up_to_the_last_whole_sample(tmp_path):
    where = tmp_path / "disk"
    where.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (the injected ENOSPC tests cover the same path)")
    try:
        with open(where / "filler", "wb", buffering=0) as f:
            try:
                while True:
                    f.write(b"\0" * 4096)
            except OSError:
                pass
        os.truncate(where / "filler", os.path.getsize(where / "filler") - 8192)  # room for the header and some rows
        w = SessionWriter(where / "s.csv", META, flush_interval_s=10)
        for t, acc in _batches(20, 200):
            w.write(t, acc)
        with pytest.raises(OSError, match=r"sample\(s\) of 4000 not written") as e:
            w.close()
        lost = int(str(e.value).split("; ")[1].split()[0])
        rec = read_session(where / "s.csv")
        assert len(rec) == 4000 - lost > 0
        np.testing.assert_array_equal(rec.t, np.arange(len(rec)) / 100.0)
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


@pytest.mark.parametrize("out", ["/proc/nope/cal.json", "{tmp}"])
def test_live_calibrate_refuses_an_unwritable_out_before_it_records(out, tmp_path, monkeypatch, capsys):
    import devices.live

    from app.cli.commands import main

    def must_not_record(*a, **k):
        raise AssertionError("the device was opened although --out cannot be written")

    monkeypatch.setattr(devices.live, "record_until_calibratable", must_not_record)
    target = out.format(tmp=tmp_path)  # an existing folder is not a file either
    assert main(["calibrate", "sim://?seed=1", "--out", target]) == 1
    assert target.split("/cal.json")[0] in capsys.readouterr().err


def test_a_failed_fsync_after_a_whole_write_repeats_nothing(tmp_path, monkeypatch):
    real_fsync, calls = os.fsync, []

    def fsync_fails_once(fd):
        calls.append(fd)
        if len(calls) == 2:  # the header's sync passes, the first batch's fails
            raise OSError(errno.EIO, "Input/output error")
        return real_fsync(fd)

    monkeypatch.setattr(session_io.os, "fsync", fsync_fails_once)
    w = SessionWriter(tmp_path / "s.csv", META, flush_interval_s=10)
    t, acc = next(_batches(1, 100))
    w.write(t, acc)
    with pytest.raises(OSError, match=r"0 sample\(s\) of 100 not written"):
        w.flush()
    w.close()
    np.testing.assert_array_equal(read_session(tmp_path / "s.csv").t, t)
