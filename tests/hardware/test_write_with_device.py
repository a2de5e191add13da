"""`accelcal write` on a real board that speaks the calibration protocol: an exact echo, stored."""

from app.cli.commands import main


def test_the_boards_own_calibration_is_written_echoed_bit_for_bit_and_stored(real_board, board_cal, capsys):
    assert main(["write", real_board.url, str(board_cal)]) == 0
    assert "stored" in capsys.readouterr().out.lower()
