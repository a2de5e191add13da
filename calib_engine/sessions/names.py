"""What the names of a table's columns say: time (and its scale), acceleration axes, temperature,
index columns; unit spellings. Shared by the layout sniffer, the column choice and the writer.
"""

from __future__ import annotations

import io
import os
import re
from typing import Sequence
import numpy as np
from calib_engine.support.errors import InputError


FORMAT_NAME = "accelcal.session"


READ_PREFIX = "read."  # metadata keys the reader adds; never written back


DEFAULT_COLUMNS = ("t", "ax", "ay", "az")


class SessionWarning(UserWarning):
    """Something in a session file was skipped or assumed; the message says what and where."""


ColumnRef = str | int


_UNIT_ALIASES = {
    "g": "g",
    "gs": "g",
    "gee": "g",
    "m/s^2": "m/s^2",
    "m/s2": "m/s^2",
    "m/s**2": "m/s^2",
    "m/s/s": "m/s^2",
    "ms^-2": "m/s^2",
    "ms-2": "m/s^2",
    "m*s^-2": "m/s^2",
    "mps2": "m/s^2",
    "mss": "m/s^2",
    "m/sec^2": "m/s^2",
    "m/sec2": "m/s^2",
    "counts": "counts",
    "count": "counts",
    "lsb": "counts",
    "raw": "counts",
    "adc": "counts",
    "a.u.": "counts",
    "au": "counts",
    "digits": "counts",
}


def normalize_units(text: str) -> str:
    """Map a unit spelling ("G", "m/s2", "mps2", "LSB", "raw", ...) to "g", "m/s^2" or "counts"."""
    key = str(text).strip().lower().replace(" ", "")
    if key in _UNIT_ALIASES:
        return _UNIT_ALIASES[key]
    raise InputError(
        f"unknown units {text!r}: use g, m/s^2 or counts (raw ADC counts; give --lsb-per-g when known)"
    )


_TIME_SCALES = {
    "": 1.0, "s": 1.0, "sec": 1.0, "secs": 1.0, "seconds": 1.0,
    "ms": 1e-3, "msec": 1e-3, "millis": 1e-3,
    "us": 1e-6, "usec": 1e-6, "micros": 1e-6, "\u00b5s": 1e-6,
    "ns": 1e-9, "nsec": 1e-9, "nanos": 1e-9,
}  # fmt: skip


# The name patterns (_RE_*) are strings, compiled where they are used (re keeps what it compiled):
# a file without a header never needs them, and compiling their alternations at import would
# cost every start-up a millisecond or two (bench startup).


_TIME_BASES = (
    "timestamp|elapsedtime|unixtime|epochtime|hosttime|sensortime|systime|seconds|second"
    "|elapsed|epoch|stamp|time|secs|sec|ts|t"
)


_RE_TIME = rf"^(?:{_TIME_BASES})(?P<scale>seconds|millis|micros|nanos|msec|usec|nsec|sec|ms|us|ns|s)?$"


_INDEX_KEYS = frozenset(
    "n i idx index sample samples nsample nsamples samplen sampleno samplenr samplenum samplenumber"
    " sampleindex sampleidx seq seqno sequence counter cnt frame frameno framenumber packet packetno"
    " row rownumber".split()
)


_TEMP_KEYS = frozenset(
    "temp temperature tempc temperaturec tempdegc temperaturedegc imutemp imutemperature dietemp"
    " sensortemp degc celsius".split()
)


_ACC_PRE = (
    "accelerometer|acceleration|linearacceleration|linacc|imuaccel|imuacc|rawaccel|rawacc"
    "|accelraw|accraw|accel|acc"
)


_ACC_PRE_SET = frozenset(_ACC_PRE.split("|"))


_RE_ACC_AXIS_LAST = rf"^(?P<pre>{_ACC_PRE}|a|raw|t|)(?P<ax>[xyz])(?P<suf>raw|mean|avg|counts|mps2|ms2|g|)$"


_RE_ACC_AXIS_FIRST = rf"^(?P<ax>[xyz])(?P<pre>{_ACC_PRE}|mean|avg|a)$"


def _name_key(name: str) -> tuple[str, str | None]:
    """A column name reduced to lowercase letters and digits, and any bracketed unit in it.

    "acc_x [m/s^2]" -> ("accx", "m/s^2"), "x_mean (g)" -> ("xmean", "g"), "t[s]" -> ("t", "s").
    """
    s = name.strip().strip("\"'").lower()
    unit = None
    m = re.search(r"[\[(]([^\])]*)[\])]", s)
    if m:
        unit = m.group(1).strip()
        s = s[: m.start()] + s[m.end() :]
    return re.sub(r"[^a-z0-9]", "", s), unit


def _time_scale_of(name: str) -> float | None:
    """Seconds per unit when ``name`` names a time column ("t", "time_ms", "time (us)"), else None."""
    key, unit = _name_key(name)
    m = re.compile(_RE_TIME).match(key)
    if not m:
        return None
    scale = _TIME_SCALES.get(m.group("scale") or "", 1.0)
    if unit is not None:
        u = unit.lower().replace(" ", "")
        if u in _TIME_SCALES and u:
            scale = _TIME_SCALES[u]
    return scale


def _axis_groups(names: Sequence[str], last: re.Pattern, first: re.Pattern) -> dict[tuple, dict[str, int]]:
    """Columns whose names match ``last`` (prefix, axis, suffix) or ``first`` (axis, prefix), grouped
    by their form, prefix and suffix: group -> {"x": column, "y": ..., "z": ...}, only the groups
    with exactly one column of each axis (a name given twice spoils its group)."""
    groups: dict[tuple, dict[str, int]] = {}
    dup: set[tuple] = set()
    for i, name in enumerate(names):
        key, _ = _name_key(name)
        for form, rx in (("last", last), ("first", first)):
            m = rx.match(key)
            if not m:
                continue
            gk = (form, m.group("pre"), m.groupdict().get("suf") or "")
            axes = groups.setdefault(gk, {})
            if m.group("ax") in axes:
                dup.add(gk)
            axes[m.group("ax")] = i
    return {gk: axes for gk, axes in groups.items() if gk not in dup and set(axes) == {"x", "y", "z"}}


def _acc_triplets(names: Sequence[str], prefer_means: bool = False) -> list[tuple[int, tuple[int, int, int], str]]:
    """Groups of three columns named like one accelerometer's x, y, z, best first.

    Each entry is (rank, (ix, iy, iz), description); rank 0 is an explicit accelerometer name
    (acc_x, accel_x, ...), then ax.., raw_x.., tx.. (as in imu_tk-style logs), plain x..; with
    ``prefer_means`` names like x_mean come first (pose-mean tables).
    """
    out: list[tuple[int, tuple[int, int, int], str]] = []
    for gk, axes in _axis_groups(names, re.compile(_RE_ACC_AXIS_LAST), re.compile(_RE_ACC_AXIS_FIRST)).items():
        _, pre, suf = gk
        is_mean = pre in ("mean", "avg") or suf in ("mean", "avg")
        if prefer_means and is_mean:
            rank = -1
        elif is_mean:
            rank = 5
        elif pre in _ACC_PRE_SET:
            rank = 0
        else:
            rank = {"a": 1, "raw": 2, "t": 3, "": 4}[pre]
        idx = (axes["x"], axes["y"], axes["z"])
        out.append((rank, idx, ", ".join(names[j] for j in idx)))
    out.sort(key=lambda g: (g[0], g[1]))
    unique, seen = [], set()
    for g in out:  # "x_mean" matches as both axis-first and axis-last: one group
        if g[1] not in seen:
            seen.add(g[1])
            unique.append(g)
    return unique


# A gyroscope's columns: gx/gy/gz, gyr_x, gyro_x, gyroscope_x, wx (omega), angvel_x,
# angular_velocity_x, rate_x... (any suffix of units or "raw"), or axis first (x_gyro).
_GYRO_PRE = "gyroscope|gyro|gyr|angularvelocity|angularrate|angvel|omega|rawgyro|imugyro|g|w"
_RE_GYRO_AXIS_LAST = rf"^(?P<pre>{_GYRO_PRE})(?P<ax>[xyz])(?P<suf>raw|counts|dps|degs|rads|rad|deg|)$"
_RE_GYRO_AXIS_FIRST = r"^(?P<ax>[xyz])(?P<pre>gyroscope|gyro|gyr|omega)$"


def _gyro_triplets(names: Sequence[str]) -> list[tuple[int, int, int]]:
    """Groups of three columns named like one gyroscope's x, y, z (gx/gy/gz, gyr_x, gyro_x,
    wx, omega_x, angular_velocity_x, x_gyro...), in column order; a name given twice spoils its group."""
    groups = _axis_groups(names, re.compile(_RE_GYRO_AXIS_LAST), re.compile(_RE_GYRO_AXIS_FIRST))
    return sorted((a["x"], a["y"], a["z"]) for a in groups.values())
