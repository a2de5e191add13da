"""The session model without Qt: one board, one session; results tied to their exact rests."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from app.model.session import (
    CURRENT_FAILED,
    CURRENT_PASSED,
    NO_RESULT,
    OUT_OF_DATE,
    Session,
    board_id_problem,
    enough,
    pose_feedback,
    pose_key,
    reconnect_decision,
    refusal_text,
    reported_board_id,
    vectors_in_words,
)
from calib_engine.poses import poses_from_means
from calib_engine.quality import Gates


def _poses(n=6):
    d = np.random.default_rng(1).normal(size=(n, 3))
    return poses_from_means(d / np.linalg.norm(d, axis=1, keepdims=True))


def _outcome(passed=True):
    cal = SimpleNamespace(passed=passed)
    return SimpleNamespace(ok=True, calibration=cal)


def test_the_session_model_imports_no_qt():
    code = "import sys, app.model.session; print(any(m.startswith(('PySide6', 'pyqtgraph')) for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_a_result_goes_out_of_date_the_moment_a_rest_is_added():
    s = Session("B1", poses=_poses())
    assert s.take_result([_outcome()], s.key, ["gnls"])
    assert s.state == CURRENT_PASSED and s.current_calibration is not None
    s.add_poses(_poses(1))
    assert s.state == OUT_OF_DATE and s.current_calibration is None and s.current_outcomes == []


def test_removing_a_rest_and_putting_it_back_restores_the_same_pose_key():
    s = Session("B1", poses=_poses())
    key = s.key
    s.set_enabled(2, False)
    assert s.key != key
    s.set_enabled(2, True)
    assert s.key == key


def test_a_solve_that_finished_after_the_rests_changed_is_out_of_date():
    s = Session("B1", poses=_poses())
    started = s.key
    s.set_enabled(0, False)
    assert not s.take_result([_outcome()], started, ["gnls"])
    assert s.state == OUT_OF_DATE


def test_export_permission_current_passed_yes_failed_only_anyway_and_tagged_out_of_date_never():
    s = Session("B1", poses=_poses())
    assert s.export_permission() == (False, "solve first: nothing to export yet")
    s.take_result([_outcome(True)], s.key, ["gnls"])
    assert s.export_permission() == (True, "")
    s.take_result([_outcome(False)], s.key, ["gnls"])
    assert s.state == CURRENT_FAILED
    assert not s.export_permission()[0] and s.export_permission(anyway=True) == (True, "FAILED")
    s.set_enabled(0, False)
    assert not s.export_permission(anyway=True)[0]


def test_unexported_work_is_said_until_the_current_result_is_exported():
    s = Session("B1")
    assert s.unexported_work is None
    s.add_poses(_poses())
    assert "6 rests" in s.unexported_work
    s.take_result([_outcome()], s.key, ["gnls"])
    s.mark_exported()
    assert s.unexported_work is None
    s.add_poses(_poses(1))
    assert "out-of-date" in s.unexported_work


@pytest.mark.parametrize("text", ["serial:/dev/pts/0", "/dev/ttyUSB0", "sim://", "a b", "", "x" * 65, "-lead"])
def test_a_port_or_url_is_not_a_board_id(text):
    assert board_id_problem(text)


def test_a_serial_number_or_asset_tag_is_a_board_id():
    assert board_id_problem("SN-000123_b.7") is None


def test_the_board_id_a_usb_board_reports_is_its_serial_number():
    assert reported_board_id({"usb": "2341:8036 serial 75735303/A"}) == "75735303-A"
    assert reported_board_id({"device": "simulated"}) is None


def test_reconnecting_asks_same_board_only_when_the_id_is_a_guess():
    s = Session("B1", port="serial:///dev/ttyUSB0", poses=_poses())
    assert reconnect_decision(None, "serial:///dev/ttyUSB0", "B1", False) == "new"
    assert reconnect_decision(s, "serial:///dev/ttyUSB0", "B1", False) == "ask"
    assert reconnect_decision(s, "serial:///dev/ttyUSB0", "B2", False) == "new"
    s.board_reported = True
    assert reconnect_decision(s, "serial:///dev/ttyUSB1", "B1", True) == "resume"
    assert reconnect_decision(s, "serial:///dev/ttyUSB0", "B1", False) == "new"  # it reported its id before
    s.board_reported, s.origin = False, "recovered"
    assert reconnect_decision(s, "serial:///dev/ttyUSB0", "B1", False) == "ask"  # a file's id is a guess too


def test_enough_needs_every_predicted_sigma_below_its_gate_and_enough_directions():
    g = lambda worst: SimpleNamespace(identifiable=True, worst=worst)  # noqa: E731
    gates = Gates()
    good = {"scale": g(0.05), "cross-axis": g(0.05), "bias": g(1.0)}
    assert enough(good, 12, gates).reached
    assert not enough(good, 11, gates).reached
    assert "bias" in enough({**good, "bias": g(6.0)}, 14, gates).text
    assert not enough({**good, "scale": SimpleNamespace(identifiable=False, worst=np.inf)}, 14, gates).reached


def test_a_raw_vector_in_a_refusal_is_said_in_words_and_the_advice_is_the_next_pose():
    text = refusal_text("nothing is known along (+0.58, -0.58, +0.58)", "X up")
    assert "(+0.58" not in text and "Next pose: X up" in text
    assert vectors_in_words("along (+1.00, +0.00, +0.00)") != "along (+1.00, +0.00, +0.00)"


def test_pose_feedback_says_how_far_to_turn_then_how_long_to_hold_then_captured():
    z, x = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    assert pose_feedback(z, x, None, 1.2, None) == "90° away from the next pose: turn towards the ★"
    assert pose_feedback(x, x, 0.4, 1.2, None) == "hold still: 0.8 s more"
    assert pose_feedback(x, x, 0.4, 1.2, 7).startswith("pose 7 captured")


def test_the_pose_key_covers_units():
    p = _poses()
    assert pose_key(p, "g") != pose_key(p, "m/s^2")


def test_no_result_until_solved():
    assert Session("B1").state == NO_RESULT
