"""Who is behind a port that came back when no window can ask, and how a port and a file are named.

Plain Python (no Qt): the window's controller uses these when a board is lost and its port comes
back (``app/gui/port_reconnect.py``) and in its status line. Without a window to ask "same
board?", a guess never mixes two boards' rests: it starts a new session under an id of its own.
"""

from __future__ import annotations

import os

from app.model.session import port_key, reconnect_decision


def decide_headless(session, port: str, board_id: str, reported: bool) -> tuple[str, str | None]:
    """Without a window to ask: a guessed "same board" starts a new session under an id of its own
    (never mixes boards, never reuses the shown board's id)."""
    choice = reconnect_decision(session, port, board_id, reported)
    return ("new", None) if choice == "ask" else (choice, board_id)


def port_words(url: str) -> str:
    """The port of ``url`` as a person names it (``/dev/ttyACM0``, ``the simulated board``)."""
    key = port_key(url)
    scheme, _, rest = key.partition("://")
    if scheme == "serial":
        return rest or url
    if scheme == "sim":
        return "the simulated board"
    return f"{scheme} device {rest}".strip()


def short_path(path: str) -> str:
    """``path`` with the home folder written as ~ (status lines are read, not pasted)."""
    home = os.path.expanduser("~")
    return "~" + path[len(home):] if home and home != "/" and path.startswith(home + os.sep) else path
