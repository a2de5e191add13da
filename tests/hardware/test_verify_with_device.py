"""`accelcal verify` on a real board holding its calibration: new rests within the prediction.

The calibration given with --hw-cal (the board's own) is written first, so the board holds
exactly it whatever ran before; turn the board through a few orientations while it runs (the
command says when to turn).
"""

from app.cli.commands import main


def test_new_rests_of_the_corrected_board_pass_its_calibrations_prediction(real_board, board_cal):
    assert main(["write", real_board.url, str(board_cal)]) == 0
    assert main(["verify", real_board.url, "--cal", str(board_cal)]) == 0
