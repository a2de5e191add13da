"""What every frame parser shares: its output batch, rejection counting, column names, units."""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass

import numpy as np

# Stable reasons a line, frame or report is rejected (the keys users see counted).
WRONG_COLUMNS = "wrong column count"
NOT_A_NUMBER = "not a number"
NOT_FINITE = "NaN or infinite value"
LINE_TOO_LONG = "line too long (no line ending)"
PARTIAL_AT_LOSS = "partial line or frame at disconnect"
MISSING_AXIS = "missing ax/ay/az label"
NOT_RAW = "not a MotionCal Raw: line"
BAD_CRC = "bad CRC"
BAD_HEADER = "bad frame header"
GARBAGE = "garbage bytes between frames"
SHORT_REPORT = "report too short"
WRONG_REPORT_ID = "wrong report id"
UNDETECTED = "format not recognised"
BANNER = "text line (e.g. a boot message)"

MAX_LINE = 4096  # a "line" longer than this without an ending is garbage, not a slow line
# A text parser that gets this many lines in a row that do not fit its layout looks at the
# stream afresh (a board that was reset, switched format, or a layout guessed from bad lines).
RECONFIGURE_AFTER = 10


@dataclass
class Parsed:
    """Samples decoded from one chunk: ``acc`` (n, 3), ``temp`` (n,) NaN when absent, and the
    device's own timestamps ``device_t`` (n,) in seconds when it sends them, else None (NaN
    for a sample that came without one among samples that have one: the timestamper fills it
    in from its neighbours instead of dropping device time for the whole batch)."""

    acc: np.ndarray
    temp: np.ndarray
    device_t: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.acc)

    @classmethod
    def empty(cls) -> "Parsed":
        return cls(np.empty((0, 3)), np.empty(0), None)

    @classmethod
    def join(cls, parts: "list[Parsed]") -> "Parsed":
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        if len(parts) == 1:
            return parts[0]
        if any(p.device_t is not None for p in parts):
            dev = np.concatenate([p.device_t if p.device_t is not None else np.full(len(p), np.nan) for p in parts])
        else:
            dev = None
        return cls(
            np.concatenate([p.acc for p in parts]),
            np.concatenate([p.temp for p in parts]),
            dev,
        )


class Rejects(Counter):
    """Counts of rejected lines/frames by reason, plus one short example of each reason."""

    def __init__(self) -> None:
        super().__init__()
        self.examples: dict[str, str] = {}
        self.garbage_bytes = 0

    def add(self, reason: str, example: bytes | str = b"", n: int = 1) -> None:
        self[reason] += n
        if reason not in self.examples and example:
            text = example.decode("latin-1") if isinstance(example, (bytes, bytearray)) else example
            self.examples[reason] = text[:60]

    @property
    def total(self) -> int:
        return sum(self.values())

    def reset(self) -> None:
        self.clear()
        self.examples.clear()
        self.garbage_bytes = 0


class FrameParser:
    """Bytes in, :class:`Parsed` batches out. Subclasses implement ``feed``.

    ``units`` and ``lsb_per_g`` describe the values it emits (``units`` may be settled only
    once the first samples have been seen, when guessed). ``feed`` never raises on bad input:
    it counts the damage in ``rejects`` and goes on.
    """

    name = "base"
    report_oriented = False  # True: each feed() is one whole HID report

    def __init__(self, units: str | None = None, lsb_per_g: float | None = None):
        self.units = units
        self.lsb_per_g = lsb_per_g
        self.rejects = Rejects()
        self.samples = 0

    def feed(self, data: bytes) -> Parsed:
        raise NotImplementedError

    def finish(self) -> Parsed:
        """End of stream: decode whatever is still buffered (e.g. a last line with no ending)."""
        return Parsed.empty()

    def discard_partial(self) -> None:
        """The connection was lost: drop (and count) any half-received line or frame."""

    @property
    def configured(self) -> bool:
        """True once the format, columns and units are settled."""
        return True


_NON_ALNUM = re.compile(r"[^a-z0-9]")
_UNIT_HINT = re.compile(r"[\[(]\s*([^\])]+?)\s*[\])]\s*$")

_AXIS_NAMES = {
    "ax": {"ax", "x", "accx", "accelx", "accelerometerx", "accelerationx", "xacc", "xaccel", "aclx", "acx", "ux", "rawx", "accxraw"},
    "ay": {"ay", "y", "accy", "accely", "accelerometery", "accelerationy", "yacc", "yaccel", "acly", "acy", "uy", "rawy", "accyraw"},
    "az": {"az", "z", "accz", "accelz", "accelerometerz", "accelerationz", "zacc", "zaccel", "aclz", "acz", "uz", "rawz", "acczraw"},
}
_TIME_NAMES: dict[str | None, set[str]] = {
    None: {"t", "time", "timestamp", "ts", "elapsed", "stamp"},  # unit guessed from the values
    "s": {"times", "sec", "secs", "seconds", "timesec", "timestamps", "ses"},
    "ms": {"ms", "millis", "timems", "tms", "timestampms", "msec", "milliseconds"},
    "us": {"us", "micros", "timeus", "tus", "timestampus", "usec", "microseconds"},
}
_TEMP_NAMES = {"temp", "temperature", "tempc", "tc", "degc", "celsius", "tempdegc"}


def canonical_column(name: str) -> tuple[str | None, str | None]:
    """Map a header or label name to ``ax``/``ay``/``az``/``t``/``temp`` (or None) plus a unit hint.

    ``"acc_x [m/s^2]"`` -> ``("ax", "m/s^2")``; ``"millis"`` -> ``("t", "ms")``; ``"gx"`` -> ``(None, None)``.
    """
    raw = name.strip().strip('"').strip("'")
    hint = None
    m = _UNIT_HINT.search(raw)
    if m:
        hint = m.group(1).strip().lower()
        raw = raw[: m.start()]
    key = _NON_ALNUM.sub("", raw.lower())
    for axis, names in _AXIS_NAMES.items():
        if key in names:
            return axis, _unit_from_hint(hint)
    for unit, names in _TIME_NAMES.items():
        if key in names:
            return "t", _time_unit_from_hint(hint) or unit
    if key in _TEMP_NAMES:
        return "temp", None
    return None, None


def _unit_from_hint(hint: str | None) -> str | None:
    if not hint:
        return None
    h = hint.replace(" ", "").replace("²", "^2")
    if h in {"g", "gee"}:
        return "g"
    if h in {"m/s^2", "m/s2", "ms^-2", "ms-2", "m/s/s"}:
        return "m/s^2"
    if h in {"counts", "lsb", "raw", "adc"}:
        return "counts"
    return None


def _time_unit_from_hint(hint: str | None) -> str | None:
    if not hint:
        return None
    return {"s": "s", "sec": "s", "ms": "ms", "us": "us", "µs": "us"}.get(hint.replace(" ", ""))


TIME_SCALE = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


def guess_time_unit(values: np.ndarray) -> str:
    """Seconds, milliseconds or microseconds, from a few consecutive device timestamps.

    Non-integer values are seconds; integer steps below 100 are milliseconds (>= 10 Hz),
    larger integer steps microseconds (up to 10 kHz). Pass ``time_unit`` to override.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or not np.all(v == np.round(v)):
        return "s"
    step = float(np.median(np.diff(v)))
    if step <= 0:
        return "s"
    return "ms" if step < 100 else "us"


def guess_units(acc: np.ndarray) -> str:
    """``g``, ``m/s^2`` or ``counts`` from the median magnitude of a few samples.

    About 1 -> g, about 9.8 -> m/s^2, above 50 -> raw counts (scale unknown unless
    ``lsb_per_g`` is given). Pass ``units`` to override.
    """
    a = np.asarray(acc, dtype=float).reshape(-1, 3)
    if not len(a):
        return "g"
    m = float(np.median(np.linalg.norm(a, axis=1)))
    if m > 50:
        return "counts"
    if 4.0 < m < 20.0:
        return "m/s^2"
    return "g"


def is_banner(line: bytes) -> bool:
    """True for a printable text line with letters and no number in it ("MPU6050 connection
    successful", "Initializing I2C devices..."): what sketches print before their data."""
    if not line.isascii() or not any(65 <= c <= 90 or 97 <= c <= 122 for c in line):
        return False
    if any(c < 32 and c != 9 for c in line):
        return False
    for tok in re.split(rb"[\s,;:=]+", line):
        try:
            float(tok)
            return False
        except ValueError:
            pass
    return True


class LineSplitter:
    """Bytes in, complete lines out (LF, CR or CRLF endings, split anywhere across chunks).

    Empty lines are dropped; an unterminated tail waits for its ending. A line longer than
    ``MAX_LINE`` bytes is dropped and counted once as ``LINE_TOO_LONG``, whether it arrives
    whole or in pieces (its bytes are not kept: the splitter skips to the next ending), so the
    lines given out never depend on how the stream was cut into reads.
    """

    def __init__(self) -> None:
        self.buffer = bytearray()
        self._skipping = False

    def split(self, data: bytes, rejects: Rejects) -> list[bytes]:
        if self._skipping:
            end = _first_ending(data)
            if end < 0:
                return []
            self._skipping = False
            data = data[end:]
        buffer = self.buffer
        buffer += data
        cut = max(buffer.rfind(b"\n"), buffer.rfind(b"\r"))
        if cut < 0:
            self._check_tail(rejects)
            return []
        complete = bytes(buffer[:cut])
        del buffer[: cut + 1]
        self._check_tail(rejects)
        if b"\r" in complete:
            complete = complete.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        out = []
        for line in complete.split(b"\n"):
            if len(line) > MAX_LINE:
                rejects.add(LINE_TOO_LONG, line[:60])
            elif line.strip():
                out.append(line)
        return out

    def _check_tail(self, rejects: Rejects) -> None:
        if len(self.buffer) > MAX_LINE:
            rejects.add(LINE_TOO_LONG, bytes(self.buffer[:60]))
            del self.buffer[:]
            self._skipping = True

    def take_tail(self) -> bytes:
        """The unterminated last line (stripped), emptying the buffer: for the end of a stream."""
        tail = bytes(self.buffer).strip()
        del self.buffer[:]
        skipped, self._skipping = self._skipping, False
        return b"" if skipped else tail

    def discard(self) -> bytes:
        """Drop the unterminated tail (a lost connection); returns what was dropped."""
        tail = bytes(self.buffer)
        del self.buffer[:]
        self._skipping = False
        return tail


def _first_ending(data: bytes) -> int:
    ends = [i for i in (data.find(b"\n"), data.find(b"\r")) if i >= 0]
    return min(ends) if ends else -1
