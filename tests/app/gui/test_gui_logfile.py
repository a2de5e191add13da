"""The GUI keeps tracebacks in a log file and tells the user where it is."""

import logging

import pytest

pytest.importorskip("PySide6")

from app.model.logfile import LOGGER, log_path, start_logging  # noqa: E402
from app.model.outcome import solve_outcome  # noqa: E402


def test_an_engine_bug_becomes_a_sentence_pointing_at_the_log_and_the_traceback_is_logged(caplog):
    def broken(method):
        raise RuntimeError("boom")

    with caplog.at_level(logging.ERROR, logger=LOGGER):
        out = solve_outcome("gnls", broken)
    assert not out.ok and out.error == "RuntimeError: boom"
    assert str(log_path()) in out.advice
    assert any(r.exc_info for r in caplog.records)


def test_start_logging_writes_to_the_file_named_by_accelcal_log(tmp_path, monkeypatch):
    path = tmp_path / "sub" / "gui.log"
    monkeypatch.setenv("ACCELCAL_LOG", str(path))
    logger = logging.getLogger(LOGGER)
    before = list(logger.handlers)
    try:
        assert start_logging() == path
        logger.error("something to keep")
        for h in logger.handlers:
            h.flush()
        assert "something to keep" in path.read_text()
    finally:
        for h in logger.handlers[len(before):]:
            h.close()
            logger.removeHandler(h)
