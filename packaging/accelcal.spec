# -*- mode: python ; coding: utf-8 -*-
"""PyInstaller spec: a one-folder bundle ``dist/accelcal/`` with two executables,
``accelcal`` (CLI) and ``accelcal-gui`` (GUI), sharing one ``_internal/`` folder.

Build with ``packaging/build.sh`` (or ``pyinstaller --noconfirm packaging/accelcal.spec``
from the project root). See packaging/README.md.
"""

import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_submodules, copy_metadata

ROOT = Path(SPECPATH).resolve().parent  # noqa: F821  (SPECPATH is set by PyInstaller)
PKG = ROOT / "packaging"

# Our own packages: the CLI imports its subcommand modules by name (app.cli.commands.COMMAND_MODULES),
# the GUI is imported lazily by `accelcal gui`, benchmarks by `accelcal bench NAME`: PyInstaller's
# static analysis sees none of those, so take every submodule.
hidden = []
for pkg in ("app", "calib_engine", "devices"):
    hidden += collect_submodules(pkg, filter=lambda name: ".tests" not in name)

# pyserial loads URL handlers by name: serial_for_url("loop://") imports
# serial.urlhandler.protocol_loop at run time (also spy://, socket://, hwgrep://, rfc2217://, alt://).
hidden += collect_submodules("serial.urlhandler")
hidden += ["serial.tools.list_ports", "serial.tools.list_ports_linux", "serial.tools.list_ports_posix",
           "serial.rfc2217"]
if sys.platform == "win32":
    hidden += ["serial.tools.list_ports_windows"]
elif sys.platform == "darwin":
    hidden += ["serial.tools.list_ports_osx"]

# PyOpenGL picks its platform module at run time: GLX on X11, EGL on Wayland
# (the contrib hook only adds GLX on Linux).
if sys.platform.startswith("linux"):
    hidden += ["OpenGL.platform.glx", "OpenGL.platform.egl"]

hidden += ["hid"]  # hidapi's compiled module; imported lazily by the HID transport

# Qt modules we never use (pyqtgraph imports QtSvg/QtOpenGLWidgets/QtTest optionally; QtTest
# only matters to tests). Leaving these out keeps Qt Quick/QML/... and their libraries out.
qt_excludes = [
    f"PySide6.{m}" for m in (
        "QtConcurrent", "QtDBus", "QtDesigner", "QtHelp", "QtLabsStyleKit", "QtNetwork",
        "QtPrintSupport", "QtQml", "QtQmlFeatures", "QtQuick", "QtQuickControls2", "QtQuickTest",
        "QtQuickWidgets", "QtSql", "QtSvgWidgets", "QtTest", "QtUiTools", "QtXml",
        "Qt3DAnimation", "Qt3DCore", "Qt3DExtras", "Qt3DInput", "Qt3DLogic", "Qt3DRender",
        "QtBluetooth", "QtCharts", "QtDataVisualization", "QtGraphs", "QtLocation", "QtMultimedia",
        "QtMultimediaWidgets", "QtPdf", "QtPdfWidgets", "QtPositioning", "QtQuick3D", "QtRemoteObjects",
        "QtScxml", "QtSensors", "QtSerialBus", "QtSerialPort", "QtSpatialAudio", "QtStateMachine",
        "QtTextToSpeech", "QtWebChannel", "QtWebEngineCore", "QtWebEngineQuick", "QtWebEngineWidgets",
        "QtWebSockets", "QtHttpServer", "QtNetworkAuth", "QtNfc",
    )
]
other_excludes = [
    "PyQt5", "PyQt6", "PySide2", "tkinter", "_tkinter", "matplotlib", "IPython", "jupyter_client",
    "pytest", "pytestqt", "_pytest", "importlinter", "grimp", "pyqtgraph.examples", "OpenGL_accelerate",
    "tests", "setuptools", "pip",
    "pyarrow",  # optional (accelcal[fast-csv]): the app reads long files with numpy's parser, ~170 MB smaller
]
if sys.platform.startswith("linux"):  # pyserial's port listers for the other systems
    other_excludes += ["serial.tools.list_ports_osx", "serial.tools.list_ports_windows"]

datas = [
    (str(PKG / "udev" / "70-accelcal.rules"), "udev"),
    (str(PKG / "icons" / "accelcal.svg"), "icons"),
    (str(PKG / "icons" / "accelcal.png"), "icons"),
    (str(PKG / "accelcal.desktop"), "share"),
]
firmware = ROOT / "devices" / "firmware"
if firmware.is_dir() and any(p.is_file() for p in firmware.rglob("*")):
    datas.append((str(firmware), "devices/firmware"))  # where devices/ looks for it, via __file__
# `accelcal --version` reads the installed distribution's metadata.
datas += copy_metadata("accelcal")

a = Analysis(  # noqa: F821
    [str(PKG / "accelcal_entry.py")],
    pathex=[str(ROOT)],
    binaries=[],
    datas=datas,
    hiddenimports=hidden,
    hookspath=[],
    hooksconfig={},
    runtime_hooks=[],
    excludes=qt_excludes + other_excludes,
    noarchive=False,
    optimize=0,  # keep docstrings and asserts: argparse help and numpy/scipy need them
)
# Trim what a Linux lab PC never needs from the bundle:
# - Qt's GTK3 platform theme and the GTK/Pango/Cairo stack only it links (about 10 MB; Qt then
#   uses its own dialogs and style, and a bundled GTK that mismatches the system's theme engines
#   is a classic cause of crashes on other distributions);
# - Qt's translations (the UI is English; about 7 MB).
GTK_ONLY = ("libqgtk3.so", "libgtk-3.so", "libgdk-3.so", "libatk-1.0.so", "libcairo-gobject.so", "libcairo.so",
            "libdatrie.so", "libfribidi.so", "libgdk_pixbuf-2.0.so", "libgraphite2.so", "libharfbuzz.so",
            "libjpeg.so", "libpango-1.0.so", "libpangocairo-1.0.so", "libpangoft2-1.0.so", "libpixman-1.so",
            "libthai.so", "libXrender.so", "libXext.so")
if sys.platform.startswith("linux"):
    a.binaries = [b for b in a.binaries if not Path(b[0]).name.startswith(GTK_ONLY)]
a.datas = [d for d in a.datas if "/translations/" not in d[0].replace("\\", "/")]

pyz = PYZ(a.pure)  # noqa: F821

# Linux executables carry no icon (the .desktop entry names one); Windows wants .ico and macOS
# .icns, made from icons/accelcal.svg where those builds are done (see README).
_icon_file = {"win32": "accelcal.ico", "darwin": "accelcal.icns"}.get(sys.platform)
icon = str(PKG / "icons" / _icon_file) if _icon_file and (PKG / "icons" / _icon_file).is_file() else None

common = dict(
    exclude_binaries=True,
    debug=False,
    bootloader_ignore_signals=False,
    strip=False,
    upx=False,  # UPX breaks Qt plugins and trips antivirus heuristics; size gain is small
    icon=icon,
)
cli = EXE(pyz, a.scripts, [], name="accelcal", console=True, **common)  # noqa: F821
gui = EXE(pyz, a.scripts, [], name="accelcal-gui", console=False, **common)  # noqa: F821

coll = COLLECT(  # noqa: F821
    cli,
    gui,
    a.binaries,
    a.datas,
    strip=False,
    upx=False,
    upx_exclude=[],
    name="accelcal",
)
