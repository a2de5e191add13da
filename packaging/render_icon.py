"""Render packaging/icons/accelcal.svg to PNG with Qt's SVG renderer (no extra tools needed).

    .venv/bin/python packaging/render_icon.py            # writes icons/accelcal.png (256 px)
    .venv/bin/python packaging/render_icon.py --size 512 --out /tmp/accelcal-512.png

Run offscreen; used once when the SVG changes (the PNG is committed), and by the Windows/macOS
notes in packaging/README.md to make .ico/.icns sources.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def render(svg: Path, out: Path, size: int) -> None:
    """Draw ``svg`` into a transparent ``size`` x ``size`` ARGB image and save it as PNG."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtCore, QtGui, QtSvg

    _app = QtGui.QGuiApplication.instance() or QtGui.QGuiApplication([])
    renderer = QtSvg.QSvgRenderer(str(svg))
    if not renderer.isValid():
        raise SystemExit(f"render_icon: {svg} is not a valid SVG")
    image = QtGui.QImage(size, size, QtGui.QImage.Format.Format_ARGB32_Premultiplied)
    image.fill(QtCore.Qt.GlobalColor.transparent)
    painter = QtGui.QPainter(image)
    painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
    renderer.render(painter)
    painter.end()
    tmp = out.with_name(out.name + ".tmp.png")
    if not image.save(str(tmp), "PNG"):
        raise SystemExit(f"render_icon: could not write {out}")
    os.replace(tmp, out)  # atomic: never a half-written icon


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--svg", type=Path, default=HERE / "icons" / "accelcal.svg")
    p.add_argument("--out", type=Path, default=HERE / "icons" / "accelcal.png")
    p.add_argument("--size", type=int, default=256)
    args = p.parse_args(argv)
    render(args.svg, args.out, args.size)
    print(f"{args.out} ({args.size}x{args.size})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
