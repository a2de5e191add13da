"""The real window driven by pytest-qt: connect, collect rests on the simulated board's tour,
solve with each solver, export, replay a session, and the never-crash behaviours around them."""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402

from app.model import session_store  # noqa: E402
from app.model.backend import Backend  # noqa: E402
from app.gui.main_window import default_window  # noqa: E402
from app.gui.settings import Settings  # noqa: E402
from calib_engine.pipeline import CalibrateOptions, detect  # noqa: E402
from calib_engine.sessions.reader import read_session
from calib_engine.sessions.writer import write_session  # noqa: E402
from calib_engine.sim.simulate import simulate_recording  # noqa: E402

pytestmark = pytest.mark.gui

# Fast and sped up: 200 Hz x10 with 1.2 s rests is about four rests per wall-clock second.
FAST_SIM = "sim://?seed=1&rate=200&speed=10&rest=1.2"


@pytest.fixture(autouse=True)
def no_dangling_threads(qtbot):
    """Fail a test that leaves a QThread, a pool worker or a reader thread running."""
    started: list[QtCore.QThread] = []
    original = QtCore.QThread.start

    def tracking_start(self, *a):
        started.append(self)
        return original(self, *a)

    QtCore.QThread.start = tracking_start
    before = set(threading.enumerate())
    try:
        yield
    finally:
        QtCore.QThread.start = original
    assert QtCore.QThreadPool.globalInstance().waitForDone(5000)
    running = [t for t in started if t.isRunning()]
    assert not running, f"QThreads left running: {running}"
    leftover = [t for t in threading.enumerate() if t not in before and t.is_alive()
                and t.name.startswith(("accelcal", "SampleStream", "SessionWriter"))]
    for t in leftover:
        t.join(2.0)
    leftover = [t for t in leftover if t.is_alive()]
    assert not leftover, f"threads left running: {leftover}"


@pytest.fixture
def settings(tmp_path):
    return Settings(QtCore.QSettings(str(tmp_path / "settings.ini"), QtCore.QSettings.IniFormat))


@pytest.fixture
def window(qtbot, tmp_path, settings):
    w = default_window(Backend(sessions_dir=tmp_path / "sessions"), settings, allow_gl=False)
    w.ask_on_close = False  # the close guard has its own tests; here closing must not wait for a dialog
    qtbot.addWidget(w)
    w.show()
    yield w
    w.close()


def solve_and_wait(qtbot, window, method: str, timeout: int = 60000):
    window.solve_panel.set_method(method)
    window.solve()
    qtbot.waitUntil(lambda: not window.controller.solving, timeout=timeout)
    return window.controller.outcomes


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    """A recorded session of 20 well-spread rests (what `accelcal record` would have written)."""
    rec, _truth = simulate_recording(rate_hz=100.0, rest_s=(2.0, 3.0), motion_s=(1.0, 1.5), seed=4, n_poses=20)
    path = tmp_path_factory.mktemp("sessions") / "recorded.csv"
    write_session(path, rec)
    return path


@pytest.fixture
def loaded(window, session_file):
    """The window holding the rests of ``session_file`` (no streaming needed)."""
    rec = read_session(session_file)
    poses = detect(rec, CalibrateOptions()).poses
    window.controller.load_poses(poses, rec.units, rec.lsb_per_g, rec.gravity)
    return window


def test_connecting_to_the_simulated_board_streams_and_plots(qtbot, window):
    assert window.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: window.plot.frames_drawn > 3, timeout=60000)
    c = window.controller
    assert c.connection.acquisition.stats.samples > 0
    assert window.device_panel.connect_button.text() == "Disconnect"
    qtbot.waitUntil(lambda: "Hz" in window.status_label.text(), timeout=60000)
    assert "lines rejected" in window.status_label.text()


def test_automatic_tour_collects_rests_until_the_gates_pass_with_every_solver(qtbot, window):
    assert window.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: len(window.controller.poses) >= 18, timeout=60000)
    window.controller.disconnect_device()
    window.tabs.setCurrentWidget(window.poses_table)  # the table fills its rows when its tab is shown
    assert window.poses_table.table.rowCount() == len(window.controller.poses)
    assert window.controller.coverage.score > 0.8
    for method in ("gn", "lm", "gnls"):
        outcomes = solve_and_wait(qtbot, window, method)
        assert [o.method for o in outcomes] == [method]
        assert outcomes[0].ok, outcomes[0].error
        assert outcomes[0].calibration.passed, outcomes[0].calibration.quality["checks"]
        assert "GATES PASSED" in window.solve_panel.verdict.text()
        assert len(outcomes[0].history) >= 2


def test_compare_shows_the_three_solvers_side_by_side(qtbot, loaded):
    loaded.compare()
    qtbot.waitUntil(lambda: not loaded.controller.solving, timeout=60000)
    assert [o.method for o in loaded.controller.outcomes] == ["gnls", "lm", "gn"]
    table = loaded.solve_panel.params
    assert table.columnCount() == 3
    assert all("±" in table.item(0, c).text() for c in range(3))


def test_export_writes_json_and_c_header_and_remembers_the_folder(qtbot, loaded, tmp_path, settings):
    solve_and_wait(qtbot, loaded, "gnls")
    panel = loaded.export_panel
    out = tmp_path / "exports"
    panel.folder.setText(str(out))
    for name, box in panel.boxes.items():
        box.setChecked(name in ("json", "header"))
    results = panel.export_selected()
    assert sorted(r.format for r in results) == ["header", "json"]
    from calib_engine.calibration.result import Calibration

    cal = Calibration.load(next(out.glob("*.json")))
    np.testing.assert_allclose(cal.matrix, loaded.controller.best_calibration().matrix)
    header = next(out.glob("*.h")).read_text()
    assert "#ifndef" in header or "#pragma once" in header
    assert settings.folder("export") == str(out)


def test_replayed_session_gives_the_same_calibration_as_accelcal_calibrate(qtbot, window, session_file, tmp_path):
    from app.cli.commands import main
    from calib_engine.calibration.result import Calibration

    assert window.replay_session(str(session_file), 0.0)
    qtbot.waitUntil(lambda: window.controller.recording is not None, timeout=60000)
    outcomes = solve_and_wait(qtbot, window, "gnls")
    # the window's detector follows the noise of the first rest: the command's --noise-profile measure
    assert main(["calibrate", str(session_file), "--noise-profile", "measure", "--out", str(tmp_path / "c.json")]) == 0
    expected = Calibration.load(tmp_path / "c.json")
    got = outcomes[0].calibration
    np.testing.assert_array_equal(got.matrix, expected.matrix)
    np.testing.assert_array_equal(got.offset, expected.offset)
    assert got.quality["pass"] == expected.quality["pass"]


def test_a_removed_pose_is_left_out_of_the_fit_and_can_be_restored(qtbot, loaded):
    n = len(loaded.controller.poses)
    loaded.controller.set_pose_enabled(0, False)
    outcome = solve_and_wait(qtbot, loaded, "gnls")[0]
    assert outcome.pose_index == list(range(1, n))
    loaded.tabs.setCurrentWidget(loaded.poses_table)
    assert loaded.poses_table.table.item(0, 6).text() == "removed"
    loaded.controller.set_pose_enabled(0, True)
    outcome = solve_and_wait(qtbot, loaded, "gnls")[0]
    assert outcome.pose_index == list(range(n))


def test_too_few_rests_give_a_reason_not_a_traceback(qtbot, window, session_file):
    rec = read_session(session_file)
    poses = detect(rec, CalibrateOptions()).poses[:4]
    window.controller.load_poses(poses, rec.units)
    outcome = solve_and_wait(qtbot, window, "gnls")[0]
    assert not outcome.ok and outcome.error
    text = window.messages.label.text()
    assert window.messages.isVisible() and "Could not calibrate" in text
    assert "Traceback" not in text and "Traceback" not in window.solve_panel.gates.item(0).text()


def test_every_connection_autosaves_its_session(qtbot, window):
    assert window.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: window.controller.connection.acquisition.stats.samples > 500, timeout=60000)
    path = window.controller.connection.session_path
    window.controller.disconnect_device()
    assert session_store.crashed_sessions(window.controller.backend.sessions_dir) == []
    rec = read_session(path)
    assert len(rec) == window.controller.live_view.total


def test_arrow_keys_turn_the_simulated_board(qtbot, window):
    assert window.connect_device(FAST_SIM, {"units": "g"})
    qtbot.waitUntil(lambda: window.controller.cursor_direction() is not None, timeout=60000)
    board = window.controller.sim_board()
    before = board.board.true_direction
    for _ in range(4):
        window.turn_actions[0].trigger()  # the Left-arrow action
    assert not board.tour and not window.coverage.tour_box.isChecked()
    qtbot.waitUntil(lambda: np.degrees(np.arccos(np.clip(board.board.true_direction @ before, -1, 1))) > 30,
                    timeout=60000)
    assert window.turn_actions[0].shortcut().toString() == "Left"


def test_device_options_are_remembered_per_device(qtbot, window, tmp_path, settings):
    window.device_panel.set_options({"baud": 9600, "format": "csv", "units": "counts", "lsb_per_g": 8192})
    assert window.connect_device(FAST_SIM, window.device_panel.options())
    window.controller.disconnect_device()
    again = default_window(Backend(sessions_dir=tmp_path / "sessions"), settings, allow_gl=False)
    qtbot.addWidget(again)
    assert again.device_panel.url() == FAST_SIM
    assert again.device_panel.options() == {"baud": 9600, "format": "csv", "units": "counts", "lsb_per_g": 8192.0}
    again.close()


def test_a_session_left_open_by_a_crash_is_offered_for_recovery(qtbot, window, session_file, monkeypatch):
    folder = window.controller.backend.sessions_dir
    folder.mkdir(parents=True, exist_ok=True)
    crashed = folder / "session-crashed.csv"
    crashed.write_bytes(session_file.read_bytes())
    (folder / "session-crashed.csv.open").write_text('{"pid": 999999999, "session": "x"}\n')
    assert session_store.crashed_sessions(folder) == [crashed]
    monkeypatch.setattr(QtWidgets.QMessageBox, "exec", lambda self: QtWidgets.QMessageBox.Open)
    assert window.offer_recovery()
    qtbot.waitUntil(lambda: window.controller.recording is not None, timeout=60000)
    assert len(window.controller.poses) >= 12
    assert session_store.crashed_sessions(folder) == []


def test_a_device_that_cannot_be_opened_is_a_message_not_a_crash(qtbot, window, tmp_path):
    assert not window.connect_device(f"serial://{tmp_path}/no-such-port", window.device_panel.options())
    assert not window.controller.connected
    assert window.messages.isVisible() and "Could not" in window.messages.label.text()
    assert "Traceback" not in window.messages.label.text()


def test_a_paused_plot_freezes_on_the_whole_ring_for_scrolling(qtbot, window):
    assert window.connect_device(FAST_SIM, {"units": "g"})
    ring = window.controller.live_view
    qtbot.waitUntil(lambda: ring.total > 2000, timeout=60000)
    drawn = window.plot.frames_drawn
    window.plot.set_paused(True)
    qtbot.waitUntil(lambda: window.plot.frames_drawn > drawn, timeout=60000)  # the one paused draw: the whole ring
    frozen = window.plot.plot.data(0)[0].copy()
    drawn, total = window.plot.frames_drawn, ring.total
    qtbot.waitUntil(lambda: ring.total > total + 2000, timeout=60000)  # 10 s more of board time, redraw ticks between
    assert window.plot.frames_drawn == drawn  # nothing redrawn while paused
    np.testing.assert_array_equal(window.plot.plot.data(0)[0], frozen)
    assert frozen[0] < -window.plot.window_s  # the whole ring is there to scroll back to
    assert window.plot.plot.mouse_enabled  # pan and zoom back in time with the mouse
    window.plot.set_paused(False)
    qtbot.waitUntil(lambda: window.plot.frames_drawn > drawn, timeout=60000)


def test_the_device_layers_simulated_board_streams_and_can_be_turned(qtbot, window):
    assert window.connect_device("sim://?seed=2&rate=500", window.device_panel.options())
    c = window.controller
    qtbot.waitUntil(lambda: c.connection.acquisition.stats.samples > 300, timeout=60000)
    assert type(c.connection.stream).__name__ == "DeviceStream"  # devices.stream.SampleStream underneath
    assert c.sim_board() is not None and c.point_board(np.array([0.0, 0.0, -1.0]))
    qtbot.waitUntil(lambda: c.cursor_direction() is not None and c.cursor_direction()[2] < -0.9, timeout=60000)
    qtbot.waitUntil(lambda: " Hz" in c.status_text(), timeout=60000)


def test_save_to_history_stores_the_calibration_under_its_board_id(qtbot, window, tmp_path):
    window.controller.backend.history_root = tmp_path / "history"
    mute = FAST_SIM + "&protocol=0"  # a board that reports no id of its own: the typed one names it
    window.device_panel.set_url(mute)
    window.device_panel.set_board_id("B-0042")
    assert window.connect_device(mute, {"units": "g"})
    qtbot.waitUntil(lambda: len(window.controller.poses) >= 14, timeout=60000)
    window.controller.disconnect_device()
    assert solve_and_wait(qtbot, window, "gnls")[0].ok
    window.export_panel.history_button.click()
    from calib_engine.production.store import open_store

    saved = open_store(tmp_path / "history").entries("B-0042")  # the record store in that folder
    assert len(saved) == 1 and "Saved to the device history" in window.messages.label.text()
    assert saved[0].load().device["id"] == "B-0042"  # the board, not its port


def test_a_serial_board_detected_as_m_s2_records_plots_and_solves_in_m_s2(qtbot, window):
    """Units come from the parser's detection at the first batch, not from a guess at connect."""
    from devices.virtual_port import VirtualSerialPort

    rec, _truth = simulate_recording(rate_hz=100.0, rest_s=(2.0, 3.0), motion_s=(1.0, 1.5), seed=5, n_poses=12,
                                     units="m/s^2")
    data = b"t,ax,ay,az\n" + b"".join(b"%.4f,%.5f,%.5f,%.5f\n" % (t, *a) for t, a in zip(rec.t, rec.acc))
    port = VirtualSerialPort(None).open()

    def feed():
        while not port.reader_connected() and port.master is not None:
            threading.Event().wait(0.01)
        port.write_raw(data)

    feeder = threading.Thread(target=feed, name="test-feeder", daemon=True)
    feeder.start()
    try:
        assert window.connect_device(port.path, {}, board_id="MS2-1")  # a board that reports no id
        c = window.controller
        qtbot.waitUntil(lambda: len(c.poses) >= 8, timeout=60000)
        assert c.connection.units == "m/s^2"
        assert window.plot._units == "m/s^2"
        path = c.connection.session_path
        c.disconnect_device()
    finally:
        port.stop()
        feeder.join(2)
    saved = read_session(path)
    assert saved.units == "m/s^2"
    assert np.median(np.linalg.norm(saved.acc, axis=1)) > 9
    outcomes = solve_and_wait(qtbot, window, "gnls")
    assert outcomes[0].ok, outcomes[0].error
    assert outcomes[0].calibration.input_units == "m/s^2"


def test_a_solve_started_before_new_poses_arrived_is_dropped_not_shown(qtbot, loaded, session_file):
    c = loaded.controller
    real_solve, release = c.backend.solve, threading.Event()

    def slow_solve(*a, **kw):
        release.wait(10)
        return real_solve(*a, **kw)

    c.backend.solve = slow_solve
    loaded.solve_panel.set_method("gnls")
    loaded.solve()
    assert c.solving
    rec = read_session(session_file)
    c.load_poses(detect(rec, CalibrateOptions()).poses[:5], rec.units, rec.lsb_per_g, rec.gravity)  # another session
    release.set()
    qtbot.waitUntil(lambda: not c.solving, timeout=60000)
    assert c.outcomes == []
    assert "GATES PASSED" not in loaded.solve_panel.verdict.text()
    assert loaded.solve_panel.solve_button.isEnabled()


def test_residual_bars_are_numbered_by_their_pose_and_gates_read_as_the_engine_displays(qtbot, loaded):
    n = len(loaded.controller.poses)
    loaded.controller.set_pose_enabled(2, False)
    outcome = solve_and_wait(qtbot, loaded, "gnls")[0]
    bars = [i for i in loaded.solve_panel.residual_plot.getPlotItem().items if hasattr(i, "opts") and "x" in i.opts]
    x = np.asarray(bars[0].opts["x"], float)
    np.testing.assert_allclose(x, [i + 1 for i in range(n) if i != 2])  # pose 3 was removed: no bar 3
    checks = outcome.calibration.quality["checks"]
    shown = [loaded.solve_panel.gates.item(i).text() for i in range(loaded.solve_panel.gates.count())]
    from app.gui.solve_panel import GATE_WORDS, format_gate

    for check in (c for c in checks if c["pass"]):  # gates in words, each with its value and unit
        assert f"✔ {GATE_WORDS[check['name']]}: {format_gate(check)}" in shown
        assert check["unit"] in format_gate(check)


def test_a_solve_error_is_shown_as_plain_text_not_escaped_markup(qtbot, window, session_file):
    rec = read_session(session_file)
    window.controller.load_poses(detect(rec, CalibrateOptions()).poses[:3], rec.units, rec.lsb_per_g, rec.gravity)
    solve_and_wait(qtbot, window, "gnls")
    window.solve_panel.show_outcomes([type(o)(**{**o.__dict__, "error": "condition > 1e6 & <limit>"})
                                      for o in window.controller.outcomes])
    assert window.solve_panel.status.text() == "condition > 1e6 & <limit>"


def test_gravity_directions_of_an_unsigned_adc_are_centred_before_normalising(qtbot, window):
    from calib_engine.poses import poses_from_means

    truth = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    means = 32768.0 + 16384.0 * truth  # a 16-bit unsigned ADC: zero g reads mid-scale
    window.controller.load_poses(poses_from_means(means), "counts", None)
    np.testing.assert_allclose(window.controller.directions(), truth, atol=1e-12)
    from app.gui.poses_table import describe_direction

    window.tabs.setCurrentWidget(window.poses_table)
    shown = [window.poses_table.table.item(r, 4).text() for r in range(len(truth))]
    assert shown == [describe_direction(d) for d in truth]


def test_the_status_shows_the_boards_own_rate_and_still_only_while_connected(qtbot, window):
    assert window.connect_device(FAST_SIM, {"units": "g"})  # 200 Hz board, sped up x10
    c = window.controller
    qtbot.waitUntil(lambda: c.connection.acquisition.rate_hz is not None, timeout=60000)
    qtbot.waitUntil(lambda: " Hz" in c.status_text() and "arriving" in c.status_text(), timeout=60000)
    assert "200 Hz (arriving x" in c.status_text()
    qtbot.waitUntil(lambda: window.coverage.still.text() != "", timeout=60000)
    c.disconnect_device()
    assert window.coverage.still.text() == ""


def test_the_end_of_a_replay_rereads_the_file_off_the_gui_thread(qtbot, window, session_file, monkeypatch):
    import threading

    seen = {}
    real = window.controller.backend.offline_poses

    def spy(path):
        seen["thread"] = threading.current_thread()
        return real(path)

    monkeypatch.setattr(window.controller.backend, "offline_poses", spy)
    assert window.replay_session(str(session_file), 0.0)
    qtbot.waitUntil(lambda: window.controller.recording is not None, timeout=60000)
    assert seen["thread"] is not threading.main_thread()


def test_send_to_board_writes_the_calibration_and_the_board_echoes_it_exactly(qtbot, window):
    """The export tab's "Send to board" runs accelcal write's code on the open port."""
    assert window.connect_device(FAST_SIM, {"units": "g"})
    c = window.controller
    qtbot.waitUntil(lambda: len(c.poses) >= 14, timeout=60000)
    # No new rests from here: while they keep coming each solve is out of date when it ends (on a
    # loaded machine a solve takes longer than the sped-up board takes to bring the next rest).
    c.set_tour(False)
    window.solve_panel.set_method("gnls")
    window.solve()
    qtbot.waitUntil(lambda: c.best_calibration() is not None, timeout=120000)  # the event: a current result
    assert c.outcomes[0].ok
    board = window.controller.connection.stream.tap.inner.board  # the simulated board behind the port
    assert window.export_panel.board_button.isEnabled()
    sent = window._export_calibration()  # what is current when the button is pressed
    window.export_panel.board_button.click()
    qtbot.waitUntil(lambda: "holds the calibration" in window.messages.label.text()
                    or "Not written" in window.messages.label.text(), timeout=60000)
    assert "echoed exactly" in window.messages.label.text()
    assert board.cal.stored is not None and np.allclose(board.cal.stored[0], sent.matrix, rtol=1e-6)
