"""The window paints before the heavy imports: the device layer, the simulator and scipy.signal
load only after the first frame is on screen (first paint of `accelcal gui --demo`), and the live
signal is on screen before pyqtgraph has loaded; the plots that need it follow."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[3]
HEAVY = ("scipy.signal", "calib_engine.sim.live_board", "calib_engine.sim.render", "app.model.device_source",
         "pyqtgraph")
# what the demo loads after its first paint (scipy.signal never: the simulator filters short series itself)
LATER = set(HEAVY) - {"scipy.signal"}


def run_python(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path),
           "ACCELCAL_SESSIONS_DIR": str(tmp_path / "sessions")}
    return subprocess.run([sys.executable, "-c", code], cwd=PROJECT, capture_output=True, text=True, timeout=180,
                          env=env)


def test_importing_the_main_window_does_not_import_scipy_signal_or_the_simulator(tmp_path):
    proc = run_python("import json, sys; import app.gui.main_window, app.gui.app\n"
                      f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []


@pytest.mark.gui
def test_the_demo_window_paints_before_the_simulated_board_is_imported_and_then_connects(tmp_path):
    code = f"""
import json, sys
from app.gui import first_paint
seen = {{}}
def probe(window, *args, **kwargs):
    def report(seconds):
        seen['seconds'] = seconds
        seen['loaded_at_paint'] = [m for m in {list(HEAVY)!r} if m in sys.modules]
    return first_paint.FirstPaintProbe(window, report=report)
first_paint.install_from_env = probe
from PySide6 import QtCore
from app.gui.app import application
app = application()
import time
deadline = time.monotonic() + 90  # only a hung connection reaches it; a loaded machine just takes longer
def check():
    wins = [x for x in app.topLevelWidgets() if x.inherits('QMainWindow')]
    if not wins or not (wins[0].controller.connected and wins[0].plots_built or time.monotonic() > deadline):
        QtCore.QTimer.singleShot(50, check)  # wait on the event (connected), not on a fixed time
        return
    w = wins[0]
    seen['connected'] = w.controller.connected
    seen['map'] = w.coverage.map is not None and w.solve_panel.residual_plot is not None
    seen['loaded_later'] = [m for m in {list(HEAVY)!r} if m in sys.modules]
    w.ask_on_close = False
    w.close()
    app.exit(0)
QtCore.QTimer.singleShot(50, check)
from app.cli.commands import main
main(['gui', '--demo', '--no-gl'])
print(json.dumps(seen))
"""
    proc = run_python(code, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen["seconds"] > 0
    assert seen["loaded_at_paint"] == []
    assert seen["connected"] is True and seen["map"] is True
    assert set(seen["loaded_later"]) == LATER


@pytest.mark.gui
def test_the_live_signal_is_on_screen_before_pyqtgraph_is_imported(tmp_path):
    code = """
import json, sys
from app.gui import first_paint
seen = {}
def probe(window, live_plot=None, has_samples=None, **kwargs):
    def report(what, seconds):
        seen[what] = 'pyqtgraph' in sys.modules
        if what == 'interactive':
            window.ask_on_close = False
            window.close()
            sys.modules['PySide6.QtCore'].QCoreApplication.exit(0)
    return first_paint.StartupProbe(window, live_plot, has_samples, report=report)
first_paint.install_from_env = probe
from app.cli.commands import main
main(['gui', '--demo', '--no-gl'])
print(json.dumps(seen))
"""
    proc = run_python(code, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen["first paint"] is False and seen["first live sample"] is False


@pytest.mark.gui
def test_a_deferred_start_runs_once_after_the_first_paint(qtbot):
    from PySide6 import QtWidgets

    from app.gui.first_paint import after_first_paint

    w = QtWidgets.QWidget()
    qtbot.addWidget(w)
    calls = []
    after_first_paint(w, lambda: calls.append(1), fallback_ms=60000)
    QtWidgets.QApplication.processEvents()
    assert calls == []  # not shown: not painted, not started
    w.show()
    qtbot.waitUntil(lambda: calls == [1], timeout=5000)
    w.update()
    qtbot.wait(50)
    assert calls == [1]


@pytest.mark.gui
def test_the_startup_probe_reports_first_paint_then_the_first_live_sample_then_interactive(qtbot):
    from PySide6 import QtWidgets

    from app.gui.first_paint import StartupProbe

    w = QtWidgets.QWidget()
    plot = QtWidgets.QLabel("no samples", w)
    qtbot.addWidget(w)
    seen = []
    samples = []
    StartupProbe(w, plot, lambda: bool(samples), report=lambda what, s: seen.append((what, s)))
    w.show()
    qtbot.waitUntil(lambda: [what for what, _ in seen] == ["first paint"], timeout=5000)
    qtbot.wait(50)
    assert [what for what, _ in seen] == ["first paint"]  # no samples on screen: neither live nor interactive
    samples.append(1)
    plot.setText("samples")  # the plot repaints with samples
    qtbot.waitUntil(lambda: len(seen) == 3, timeout=10000)
    assert [what for what, _ in seen] == ["first paint", "first live sample", "interactive"]
    paint, live, interactive = (s for _, s in seen)
    assert paint <= live and paint <= interactive


@pytest.mark.gui
def test_the_startup_probe_reports_when_the_plots_were_built_and_the_longest_pause_before(qtbot):
    import time as _time

    from PySide6 import QtCore, QtWidgets

    from app.gui.first_paint import StartupProbe

    class Window(QtWidgets.QWidget):
        built = QtCore.Signal()

    w = Window()
    qtbot.addWidget(w)
    seen = {}
    StartupProbe(w, report=lambda what, s: seen.setdefault(what, s), plots_ready=w.built)
    w.show()
    qtbot.waitUntil(lambda: "interactive" in seen, timeout=10000)
    assert "plots built" not in seen  # still waited for
    _time.sleep(0.3)  # the window is away building its plots (a pause of at least this long)
    w.built.emit()
    assert "plots built" in seen and seen["longest pause"] >= 0.3
