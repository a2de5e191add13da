"""The ``accelcal`` command line. Qt-free: only ``accelcal gui`` imports the GUI, lazily.

Each group of subcommands lives in its own ``app.cli_*`` module exposing
``register(subparsers)``; every subcommand sets ``func(args) -> exit status``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from importlib import metadata

from calib_engine.errors import EXIT_FAILED, EXIT_USAGE, CalibrationError, InputError
from devices.errors import DeviceError

# Subcommand modules, in the order their commands appear in --help.
COMMAND_MODULES: tuple[str, ...] = (
    "app.cli_calibrate",
    "app.cli_devices",
    "app.cli_bench",
    "app.cli_export",
    "app.cli_history",
    "app.cli_board",
    "app.cli_batch",
    "app.cli_certificate",
    "app.cli_gui",
)


def version() -> str:
    try:
        return metadata.version("accelcal")
    except metadata.PackageNotFoundError:  # running from a source tree that was never installed
        return "0+unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="accelcal",
        description="Field calibration of MEMS accelerometers: record, detect rests, solve, export.",
    )
    parser.add_argument("--version", action="version", version=f"accelcal {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings reach a user as one plain line, not as a source location."""
    return f"accelcal: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _format_warning
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse exits 2 on bad usage, 0 on --help/--version
        return int(e.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args))
    except CalibrationError as e:
        print(f"accelcal: could not calibrate: {e}", file=sys.stderr)
        return EXIT_FAILED
    except InputError as e:
        print(f"accelcal: {e}", file=sys.stderr)
        return EXIT_USAGE
    except DeviceError as e:
        from app.permissions import device_error_text

        print(f"accelcal: {device_error_text(e)}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`): not an error to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as e:  # a file or folder the command could not write or read
        where = f"{e.filename}: " if e.filename else ""
        print(f"accelcal: {where}{e.strerror or e}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("accelcal: interrupted", file=sys.stderr)
        return 130


def gui_main() -> int:
    """Entry point of ``accelcal-gui``."""
    return main(["gui", *sys.argv[1:]])
