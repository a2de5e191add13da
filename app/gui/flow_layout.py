"""A layout that wraps: its widgets sit on one line while it is wide enough and flow onto further
lines when it is not (Qt's "Flow Layout" example, with expanding items sharing a line's room).

Used where a row of controls would otherwise set the window's minimum width or be clipped at
the window's minimum size (the device bar, the export buttons): narrow, the row wraps instead.
"""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets


class FlowLayout(QtWidgets.QLayout):
    """Left to right, wrapping; items added with ``add(widget, expand=True)`` share a line's spare width."""

    def __init__(self, parent: QtWidgets.QWidget | None = None, spacing: int = 6):
        super().__init__(parent)
        self._items: list[QtWidgets.QLayoutItem] = []
        self._expand: list[bool] = []  # per item: it shares its line's spare width
        self._spacing = spacing
        self.setContentsMargins(0, 0, 0, 0)

    # -- QLayout's item list ---------------------------------------------------------------------
    def addItem(self, item: QtWidgets.QLayoutItem) -> None:  # noqa: N802 (Qt override)
        self._items.append(item)
        self._expand.append(False)

    def add(self, widget: QtWidgets.QWidget, expand: bool = False) -> None:
        """Add ``widget``; ``expand``: it takes the spare width of the line it lands on."""
        self.addWidget(widget)
        self._expand[-1] = bool(expand)

    def count(self) -> int:
        return len(self._items)

    def itemAt(self, index: int):  # noqa: N802
        return self._items[index] if 0 <= index < len(self._items) else None

    def takeAt(self, index: int):  # noqa: N802
        if not 0 <= index < len(self._items):
            return None
        self._expand.pop(index)
        return self._items.pop(index)

    # -- sizes -----------------------------------------------------------------------------------
    def expandingDirections(self) -> QtCore.Qt.Orientation:  # noqa: N802
        return QtCore.Qt.Orientation.Horizontal

    def hasHeightForWidth(self) -> bool:  # noqa: N802
        return True

    def heightForWidth(self, width: int) -> int:  # noqa: N802
        return self._arrange(QtCore.QRect(0, 0, width, 0), apply=False)

    def sizeHint(self) -> QtCore.QSize:  # noqa: N802 (one line: every item side by side)
        m = self.contentsMargins()
        items = [i for i in self._items if not i.isEmpty()]
        w = sum(i.sizeHint().width() for i in items) + self._spacing * max(0, len(items) - 1)
        h = max((i.sizeHint().height() for i in items), default=0)
        return QtCore.QSize(w + m.left() + m.right(), h + m.top() + m.bottom())

    def minimumSize(self) -> QtCore.QSize:  # noqa: N802 (the widest single item: the rest wraps)
        m = self.contentsMargins()
        size = QtCore.QSize()
        for i in self._items:
            size = size.expandedTo(i.minimumSize())
        return size + QtCore.QSize(m.left() + m.right(), m.top() + m.bottom())

    def setGeometry(self, rect: QtCore.QRect) -> None:  # noqa: N802
        super().setGeometry(rect)
        self._arrange(rect, apply=True)

    def _arrange(self, rect: QtCore.QRect, apply: bool) -> int:
        """Lay the items out in ``rect`` (only measure unless ``apply``); the height used."""
        m = self.contentsMargins()
        r = rect.adjusted(m.left(), m.top(), -m.right(), -m.bottom())
        lines: list[list[tuple]] = [[]]
        used = 0
        for item, expand in zip(self._items, self._expand):
            if item.isEmpty():
                continue
            w = item.sizeHint().width()
            if lines[-1] and used + self._spacing + w > r.width():
                lines.append([])
                used = 0
            used += (self._spacing if lines[-1] else 0) + w
            lines[-1].append((item, expand))
        y = r.y()
        for line in lines:
            if not line:
                continue
            hints = [i.sizeHint() for i, _ in line]
            height = max(h.height() for h in hints)
            if apply:
                spare = r.width() - sum(h.width() for h in hints) - self._spacing * (len(line) - 1)
                n_grow = sum(e for _, e in line)
                extra = max(0, spare) // n_grow if n_grow else 0
                x = r.x()
                for (item, expand), hint in zip(line, hints):
                    w = hint.width() + (extra if expand else 0)
                    w = min(w, r.width())
                    item.setGeometry(QtCore.QRect(QtCore.QPoint(x, y + (height - hint.height()) // 2),
                                                  QtCore.QSize(w, hint.height())))
                    x += w + self._spacing
            y += height + self._spacing
        return y - self._spacing - rect.y() + m.bottom() if y > r.y() else m.top() + m.bottom()


def pair(label: str | QtWidgets.QWidget | None, *widgets: QtWidgets.QWidget, expanding: bool = False) -> QtWidgets.QWidget:
    """A label and its controls as one unit of a flow (they never wrap apart); ``expanding``: the
    controls take the unit's extra width (add the unit with ``FlowLayout.add(unit, expand=True)``)."""
    box = QtWidgets.QWidget()
    row = QtWidgets.QHBoxLayout(box)
    row.setContentsMargins(0, 0, 0, 0)
    row.setSpacing(4)
    if label is not None:
        row.addWidget(QtWidgets.QLabel(label) if isinstance(label, str) else label)
    for w in widgets:
        row.addWidget(w, 1 if expanding else 0)
    return box


__all__ = ["FlowLayout", "pair"]
