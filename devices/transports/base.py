"""The transport interface: open, read bytes (or one HID report) with a timeout, write, close.

Transports know nothing of wire formats (``devices.parsers`` does), so N formats and M
transports make N + M classes, composed by ``devices.urls`` (one driver + one frame reader).
"""

from __future__ import annotations


class Transport:
    """A byte (or report) source/sink. Subclasses implement the methods below.

    ``kind`` is ``"bytes"`` (a stream: chunks may split anywhere) or ``"reports"`` (each
    ``read`` returns one whole HID input report). ``read(timeout)`` returns ``b""`` when
    nothing arrived within ``timeout`` seconds and raises :class:`~devices.errors.ConnectionLost`
    when the device went away. ``finished`` turns True when a finite source (a replayed
    file, a simulator with a sample count) has delivered everything.
    """

    kind = "bytes"
    reconnectable = False  # True: after ConnectionLost, open() may succeed again later

    def __init__(self) -> None:
        self.finished = False

    @property
    def description(self) -> str:
        return type(self).__name__

    @property
    def is_open(self) -> bool:
        raise NotImplementedError

    def open(self) -> None:
        raise NotImplementedError

    def read(self, timeout: float) -> bytes:
        raise NotImplementedError

    def write(self, data: bytes) -> int:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def cancel_read(self) -> None:
        """Wake a ``read`` blocked in another thread (best effort; reads time out anyway)."""

    def defaults(self) -> dict:
        """Parser options this source knows best (e.g. a replayed file's units and columns)."""
        return {}

    def info(self) -> dict:
        """``# key: value`` metadata for the session file (device, port, ids, ...)."""
        return {"device": self.description}

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
