"""Text line parsers, as sentences: what each accepts, what it rejects and counts, and that it never stalls."""

import numpy as np
import pytest

from devices.parsers import CsvParser, MotionCalParser, Parsed, PlotterParser, make_parser
from devices.parsers.common import MAX_LINE


def feed_all(parser, data: bytes, chunk: int = 7) -> Parsed:
    parts = [parser.feed(data[i : i + chunk]) for i in range(0, len(data), chunk)]
    parts.append(parser.finish())
    return Parsed.join(parts)


LINES = [(0.01 * i, 0.1 + i, -0.2, 0.98) for i in range(8)]


def csv_bytes(ending: bytes, header: bool = True) -> bytes:
    head = b"t,ax,ay,az" + ending if header else b""
    return head + b"".join(b"%g,%g,%g,%g" % row + ending for row in LINES)


@pytest.mark.parametrize("ending", [b"\n", b"\r", b"\r\n"])
def test_any_line_ending_gives_the_same_samples(ending):
    got = feed_all(CsvParser(), csv_bytes(ending))
    assert len(got) == len(LINES)
    np.testing.assert_allclose(got.acc, np.array(LINES)[:, 1:])
    np.testing.assert_allclose(got.device_t, np.array(LINES)[:, 0])


def test_a_crlf_split_between_chunks_does_not_make_an_extra_or_lost_line():
    data = csv_bytes(b"\r\n")
    p = CsvParser()
    cut = data.index(b"\r\n", 20) + 1  # between \r and \n
    got = Parsed.join([p.feed(data[:cut]), p.feed(data[cut:]), p.finish()])
    assert len(got) == len(LINES) and p.rejects.total == 0


def test_an_incomplete_trailing_line_stays_buffered_until_its_ending_arrives():
    p = CsvParser(columns="ax,ay,az", probe_lines=1)
    first = p.feed(b"1,2,3\n4,5,6\n7,8")
    assert len(first) == 2
    second = p.feed(b",9\n")
    np.testing.assert_array_equal(second.acc, [[7, 8, 9]])


@pytest.mark.parametrize("delim", [b",", b"\t", b" ", b";"])
def test_comma_tab_space_and_semicolon_delimiters_are_recognised(delim):
    data = b"".join(delim.join(b"%g" % v for v in row) + b"\n" for row in LINES)
    got = feed_all(CsvParser(), data)
    np.testing.assert_allclose(got.acc, np.array(LINES)[:, 1:])


def test_semicolon_files_may_use_decimal_commas():
    data = b"".join(b"0,5;-0,25;0,981\n" for _ in range(6))
    got = feed_all(CsvParser(), data)
    np.testing.assert_allclose(got.acc, [[0.5, -0.25, 0.981]] * 6)


def test_a_header_names_the_columns_in_any_order_and_with_units():
    data = b"temp,acc_z [m/s^2],acc_y [m/s^2],acc_x [m/s^2],millis\n" + b"".join(
        b"25.0,9.8,0.1,0.2,%d\n" % (1000 + 10 * i) for i in range(6))
    p = CsvParser()
    got = feed_all(p, data)
    np.testing.assert_allclose(got.acc, [[0.2, 0.1, 9.8]] * 6)
    np.testing.assert_allclose(got.temp, 25.0)
    np.testing.assert_allclose(np.diff(got.device_t), 0.01)
    assert p.units == "m/s^2"


def test_without_a_header_four_columns_are_time_then_xyz():
    got = feed_all(CsvParser(), csv_bytes(b"\n", header=False))
    np.testing.assert_allclose(got.device_t, np.array(LINES)[:, 0])


def test_integer_time_steps_are_read_as_milliseconds_or_microseconds():
    ms = b"".join(b"%d,0,0,1\n" % (5 * i) for i in range(8))
    us = b"".join(b"%d,0,0,1\n" % (1000 * i) for i in range(8))
    np.testing.assert_allclose(np.diff(feed_all(CsvParser(), ms).device_t), 0.005)
    np.testing.assert_allclose(np.diff(feed_all(CsvParser(), us).device_t), 0.001)


def test_units_are_guessed_from_the_magnitude_unless_given():
    counts = b"".join(b"100,-200,16384\n" for _ in range(6))
    assert (p := CsvParser()) and feed_all(p, counts) is not None and p.units == "counts"
    p2 = CsvParser(units="g")
    feed_all(p2, counts)
    assert p2.units == "g"


def test_wrong_column_counts_garbage_and_nan_are_counted_by_reason_and_skipped():
    data = (b"t,ax,ay,az\n0,0,0,1\n0.01,0,0\n0.02,x,0,1\n0.03,nan,0,1\n\xff\xfe\x00garbage\n"
            b"0.04,0,0,1\n0.05,0,0,1\n0.06,0,0,1\n0.07,0,0,1\n")
    p = CsvParser()
    got = feed_all(p, data)
    assert len(got) == 5
    assert p.rejects["wrong column count"] == 2  # the short line and the binary garbage
    assert p.rejects["not a number"] == 1
    assert p.rejects["NaN or infinite value"] == 1
    assert "0.01,0,0" in p.rejects.examples["wrong column count"]


def test_a_header_repeated_by_a_board_reset_is_skipped_silently():
    data = csv_bytes(b"\n") + b"t,ax,ay,az\n" + b"1,0,0,1\n"
    p = CsvParser()
    got = feed_all(p, data)
    assert len(got) == len(LINES) + 1 and p.rejects.total == 0


def test_comment_lines_are_ignored():
    data = b"# MPU6050 ready\n" + csv_bytes(b"\n")
    p = CsvParser()
    assert len(feed_all(p, data)) == len(LINES) and p.rejects.total == 0


def test_an_endless_line_without_ending_is_dropped_and_counted_never_stalls():
    p = CsvParser(columns="ax,ay,az", probe_lines=1)
    p.feed(b"9" * (MAX_LINE + 10))
    assert p.rejects["line too long (no line ending)"] == 1
    got = p.feed(b"\n1,2,3\n4,5,6\n")
    assert len(got) == 2


def test_columns_option_picks_and_skips_columns():
    data = b"".join(b"%d,1,2,3,9,9,9,24.5\n" % i for i in range(6))
    got = feed_all(CsvParser(columns="ms,ax,ay,az,_,_,_,temp"), data)
    np.testing.assert_allclose(got.acc, [[1, 2, 3]] * 6)
    np.testing.assert_allclose(got.temp, 24.5)
    np.testing.assert_allclose(np.diff(got.device_t), 0.001)


def test_plotter_label_value_pairs_in_any_separator():
    data = b"ax:0.1 ay:0.2 az:0.9\nax:0.1,ay:0.2,az:0.9\nax:0.1\tay:0.2\taz:0.9\nx:0.1 y:0.2 z:0.9 temp:25\n" * 2
    p = PlotterParser()
    got = feed_all(p, data)
    assert len(got) == 8 and p.rejects.total == 0
    np.testing.assert_allclose(got.acc, [[0.1, 0.2, 0.9]] * 8)


def test_plotter_lines_missing_an_axis_are_rejected():
    p = PlotterParser(probe_lines=1)
    got = feed_all(p, b"ax:1 ay:2 az:3\nax:1 ay:2\nax:1 ay:oops az:3\n")
    assert len(got) == 1
    assert p.rejects["missing ax/ay/az label"] == 1 and p.rejects["not a number"] == 1


def test_motioncal_raw_lines_are_counts_at_8192_per_g_and_other_lines_are_counted():
    data = b"Raw:10,-20,8192,1,2,3,4,5,6\r\nUni:0.1,0.2\r\nRaw:1,2,3\r\nRaw:11,-21,8190,1,2,3,4,5,6\r\n"
    p = MotionCalParser()
    got = feed_all(p, data)
    np.testing.assert_array_equal(got.acc, [[10, -20, 8192], [11, -21, 8190]])
    assert p.units == "counts" and p.lsb_per_g == 8192
    assert p.rejects["not a MotionCal Raw: line"] == 1 and p.rejects["wrong column count"] == 1


@pytest.mark.parametrize("data, fmt", [
    (b"Raw:1,2,8192,0,0,0,0,0,0\n" * 5, "motioncal"),
    (b"ax:0.1 ay:0.2 az:0.9\n" * 5, "plotter"),
    (b"0.1,0.2,0.9\n" * 5, "csv"),
    (b"t\tax\tay\taz\n" + b"0.1\t0.1\t0.2\t0.9\n" * 5, "csv"),
])
def test_auto_recognises_the_format_from_the_first_lines_and_loses_no_sample(data, fmt):
    p = make_parser("auto")
    got = feed_all(p, data, chunk=3)
    assert p.detected == fmt
    assert len(got) == 5


def test_auto_decides_even_when_a_short_stream_ends_early():
    p = make_parser("auto")
    got = feed_all(p, b"Raw:1,2,8192,0,0,0,0,0,0\n")
    assert p.detected == "motioncal" and len(got) == 1


def test_auto_gives_up_on_a_stream_with_no_structure_without_stalling():
    p = make_parser("auto")
    rng = np.random.default_rng(0)
    for _ in range(10):
        p.feed(rng.integers(0x80, 256, 4096).astype(np.uint8).tobytes())
    assert p.rejects["format not recognised"] >= 1
    assert p.detected is None
