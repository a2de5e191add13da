"""One status line for long-running commands (recording, live calibration, batches).

On a terminal the line overwrites itself in place (``\\r``, padded to clear the previous text,
cut to the terminal width so it never wraps); to a log file or a pipe it becomes whole lines,
written only when the status changes or every ``log_interval_s`` seconds, so a log of a
ten-minute recording is a few hundred lines, not thousands of near-copies.

::

    line = ProgressLine()                      # stderr
    line.update(f"{n} samples; 4 rests")       # redrawn in place / logged when it changes
    line.note("[disconnected] port closed")    # a whole line between updates
    line.done("wrote session.csv")             # ends the line

``update(text, key=...)``: ``key`` says what counts as "the status changed" in a log (default:
the text itself); pass the part without ever-changing counters (elapsed seconds, sample
counts) so a log gets a line when something happens, and otherwise one every
``log_interval_s``.
"""

from __future__ import annotations

import shutil
import sys
import time
from typing import Callable, Hashable, TextIO

_UNSET = object()


class ProgressLine:
    """A self-overwriting status line on a terminal, rate-limited whole lines elsewhere."""

    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        tty: bool | None = None,
        width: int | None = None,
        min_interval_s: float = 0.1,
        log_interval_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else bool(tty)
        if width is None:
            width = max(20, shutil.get_terminal_size((151, 24)).columns - 1) if self.tty else 10_000
        self.width = int(width)
        self.min_interval_s = float(min_interval_s)
        self.log_interval_s = float(log_interval_s)
        self.clock = clock
        self._shown = 0  # characters of the open line on a terminal (0: no open line)
        self._last_key: object = _UNSET
        self._last_at = float("-inf")
        self._pending: str | None = None  # an update skipped by the terminal rate limit

    def update(self, text: str, key: Hashable | None = None) -> bool:
        """Show ``text`` (its first line) as the current status; True when it was written now."""
        text = text.splitlines()[0] if text else ""
        now = self.clock()
        if self.tty:
            if now - self._last_at < self.min_interval_s:
                self._pending = text
                return False
            self._draw(text)
        else:
            k = text if key is None else key
            if k == self._last_key and now - self._last_at < self.log_interval_s:
                return False
            self._last_key = k
            self.stream.write(text + "\n")
        self._last_at = now
        self._pending = None
        self.stream.flush()
        return True

    def note(self, text: str) -> None:
        """Print ``text`` as a whole line (an event), leaving the status line to the next update."""
        self._end_line()
        self.stream.write(text + "\n")
        self.stream.flush()

    def done(self, text: str | None = None) -> None:
        """End the status line: with ``text``, that is the final status (always written)."""
        if text is not None:
            text = text.splitlines()[0] if text else ""
            if self.tty:
                self._draw(text)
            else:
                self.stream.write(text + "\n")
        elif self.tty and self._pending is not None:
            self._draw(self._pending)
        self._pending = None
        self._end_line()
        self._last_key = _UNSET
        self._last_at = float("-inf")
        self.stream.flush()

    def _draw(self, text: str) -> None:
        text = text[: self.width]
        self.stream.write("\r" + text + " " * max(0, self._shown - len(text)))
        self._shown = max(1, len(text))

    def _end_line(self) -> None:
        if self.tty and self._shown:
            self.stream.write("\n")
        self._shown = 0
