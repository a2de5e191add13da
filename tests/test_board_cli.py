"""`accelcal write` and `accelcal verify` against a board in another process on a real tty.

The board is `accelcal sim --pty` (the simulated board speaks the calibration protocol of
devices/firmware/PROTOCOL.md); each test talks to it only through its serial port, as to a real
board.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from calib_engine.calibration import Calibration

PY = [sys.executable, "-m", "app"]
SEED = 3


@pytest.fixture(scope="module")
def board_cal(tmp_path_factory) -> Path:
    """A real calibration of the simulated board (seed 3), from its own stream."""
    out = tmp_path_factory.mktemp("cal") / "cal.json"
    assert main(["calibrate", f"sim://?seed={SEED}&speed=max&rest=2", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """The simulated board on a virtual serial port in its own process, 20x time (one for the
    module: every test writes the calibration it needs first)."""
    link = tmp_path_factory.mktemp("board") / "board"
    sim = subprocess.Popen(PY + ["sim", "--pty", "--seed", str(SEED), "--speed", "20", "--rest", "1.6",
                                 "--link", str(link)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert sim.stdout.readline().strip()
        yield str(link)
    finally:
        sim.terminate()
        sim.wait(timeout=10)


@pytest.fixture
def run(capsys):
    """``accelcal ARGS`` in this process (the board is in its own): (exit status, stdout, stderr)."""
    def call(*args: str):
        code = main(list(args))
        out = capsys.readouterr()
        return subprocess.CompletedProcess(args, code, out.out, out.err)
    return call


def scaled(cal_path: Path, factor: float, tmp_path: Path) -> Path:
    cal = Calibration.load(cal_path)
    cal.matrix = cal.matrix * factor
    out = tmp_path / "wrong.json"
    cal.save(out)
    return out


@pytest.mark.slow
def test_write_echoes_every_number_exactly_and_exits_0(board, board_cal, run):
    proc = run("write", board, str(board_cal))
    assert proc.returncode == 0, proc.stderr
    assert "all 12 numbers echoed exactly" in proc.stdout and "stored" in proc.stdout


@pytest.mark.slow
def test_a_written_calibration_is_still_on_the_board_after_it_resets(board, board_cal, run):
    from devices.board_link import BoardLink, board_numbers
    from devices.board_verify import open_tap
    from devices.calproto import as_float32

    assert run("write", board, str(board_cal)).returncode == 0
    tap = open_tap(board)  # opening the port again resets the board, as an Arduino's does
    try:
        link = BoardLink(tap)
        hello = link.hello()
        held = link.get()
    finally:
        tap.close()
    want = as_float32(*board_numbers(Calibration.load(board_cal), hello))
    assert hello.stored and hello.mode == "RAW"
    assert np.array_equal(held[0], want[0]) and np.array_equal(held[1], want[1])


@pytest.mark.slow
def test_verify_passes_with_the_right_calibration_on_the_board(board, board_cal, tmp_path, run):
    assert run("write", board, str(board_cal)).returncode == 0
    proc = run("verify", board, "--cal", str(board_cal), "--rests", "5", "--duration", "60",
               "--json", str(tmp_path / "v.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "the board's own corrected output" in proc.stdout and "verification PASSED" in proc.stdout
    v = json.loads((tmp_path / "v.json").read_text())
    assert v["passed"] and v["corrected_on"] == "board" and v["holds_calibration"] and len(v["rests"]) == 5


@pytest.mark.slow
def test_verify_fails_with_exit_3_when_the_board_holds_a_2_percent_scale_error(board, board_cal, tmp_path, run):
    wrong = scaled(board_cal, 1.02, tmp_path)
    assert run("write", board, str(wrong)).returncode == 0
    proc = run("verify", board, "--cal", str(wrong), "--rests", "4", "--duration", "60")
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "verification FAILED" in proc.stdout and "FAIL" in proc.stdout


@pytest.mark.slow
def test_verify_on_the_host_applies_the_calibration_to_the_raw_stream(board, board_cal, run):
    proc = run("verify", board, "--cal", str(board_cal), "--rests", "4", "--duration", "60", "--apply-on", "host")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "raw output corrected on this computer" in proc.stdout


@pytest.mark.slow
def test_verify_says_when_the_board_holds_other_numbers_than_the_file(board, board_cal, tmp_path, run):
    assert run("write", board, str(scaled(board_cal, 1.001, tmp_path))).returncode == 0
    proc = run("verify", board, "--cal", str(board_cal), "--rests", "3", "--duration", "60")
    assert "the board holds other numbers than" in proc.stdout


def test_write_to_a_port_that_does_not_exist_exits_1(tmp_path, board_cal, run):
    proc = run("write", str(tmp_path / "no-such-port"), str(board_cal), "--timeout", "0.5")
    assert proc.returncode == 1, proc.stderr


def test_verify_refuses_zero_rests_as_bad_usage(board_cal):
    assert main(["verify", "sim://", "--cal", str(board_cal), "--rests", "0"]) == 2
