"""``auto``: recognise the stream format from its first lines or frames, then hand over.

Binary when at least 3 valid AccelCal frames are found and cover most of the bytes seen;
otherwise, once 3 complete lines are in: ``motioncal`` when most start with ``Raw:``,
``plotter`` when most are ``label:value`` pairs, else ``csv``. Everything buffered so far is
then replayed into the chosen parser, so no sample is lost to the detection. A stream that
shows neither line endings nor frames within 8 KiB is counted as unrecognised and dropped
chunk by chunk (it never stalls).
"""

from __future__ import annotations

import re

from .binary import BinaryParser
from .common import UNDETECTED, FrameParser, Parsed, Rejects, split_lines
from .text import CsvParser, MotionCalParser, PlotterParser

_PLOTTER_LINE = re.compile(rb"^\s*[A-Za-z_][^:,\s]*\s*:\s*[-+.\d]")
DECIDE_LINES = 3
GIVE_UP_BYTES = 8192


def detect_format(data: bytes, final: bool = False) -> str | None:
    """``binary``, ``motioncal``, ``plotter`` or ``csv`` for the first bytes of a stream, or
    None when there is not enough to tell yet (``final``: the stream ended, decide anyway)."""
    probe = BinaryParser()
    got = probe.feed(data)
    if len(got) >= (1 if final else DECIDE_LINES) and len(got) * 12 >= 0.5 * len(data):
        return "binary"
    scratch = bytearray()
    lines = split_lines(scratch, data + (b"\n" if final else b""), Rejects())
    if not final:
        lines = lines[1:]  # the first line may be the tail of one sent before we connected
    lines = [ln for ln in lines if not ln.lstrip().startswith((b"#", b"//"))]
    if len(lines) < (1 if final else DECIDE_LINES):
        return None
    raw = sum(ln.lstrip().startswith(b"Raw:") for ln in lines)
    plot = sum(bool(_PLOTTER_LINE.match(ln)) for ln in lines)
    if raw * 2 > len(lines):
        return "motioncal"
    if plot * 2 > len(lines):
        return "plotter"
    return "csv"


def build(fmt: str, options: dict) -> FrameParser:
    """The parser for ``fmt`` with whichever ``options`` apply to it."""
    units = options.get("units")
    lsb = options.get("lsb_per_g")
    if fmt == "csv":
        return CsvParser(options.get("delimiter"), options.get("columns"), options.get("time_unit"), units, lsb)
    if fmt == "plotter":
        return PlotterParser(units, lsb, options.get("time_unit"))
    if fmt == "motioncal":
        return MotionCalParser(lsb if lsb is not None else 8192.0, units)
    if fmt == "binary":
        return BinaryParser(lsb, units)
    raise ValueError(f"unknown stream format {fmt!r} (auto, csv, plotter, motioncal, binary)")


class AutoParser(FrameParser):
    """Buffers the first bytes until :func:`detect_format` decides, then delegates."""

    name = "auto"

    def __init__(self, **options):
        super().__init__(options.get("units"), options.get("lsb_per_g"))
        self.options = options
        self.inner: FrameParser | None = None
        self._buf = b""

    @property
    def detected(self) -> str | None:
        return self.inner.name if self.inner else None

    @property
    def configured(self) -> bool:
        return self.inner is not None and self.inner.configured

    def _sync(self) -> None:
        if self.inner is not None:
            self.units = self.inner.units
            self.lsb_per_g = self.inner.lsb_per_g
            self.samples = self.inner.samples

    def feed(self, data: bytes) -> Parsed:
        if self.inner is not None:
            out = self.inner.feed(data)
            self._sync()
            return out
        self._buf += data
        fmt = detect_format(self._buf)
        if fmt is None:
            if len(self._buf) > GIVE_UP_BYTES:
                self.rejects.add(UNDETECTED, self._buf[:60])
                self.rejects.garbage_bytes += len(self._buf) - 1024
                self._buf = self._buf[-1024:]
            return Parsed.empty()
        self.inner = build(fmt, self.options)
        self.inner.rejects = self.rejects
        buf, self._buf = self._buf, b""
        out = self.inner.feed(buf)
        self._sync()
        return out

    def finish(self) -> Parsed:
        if self.inner is None and self._buf:
            # Too short to decide by majority: a short file or a board that said little.
            self.inner = build(detect_format(self._buf, final=True) or "csv", self.options)
            self.inner.rejects = self.rejects
            buf, self._buf = self._buf, b""
            first = self.inner.feed(buf)
            rest = self.inner.finish()
            self._sync()
            return Parsed.join([first, rest])
        if self.inner is None:
            return Parsed.empty()
        out = self.inner.finish()
        self._sync()
        return out

    def discard_partial(self) -> None:
        if self.inner is not None:
            self.inner.discard_partial()
        # Undecided bytes are kept: the same board will most likely continue the same format.
