"""Light and dark palettes: follow the system's colour scheme, or the View menu's choice.

Every colour the window draws itself (verdicts, gate lines, steps, plot axes, map labels) comes
from here, in a light and a dark variant, so labels, hints and plots stay readable on either.
"""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets

MODES = ("system", "light", "dark")

# (light, dark) pairs, readable on their palette's window colour
_COLOURS = {
    "good": ("#156B30", "#7BD88F"),
    "bad": ("#B00020", "#FF7A85"),
    "warn": ("#8a5300", "#F2B84B"),
    "hint": ("#5c5f66", "#b4b4b8"),  # secondary text: hints, descriptions, the frame rate
}
HINT_PROPERTY = "hint"


def dark_palette() -> QtGui.QPalette:
    """Fusion's palette in dark greys, with the highlight and link colours kept legible."""
    p = QtGui.QPalette()
    C = QtGui.QColor  # noqa: N806
    roles = {
        QtGui.QPalette.Window: C(45, 45, 48), QtGui.QPalette.WindowText: C(230, 230, 230),
        QtGui.QPalette.Base: C(30, 30, 32), QtGui.QPalette.AlternateBase: C(55, 55, 60),
        QtGui.QPalette.ToolTipBase: C(60, 60, 64), QtGui.QPalette.ToolTipText: C(235, 235, 235),
        QtGui.QPalette.Text: C(230, 230, 230), QtGui.QPalette.Button: C(55, 55, 60),
        QtGui.QPalette.ButtonText: C(230, 230, 230), QtGui.QPalette.BrightText: C(255, 90, 90),
        QtGui.QPalette.Link: C(120, 180, 255), QtGui.QPalette.Highlight: C(60, 120, 200),
        QtGui.QPalette.HighlightedText: C(255, 255, 255), QtGui.QPalette.PlaceholderText: C(150, 150, 150),
        QtGui.QPalette.Mid: C(150, 150, 155), QtGui.QPalette.Dark: C(25, 25, 28), QtGui.QPalette.Light: C(80, 80, 85),
    }
    for role, colour in roles.items():
        p.setColor(role, colour)
    for role in (QtGui.QPalette.WindowText, QtGui.QPalette.Text, QtGui.QPalette.ButtonText):
        p.setColor(QtGui.QPalette.Disabled, role, C(125, 125, 125))
    return p


def system_is_dark() -> bool:
    hints = QtGui.QGuiApplication.styleHints()
    scheme = getattr(hints, "colorScheme", None)
    return bool(scheme is not None and scheme() == QtCore.Qt.ColorScheme.Dark)


def is_dark(palette: QtGui.QPalette | None = None) -> bool:
    p = palette or QtWidgets.QApplication.palette()
    return p.color(QtGui.QPalette.Window).lightness() < 128


def colour(name: str) -> str:
    """A named colour ("good", "bad", "warn") for the palette in use."""
    light, dark = _COLOURS[name]
    return dark if is_dark() else light


def apply(mode: str, app: QtWidgets.QApplication | None = None) -> None:
    """Set the application's palette: "dark", "light" or "system" (the system's scheme)."""
    app = app or QtWidgets.QApplication.instance()
    dark = mode == "dark" or (mode == "system" and system_is_dark())
    app.setPalette(dark_palette() if dark else app.style().standardPalette())
    # hints are marked (mark_hint) rather than styled one by one, so a palette switch reaches them all
    light, dark_hint = _COLOURS["hint"]
    app.setStyleSheet(f'QLabel[{HINT_PROPERTY}="true"] {{ color: {dark_hint if dark else light}; }}')
    from app.gui import plot_library

    plot_library.follow_palette()


def emphasise(label: QtWidgets.QLabel, scale: float = 1.0) -> QtWidgets.QLabel:
    """Bold ``label``'s font, ``scale`` times its size: a panel's headline or verdict."""
    f = label.font()
    if scale != 1.0:
        f.setPointSizeF(f.pointSizeF() * scale)
    f.setBold(True)
    label.setFont(f)
    return label


def emphasise_item(item: QtWidgets.QTableWidgetItem) -> QtWidgets.QTableWidgetItem:
    """Bold a table cell (a verdict), as :func:`emphasise` does a label."""
    f = item.font()
    f.setBold(True)
    item.setFont(f)
    return item


def mark_hint(label: QtWidgets.QWidget) -> QtWidgets.QWidget:
    """Draw ``label`` as secondary text, readable on the palette in use (palette(mid) is not)."""
    label.setProperty(HINT_PROPERTY, True)
    return label


def restyle_plots(root: QtWidgets.QWidget) -> None:
    """Give every plot under ``root`` the palette's colours: its base colour behind the plots (the
    live plot, the result's plots, the 2D map, the 3D sphere) and its text colour for axes, ticks,
    titles and map labels, so a switch of palette at run time reaches every one of them. (The
    live trace paints in the palette's colours by itself.)"""
    import sys

    palette = QtWidgets.QApplication.palette()
    fg = palette.color(QtGui.QPalette.WindowText)
    base = palette.color(QtGui.QPalette.Base)
    for w in root.findChildren(QtWidgets.QWidget):
        if hasattr(w, "set_background") and hasattr(w, "grabFramebuffer"):  # the 3D sphere
            w.set_background(base)
    if "pyqtgraph" not in sys.modules:
        return  # no pyqtgraph plot exists yet: each takes the palette when it is made
    import pyqtgraph as pg

    for w in root.findChildren(pg.PlotWidget):
        w.setBackground(base)
        item = w.getPlotItem()
        for name in ("left", "bottom", "right", "top"):
            ax = item.getAxis(name)
            ax.setPen(fg)
            ax.setTextPen(fg)
        if item.titleLabel is not None and item.titleLabel.text:
            item.setTitle(item.titleLabel.text, color=fg, size="9pt")
        for it in item.getViewBox().addedItems:
            if isinstance(it, pg.TextItem):
                it.setColor(fg)
        legend = item.legend
        if legend is not None:
            legend.setLabelTextColor(fg)


__all__ = ["MODES", "apply", "mark_hint", "colour", "dark_palette", "is_dark", "restyle_plots", "system_is_dark"]
