"""Calibration exporters: one small module per format, and a registry to reach them by name.

``FORMATS`` maps each DESIGN.md export format (json, header, csv, imu_tk, ros-yaml, ardupilot,
px4) to its module's ``render(cal, **options) -> (text, warnings)`` and, where the format can be
read back, ``parse(text, where=..., **options)``. ``export(cal, fmt, path)`` writes atomically and
returns the warnings (what the format dropped or converted), which the CLI prints; the files say
the same in a comment wherever the format allows comments.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Callable

import importlib

from calib_engine.support.atomic import write_text_atomic
from calib_engine.calibration.result import Calibration
from calib_engine.exporters.errors import ExportError


@dataclass(frozen=True)
class Format:
    name: str
    suffix: str
    description: str
    render: Callable[..., tuple[str, list[str]]]
    parse: Callable[..., object] | None = None


def _fmt(name: str, mod: ModuleType) -> Format:
    return Format(name, mod.SUFFIX, mod.DESCRIPTION, mod.render, getattr(mod, "parse", None))


# format name -> its module; loaded on first use of FORMATS, so a command that exports nothing
# (``accelcal calibrate`` without --export) does not pay for importing every format
_MODULES: dict[str, str] = {
    "json": "json_format",
    "header": "c_header",
    "csv": "csv_format",
    "imu_tk": "imu_tk",
    "ros-yaml": "ros_yaml",
    "ardupilot": "ardupilot",
    "px4": "px4",
}


def _formats() -> dict[str, Format]:
    """FORMATS, built (and kept as the module's attribute) the first time it is needed."""
    formats = globals().get("FORMATS")
    if formats is None:
        built = {name: _fmt(name, importlib.import_module(f".{mod}", __name__)) for name, mod in _MODULES.items()}
        formats = globals().setdefault("FORMATS", built)  # threads building it at once all get the first one
    return formats


def __getattr__(name: str):
    if name == "FORMATS":
        return _formats()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass
class ExportResult:
    """Where an export went and what it had to drop or convert.

    Iterating gives the warnings, so ``for w in export(...)`` prints them.
    """

    path: Path
    format: str
    warnings: list[str] = field(default_factory=list)

    def __iter__(self):
        return iter(self.warnings)


def get_format(fmt: str) -> Format:
    try:
        return _formats()[fmt]
    except KeyError:
        raise ExportError(f"unknown export format {fmt!r}: use one of {', '.join(_formats())}") from None


def render(cal: Calibration, fmt: str, **options: object) -> tuple[str, list[str]]:
    """The export as text, and its warnings, without writing anything."""
    from calib_engine.calibration.result import CalibrationFileError
    from calib_engine.exporters.units import UnitError

    try:
        return get_format(fmt).render(cal, **options)
    except (UnitError, CalibrationFileError) as e:
        raise ExportError(f"{fmt}: {e}") from None


def export(cal: Calibration, fmt: str, path: str | os.PathLike, **options: object) -> ExportResult:
    """Write ``cal`` as ``fmt`` to ``path`` (atomically); returns the path and the warnings."""
    text, warnings = render(cal, fmt, path=path, **options)
    return ExportResult(write_text_atomic(path, text), fmt, list(warnings))


def read(path: str | os.PathLike, fmt: str | None = None, **options: object):
    """Read a calibration file back (a list of calibrations for csv). ``fmt`` defaults from the suffix."""
    path = Path(path)
    if fmt is None:
        by_suffix = {f.suffix: f.name for f in _formats().values()}
        fmt = by_suffix.get(path.suffix.lower(), "json")
    f = get_format(fmt)
    if f.parse is None:
        raise ExportError(f"format {fmt!r} has no reader")
    return f.parse(path.read_text(encoding="utf-8"), where=str(path), **options)


def readable_formats() -> list[str]:
    return [name for name, f in _formats().items() if f.parse is not None]
