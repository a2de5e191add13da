"""Qt set-up shared by the GUI modules: the binding pyqtgraph must use, and the OpenGL probe.

Importing this module selects PySide6 for pyqtgraph before pyqtgraph is imported anywhere.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYQTGRAPH_QT_LIB", "PySide6")

from PySide6 import QtGui  # noqa: E402

_gl_state: dict[str, object] = {}


def opengl_problem() -> str | None:
    """Why the 3D sphere cannot be shown here, or None when it can.

    ``QOpenGLContext().create()`` is a cheap probe (it fails under QT_QPA_PLATFORM=offscreen
    and on machines without a GL driver); pyqtgraph.opengl also needs PyOpenGL. The answer is
    cached: it cannot change while the process runs. ``ACCELCAL_NO_GL=1`` forces the 2D map.
    """
    if "problem" in _gl_state:
        return _gl_state["problem"]  # type: ignore[return-value]
    problem: str | None = None
    if os.environ.get("ACCELCAL_NO_GL", "") not in ("", "0"):
        problem = "OpenGL disabled by ACCELCAL_NO_GL"
    else:
        try:
            ctx = QtGui.QOpenGLContext()
            if not ctx.create():
                problem = f"no OpenGL context on the '{QtGui.QGuiApplication.platformName()}' platform"
        except Exception as e:  # a broken driver must not take the window down
            problem = f"OpenGL probe failed: {e}"
    if problem is None:
        try:
            import pyqtgraph.opengl  # noqa: F401
        except Exception as e:  # PyOpenGL missing or broken
            problem = f"pyqtgraph.opengl unavailable: {e}"
    _gl_state["problem"] = problem
    return problem


def reset_opengl_probe() -> None:
    """Forget the cached probe (tests switch ACCELCAL_NO_GL)."""
    _gl_state.clear()
