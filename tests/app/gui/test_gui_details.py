"""Issue 19's smaller points: the dark palette reaches every plot at run time, the sphere's region
edges follow the regions and its labels stay in view, Help > About says the version, the JSON of a
live session traces its recording, session files can be seen and removed, and the demo's
temporary folder never becomes a real board's export folder."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402

pytestmark = [pytest.mark.gui, pytest.mark.qt_log_ignore("does not support propagateSizeHints")]

from tests.app.gui.test_gui_flow import settings, window  # noqa: E402,F401  (fixtures)
from tests.app.gui.test_gui_session import FAST_SIM  # noqa: E402


@pytest.fixture
def light_then_back():
    from app.gui import theme

    theme.apply("light")
    yield
    theme.apply("system")


def test_switching_to_the_dark_palette_at_run_time_darkens_every_plot(window, light_then_back):
    import pyqtgraph as pg

    def live_background() -> int:  # the live trace paints itself (QPainter) in the palette's base colour
        return window.plot.plot.grab().toImage().pixelColor(2, 2).lightness()

    window.set_palette("light", remember=False)
    plots = window.findChildren(pg.PlotWidget)
    assert len(plots) >= 3  # the 2D map, the result's two plots
    assert all(p.backgroundBrush().color().lightness() > 200 for p in plots)
    assert live_background() > 200
    window.set_palette("dark", remember=False)
    assert all(p.backgroundBrush().color().lightness() < 60 for p in plots), \
        [p.backgroundBrush().color().name() for p in plots]
    assert live_background() < 60
    labels = [it for it in window.coverage.map.getPlotItem().getViewBox().addedItems if isinstance(it, pg.TextItem)]
    assert labels and all(lb.color.lightness() > 150 for lb in labels)  # readable on the dark map


def test_every_triangle_of_the_sphere_lies_in_one_region_so_its_bands_are_not_jagged():
    from app.gui.sphere_gl import region_mesh
    from calib_engine import coverage

    verts, faces, regions = region_mesh()
    tri = verts[faces]
    centres = tri.mean(axis=1)
    for k in range(3):  # each corner, moved a hair towards its triangle's centre, is in the same region
        inside = tri[:, k] + 1e-6 * (centres - tri[:, k])
        assert np.array_equal(coverage.region_of(inside), regions)
    assert set(regions) == set(range(coverage.N_REGIONS))


@pytest.mark.parametrize("size", [(600, 240), (240, 600), (420, 420)])
def test_the_sphere_and_its_axis_labels_stay_inside_the_view_whatever_its_shape(qtbot, size):
    from app.model.coverage import CoverageGeometry
    from app.gui.sphere_gl import AXIS_LABEL_AT, SphereScene

    scene = SphereScene(CoverageGeometry())
    w, h = size
    scene.fit_camera(w, h)
    ball = AXIS_LABEL_AT + 0.1  # the tips and the text beside them
    pts = np.vstack([np.eye(3), -np.eye(3), np.array([[1, 1, 1], [-1, 1, 0], [1, -1, 1]]) / np.sqrt(3)]) * ball
    for azimuth in range(0, 360, 30):
        for elevation in (-60, 0, 24, 60):
            scene.opts.update(azimuth=azimuth, elevation=elevation)
            m = scene.projectionMatrix((0, 0, w, h), (0, 0, w, h)) * scene.viewMatrix()
            for p in pts:
                q = m.map(QtGui.QVector3D(*p))
                assert max(abs(q.x()), abs(q.y())) <= 1 + 1e-6, (size, azimuth, elevation, p)  # the edge at worst


def test_help_about_names_the_version_and_what_it_runs_on(window):
    from app.version import version

    help_menu = next(a.menu() for a in window.menuBar().actions() if a.text() == "&Help")
    assert window.act_about in help_menu.actions()
    text = window.about_text()
    assert f"AccelCal {version()}" in text and "PySide6" in text and "coverage view" in text


def test_the_json_of_a_session_still_recording_carries_the_hash_of_its_recording(qtbot, window, tmp_path):
    c = window.controller
    assert window.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: len(c.poses) >= 14, timeout=30000)
    window.set_tour(False)  # the board rests where it is: the result stays current
    window.solve()
    qtbot.waitUntil(lambda: c.best_calibration() is not None and not c.solving, timeout=30000)
    panel = window.export_panel
    panel.folder.setText(str(tmp_path))
    for name, box in panel.boxes.items():
        box.setChecked(name == "json")
    res = panel.export_to("json", tmp_path / "live.json", anyway=True)
    assert not any("session hash" in w for w in res.warnings), res.warnings
    src = json.loads((tmp_path / "live.json").read_text())["source"]
    recorded = open(src["file"], "rb").read()[: src["bytes"]]
    assert src["file"] == c.connection.session_path and src["bytes"] > 1000
    assert hashlib.sha256(recorded).hexdigest() == src["sha256"]


def _session(folder, name, rows=50, board="B-1"):
    path = folder / name
    path.write_text(f"# board: {board}\nt,ax,ay,az\n" + "".join(f"{i * 0.01},0,0,1\n" for i in range(rows)))
    return path


def test_session_files_are_listed_with_size_and_date_and_can_be_removed(qtbot, tmp_path, monkeypatch):
    from app.model import session_store
    from app.gui.sessions_dialog import SessionFilesDialog

    old = _session(tmp_path, "session-20260101-000000-B-1.csv")
    live = _session(tmp_path, "session-20260102-000000-B-2.csv", board="B-2")
    session_store.mark_open(tmp_path, live)  # this process records it now
    dialog = SessionFilesDialog(tmp_path)
    qtbot.addWidget(dialog)
    rows = {dialog.table.item(r, 0).text(): [dialog.table.item(r, c).text() for c in range(5)]
            for r in range(dialog.table.rowCount())}
    assert set(rows) == {old.name, live.name}
    assert rows[old.name][1] == "B-1" and rows[old.name][2].endswith("B") and rows[old.name][3].startswith("20")
    assert rows[live.name][4] == session_store.RECORDING
    dialog.table.selectAll()
    removed = dialog.remove_selected(confirm=False)
    assert removed == [old] and not old.exists()
    assert live.exists() and "being recorded now" in dialog.summary.text()
    opened = []
    monkeypatch.setattr(QtGui.QDesktopServices, "openUrl", lambda url: opened.append(url.toLocalFile()) or True)
    assert dialog.open_folder() and opened == [str(tmp_path)]


def test_the_file_menu_opens_the_session_files_of_the_window(qtbot, window):
    window.act_sessions.trigger()
    dialog = window._sessions_dialog
    assert dialog.isVisible() and dialog.folder == window.controller.backend.sessions_dir
    dialog.close()


def test_the_demos_temporary_export_folder_never_becomes_the_next_boards_default(qtbot, window, tmp_path):
    from app.gui.app import DEMO_URL, DemoDriver

    before = window.export_panel.folder.text()
    remembered = window.settings.folder("export", "unset")
    assert window.connect_device(DEMO_URL.format(speed=10), {"units": "g"}, board_id="sim-demo-1")
    driver = DemoDriver(window, 10.0, export_dir=str(tmp_path / "demo"))
    qtbot.waitUntil(lambda: driver.stage == "done", timeout=90000)
    assert sorted(p.suffix for p in (tmp_path / "demo").iterdir()) == [".h", ".json"]
    assert window.settings.folder("export", "unset") == remembered
    assert window.export_panel.folder.text() == before
    window.controller.disconnect_device()
