"""A window whose plots come later (``accelcal gui``): it streams, finds rests and solves before
pyqtgraph's views exist, and the views, once built, show what happened meanwhile."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore

from app.gui.main_window import default_window
from app.gui.settings import Settings
from app.model.backend import Backend

pytestmark = pytest.mark.gui

FAST_SIM = "sim://?seed=1&rate=200&speed=10&rest=1.2"


@pytest.fixture
def later(qtbot, tmp_path):
    settings = Settings(QtCore.QSettings(str(tmp_path / "settings.ini"), QtCore.QSettings.IniFormat))
    w = default_window(Backend(sessions_dir=tmp_path / "sessions"), settings, allow_gl=False, plots_later=True)
    w.ask_on_close = False
    qtbot.addWidget(w)
    w.show()
    yield w
    w.close()


def test_before_the_plots_are_built_the_panels_hold_no_pyqtgraph_view(later):
    assert later.coverage.map is None and later.coverage.sphere is None
    assert later.solve_panel.residual_plot is None and not later.plots_built
    assert later.coverage.loading.isVisibleTo(later.coverage)


def test_the_map_built_later_shows_the_rests_found_before_it_existed(qtbot, later):
    assert later.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: len(later.controller.poses) >= 3, timeout=60000)
    assert later.coverage.map is None
    later.load_plots()
    qtbot.waitUntil(lambda: later.plots_built, timeout=60000)
    drawn = later.coverage.map.rests.getData()
    assert drawn[0] is not None and len(drawn[0]) >= 3  # every rest found so far is a dot on the map


def test_a_result_before_the_plots_were_loaded_builds_the_result_plots_it_needs(qtbot, later):
    assert later.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: len(later.controller.poses) >= 18, timeout=60000)  # the tour's well-spread rests
    later.controller.disconnect_device()
    later.solve()
    qtbot.waitUntil(lambda: not later.controller.solving and bool(later.controller.outcomes), timeout=60000)
    assert later.controller.outcomes[0].ok, later.controller.outcomes[0].error
    rp = later.solve_panel.residual_plot
    assert rp is not None and rp.getPlotItem().items  # drawn on plots made for it
    assert later.coverage.map is None  # the coverage views still wait for pyqtgraph's loader


def test_the_loader_builds_the_plots_once_even_when_asked_twice(qtbot, later, monkeypatch):
    import threading

    from app.gui.plot_library import PlotLibraryLoader

    started = []
    start = PlotLibraryLoader.start
    monkeypatch.setattr(PlotLibraryLoader, "start", lambda self: (started.append(self), start(self)))
    built = []
    later.plotsBuilt.connect(lambda: built.append(1))
    later.load_plots()
    later.load_plots()
    qtbot.waitUntil(lambda: later.plots_built, timeout=60000)
    qtbot.waitUntil(lambda: not any(t.name == "accelcal-imports" for t in threading.enumerate()), timeout=60000)
    assert len(started) == 1  # the second call starts no second loader
    assert built == [1]
    assert np.isfinite(later.coverage.coverage_bar.value())


def test_a_module_that_fails_to_load_in_the_background_is_reported_with_its_name(qtbot):
    from app.gui.plot_library import PlotLibraryLoader

    errors = []
    loader = PlotLibraryLoader(lambda: ("accelcal_no_such_module",))
    loader.failed.connect(errors.append)
    loader.start()
    qtbot.waitUntil(lambda: bool(errors), timeout=60000)
    assert "accelcal_no_such_module" in errors[0]


def test_the_interpreter_hands_over_as_before_once_the_loader_is_done(qtbot):
    import sys

    from app.gui.plot_library import PlotLibraryLoader

    before = sys.getswitchinterval()
    done = []
    loader = PlotLibraryLoader(first=("json",))
    loader.loaded.connect(lambda: done.append(sys.getswitchinterval()))
    loader.start()
    qtbot.waitUntil(lambda: bool(done), timeout=60000)
    assert done == [before]


def test_a_window_closed_while_pyqtgraph_loads_ends_its_loader_quietly(qtbot, capfd):
    import threading

    from PySide6 import QtWidgets

    from app.gui.plot_library import PlotLibraryLoader

    parent = QtWidgets.QWidget()
    loader = PlotLibraryLoader(first=("json",), parent=parent)
    loader.start()
    parent.deleteLater()  # the window goes before the worker has reported
    qtbot.waitUntil(lambda: not any(t.name == "accelcal-imports" for t in threading.enumerate()), timeout=60000)
    assert "Traceback" not in capfd.readouterr().err
