"""`accelcal record` on a real board: samples arrive, in g or counts, and the file reads back."""

from app.cli.commands import main
from calib_engine.sessions.reader import read_session


def test_a_few_seconds_of_a_real_board_record_and_read_back(real_board, tmp_path):
    out = tmp_path / "board.csv"
    assert main(["record", real_board.url, "--out", str(out), "--duration", "3"]) == 0
    rec = read_session(out)
    assert len(rec) > 10 and rec.acc.shape[1] == 3
    assert rec.metadata["url"].startswith("serial://")
