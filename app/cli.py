"""The ``accelcal`` command line. Qt-free: only ``accelcal gui`` imports the GUI, lazily.

Each group of subcommands lives in its own ``app.cli_*`` module exposing
``register(subparsers)``; every subcommand sets ``func(args) -> exit status``.

Start-up is part of the interface (``accelcal bench startup``): ``main`` imports only the
module of the command being run. The others are listed from ``COMMANDS`` (name and one-line
help, which ``tests/test_startup.py`` checks against what each module registers), so
``accelcal --help`` and ``--version`` import no subcommand, numpy or the engine.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from calib_engine.errors import EXIT_FAILED, EXIT_USAGE, CalibrationError, InputError
from devices.errors import DeviceError

# Subcommand modules, in the order their commands appear in --help, with the commands each
# registers and their one-line help (what --help lists without importing the module).
COMMANDS: dict[str, tuple[tuple[str, str], ...]] = {
    "app.cli_calibrate": (("calibrate", "calibrate from a session file or a live device"),
                          ("apply", "apply a calibration to a session file")),
    "app.cli_devices": (("record", "record a device stream to a session file"),
                        ("sim", "a simulated board (on stdout, or on a virtual serial port with --pty)"),
                        ("devices", "list serial ports and HID devices")),
    "app.cli_bench": (("bench", "run a benchmark and print its table"),),
    "app.cli_export": (("export", "export a calibration JSON to firmware and tool formats"),
                       ("history", "per-device calibration history: store, list, drift, in force at a date")),
    "app.cli_batch": (("batch", "calibrate many recordings or live devices in parallel, with a summary"),),
    "app.cli_gui": (("gui", "start the desktop application"),),
}
COMMAND_MODULES: tuple[str, ...] = tuple(COMMANDS)


def version() -> str:
    from importlib import metadata  # not at start-up: it costs more than the rest of --help

    try:
        return metadata.version("accelcal")
    except metadata.PackageNotFoundError:  # running from a source tree that was never installed
        return "0+unknown"


class _VersionAction(argparse._VersionAction):
    """``--version`` that looks the version up only when asked."""

    def __call__(self, parser, namespace, values, option_string=None):
        self.version = f"accelcal {version()}"
        super().__call__(parser, namespace, values, option_string)


def command_module(argv: list[str]) -> str | None:
    """The module of the command ``argv`` runs (its first word that is not an option), if any."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return next((m for m, cmds in COMMANDS.items() if any(name == word for name, _ in cmds)), None)


def build_parser(only: str | None = None, *, lazy: bool = False) -> argparse.ArgumentParser:
    """The full parser; with ``lazy``, only module ``only`` registers its commands for real and
    every other command is a placeholder with the same name and help (enough for --help and
    for argparse's "invalid choice" message)."""
    parser = argparse.ArgumentParser(
        prog="accelcal",
        description="Field calibration of MEMS accelerometers: record, detect rests, solve, export.",
    )
    parser.add_argument("--version", action=_VersionAction, version="accelcal")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, commands in COMMANDS.items():
        if not lazy or name == only:
            importlib.import_module(name).register(sub)
        else:
            for command, help_text in commands:
                sub.add_parser(command, help=help_text)
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings reach a user as one plain line, not as a source location."""
    return f"accelcal: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _format_warning
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_module(argv), lazy=True)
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
