"""Boot banners: an Arduino resets when the port opens and its sketch prints text before data.
The text parsers take their layout from the lines most of which fit it, skip (and count) the
rest, and look again when nothing fits for a while; `accelcal record` keeps every data line."""

import subprocess
import sys

import numpy as np
import pytest

from calib_engine.sessions.reader import read_session
from devices.parsers import CsvParser, Parsed, PlotterParser, make_parser
from devices.parsers.common import BANNER, RECONFIGURE_AFTER
from devices.virtual_port import ScriptedPort

# What the i2cdevlib MPU6050_raw sketch and its cousins print after a reset.
BANNER_LINES = [b"Initializing I2C devices...", b"Testing device connections...",
                b"MPU6050 connection successful"]
ROWS = [(10 * i, 0.01 * i, -0.02, 0.98 + 0.001 * i) for i in range(30)]


def csv_lines(rows=ROWS, sep=b",") -> list[bytes]:
    return [sep.join(b"%g" % v for v in row) for row in rows]


def stream(*lines: bytes, ending=b"\r\n") -> bytes:
    return b"".join(ln + ending for ln in lines)


def feed_lines(parser, data: bytes) -> Parsed:
    """One read per line, as a slow board delivers them."""
    parts = [parser.feed(ln + b"\n") for ln in data.split(b"\n") if ln]
    return Parsed.join(parts + [parser.finish()])


def test_a_banner_before_csv_data_does_not_decide_the_layout():
    p = CsvParser()
    got = feed_lines(p, stream(*BANNER_LINES, *csv_lines()))
    assert len(got) == len(ROWS)
    np.testing.assert_allclose(got.acc, np.array(ROWS)[:, 1:])
    np.testing.assert_allclose(got.device_t, np.array(ROWS)[:, 0] * 1e-3)
    assert p.units == "g" and p.rejects == {BANNER: 3}


def test_a_banner_of_three_words_is_not_taken_for_the_header_of_three_columns():
    p = CsvParser()
    got = feed_lines(p, stream(b"MPU6050 connection successful", *csv_lines([r[1:] for r in ROWS], b" ")))
    np.testing.assert_allclose(got.acc, np.array(ROWS)[:, 1:])
    assert p.header is None and p.rejects[BANNER] == 1


def test_a_banner_then_a_header_then_data_keeps_the_header_names():
    p = CsvParser()
    data = stream(*BANNER_LINES, b"millis,az,ay,ax", *csv_lines())
    got = feed_lines(p, data)
    np.testing.assert_allclose(got.acc, np.array(ROWS)[:, :0:-1])
    assert p.time_unit == "ms" and p.rejects.total == 3


def test_auto_is_not_fooled_into_csv_by_a_banner_before_plotter_lines():
    lines = [b"t:%d ax:%g ay:%g az:%g" % row for row in ROWS]
    p = make_parser("auto")
    got = feed_lines(p, stream(*BANNER_LINES, *lines))
    assert p.detected == "plotter" and len(got) == len(ROWS)
    np.testing.assert_allclose(got.acc, np.array(ROWS)[:, 1:])


def test_auto_is_not_fooled_into_csv_by_a_banner_before_motioncal_lines():
    lines = [b"Raw:%d,%d,%d,0,0,0,0,0,0" % (i, -i, 8192) for i in range(20)]
    p = make_parser("auto")
    got = feed_lines(p, stream(*BANNER_LINES, *lines))
    assert p.detected == "motioncal" and len(got) == 20


def test_a_board_that_changes_layout_is_followed_after_lines_stop_fitting_and_none_is_lost():
    before = csv_lines(ROWS[:10])
    after = [b"%d,1,2,3,%g,%g,%g" % (r[0], r[1], r[2], r[3]) for r in ROWS[10:]]  # t, gyro, accel
    p = CsvParser(columns=None)
    got = feed_lines(p, stream(*before, *after))
    assert p.reconfigurations == 1 and len(got) == len(ROWS)
    np.testing.assert_allclose(got.acc[10:], [[1, 2, 3]] * 20)  # 7 columns: t,ax,ay,az + ignored
    assert p.rejects.total == 0


def test_a_few_stray_lines_in_the_data_are_counted_and_do_not_reconfigure():
    lines = csv_lines()
    data = stream(*lines[:15], *BANNER_LINES, *lines[15:])  # the board printed its banner again
    p = CsvParser()
    got = feed_lines(p, data)
    assert len(got) == len(ROWS) and p.reconfigurations == 0 and p.rejects[BANNER] == 3
    assert RECONFIGURE_AFTER > len(BANNER_LINES)


def test_auto_follows_a_board_that_switches_from_csv_to_plotter_lines():
    plot = [b"ax:%g ay:%g az:%g" % row[1:] for row in ROWS]
    p = make_parser("auto")
    got = feed_lines(p, stream(*csv_lines(ROWS[:10]), *plot[10:]))
    assert p.detected == "plotter" and len(got) == len(ROWS)
    np.testing.assert_allclose(got.acc, np.array(ROWS)[:, 1:])


def test_plotter_lines_without_time_keep_their_sample_with_no_device_time():
    lines = [b"t:%d ax:%g ay:%g az:%g" % row for row in ROWS]
    lines[12] = b"ax:%g ay:%g az:%g" % ROWS[12][1:]
    p = PlotterParser()
    got = feed_lines(p, stream(*lines))
    assert len(got) == len(ROWS) and p.rejects.total == 0
    assert np.isnan(got.device_t[12]) and np.isfinite(np.delete(got.device_t, 12)).all()


@pytest.mark.slow
def test_record_on_a_board_that_prints_a_banner_keeps_every_data_line(tmp_path):
    header = b"t_ms,ax,ay,az"
    data = csv_lines()
    port = ScriptedPort([ln + b"\r\n" for ln in (*BANNER_LINES, header, *data)], interval_s=0.003).start()
    out = tmp_path / "banner.csv"
    try:
        rec = subprocess.run([sys.executable, "-m", "app", "record", port.path, "--out", str(out),
                              "--samples", str(len(data)), "--duration", "20", "--quiet"],
                             capture_output=True, text=True, timeout=60)
    finally:
        port.stop()
    assert rec.returncode == 0, rec.stderr
    got = read_session(out)
    np.testing.assert_allclose(got.acc, np.array(ROWS)[:, 1:])
    np.testing.assert_allclose(np.diff(got.t), 0.01, atol=1e-9)  # the board's own millis
    assert got.metadata["stream_format"] == "csv"
    assert f"{len(data)} samples" in rec.stdout and "3 x text line" in rec.stdout
