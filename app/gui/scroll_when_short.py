"""A scroll area that scrolls only when it must: the Calibration tab at the window's minimum height.

At a small window the calibration's tables scroll instead of being clipped; at any other height
the panel sits at its own height, as in a plain layout.
"""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets


class ScrollWhenShort(QtWidgets.QScrollArea):
    """Holds ``widget`` at exactly its own height, as a layout would, until that is less than the
    widget's minimum: then it keeps the minimum and scrolls (a small screen never clips it).

    (A plain resizable scroll area sizes a widget with word-wrapped labels by its height for the
    width, its preferred height, and scrolls long before it must.)"""

    def __init__(self, widget: QtWidgets.QWidget, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.setWidget(widget)
        self.setWidgetResizable(False)
        self.setFrameShape(QtWidgets.QFrame.NoFrame)
        self.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarAlwaysOff)
        widget.installEventFilter(self)  # its minimum changes with what it shows: fit again then

    def eventFilter(self, obj, ev) -> bool:  # noqa: N802 (Qt override)
        if ev.type() == QtCore.QEvent.Type.LayoutRequest:
            QtCore.QTimer.singleShot(0, self._fit)
        return False

    def minimumSizeHint(self) -> QtCore.QSize:  # noqa: N802 (the widget's width; any height scrolls)
        return QtCore.QSize(self.widget().minimumSizeHint().width() + self.verticalScrollBar().sizeHint().width(), 80)

    def resizeEvent(self, ev: QtGui.QResizeEvent) -> None:  # noqa: N802 (Qt override)
        super().resizeEvent(ev)
        self._fit()

    def _fit(self) -> None:
        vp = self.viewport().size()
        need = self.widget().minimumSizeHint().height()
        bar = self.verticalScrollBar().sizeHint().width() if need > vp.height() else 0
        self.widget().resize(max(vp.width() - bar, 1), max(vp.height(), need))


__all__ = ["ScrollWhenShort"]
