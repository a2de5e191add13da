"""Entry script of the frozen (PyInstaller) AccelCal bundle.

The bundle holds two executables built from this one script, ``accelcal`` (the command line)
and ``accelcal-gui`` (the window, no console on Windows), sharing one folder of libraries. Each
dispatches on its own file name, so both behave exactly like the console and GUI scripts that
``pip install accelcal`` creates.
"""

import multiprocessing
import os
import sys


def _program_name() -> str:
    exe = sys.executable if getattr(sys, "frozen", False) else sys.argv[0]
    return os.path.splitext(os.path.basename(exe))[0].lower()


def run() -> int:
    from app.cli.commands import gui_main, main

    if _program_name() == "accelcal-gui":
        return gui_main()
    return main()


if __name__ == "__main__":
    multiprocessing.freeze_support()  # batch mode may use worker processes
    raise SystemExit(run())
