"""A real board for the opt-in hardware tests: ``--hw-serial PORT`` (and ``--hw-baud``,
``--hw-cal CAL.json`` for write and verify). Without ``--hw-serial`` every test here skips, so
the suite never needs hardware; a lab runs them with one command::

    .venv/bin/python -m pytest tests/hardware --hw-serial /dev/ttyACM0 --hw-cal board-7.json

The options themselves are registered in tests/conftest.py (pytest reads options only there).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest


@dataclass
class RealBoard:
    port: str
    baud: int
    cal: Path | None

    @property
    def url(self) -> str:
        return f"serial://{self.port}?baud={self.baud}"


@pytest.fixture
def real_board(request) -> RealBoard:
    port = request.config.getoption("--hw-serial")
    if not port:
        pytest.skip("no board given: run with --hw-serial PORT (e.g. /dev/ttyACM0)")
    cal = request.config.getoption("--hw-cal")
    return RealBoard(port, int(request.config.getoption("--hw-baud")), Path(cal) if cal else None)


@pytest.fixture
def board_cal(real_board) -> Path:
    if real_board.cal is None:
        pytest.skip("no calibration given: run with --hw-cal CAL.json (the board's own, from calibrate)")
    return real_board.cal
