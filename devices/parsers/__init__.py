"""Frame parsers: bytes in, :class:`~devices.parsers.common.Parsed` sample batches out.

Formats (``make_parser(name, **options)``): ``auto`` (default), ``csv``, ``plotter``,
``motioncal``, ``binary`` for byte streams, and ``hid`` for whole HID input reports. Options:
``units``, ``lsb_per_g``, ``columns``, ``delimiter``, ``time_unit`` (text), ``layout`` (hid).
Parsers never raise on bad data: they count it by reason in ``parser.rejects`` and go on.

Modules: ``common`` (batches, reject reasons, units and time guesses), ``line_parser`` (the text
parsers' base), ``delimited`` (csv), ``plotter``, ``motioncal``, ``binary``, ``hid_layout``, and
``auto`` (detects the format of a byte stream).
"""

from __future__ import annotations

from devices.parsers.auto import AutoParser, build, detect_format
from devices.parsers.binary import BinaryParser, crc16, encode_frame, encode_frames
from devices.parsers.common import FrameParser, Parsed, Rejects
from devices.parsers.hid_layout import HidLayout, HidReportParser
from devices.parsers.delimited import CsvParser
from devices.parsers.motioncal import MotionCalParser
from devices.parsers.plotter import PlotterParser

FORMATS = ("auto", "csv", "plotter", "motioncal", "binary", "hid")


def make_parser(fmt: str = "auto", **options) -> FrameParser:
    """A fresh parser for stream format ``fmt`` (see the module docstring for the options)."""
    options = {k: v for k, v in options.items() if v is not None}
    if fmt == "auto":
        return AutoParser(**options)
    if fmt == "hid":
        return HidReportParser(options.get("layout"), options.get("lsb_per_g"), options.get("units"))
    return build(fmt, options)


__all__ = [
    "FORMATS", "AutoParser", "BinaryParser", "CsvParser", "FrameParser", "HidLayout",
    "HidReportParser", "MotionCalParser", "Parsed", "PlotterParser", "Rejects", "crc16",
    "detect_format", "encode_frame", "encode_frames", "make_parser",
]
