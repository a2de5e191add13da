"""`accelcal verify` on a real board holding its calibration: new rests within the prediction.

Turn the board through a few orientations while it runs (the command says when to turn).
"""

from app.cli.commands import main


def test_new_rests_of_the_corrected_board_pass_its_calibrations_prediction(real_board, board_cal):
    assert main(["verify", real_board.url, "--cal", str(board_cal)]) == 0
