"""The coverage views' cost does not grow with the session: after hundreds of rests a new rest
repaints only the regions whose fill changed, and what did not change is not redrawn."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from app.model.coverage import CoverageGeometry  # noqa: E402
from calib_engine import coverage  # noqa: E402
from calib_engine.sim.render import tour_directions  # noqa: E402

pytestmark = pytest.mark.gui


@pytest.fixture
def sphere_map(qtbot):
    from app.gui.sphere_map import SphereMap

    m = SphereMap(CoverageGeometry())
    qtbot.addWidget(m)
    return m


def _counting(monkeypatch, item) -> list:
    calls = []
    orig = item.setData
    monkeypatch.setattr(item, "setData", lambda *a, **k: (calls.append(1), orig(*a, **k)))
    return calls


def test_a_new_rest_after_300_refills_only_the_regions_whose_colour_changed(sphere_map):
    d = tour_directions(300, seed=4)
    sphere_map.set_counts(coverage.coverage_counts(d))
    before = coverage.coverage_counts(d)
    new = np.array([[0.0, 0.0, 1.0]])
    after = coverage.coverage_counts(np.vstack([d, new]))
    sphere_map.set_counts(after)
    changed_counts = set(np.flatnonzero(after != before))
    assert len(changed_counts) == 1
    assert set(sphere_map.last_touched) <= changed_counts  # at most the one region, never all 100
    became = (np.minimum(after, 2) != np.minimum(before, 2))
    assert set(sphere_map.last_touched) == set(np.flatnonzero(became))


def test_the_map_fills_a_region_by_its_count_with_one_shared_brush_per_colour(sphere_map):
    counts = np.zeros(coverage.N_REGIONS, int)
    counts[[3, 4]] = 1
    counts[7] = 5
    sphere_map.set_counts(counts)
    colour = [p.brush().color().getRgb() for p in sphere_map._polys]
    assert colour[3] == colour[4] != colour[7] != colour[0]
    assert len({c for c in colour}) == 3


def test_the_same_rests_again_do_not_rebuild_the_dots(sphere_map, monkeypatch):
    d = tour_directions(300, seed=4)
    sphere_map.set_rests(d)
    calls = _counting(monkeypatch, sphere_map.rests)
    sphere_map.set_rests(d.copy())
    assert calls == []
    sphere_map.set_rests(np.vstack([d, [[0, 0, 1.0]]]))
    assert calls == [1]


def test_a_board_at_rest_does_not_redraw_the_map_cursor(sphere_map, monkeypatch):
    calls = _counting(monkeypatch, sphere_map.cursor)
    u = np.array([0.0, 0.0, 1.0])
    sphere_map.set_cursor(u)
    tiny = np.array([np.sin(np.radians(0.1)), 0.0, np.cos(np.radians(0.1))])
    sphere_map.set_cursor(tiny)  # 0.1 degree: noise of a rest
    assert calls == [1]
    turned = np.array([np.sin(np.radians(2.0)), 0.0, np.cos(np.radians(2.0))])
    sphere_map.set_cursor(turned)
    assert calls == [1, 1]
    sphere_map.set_cursor(None)
    sphere_map.set_cursor(None)
    assert calls == [1, 1, 1]


def test_the_gui_benchmark_compares_the_start_with_after_300_rests(capsys):
    from app.bench import gui as bench_gui

    assert bench_gui.main(["--duration", "3", "--rate", "500", "--poses", "300", "--startup-runs", "0"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("start ", "after "))]
    assert {r.split()[1] for r in rows if r.startswith("start ")} >= {"live", "2D", "window"}
    after = [r for r in rows if r.startswith("after ")]
    assert after and int(after[0].split()[1]) >= 300
    assert "GUI-thread CPU" in out and "longest gap" in out
    assert any(line.startswith("longest frame gap") and line.rstrip().endswith("(measured phases)")
               for line in out.splitlines())  # the worst stall in the summary, not only the mean rate


def test_the_3d_sphere_is_a_gl_window_of_its_own_so_the_window_is_not_composed_through_opengl(qtbot):
    from PySide6 import QtGui, QtOpenGLWidgets

    from app.gui.sphere_gl import SphereView

    view = SphereView(CoverageGeometry())
    qtbot.addWidget(view)
    # a QOpenGLWidget anywhere in a window makes Qt compose all of it through OpenGL every frame
    # (1-8 fps on llvmpipe at 1920x1080); a native GL window repaints only itself
    assert not view.findChildren(QtOpenGLWidgets.QOpenGLWidget)
    assert isinstance(view.scene, QtGui.QWindow) and view.container.parent() is view


def test_the_arrow_keys_on_the_3d_sphere_still_turn_the_board(qtbot):
    from PySide6 import QtCore, QtGui

    from app.gui.sphere_gl import SphereView

    view = SphereView(CoverageGeometry())
    qtbot.addWidget(view)
    got = []
    view.turnRequested.connect(lambda dx, dy: got.append((dx, dy)))
    for key in (QtCore.Qt.Key_Left, QtCore.Qt.Key_Down):  # the sphere has the keyboard focus
        view.scene.keyPressEvent(QtGui.QKeyEvent(QtCore.QEvent.KeyPress, key, QtCore.Qt.NoModifier))
    assert got == [(-15.0, 0.0), (0.0, 15.0)]  # as the window's own arrow-key turns


def _poses(n, seed=2):
    from calib_engine.poses import Pose

    d = tour_directions(n, seed=seed)
    return [Pose(t_start=4.0 * i, t_end=4.0 * i + 2, n=400, mean=d[i], cov=np.eye(3) * 1e-5,
                 mean_cov=np.eye(3) * 2.5e-8) for i in range(n)]


def test_the_poses_table_fills_its_rows_when_shown_and_a_re_solve_sets_only_the_residuals(qtbot, monkeypatch):
    from PySide6 import QtWidgets

    from app.gui.poses_table import PosesTable

    tabs = QtWidgets.QTabWidget()
    qtbot.addWidget(tabs)
    tabs.addTab(QtWidgets.QLabel("calibration"), "Calibration")
    table = PosesTable()
    tabs.addTab(table, "Poses")
    tabs.show()
    poses = _poses(300)
    table.set_poses(poses, {i: 1e-4 for i in range(300)}, 1000.0)
    assert table.table.rowCount() == 0 and table.summary.text() == "300 used, 0 removed"  # hidden: no rows built
    tabs.setCurrentWidget(table)
    assert table.table.rowCount() == 300 and table.table.item(299, 5).text() == "+0.10 mg"
    calls = []
    orig = QtWidgets.QTableWidgetItem.setText
    monkeypatch.setattr(QtWidgets.QTableWidgetItem, "setText", lambda item, text: (calls.append(text), orig(item, text)))
    table.set_poses(poses, {i: 2e-4 for i in range(300)}, 1000.0)  # a re-solve: new residuals only
    assert len(calls) == 300 and set(calls) == {"+0.20 mg"}


def test_the_live_plot_shades_only_the_rests_inside_its_window_of_a_long_session(qtbot):
    from app.gui.live_plot import LivePlot
    from app.model.acquisition import LatestSamples
    from devices.samples import Samples

    plot = LivePlot(window_s=10.0)
    qtbot.addWidget(plot)
    plot.rate_hz = 100.0
    t = np.arange(0, 30, 0.01)
    acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.ones_like(t)])

    class Stream:  # the device layer's latest-samples view of a stream that received t
        samples = len(t)

        def latest(self, n):
            return Samples(t[-n:], acc[-n:], np.full(n, np.nan), "g", None)

    rests = [(float(a), float(a) + 1.0) for a in np.arange(-2000.0, 29.0, 3.0)]  # 677 rests, 4 in view
    plot.refresh(LatestSamples(Stream()), rests)
    shown = plot.plot.spans()
    in_view = [(a, b) for a, b in rests if b - t[-1] >= -12.5]
    assert [tuple(round(v, 6) for v in r) for r in shown] == \
        [(round(a - t[-1], 6), round(b - t[-1], 6)) for a, b in in_view]
