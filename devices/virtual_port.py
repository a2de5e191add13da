"""The simulated board on a real tty: a pseudo-terminal pair whose slave end any serial tool
(minicom, the Arduino serial monitor, AccelCal itself) opens like a USB board.

``VirtualSerialPort(board)`` opens a pty pair (raw mode), closes its own copy of the slave so
it can tell when a reader is connected (the master reports POLLHUP while nobody holds the
slave open), and streams from its own thread: samples are generated in real time (``board.speed``
times faster with a time-compressed board) only while a reader is connected (a pty holds ~20 KB
unread and pyserial flushes input on open, so streaming into an unopened port would only lose
samples), starting ``settle_s`` after the reader opens the port and with a fresh header,
like a board reset by the port opening.
When ``board.count`` samples are sent it waits for the reader to let go (or ``linger_s``).
``duration_s`` is wall time from ``start()``: the port then stops whether or not anyone ever
opened it (``streaming_s`` says how long it actually streamed to a reader).

``link`` makes a stable symlink to the slave (``/tmp/ttyACCEL``); ``unplug()`` and
``replug()`` close the pty and open a new one behind the same link: a USB cable pulled and
plugged back in, for tests of the reconnection logic.

``ScriptedPort(lines)`` plays fixed lines on a pty, one write per line (a sketch's boot banner
then its data), for tests of what real sketches print.

``SentLog`` records every sample sent (index, t, ax, ay, az, temp, damaged) to a CSV file, in
the values a receiver decodes, so tests can check that every sample arrived.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import time
import tty
from pathlib import Path

import numpy as np

from devices.transports.simulated import SimulatedBoard


class SentLog:
    """CSV log of what a simulated board sent: ``i,t,ax,ay,az,temp,damaged`` (exact repr floats)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = open(self.path, "w", encoding="utf-8")
        self._f.write("i,t,ax,ay,az,temp,damaged\n")
        self._lock = threading.Lock()
        self.count = 0

    def __call__(self, first: int, t, acc, temp, damaged) -> None:
        n = len(t)
        rows = "".join(
            "%d,%r,%r,%r,%r,%r,%d\n" % (first + i, float(t[i]), float(acc[i, 0]), float(acc[i, 1]), float(acc[i, 2]),
                                         float(temp[i]), int(damaged[i]))
            for i in range(n)
        )
        with self._lock:
            self._f.write(rows)
            self.count += n

    def close(self) -> None:
        with self._lock:
            if not self._f.closed:
                self._f.close()

    @staticmethod
    def read(path: str | Path) -> dict[str, np.ndarray]:
        """The log as columns: i, t, acc (n,3), temp, damaged (bool)."""
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return {"i": data[:, 0].astype(int), "t": data[:, 1], "acc": data[:, 2:5], "temp": data[:, 5],
                "damaged": data[:, 6].astype(bool)}


class VirtualSerialPort:
    """A pty pair fed by a :class:`SimulatedBoard` from its own thread."""

    def __init__(self, board: SimulatedBoard, link: str | Path | None = None, settle_s: float = 0.15,
                 chunk_s: float = 0.005, linger_s: float = 30.0, duration_s: float | None = None,
                 wait_for_reader: bool = True):
        self.board = board
        self.link = Path(link) if link else None
        self.settle_s = settle_s
        self.chunk_s = chunk_s
        self.linger_s = linger_s
        self.duration_s = duration_s
        self.wait_for_reader = wait_for_reader
        self.master: int | None = None
        self.slave_path: str = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._plug_lock = threading.Lock()
        self._deadline: float | None = None  # monotonic time the port stops (from duration_s)
        self.streaming_s = 0.0  # seconds streamed to a reader (duration_s counts wall time instead)
        self.readers = 0  # reader connections seen
        self.done = threading.Event()
        self.paused = threading.Event()  # set: the board sends nothing (and does not catch up)

    @property
    def path(self) -> str:
        """What to open: the link when there is one, else the slave path."""
        return str(self.link) if self.link else self.slave_path

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(master)
        self.slave_path = os.ttyname(slave)
        os.close(slave)  # so POLLHUP on the master says "nobody has the port open"
        os.set_blocking(master, False)  # a reader that never reads must not hang the board past its duration
        self.master = master
        if self.link:
            tmp = self.link.with_name(self.link.name + ".tmp")
            if tmp.is_symlink() or tmp.exists():
                tmp.unlink()
            os.symlink(self.slave_path, tmp)
            os.replace(tmp, self.link)

    def open(self) -> "VirtualSerialPort":
        self._open_pty()
        return self

    def start(self) -> "VirtualSerialPort":
        if self.master is None:
            self._open_pty()
        self._thread = threading.Thread(target=self._run, name="VirtualSerialPort", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self._close_pty(remove_link=True)

    def _close_pty(self, remove_link: bool) -> None:
        with self._plug_lock:
            if self.master is not None:
                try:
                    os.close(self.master)
                except OSError:
                    pass
                self.master = None
            if remove_link and self.link and self.link.is_symlink():
                self.link.unlink()

    def unplug(self) -> None:
        """Pull the cable: close the pty (the reader gets an I/O error) and remove the link."""
        self._close_pty(remove_link=True)

    def replug(self) -> None:
        """Plug it back: a new pty behind the same link (a new /dev/pts/N, like ttyUSB0 -> ttyUSB1)."""
        with self._plug_lock:
            self._open_pty()

    def write_raw(self, data: bytes) -> bool:
        """Send bytes that are not samples (tests: half a frame before an unplug)."""
        return self._write_all(data)

    def reader_connected(self) -> bool:
        m = self.master
        if m is None:
            return False
        p = select.poll()
        p.register(m, select.POLLHUP)
        try:
            ev = p.poll(0)
        except OSError:
            return False
        return not any(e & select.POLLHUP for _, e in ev)

    def _write_all(self, data: bytes) -> bool:
        view = memoryview(data)
        while view and not self._stop.is_set():
            m = self.master
            if m is None:
                return False
            try:
                n = os.write(m, view)
            except BlockingIOError:  # the reader's buffer is full
                if self._deadline is not None and time.monotonic() >= self._deadline:
                    return False
                time.sleep(0.001)
                continue
            except OSError as e:
                if e.errno in (errno.EIO, errno.EBADF):
                    return False
                raise
            view = view[n:]
        return True

    def _service_input(self) -> None:
        """Hand what the host wrote to the board (the calibration protocol); a board with nothing
        to stream still answers."""
        m = self.master
        if m is None:
            return
        try:
            data = os.read(m, 4096)
        except (BlockingIOError, OSError):
            return
        if data:
            self.board.receive(data)
            if self.board.done or self.paused.is_set():
                self._write_all(self.board.take_replies())

    def _run(self) -> None:
        b = self.board
        done_at = started = time.monotonic()
        deadline = self._deadline = None if self.duration_s is None else started + self.duration_s
        try:
            while not self._stop.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                if self.wait_for_reader and not self.reader_connected():
                    if b.done and self.readers:
                        break  # everything sent and the reader has let go
                    self._stop.wait(0.01)
                    continue
                if b.done:
                    if time.monotonic() - done_at > self.linger_s:
                        break
                    self._service_input()
                    self._stop.wait(0.02)
                    continue
                # a reader just connected (an Arduino resets when its port opens): settle, then
                # stream in real time from here
                self.readers += 1
                self._stop.wait(self.settle_s)
                b.reset()
                t0 = time.monotonic()
                sent0 = b.sent
                while not self._stop.is_set() and not b.done:
                    if self.wait_for_reader and not self.reader_connected():
                        break
                    self._service_input()
                    if self.paused.is_set():
                        self._stop.wait(0.005)
                        t0, sent0 = time.monotonic(), b.sent
                        continue
                    now = time.monotonic()
                    if deadline is not None and now >= deadline:
                        break
                    rate = b.wall_rate  # rate * speed samples per wall second
                    if rate == float("inf"):  # unpaced: as fast as the reader drains the pty
                        if not self._write_all(b.produce(max(1, int(b.rate * self.chunk_s)))):
                            break
                        continue
                    due = int((now - t0) * rate) - (b.sent - sent0)
                    if due > 0:
                        if not self._write_all(b.produce(min(due, max(1, int(rate))))):
                            break
                    nxt = t0 + (b.sent - sent0 + max(1, int(rate * self.chunk_s))) / rate
                    wait = max(0.0005, nxt - time.monotonic())
                    self._stop.wait(wait if deadline is None else min(wait, max(0.0, deadline - time.monotonic())))
                self.streaming_s += time.monotonic() - t0
                done_at = time.monotonic()
        finally:
            self.done.set()


def serve_pty(board_kwargs: dict, path_queue, log_path: str | None = None, duration_s: float | None = None,
              link: str | None = None) -> None:
    """Run a virtual port in this process until done (for ``multiprocessing`` in the benchmark):
    puts the slave path on ``path_queue``, then ``("done", samples_sent)``."""
    log = SentLog(log_path) if log_path else None
    board = SimulatedBoard(on_sent=log, **board_kwargs)
    port = VirtualSerialPort(board, link=link, duration_s=duration_s, linger_s=5.0).start()
    path_queue.put(port.path)
    port.done.wait()
    port.stop()
    if log:
        log.close()
    path_queue.put(("done", board.sent))


class ScriptedPort(VirtualSerialPort):
    """A pty board that plays fixed ``lines`` (bytes, endings included) one write per line,
    ``interval_s`` apart, starting ``settle_s`` after a reader opens the port, like a sketch
    that restarts when the port opens and prints its boot banner before its data. Tests of
    what a real sketch sends (banners, headers, odd lines) over a real tty."""

    def __init__(self, lines: list[bytes], interval_s: float = 0.002, settle_s: float = 0.1,
                 linger_s: float = 10.0, link: str | Path | None = None):
        super().__init__(None, link=link, settle_s=settle_s, linger_s=linger_s)
        self.lines = list(lines)
        self.interval_s = interval_s
        self.sent_lines = 0

    def _run(self) -> None:
        try:
            deadline = time.monotonic() + self.linger_s
            while not self._stop.is_set() and not self.reader_connected():
                if time.monotonic() > deadline:
                    return
                self._stop.wait(0.01)
            self.readers += 1
            self._stop.wait(self.settle_s)
            for line in self.lines:
                if self._stop.is_set() or not self.reader_connected() or not self._write_all(line):
                    break
                self.sent_lines += 1
                self._stop.wait(self.interval_s)
            deadline = time.monotonic() + self.linger_s
            while not self._stop.is_set() and self.reader_connected() and time.monotonic() < deadline:
                self._stop.wait(0.02)
        finally:
            self.done.set()
