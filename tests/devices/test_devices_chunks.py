"""Chunk independence: the same bytes cut into reads of any sizes give exactly the same samples
(and, for text, the same rejects), for every stream parser. Streams are drawn by hypothesis
from what boards really send: data lines with every line ending, boot banners, lines without
a time field, over-long lines, headers, junk bytes; binary frames of every type, damaged
frames and garbage."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.parsers import Parsed, encode_frame, make_parser
from devices.parsers.common import MAX_LINE

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)

BANNERS = [b"Initializing I2C devices...", b"Testing device connections...",
           b"MPU6050 connection successful", b"ADXL345 ready, range 2g", b"Send any character to begin"]
ENDINGS = st.sampled_from([b"\n", b"\r\n", b"\r"])
VALUES = st.floats(-20, 20, allow_nan=False).map(lambda v: b"%.4f" % v)
KINDS = ["data"] * 8 + ["no time", "banner", "long", "header", "junk", "nan"]


def overlong(draw) -> bytes:
    return b"9" * draw(st.integers(MAX_LINE - 2, MAX_LINE + 40))


@st.composite
def csv_stream(draw) -> bytes:
    timed = draw(st.booleans())
    out = []
    for i, kind in enumerate(draw(st.lists(st.sampled_from(KINDS), min_size=1, max_size=50))):
        acc = [draw(VALUES) for _ in range(3)]
        t = [b"%d" % (10 * i)] if timed else []
        line = {
            "data": lambda: b",".join(t + acc),
            "no time": lambda: b",".join(acc[:2] if not timed else acc),
            "banner": lambda: draw(st.sampled_from(BANNERS)),
            "long": lambda: overlong(draw),
            "header": lambda: b"t,ax,ay,az" if timed else b"ax,ay,az",
            "junk": lambda: draw(st.binary(max_size=12)),
            "nan": lambda: b",".join(t + [b"nan"] + acc[1:]),
        }[kind]()
        out.append(line + draw(ENDINGS))
    return b"".join(out)


@st.composite
def plotter_stream(draw) -> bytes:
    out = []
    for i, kind in enumerate(draw(st.lists(st.sampled_from(KINDS), min_size=1, max_size=50))):
        ax, ay, az = (draw(VALUES) for _ in range(3))
        pairs = b"ax:%s ay:%s az:%s" % (ax, ay, az)
        line = {
            "data": lambda: b"t:%d %s" % (10 * i, pairs),
            "no time": lambda: pairs,
            "banner": lambda: draw(st.sampled_from(BANNERS)),
            "long": lambda: overlong(draw),
            "header": lambda: b"ax:%s ay:%s" % (ax, ay),  # a line missing an axis
            "junk": lambda: draw(st.binary(max_size=12)),
            "nan": lambda: b"t:%d ax:nan ay:%s az:%s" % (10 * i, ay, az),
        }[kind]()
        out.append(line + draw(ENDINGS))
    return b"".join(out)


@st.composite
def motioncal_stream(draw) -> bytes:
    out = []
    for kind in draw(st.lists(st.sampled_from(KINDS), min_size=1, max_size=50)):
        v = [b"%d" % draw(st.integers(-32768, 32767)) for _ in range(9)]
        line = {
            "data": lambda: b"Raw:" + b",".join(v),
            "no time": lambda: b"Uni:" + b",".join(v[:3]),
            "banner": lambda: draw(st.sampled_from(BANNERS)),
            "long": lambda: overlong(draw),
            "header": lambda: b"Raw:" + b",".join(v[:5]),
            "junk": lambda: draw(st.binary(max_size=12)),
            "nan": lambda: b"Raw:" + b",".join([b"x"] + v[1:]),
        }[kind]()
        out.append(line + draw(ENDINGS))
    return b"".join(out)


@st.composite
def binary_stream(draw) -> bytes:
    out = []
    for i, kind in enumerate(draw(st.lists(st.sampled_from(["frame"] * 6 + ["garbage", "cut", "crc"]),
                                           min_size=1, max_size=60))):
        acc = [draw(st.integers(-32768, 32767)) for _ in range(3)]
        temp = draw(st.sampled_from([None, 21.5]))
        ts = draw(st.sampled_from([None, 1000 * i, 1000 * i]))
        frame = encode_frame(acc, temp, ts)
        if kind == "garbage":
            out.append(draw(st.binary(max_size=20)))
        elif kind == "cut":
            out.append(frame[: draw(st.integers(1, len(frame) - 1))])
        elif kind == "crc":
            out.append(frame[:-1] + bytes([frame[-1] ^ 0x55]))
        out.append(frame if kind != "cut" else b"")
    return b"".join(out)


def cuts(data: bytes):
    return st.lists(st.integers(0, len(data)), max_size=40).map(sorted)


def feed(parser, data: bytes, at: list[int]) -> Parsed:
    edges = [0, *at, len(data)]
    parts = [parser.feed(data[a:b]) for a, b in zip(edges[:-1], edges[1:])]
    return Parsed.join(parts + [parser.finish()])


def assert_same_samples(a: Parsed, b: Parsed) -> None:
    np.testing.assert_array_equal(a.acc.reshape(-1, 3), b.acc.reshape(-1, 3))
    np.testing.assert_array_equal(a.temp, b.temp)
    assert (a.device_t is None) == (b.device_t is None)
    if a.device_t is not None:
        np.testing.assert_array_equal(a.device_t, b.device_t)


def check(fmt: str, data: bytes, at: list[int], rejects: bool = True) -> None:
    whole, split = make_parser(fmt), make_parser(fmt)
    ref = feed(whole, data, [])
    got = feed(split, data, at)
    assert_same_samples(ref, got)
    assert whole.units == split.units
    if rejects:
        assert dict(whole.rejects) == dict(split.rejects)


def any_stream():
    return st.one_of(csv_stream(), plotter_stream(), motioncal_stream(), binary_stream())


@pytest.mark.parametrize("fmt, streams, rejects", [
    ("csv", csv_stream, True),
    ("plotter", plotter_stream, True),
    ("motioncal", motioncal_stream, True),
    ("binary", binary_stream, False),  # garbage runs are counted per read
    ("auto", any_stream, False),
])
@SETTINGS
@given(data=st.data())
def test_samples_do_not_depend_on_how_the_bytes_were_cut(fmt, streams, rejects, data):
    stream = data.draw(streams())
    check(fmt, stream, data.draw(cuts(stream)), rejects)


def test_an_overlong_line_is_one_reject_whether_it_arrives_whole_or_byte_by_byte():
    data = b"1,2,3\n" * 6 + b"4" * (MAX_LINE + 100) + b",5,6\n" + b"7,8,9\n"
    for at in ([], list(range(1, len(data)))):
        p = make_parser("csv")
        got = feed(p, data, at)
        np.testing.assert_array_equal(got.acc[-1], [7, 8, 9])
        assert len(got) == 7 and p.rejects["line too long (no line ending)"] == 1


def test_the_layout_is_settled_by_the_same_lines_whatever_the_reads():
    # Millisecond stamps, then the board's loop slows down: the time unit must come from the
    # first lines, not from however many lines happened to arrive in the first read.
    data = b"".join(b"%d,0,0,1\n" % (5 * i) for i in range(5)) + b"".join(
        b"%d,0,0,1\n" % (25 + 1000 * i) for i in range(1, 30))
    check("csv", data, list(range(1, len(data))))
