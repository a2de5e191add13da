"""``accelcal export``: a calibration JSON to any format (``accelcal history`` is in app.cli.history)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from calib_engine.calibration.result import Calibration, CalibrationFileError
from calib_engine.support.errors import EXIT_OK, InputError


def _load(path: str) -> Calibration:
    try:
        return Calibration.load(path)
    except CalibrationFileError as e:
        raise InputError(str(e)) from None


# export options that only some formats read: giving one to another format is a usage error
FORMAT_OPTIONS = {
    "instance": ("ardupilot", "px4"),
    "px4_device_id": ("px4",),
    "ardupilot_device_id": ("ardupilot",),
    "qgc_vehicle_id": ("px4",),
    "rotation": ("ardupilot", "px4"),
    "force": ("ardupilot", "px4", "ros-yaml", "imu_tk"),
    "append": ("csv",),
    "lsb_per_g": ("ardupilot", "px4", "ros-yaml"),
    "gravity": ("ardupilot", "px4", "ros-yaml", "imu_tk"),
}


def _positive(option: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{text!r}: {option} must be a positive number")
        return value

    return parse


def export_options(args: argparse.Namespace) -> dict:
    """The exporter options given on the command line, refused where the format does not read them."""
    given = {k: getattr(args, k) for k in FORMAT_OPTIONS if getattr(args, k) not in (None, False)}
    for name in given:
        if args.format not in FORMAT_OPTIONS[name]:
            flag = "--" + name.replace("_", "-")
            raise InputError(f"{flag} applies to --format {' or '.join(FORMAT_OPTIONS[name])} only, "
                             f"not to {args.format}")
    return given


def run_export(args: argparse.Namespace) -> int:
    from calib_engine.exporters import ExportError, export

    options = export_options(args)
    cal = _load(args.calibration)
    if args.device_id:
        cal.device = {**(cal.device if isinstance(cal.device, dict) else {}), "id": args.device_id}
    if args.session:
        from calib_engine.exporters.identity import with_provenance

        if not Path(args.session).is_file():
            raise InputError(f"--session {args.session}: no such file")
        with_provenance(cal, session=args.session)
    try:
        result = export(cal, args.format, args.out, **options)
    except (ExportError, CalibrationFileError) as e:
        raise InputError(str(e)) from None
    except ValueError as e:  # numbers the format cannot hold (e.g. a singular matrix)
        raise InputError(f"{args.calibration}: cannot be exported as {args.format}: {e}") from None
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
    p.add_argument("--instance", type=int, help="ardupilot: accelerometer 0-2 (INS_ACC, INS_ACC2, INS_ACC3); "
                   "px4: calibration slot 0-3 (CAL_ACC0..3); default 0")
    p.add_argument("--px4-device-id", metavar="ID",
                   help="px4: the sensor's DEVICE_ID (decimal or 0x hex), written as CAL_ACCn_ID")
    p.add_argument("--ardupilot-device-id", metavar="ID",
                   help="ardupilot: the accelerometer's id (read INS_ACC_ID from the vehicle), written as "
                   "INS_ACC_ID/INS_ACC2_ID/INS_ACC3_ID so ArduPilot accepts the calibration")
    p.add_argument("--qgc-vehicle-id", metavar="N", help="px4: the vehicle's MAVLink system id 1-255 in the "
                   "first column (QGroundControl refuses a .params file saved for another id; default 1)")
    p.add_argument("--rotation", metavar="ROT",
                   help="ardupilot/px4: the rotation (number or name of the autopilot's Rotation enum, e.g. 8 or "
                   "ROLL_180) by which the autopilot's driver turns the chip's axes, when the calibration was made "
                   "on the bare chip's axes; right angles only")
    p.add_argument("--force", action="store_true",
                   help="ardupilot/px4: export offsets beyond what the autopilot accepts (e.g. an unsigned ADC's); "
                   "ardupilot/px4/ros-yaml: export with an --lsb-per-g other than the calibration's own; "
                   "imu_tk: export a diagonal calibration (its file cannot say the cross-axis terms are unknown)")
    p.add_argument("--gravity", type=_positive("--gravity"),
                   help="m/s^2 per g: ros-yaml: imu_calib's reference (default 9.80665); imu_tk: its g_mag "
                   "(default: the calibration's local gravity); the autopilots always use 9.80665")
    p.add_argument("--lsb-per-g", type=_positive("--lsb-per-g"),
                   help="counts per g the consumer's driver uses (datasheet), for a calibration on counts; one other "
                   "than the calibration's own is refused (exit 2, saying what the consumer would read at rest) "
                   "unless --force")
    p.add_argument("--append", action="store_true", help="csv: add a row to an existing file")
    p.set_defaults(func=run_export)
