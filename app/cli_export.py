"""``accelcal export``: a calibration JSON to any format (``accelcal history`` is in app.cli_history)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from calib_engine.calibration import Calibration, CalibrationFileError
from calib_engine.errors import EXIT_OK, InputError


def _load(path: str) -> Calibration:
    try:
        return Calibration.load(path)
    except CalibrationFileError as e:
        raise InputError(str(e)) from None


def run_export(args: argparse.Namespace) -> int:
    from calib_engine.exporters import ExportError, export

    cal = _load(args.calibration)
    options = {k: v for k, v in (("instance", args.instance), ("px4_device_id", args.px4_device_id),
                                 ("gravity", args.gravity), ("lsb_per_g", args.lsb_per_g),
                                 ("append", args.append or None)) if v is not None}
    if args.device_id:
        cal.device = {**cal.device, "id": args.device_id}
    if args.session:
        from calib_engine.exporters.identity import with_provenance

        if not Path(args.session).is_file():
            raise InputError(f"--session {args.session}: no such file")
        with_provenance(cal, session=args.session)
    try:
        result = export(cal, args.format, args.out, **options)
    except ExportError as e:
        raise InputError(str(e)) from None
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {result.path} ({args.format})")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    from calib_engine.exporters import FORMATS

    p = sub.add_parser("export", help="export a calibration JSON to firmware and tool formats",
                       description="Formats: " + "; ".join(f"{k}: {f.description}" for k, f in FORMATS.items())
                       + ". Warnings say what a format drops or converts.")
    p.add_argument("calibration", help="calibration JSON")
    p.add_argument("--format", required=True, choices=list(FORMATS))
    p.add_argument("--out", required=True, help="file to write")
    p.add_argument("--device-id", help="override the device id written to the export")
    p.add_argument("--session", help="the raw session file: records its sha256 when the calibration has none")
    p.add_argument("--instance", type=int, help="ardupilot/px4: accelerometer instance (0 = first)")
    p.add_argument("--px4-device-id", type=int, help="px4: the sensor's DEVICE_ID, written as CAL_ACCn_ID")
    p.add_argument("--gravity", type=float, help="local gravity in m/s^2 for g <-> m/s^2 conversions")
    p.add_argument("--lsb-per-g", type=float, help="counts per g, when a counts calibration must become m/s^2")
    p.add_argument("--append", action="store_true", help="csv: add a row to an existing file")
    p.set_defaults(func=run_export)
