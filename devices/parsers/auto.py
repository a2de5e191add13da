"""``auto``: recognise the stream format from its first lines or frames, then hand over.

Binary when at least 3 valid AccelCal frames are found and cover most of the bytes seen.
Text otherwise, decided by the first 3 lines that look like data of some format (``Raw:``
lines, ``label:value`` lines with 3 or more numbers, lines of 3 or more numbers): ``motioncal``
when most start with ``Raw:``, ``plotter`` when most are ``label:value`` pairs, else ``csv``.
Lines that look like no data (a boot banner such as "Initializing I2C devices...") never
decide, and the first line of a stream never does either (it may be the tail of a line sent
before we connected). Every line held so far is then given to the chosen parser, so no sample
is lost to the detection. When ``RECONFIGURE_AFTER`` lines in a row do not fit the chosen text
format, the format is recognised again from those lines (the units, once samples went out,
stay). A stream that shows neither data lines nor frames within 8 KiB is counted as
unrecognised and dropped chunk by chunk (it never stalls).
"""

from __future__ import annotations

import re

from devices.parsers.binary import BinaryParser
from devices.parsers.common import (
    BANNER,
    PARTIAL_AT_LOSS,
    UNDETECTED,
    FrameParser,
    LineSplitter,
    Parsed,
    Rejects,
    is_banner,
)
from devices.parsers.delimited import CsvParser, numeric_layouts
from devices.parsers.line_parser import MAX_PENDING, LineParser
from devices.parsers.motioncal import MotionCalParser
from devices.parsers.plotter import PlotterParser

_PLOTTER_PAIR = re.compile(rb"^[A-Za-z_][^:]*:[-+]?(\d|\.\d)")
_PLOTTER_SPLIT = re.compile(rb"[,\s]+")
DECIDE_LINES = 3
GIVE_UP_BYTES = 8192


def line_kind(line: bytes) -> str | None:
    """The text format ``line`` is data of (``motioncal``, ``plotter``, ``csv``), or None."""
    s = line.strip()
    if s.startswith((b"#", b"//")):
        return None
    if s.startswith(b"Raw:"):
        return "motioncal"
    if sum(bool(_PLOTTER_PAIR.match(tok)) for tok in _PLOTTER_SPLIT.split(s)) >= 3:
        return "plotter"
    if numeric_layouts(s):
        return "csv"
    return None


def _majority(kinds: list[str]) -> str:
    n = len(kinds)
    if 2 * kinds.count("motioncal") > n:
        return "motioncal"
    if 2 * kinds.count("plotter") > n:
        return "plotter"
    return "csv"


def _looks_binary(data: bytes, final: bool = False) -> bool:
    got = BinaryParser().feed(bytes(data))
    return len(got) >= (1 if final else DECIDE_LINES) and len(got) * 12 >= 0.5 * len(data)


def detect_format(data: bytes, final: bool = False) -> str | None:
    """``binary``, ``motioncal``, ``plotter`` or ``csv`` for the first bytes of a stream, or
    None when there is not enough to tell yet (``final``: the stream ended, decide anyway)."""
    if _looks_binary(data, final):
        return "binary"
    lines = LineSplitter().split(data + (b"\n" if final else b""), Rejects())
    kinds = [k for k in map(line_kind, lines if final else lines[1:]) if k]
    if len(kinds) < (1 if final else DECIDE_LINES):
        return None
    return _majority(kinds[:DECIDE_LINES])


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
    """Holds the first bytes (and lines) until the format is clear, then delegates."""

    name = "auto"

    def __init__(self, **options):
        super().__init__(options.get("units"), options.get("lsb_per_g"))
        self.options = options
        self.inner: FrameParser | None = None
        self._raw = bytearray()  # undecided bytes, replayed if the stream turns out binary
        self._splitter = LineSplitter()
        self._scan_rejects = Rejects()  # what splitting undecided bytes into lines rejected
        self._text = False  # the stream is text (no more binary check)
        self._held: list[tuple[bytes, str | None]] = []  # lines seen while no text format is chosen
        self._first = True  # the next line is the stream's first
        self._previous: LineParser | None = None  # the text parser before a re-detection
        self.redetections = 0

    @property
    def detected(self) -> str | None:
        return self.inner.name if self.inner else None

    @property
    def configured(self) -> bool:
        return self.inner is not None and self.inner.configured

    def _sync(self, out: Parsed) -> Parsed:
        self.samples += len(out)
        if self.inner is not None:
            self.units = self.inner.units
            self.lsb_per_g = self.inner.lsb_per_g
        return out

    # -- bytes ----------------------------------------------------------------------------
    def feed(self, data: bytes) -> Parsed:
        if self.inner is not None and not self._text:
            return self._sync(self.inner.feed(data))
        if self._text:
            return self._sync(self._take(self._splitter.split(data, self.rejects)))
        self._raw += data
        if _looks_binary(self._raw):
            return self._sync(self._start_binary())
        out = self._take(self._splitter.split(data, self._scan_rejects))
        if self.inner is None and len(self._raw) > GIVE_UP_BYTES:
            self.rejects.add(UNDETECTED, bytes(self._raw[:60]))
            self.rejects.garbage_bytes += len(self._raw) - 1024
            del self._raw[:-1024]
        return self._sync(out)

    def _start_binary(self) -> Parsed:
        self.inner = BinaryParser(self.options.get("lsb_per_g"), self.options.get("units"))
        self.inner.rejects = self.rejects
        raw, self._raw = bytes(self._raw), bytearray()
        self._held, self._scan_rejects = [], Rejects()
        return self.inner.feed(raw)

    def finish(self) -> Parsed:
        if self.inner is not None and not self._text:
            return self._sync(self.inner.finish())
        if not self._text and self.inner is None and _looks_binary(self._raw, final=True):
            out = self._start_binary()
            return self._sync(Parsed.join([out, self.inner.finish()]))
        tail = self._splitter.take_tail()
        parts = [self._take([tail] if tail else [])]
        if self.inner is None and self._held:
            kinds = [k for k in (line_kind(ln) for ln, _ in self._held) if k]  # the first line counts now
            self._choose(_majority(kinds[:DECIDE_LINES]) if kinds else "csv")
            parts.append(self._prime_held())
        if isinstance(self.inner, LineParser):
            parts.append(self.inner.end())
        return self._sync(Parsed.join(parts))

    def discard_partial(self) -> None:
        if self.inner is not None and not self._text:
            self.inner.discard_partial()
        elif self._text:
            tail = self._splitter.discard()
            if tail.strip():
                self.rejects.add(PARTIAL_AT_LOSS, tail[:60])
        # Undecided bytes are kept: the same board will most likely continue the same format.

    # -- text -----------------------------------------------------------------------------
    def _take(self, lines: list[bytes]) -> Parsed:
        parts = []
        while lines:
            if self.inner is None:
                i = 0
                while i < len(lines) and self.inner is None:
                    self._hold(lines[i])
                    i += 1
                lines = lines[i:]
                if self.inner is None:
                    break
                parts.append(self._prime_held())
                continue
            got, stuck = self.inner.lines_until_stuck(lines)
            parts.append(got)
            if stuck is None:
                break
            run, lines = stuck
            parts.append(self.inner.end())
            self._previous, self.inner = self.inner, None
            self.redetections += 1
            for line in run:
                self._hold(line)
            if self.inner is not None:
                parts.append(self._prime_held())
        return Parsed.join(parts)

    def _hold(self, line: bytes) -> None:
        """Keep ``line`` for the parser to come; decide the format at the 3rd data line."""
        if self.inner is not None:
            self._held.append((line, None))
            return
        kind = None if self._first else line_kind(line)
        self._first = False
        self._held.append((line, kind))
        if len(self._held) > MAX_PENDING:
            old, _ = self._held.pop(0)
            self.rejects.add(BANNER if is_banner(old) else UNDETECTED, old)
        kinds = [k for _, k in self._held if k]
        if len(kinds) >= DECIDE_LINES:
            self._choose(_majority(kinds[:DECIDE_LINES]))

    def _choose(self, fmt: str) -> None:
        if not self._text:  # the stream is text from here on: what splitting it rejected counts
            self._text = True
            self._raw = bytearray()
            for reason, n in self._scan_rejects.items():
                self.rejects.add(reason, self._scan_rejects.examples.get(reason, b""), n)
            self.rejects.garbage_bytes += self._scan_rejects.garbage_bytes
        prev = self._previous
        if prev is not None and prev.name == fmt:
            prev._reprobe()
            prev.reconfigurations += 1
            self.inner = prev
            return
        options = dict(self.options)
        if self.samples and self.units:  # one stream, one unit: samples already went out in it
            options["units"] = self.units
            options["lsb_per_g"] = self.lsb_per_g
        self.inner = build(fmt, options)
        self.inner.rejects = self.rejects

    def _prime_held(self) -> Parsed:
        lines = [ln for ln, _ in self._held]
        self._held = []
        return self.inner.prime(lines)
