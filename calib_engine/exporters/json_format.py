"""AccelCal's own calibration JSON (the DESIGN.md contract), with provenance filled in.

Writing adds ``device.id`` and the raw session's ``source.sha256`` when they are known and
missing (only keys are added); reading is ``Calibration.from_dict`` with its checks.
"""

from __future__ import annotations

from calib_engine.calibration.result import Calibration
from calib_engine.calibration.schema import parse as parse_json
from calib_engine.exporters.errors import ExportError
from calib_engine.exporters.identity import with_provenance

SUFFIX = ".json"
DESCRIPTION = "AccelCal calibration JSON (full model, covariance, poses, provenance)"


def render(cal: Calibration, device: str | None = None, session=None, **_: object) -> tuple[str, list[str]]:
    """The JSON text (every string escaped by ``json.dumps``, non-ASCII as ``\\uXXXX``) and its warnings."""
    try:
        out = with_provenance(Calibration.from_dict(cal.to_dict()), device=device, session=session)
        text = out.to_json()
    except ValueError as e:  # a model name no gauge knows, a value JSON cannot hold (NaN)
        raise ExportError(f"the calibration cannot be written as JSON: {e}") from None
    warnings = []
    if not out.source.get("sha256"):
        warnings.append("no raw session hash: the calibration cannot be traced back to its recording")
    return text, warnings


def parse(text: str, where: str = "calibration", **_: object) -> Calibration:
    return Calibration.from_dict(parse_json(text, where=where), where=where)
