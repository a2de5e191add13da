"""The jig view: four simulated boards turned together on one fixture, each its own session."""

import json

import numpy as np
import pytest

# the offscreen platform plugin says it cannot propagate size hints (a word-wrapped table cell
# asking for more height): a limit of the plugin, not of the window
pytestmark = [pytest.mark.gui, pytest.mark.qt_log_ignore("does not support propagateSizeHints")]

URLS = [f"sim://?seed={i}&part={i}&tour=0&rate=100&speed=20" for i in range(1, 5)]


@pytest.fixture
def jig_window(qtbot, tmp_path):
    from app.gui.backend import Backend
    from app.gui.jig_window import JigTour, JigWindow
    from app.jig_model import Jig

    # k = 4: these tests check the flow, not the statistics (at k = 3 one rest in 370 fails by chance)
    jig = Jig(URLS, Backend(sessions_dir=tmp_path / "sessions"), verify_k=4.0)
    jig.open_all()
    window = JigWindow(jig, export_dir=str(tmp_path))
    qtbot.addWidget(window)
    window.tour = JigTour(jig, dwell_ms=180, parent=window)  # 3.6 s of board time per orientation
    enough = []
    window.tour.enough.connect(lambda: enough.append(True))
    window.show()
    qtbot.waitUntil(lambda: bool(enough), timeout=60000)
    yield window
    window.close()


def solve_all(qtbot, window):
    window.solve_all()
    qtbot.waitUntil(lambda: not window.busy, timeout=30000)


def test_each_board_is_known_by_the_id_it_reports_not_by_its_port(jig_window):
    ids = [b.session.board_id for b in jig_window.jig.boards]
    assert ids == [f"SIM-mpu6050-{i}-{i}" for i in range(1, 5)]


def test_the_tour_stops_when_every_board_has_enough_for_its_target_accuracy(jig_window):
    for b in jig_window.jig.boards:
        assert jig_window.jig.enough(b).reached, jig_window.jig.enough(b).text


def test_solve_all_gives_every_board_its_own_passed_calibration(qtbot, jig_window):
    solve_all(qtbot, jig_window)
    cals = [b.session.current_calibration for b in jig_window.jig.boards]
    assert all(c is not None and c.passed for c in cals)
    assert all(jig_window.table.item(i, 4).text().startswith("PASSED") for i in range(4))
    # four parts, four calibrations: each board's own errors, not one result copied
    assert min(np.abs(cals[0].matrix - c.matrix).max() for c in cals[1:]) > 1e-3


def test_solving_ends_collecting_so_the_result_stays_that_of_the_rests_shown(qtbot, jig_window):
    solve_all(qtbot, jig_window)
    before = [b.session.key for b in jig_window.jig.boards]
    for d in jig_window.tour.opening[:3]:  # the fixture turned to new rests after the solve
        jig_window.tour._point(d)
        qtbot.wait(250)
    assert [b.session.key for b in jig_window.jig.boards] == before
    assert all(jig_window.table.item(i, 4).text().startswith("PASSED") for i in range(4))


def test_a_board_whose_rests_changed_after_the_solve_is_out_of_date(qtbot, jig_window):
    solve_all(qtbot, jig_window)
    b = jig_window.jig.boards[2]
    b.session.set_enabled(0, False)
    jig_window.refresh()
    assert jig_window.table.item(2, 4).text() == "out of date: Solve"
    assert not jig_window.buttons[2]["Export"].isEnabled()


def test_export_writes_json_and_header_named_by_the_board_id(qtbot, jig_window, tmp_path):
    solve_all(qtbot, jig_window)
    paths = jig_window.export_board(jig_window.jig.boards[1])
    assert [p.rsplit("/", 1)[1] for p in paths] == ["SIM-mpu6050-2-2.json", "SIM-mpu6050-2-2.h"]
    assert json.loads((tmp_path / "SIM-mpu6050-2-2.json").read_text())["device"]["id"] == "SIM-mpu6050-2-2"


def test_write_then_verify_one_board_passes_on_its_own_corrected_output(qtbot, jig_window):
    solve_all(qtbot, jig_window)
    w = jig_window
    w.act(0, "Write")
    qtbot.waitUntil(lambda: not w.busy, timeout=20000)
    assert w.jig.boards[0].written, w.message.text()
    w.act(0, "Verify")
    qtbot.waitUntil(lambda: not w.busy, timeout=60000)
    v = w.jig.boards[0].session.verification
    assert v is not None and v.passed and len(v.checks) == 4, w.message.text()
    assert "verify passed" in w.table.item(0, 4).text()
    assert w.jig.boards[1].session.verification is None  # the others were not verified
