"""Samples carried in USB HID input reports: a documented default layout, configurable for others.

The default layout (``layout=accelcal``) is the binary frame's payload behind a report id::

    byte 0        report id (1)
    bytes 1..6    int16 ax, ay, az, little-endian, raw counts
    bytes 7..8    int16 temperature, 0.01 degC per count   (present when the report is >= 9 bytes)
    bytes 9..12   uint32 device timestamp, microseconds     (present when the report is >= 13 bytes)

Other vendors' reports are described with a layout string of comma-separated tokens::

    id:1          expected report id in byte 0 (omit or id:none for unnumbered reports)
    ax:1 ay:3 az:5    byte offsets of the three axes (from the start of the report as read)
    temp:7        byte offset of the temperature (optional); tempscale:0.01 degC per count
    ts:9          byte offset of the timestamp (optional, uint32); tsscale:1e-6 s per count
    i16 | u16 | i32 | f32    axis value type (default i16)
    le | be       byte order (default le)
    count:2 stride:6   several samples per report, ``stride`` bytes apart (default 1 sample)

e.g. ``hid://046d:c52b?layout=id:3,ax:2,ay:4,az:6,be`` or a preset name: ``accelcal``,
``ds4`` (Sony DualShock 4 over USB, 054c:05c4/09cc: report 1, gyro at 13, accel int16 LE at
19/21/23, about 8192 counts per g), ``dualsense`` (Sony DualSense over USB, 054c:0ce6: report 1,
accel at 22/24/26).
Values are scaled by ``lsb_per_g`` downstream (units "counts"); pass ``units=g`` with ``f32``
for boards that send floats in g.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from devices.parsers.common import NOT_FINITE, SHORT_REPORT, WRONG_REPORT_ID, FrameParser, Parsed

PRESETS = {
    "ds4": "id:1,ax:19,ay:21,az:23,i16,le",
    "dualsense": "id:1,ax:22,ay:24,az:26,i16,le",
}

_TYPES = {"i16": ("h", 2), "u16": ("H", 2), "i32": ("i", 4), "f32": ("f", 4)}


@dataclass(frozen=True)
class HidLayout:
    """Where the samples sit in one input report (see the module docstring)."""

    report_id: int | None = 1
    ax: int = 1
    ay: int = 3
    az: int = 5
    temp: int | None = 7
    ts: int | None = 9
    value_type: str = "i16"
    big_endian: bool = False
    count: int = 1
    stride: int = 12
    temp_scale: float = 0.01
    ts_scale: float = 1e-6
    optional_tail: bool = True  # temp/ts only when the report is long enough (default layout)

    @classmethod
    def parse(cls, spec: str | None) -> "HidLayout":
        """A layout from a preset name or a token string; raises ValueError naming the bad token."""
        if spec is None or spec.strip().lower() in ("", "accelcal", "default"):
            return cls()
        spec = PRESETS.get(spec.strip().lower(), spec)
        fields: dict = {"temp": None, "ts": None, "optional_tail": False}
        for raw in spec.replace(";", ",").split(","):
            tok = raw.strip().lower()
            if not tok:
                continue
            if tok in _TYPES:
                fields["value_type"] = tok
                continue
            if tok in ("le", "be"):
                fields["big_endian"] = tok == "be"
                continue
            key, sep, value = tok.partition(":")
            if not sep:
                raise ValueError(f"HID layout token {raw!r} is not key:value, i16/u16/i32/f32 or le/be")
            try:
                if key == "id":
                    fields["report_id"] = None if value in ("none", "-") else int(value, 0)
                elif key in ("ax", "ay", "az", "temp", "ts", "count", "stride"):
                    fields[key] = int(value, 0)
                elif key in ("tempscale", "tsscale"):
                    fields["temp_scale" if key == "tempscale" else "ts_scale"] = float(value)
                else:
                    raise ValueError(f"unknown HID layout key {key!r} in {raw!r}")
            except ValueError as e:
                if "unknown" in str(e):
                    raise
                raise ValueError(f"HID layout token {raw!r}: {value!r} is not a number") from None
        if "report_id" not in fields:
            fields["report_id"] = None
        if "stride" not in fields:
            fields["stride"] = 0
        if fields.get("count", 1) < 1:
            raise ValueError("HID layout count must be at least 1")
        if fields.get("count", 1) > 1 and fields["stride"] <= 0:
            raise ValueError("HID layout with count > 1 needs stride:N (bytes between samples)")
        return cls(**fields)

    def min_length(self) -> int:
        size = _TYPES[self.value_type][1]
        last = max(self.ax, self.ay, self.az) + size
        if not self.optional_tail:
            if self.temp is not None:
                last = max(last, self.temp + 2)
            if self.ts is not None:
                last = max(last, self.ts + 4)
        return last + (self.count - 1) * self.stride

    def encode(self, acc, temp_c: float | None = None, timestamp_us: int | None = None, length: int = 13) -> bytes:
        """One report in this layout (for tests, the simulator and firmware authors)."""
        end = ">" if self.big_endian else "<"
        code, size = _TYPES[self.value_type]
        out = bytearray(max(length, self.min_length()))
        if self.report_id is not None:
            out[0] = self.report_id
        for off, v in zip((self.ax, self.ay, self.az), acc):
            struct.pack_into(end + code, out, off, v if code == "f" else int(v))
        if temp_c is not None and self.temp is not None:
            struct.pack_into(end + "h", out, self.temp, int(round(temp_c / self.temp_scale)))
        if timestamp_us is not None and self.ts is not None:
            struct.pack_into(end + "I", out, self.ts, int(timestamp_us) & 0xFFFFFFFF)
        return bytes(out)


class HidReportParser(FrameParser):
    """Decodes whole HID input reports (one ``feed`` = one report) with a :class:`HidLayout`."""

    name = "hid"
    report_oriented = True

    def __init__(self, layout: HidLayout | str | None = None, lsb_per_g: float | None = None, units: str | None = None):
        layout = layout if isinstance(layout, HidLayout) else HidLayout.parse(layout)
        super().__init__(units or ("g" if layout.value_type == "f32" else "counts"), lsb_per_g)
        self.layout = layout
        end = ">" if layout.big_endian else "<"
        code, _ = _TYPES[layout.value_type]
        self._fmt = end + code
        self._t16 = end + "h"
        self._u32 = end + "I"
        self._last_ts: int | None = None
        self._wraps = 0

    def feed(self, data: bytes) -> Parsed:
        lay = self.layout
        report = bytes(data)
        if not report:
            return Parsed.empty()
        if lay.report_id is not None and report[0] != lay.report_id:
            self.rejects.add(WRONG_REPORT_ID, report[:16])
            return Parsed.empty()
        if len(report) < lay.min_length():
            self.rejects.add(SHORT_REPORT, report[:16])
            return Parsed.empty()
        acc = np.empty((lay.count, 3))
        temp = np.full(lay.count, np.nan)
        dev: list[int] | None = [] if lay.ts is not None else None
        for i in range(lay.count):
            base = i * lay.stride
            for j, off in enumerate((lay.ax, lay.ay, lay.az)):
                acc[i, j] = struct.unpack_from(self._fmt, report, base + off)[0]
            if lay.temp is not None and len(report) >= base + lay.temp + 2:
                temp[i] = struct.unpack_from(self._t16, report, base + lay.temp)[0] * lay.temp_scale
            if dev is not None:
                if len(report) >= base + lay.ts + 4:
                    dev.append(struct.unpack_from(self._u32, report, base + lay.ts)[0])
                else:
                    dev = None
        good = np.isfinite(acc).all(axis=1)
        if not good.all():
            self.rejects.add(NOT_FINITE, report[:16], int((~good).sum()))
        dev_t = None
        if dev is not None:
            raw = np.array(dev, dtype=np.int64)
            for k in range(len(raw)):
                if self._last_ts is not None and raw[k] - self._last_ts < -(1 << 31):
                    self._wraps += 1
                self._last_ts = int(raw[k])
                raw[k] += self._wraps << 32
            dev_t = (raw * lay.ts_scale)[good]
        self.samples += int(good.sum())
        return Parsed(acc[good], temp[good], dev_t)
