"""Who a calibration belongs to: its device id, and names derived from it.

The device id is what the history files calibrations under and what exports print. It is taken,
in this order, from ``cal.device["id"]``, ``["serial"]``, ``["name"]``, the session file's stem,
and finally "unknown". Identifiers for C and file names are derived from it deterministically, so
the same board always gets the same header symbols and the same history folder.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from calib_engine.calibration.result import Calibration

C_KEYWORDS = frozenset(
    """auto break case char const continue default do double else enum extern float for goto if
    inline int long register restrict return short signed sizeof static struct switch typedef
    union unsigned void volatile while _Bool _Complex _Imaginary bool true false""".split()
)


def device_id(cal: Calibration) -> str:
    """The calibration's device id (see the module docstring for where it comes from)."""
    for key in ("id", "serial", "name"):
        value = cal.device.get(key) if isinstance(cal.device, dict) else None
        if value not in (None, ""):
            return str(value)
    src = cal.source.get("file") if isinstance(cal.source, dict) else None
    if src:
        return Path(str(src)).stem
    return "unknown"


def c_identifier(name: str, default: str = "accel") -> str:
    """A valid, lower-case C identifier from any device name ("3-axis #7" -> "dev_3_axis_7")."""
    ident = re.sub(r"[^0-9A-Za-z_]+", "_", name).strip("_").lower()
    ident = re.sub(r"_+", "_", ident)
    if not ident:
        ident = default
    if ident[0].isdigit():
        ident = "dev_" + ident
    if ident in C_KEYWORDS:
        ident += "_dev"
    return ident


def file_slug(name: str) -> str:
    """A portable file/folder name for a device id; a short hash keeps distinct ids distinct."""
    slug = re.sub(r"[^0-9A-Za-z._-]+", "_", name).strip("._") or "device"
    if slug != name:
        slug += "-" + hashlib.sha1(name.encode("utf-8")).hexdigest()[:6]
    return slug[:96]


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes (the raw session's hash recorded in calibration files)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def with_provenance(
    cal: Calibration,
    device: str | None = None,
    session: str | os.PathLike | None = None,
    sha256: str | None = None,
) -> Calibration:
    """Fill in ``device.id`` and ``source.file``/``source.sha256`` where they are missing.

    Only adds keys (the DESIGN.md contract): an id or hash already in the calibration wins over
    a guessed one, but an explicit ``device`` argument overrides. ``cal`` is modified and returned.
    """
    cal.device = dict(cal.device or {})
    cal.source = dict(cal.source or {})
    if session is not None and not cal.source.get("file"):
        cal.source["file"] = str(session)
    if sha256:
        cal.source.setdefault("sha256", sha256)
    elif session is not None and not cal.source.get("sha256") and Path(session).is_file():
        cal.source["sha256"] = file_sha256(session)
    if device:
        cal.device["id"] = str(device)
    elif not cal.device.get("id"):
        cal.device["id"] = device_id(cal)
    return cal
