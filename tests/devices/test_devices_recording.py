"""`accelcal record` and the recorder: session files written as samples arrive, clean stops, the live hook."""

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from app.cli.devices import register
from calib_engine.sessions.reader import read_session
from calib_engine.live_rests import enough_rests
from devices.live import live_batches, record_until_calibratable
from devices.recorder import record


def test_a_recording_is_a_readable_session_with_the_device_metadata(tmp_path):
    out = tmp_path / "s.csv"
    res = record("sim://?rate=500&wire=binary&seed=3", out, duration=1.0)
    assert res.stopped_by == "duration" and res.samples > 400
    rec = read_session(out)
    assert len(rec) == res.samples
    assert rec.units == "counts" and rec.lsb_per_g == 16384
    assert rec.metadata["url"].startswith("sim://") and "MPU-6050" in rec.metadata["device"]
    assert rec.temp is not None


def test_samples_are_on_disk_while_the_recording_runs(tmp_path):
    out = tmp_path / "s.csv"
    stop = threading.Event()
    t = threading.Thread(target=record, args=("sim://?rate=500", out), kwargs={"stop_event": stop})
    t.start()
    def rows() -> int:
        return len([ln for ln in out.read_text().splitlines() if ln and not ln.startswith("#")]) if out.exists() else 0

    try:
        deadline = time.monotonic() + 60  # a bound for a broken recorder, not the expectation
        while rows() <= 200 and t.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert t.is_alive() and not stop.is_set()  # the recording has not ended ...
        assert rows() > 200  # ... and its rows are on disk already
    finally:
        stop.set()
        t.join()


def test_ctrl_c_stops_cleanly_and_keeps_what_arrived(tmp_path):
    out = tmp_path / "s.csv"
    # Ctrl-C as a terminal delivers it: a suite started in the background (`pytest &`) hands its
    # children SIGINT ignored, and Python then installs no KeyboardInterrupt handler of its own
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from app.cli.commands import main; sys.exit(main(['record', 'sim://?rate=200', '--out', %r]))" % str(out)
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while (not out.exists() or out.stat().st_size < 2000) and time.monotonic() < deadline:
        time.sleep(0.05)
    p.send_signal(2)  # SIGINT, as Ctrl-C
    stdout, stderr = p.communicate(timeout=10)
    assert p.returncode == 0, stderr
    assert "stopped by Ctrl-C" in stdout
    assert len(read_session(out)) > 10


def test_a_finite_source_ends_the_recording(tmp_path):
    res = record("sim://?rate=1000&count=250", tmp_path / "s.csv", duration=10)
    assert res.stopped_by == "finished" and res.samples == 250


def test_an_existing_session_is_never_overwritten(tmp_path):
    out = tmp_path / "s.csv"
    out.write_text("precious\n")
    with pytest.raises(FileExistsError):
        record("sim://?rate=100", out, duration=0.2)
    assert out.read_text() == "precious\n"


def test_record_cli_reports_a_bad_url_as_usage(tmp_path, capsys):
    import argparse

    ap = argparse.ArgumentParser()
    register(ap.add_subparsers())
    args = ap.parse_args(["record", "sim://?colour=red", "--out", str(tmp_path / "x.csv")])
    assert args.func(args) == 2
    assert "unknown option 'colour'" in capsys.readouterr().err


def test_live_batches_stop_when_the_caller_says_so():
    seen = []
    for batch in live_batches("sim://?rate=500", until=lambda b: sum(map(len, seen)) >= 100, duration=5):
        seen.append(batch)
    assert sum(map(len, seen)) >= 100


def test_record_until_calibratable_stops_once_the_rests_are_enough(tmp_path):
    # an endless simulated tour: only the stop rule can end the recording (the duration is a
    # fail-safe whose end would say "recording ended"), however the samples are batched
    lines = []
    got = record_until_calibratable("sim://?seed=2&rate=100&tour=1&speed=50&rest=2.5", out=tmp_path / "live.csv",
                                    duration=60, progress=lines.append)
    assert len(got) > 0
    assert lines[-1].startswith("enough rests"), lines[-1]
    assert len(read_session(tmp_path / "live.csv")) == len(got)


def test_enough_rests_explains_what_is_missing():
    ok, why = enough_rests([])
    assert not ok and "no rests" in why


def _record_cli(argv):
    import argparse

    ap = argparse.ArgumentParser()
    register(ap.add_subparsers())
    args = ap.parse_args(["record", *argv])
    return args.func(args)


def test_record_cli_refuses_an_existing_out_before_opening_the_device(tmp_path, capsys, monkeypatch):
    import devices.stream

    out = tmp_path / "s.csv"
    out.write_text("precious\n")
    monkeypatch.setattr(devices.stream, "SampleStream", lambda *a, **k: pytest.fail("device opened"))
    assert _record_cli(["sim://?rate=100", "--out", str(out), "--duration", "0.2"]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "--overwrite" in err
    assert out.read_text() == "precious\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /proc")
def test_record_cli_names_an_unwritable_out_and_exits_1(capsys):
    assert _record_cli(["sim://?rate=100", "--out", "/proc/x.csv", "--duration", "0.2", "-q"]) == 1
    err = capsys.readouterr().err
    assert "cannot write the session file /proc/x.csv" in err and "Traceback" not in err


def test_record_cli_warns_and_exits_1_when_the_recorder_dropped_samples(tmp_path, capsys, monkeypatch):
    import dataclasses

    import devices.recorder

    real = devices.recorder.record
    monkeypatch.setattr(devices.recorder, "record", lambda *a, **k: dataclasses.replace(real(*a, **k), lost=37))
    assert _record_cli(["sim://?rate=200", "--out", str(tmp_path / "s.csv"), "--duration", "0.3", "-q"]) == 1
    assert "warning: 37 samples were dropped" in capsys.readouterr().err


def test_record_cli_progress_in_a_log_is_a_whole_line_not_carriage_returns(tmp_path, capsys):
    assert _record_cli(["sim://?rate=200", "--out", str(tmp_path / "s.csv"), "--duration", "1.2"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    progress = [ln for ln in err.splitlines() if ln.startswith(f"recording {tmp_path}")]
    assert 1 <= len(progress) <= 2  # a line when the state changes (and at the end), not every 0.5 s


def test_record_cli_puts_back_the_callers_sigterm_handler(tmp_path):
    import signal

    before = signal.getsignal(signal.SIGTERM)
    assert _record_cli(["sim://?rate=200", "--out", str(tmp_path / "s.csv"), "--duration", "0.2", "-q"]) == 0
    assert signal.getsignal(signal.SIGTERM) is before  # forked workers later must still die on SIGTERM
