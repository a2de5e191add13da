"""The session controller: the one GUI-thread object between the views and the engine/devices.

It owns the connection (device stream + acquisition thread + autosaved session file), the
poses found so far, the coverage and guidance derived from them, and the solve jobs. A single
``QTimer`` (``Qt.PreciseTimer``, ~33 ms) drains what the acquisition thread queued and emits
``frame``; views redraw from the ring buffer then, never once per sample. Everything that can
take long (reading, detection, solving) runs off the GUI thread.

Collaborators come in through the constructor (a :class:`Backend`), so tests and the demo use
the real engine with the simulated board, and nothing here needs patching.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
from PySide6 import QtCore

from app.model.permissions import device_error_text
from app.model.session import (
    NO_RESULT,
    OUT_OF_DATE,
    Session,
    enough,
    enough_for,
    new_board_id,
    port_key,
    reconnect_decision,
    reconnect_identity,
)
from calib_engine.pipeline import rough_directions

from app.model.acquisition import Acquisition
from app.model.ring import SampleRing
from app.gui.solve_worker import CallJob, SolveJob
from app.model.outcome import SolveOutcome

FRAME_MS = 33
RING_SECONDS = 120.0


@dataclass
class Connection:
    """What is open now: the URL, the stream's units and the acquisition around it."""

    url: str
    units: str
    lsb_per_g: float | None
    rate_hz: float
    acquisition: Acquisition
    stream: object
    session_path: str | None = None
    units_known: bool = False  # units/lsb_per_g re-read from the stream once its first batch arrived
    is_replay: bool = False
    replay_path: str | None = None
    started: float = field(default_factory=time.monotonic)
    options: dict = field(default_factory=dict)
    collect_from: float = float("-inf")  # stream time from which rests are collected (after "Collect more")
    identifying: bool = False  # the port came back: asking the board who it is


class SessionController(QtCore.QObject):
    """Connection, the session (one board: its rests and result), guidance, solving, verifying."""

    frame = QtCore.Signal()  # a timer tick with something new to draw
    connectionChanged = QtCore.Signal(bool)
    statusChanged = QtCore.Signal(str)  # the live status line
    message = QtCore.Signal(str, str)  # (level 'info'|'warning'|'error', text) for the user
    posesChanged = QtCore.Signal()
    guidanceChanged = QtCore.Signal()
    solveStarted = QtCore.Signal(list)
    solved = QtCore.Signal(list)  # list[SolveOutcome] of the current result
    replayFinished = QtCore.Signal()
    solveDropped = QtCore.Signal()  # a solve of an earlier session finished: its result was dropped
    unitsChanged = QtCore.Signal(str)  # the stream's units, once its first batch showed them
    sessionChanged = QtCore.Signal()  # another session (board) is shown now: every view starts over
    resultChanged = QtCore.Signal()  # the result's state changed (solved, out of date, exported)
    verificationChanged = QtCore.Signal()
    poseCaptured = QtCore.Signal(int)  # number (from 1) of the rest just found
    deviceLost = QtCore.Signal(str)  # the port went away (in words); cleared by deviceBack
    deviceBack = QtCore.Signal(str)  # the port is back and who is behind it is settled (in words)
    collectingChanged = QtCore.Signal(bool)  # new rests become calibration rests, or not

    def __init__(self, backend, parent: QtCore.QObject | None = None, frame_ms: int = FRAME_MS):
        super().__init__(parent)
        self.backend = backend
        self.connection: Connection | None = None
        self.ring = SampleRing(1024)
        self.session: Session | None = None
        self.coverage = backend.coverage_summary(np.zeros((0, 3)))
        self.suggestion = None
        self.predicted = None
        self._enough = enough(None, 0, backend.quality_gates())
        self.last_session_path: str | None = None
        self.frames = 0
        self.verifying = False
        self.auto_resolve = True  # an out-of-date result is solved again in the background
        # (session, port, board id, reported) -> ("new" | "resume" | "cancel", board id); the window
        # asks "same board?" and gives a new id to a board that is not the same
        self.decide_session = _decide_headless
        # port -> a board id typed for a board that reports none (None: cancel); the window asks
        self.ask_board_id = lambda port: new_board_id()
        self._identifying = False
        self._ident_jobs: dict[int, tuple[CallJob, Connection]] = {}
        self._jobs: dict[int, SolveJob | CallJob] = {}
        self._replay_paths: dict[int, str] = {}  # job id -> the replayed file it re-reads
        self._job_generation: dict[int, int] = {}  # job id -> the session generation it solved
        self._job_keys: dict[int, tuple[str, list, str]] = {}  # job id -> (pose key, methods, model)
        self._resolve_pending = False
        self._last_solve: tuple[list, str] | None = None  # methods, model of the last solve asked for
        self.generation = 0  # bumped whenever another session is shown
        self._job_ids = itertools.count(1)
        self._pool = QtCore.QThreadPool(self)
        self._pool.setMaxThreadCount(1)
        self.timer = QtCore.QTimer(self)
        self.timer.setTimerType(QtCore.Qt.PreciseTimer)
        self.timer.setInterval(frame_ms)
        self.timer.timeout.connect(self._tick)
        self._last_total = 0
        self._last_status = 0.0

    # -- the session -----------------------------------------------------------------------------
    @property
    def poses(self) -> list:
        return [] if self.session is None else self.session.poses

    @property
    def outcomes(self) -> list[SolveOutcome]:
        """The outcomes of the current result (none when nothing is solved or it is out of date)."""
        return [] if self.session is None else self.session.current_outcomes

    @property
    def recording(self):
        return None if self.session is None else self.session.recording

    @property
    def device(self) -> dict:
        conn = self.connection
        return {} if self.session is None else self.session.device(conn.url if conn is not None else "")

    def new_session(self, board_id: str, port: str = "", origin: str = "live", reported: bool = False) -> Session:
        """Show a new session: nothing of the previous one stays (its late solves are dropped)."""
        self.generation += 1
        self.verifying = False
        self._resolve_pending = False
        self._last_solve = None
        g = self.backend.gravity
        self.session = Session(board_id=board_id, port=port, origin=origin, generation=self.generation,
                               gravity=g, board_reported=reported)
        self._update_coverage()
        self.sessionChanged.emit()
        self.posesChanged.emit()
        self.resultChanged.emit()
        return self.session

    @property
    def enough(self):
        """"Enough, you can stop" for the rests shown, never beside a refused or failed result."""
        return enough_for(self.state, self._enough)

    @property
    def collecting(self) -> bool:
        return self.session is not None and self.session.collecting

    def set_collecting(self, on: bool) -> None:
        """Rests found from now on become calibration rests (on), or are left out (off: after an
        export, a verification or "Stop collecting"); the session file records only while collecting,
        so a replay of it gives the rests and the calibration exported from it."""
        s = self.session
        if s is None or s.collecting == on:
            return
        s.collecting = on
        conn = self.connection
        if conn is not None:
            conn.acquisition.recording = on and not self.verifying
            if on:  # a rest already under way began before the technician asked: it is not taken
                last = conn.acquisition.stats.last_t
                conn.collect_from = float(last) if np.isfinite(last) else float("-inf")
        self.collectingChanged.emit(on)

    def mark_exported(self) -> None:
        """The current result was exported: this board is done, collection stops until "Collect more"."""
        if self.session is not None:
            self.session.mark_exported()
            self.set_collecting(False)
            self.resultChanged.emit()

    # -- connection ----------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self.connection is not None

    def connect_device(self, url: str, options: dict | None = None, record: bool = True,
                       board_id: str | None = None, fresh: bool = False) -> bool:
        """Open ``url``, start reading, recording and detecting. False (with a message) on failure.

        The board is the id it reports itself (USB serial number, protocol HELLO), else
        ``board_id`` (typed), else the one :attr:`ask_board_id` gets (the window asks; never a
        leftover of another board). Whether this continues the session shown or starts another is
        :attr:`decide_session`'s answer (the window asks "same board?" where only a typed id says
        so); ``fresh`` starts a new session without asking (another board is known to be there).
        """
        if self._identifying:
            self.message.emit("warning", "Still asking the board who it is: wait a moment.")
            return False
        if self.connection is not None:
            self.disconnect_device()
        options = dict(options or {})
        try:
            stream = self.backend.open_stream(url, options)
        except Exception as e:  # a missing port or a bad URL is a sentence for the user
            self.message.emit("error", f"Could not open {url}: {e}")
            self.statusChanged.emit(f"not connected — {e}")
            return False
        try:
            stream.start()  # opens the device: its units and format are known from here on
        except Exception as e:
            text = device_error_text(e)  # a permission problem gets this machine's exact fix
            self.message.emit("error", f"Could not open {url}: {text}")
            self.statusChanged.emit(f"not connected — {text.splitlines()[0]}")
            return False
        is_replay = url.startswith("replay:")
        port = port_key(url)
        reported = None
        if not is_replay:
            self.statusChanged.emit(f"opened {url}: asking the board who it is…")
            reported = self._identify(stream)
        s = self.session
        if is_replay:
            choice, ident = "new", board_id or "replay"
        elif fresh:
            choice, ident = "new", reported or board_id
        else:
            shown = s.board_id if s is not None and s.poses else None
            guess = reported or board_id or shown
            if guess is None:
                choice, ident = "new", None
            else:
                choice, ident = self.decide_session(s, port, guess, reported is not None)
                if choice == "new" and ident == shown and not reported and not board_id:
                    ident = None  # not that board: it gets an id of its own, never the one shown
        if choice == "new" and not ident:
            ident = self.ask_board_id(port)
            if not ident:
                choice = "cancel"
        if choice == "cancel":
            stream.stop()
            self.statusChanged.emit("not connected")
            return False
        if choice == "resume" and self.session is not None:
            self.session.port = port
            self.session.origin = "live"
            if reported and reported == self.session.board_id:
                self.session.board_reported = True
        else:
            self.new_session(ident, port, "replay" if is_replay else "live", reported is not None and ident == reported)
        session = self.session
        # The parser detects units (g, m/s^2, counts) and LSB/g from the first records, so these
        # are provisional until the first batch arrives (_confirm_units), as devices.recorder does.
        units = options.get("units") or "g"
        lsb = options.get("lsb_per_g") if units == "counts" else None
        rate = float(getattr(stream, "nominal_rate_hz", 0) or 0) or 200.0
        writer = path = None
        if record and not is_replay:
            try:
                writer, path = self.backend.open_session_writer(url, stream, board=session.board_id,
                                                                reported=session.board_reported)
            except Exception as e:
                self.message.emit("warning", f"This session is not being recorded: {e}")
        self.ring = SampleRing(int(max(rate, 1000.0) * RING_SECONDS))
        if not session.poses:
            session.units, session.lsb_per_g = units, lsb
        acq = Acquisition(stream, self.ring, writer=writer, stream_started=True,
                          detector_factory=lambda r, s=stream, u=units, b=lsb: self.backend.make_detector(
                              r, getattr(s, "units", None) or u, getattr(s, "lsb_per_g", None) or b))
        acq.recording = session.collecting
        try:
            acq.start()
        except Exception as e:
            stream.stop()
            if writer is not None:
                writer.close()
            self.message.emit("error", f"Could not start {url}: {e}")
            return False
        self.connection = Connection(url, units, lsb, rate, acq, stream, path, is_replay=is_replay, options=options)
        if path:
            self.last_session_path = path
            session.files.append(path)
        self._last_total = 0
        self._update_coverage()
        self.posesChanged.emit()
        self.timer.start()
        self.connectionChanged.emit(True)
        resumed = " (continuing this board's session)" if choice == "resume" else ""
        self.statusChanged.emit(f"connected to {url}{resumed}")
        return True

    def _identify(self, stream) -> str | None:
        """The id the board reports, asked off the GUI thread (HELLO may wait for a board that
        boots, or never answers); the window keeps painting meanwhile."""
        result: dict = {}
        loop = QtCore.QEventLoop()
        job = CallJob(0, self.backend.reported_board_id, stream)

        def done(_job_id: int, r: tuple) -> None:
            result["r"] = r
            loop.quit()

        job.signals.finished.connect(done)
        self._identifying = True
        try:
            QtCore.QThreadPool.globalInstance().start(job)
            while "r" not in result:
                loop.exec()
        finally:
            self._identifying = False
        value, error = result["r"]
        return value if error is None and value else None

    # -- the port lost and back ----------------------------------------------------------------
    def _on_lost(self, conn: Connection, text: str) -> None:
        where = _port_words(conn.url)
        n = len(self.poses)
        words = (f"Lost the connection to {where}: the cable may be unplugged or the board reset. "
                 f"Waiting for it to come back; the {n} rests so far are kept.")
        self.statusChanged.emit(f"lost {where}: waiting for it to come back")
        self.deviceLost.emit(words)

    def _on_port_back(self, conn: Connection) -> None:
        """The port is back: who is behind it is asked before anything it sends is used."""
        if conn.identifying:
            return
        conn.identifying = True
        self.statusChanged.emit(f"{_port_words(conn.url)} is back: asking the board who it is…")
        job_id = next(self._job_ids)
        job = CallJob(job_id, self.backend.reported_board_id, conn.stream)
        job.signals.finished.connect(self._on_reidentified)
        self._ident_jobs[job_id] = (job, conn)
        QtCore.QThreadPool.globalInstance().start(job)

    @QtCore.Slot(int, object)
    def _on_reidentified(self, job_id: int, result: tuple) -> None:
        _job, conn = self._ident_jobs.pop(job_id, (None, None))
        if conn is None or conn is not self.connection:
            return  # disconnected meanwhile
        conn.identifying = False
        value, error = result
        reported = value if error is None and value else None
        s = self.session
        where = _port_words(conn.url)
        verdict = reconnect_identity(s, reported)
        if verdict == "ask" and not s.poses:
            verdict = "same"  # nothing collected yet: nothing can be mixed
        if verdict == "ask":
            choice, ident = self.decide_session(s, s.port, s.board_id, False)
            if conn is not self.connection:
                return
            if choice == "resume":
                verdict = "same"
            elif choice == "cancel":
                self.disconnect_device()
                self.deviceBack.emit(f"{where} is back; not knowing which board it is, AccelCal disconnected. "
                                     f"Board {s.board_id}'s {len(s.poses)} rests are kept.")
                return
            else:
                self._restart_as_new(conn, ident)
                return
        if verdict == "same":
            conn.acquisition.resume()
            how = "it reports its id" if reported else "as you said"
            self.statusChanged.emit(self.status_text())
            self.deviceBack.emit(f"Reconnected to {where}: the same board {s.board_id} ({how}); its session goes on.")
            return
        self._restart_as_new(conn, reported)

    def _restart_as_new(self, conn: Connection, board_id: str | None) -> None:
        """Another board is behind the port now: the old session stops here, the new board starts its own."""
        old = self.session
        url, options = conn.url, dict(conn.options)
        self.disconnect_device()
        files = ", ".join(_short_path(f) for f in old.files) or "no session file"
        if self.connect_device(url, options, board_id=board_id, fresh=True):
            self.deviceBack.emit(f"Another board is behind {_port_words(url)} now ({self.session.board_id}, was "
                                 f"{old.board_id}): it starts a session of its own. Board {old.board_id}'s "
                                 f"{len(old.poses)} rests are kept in {files}.")
        else:
            self.deviceBack.emit(f"Another board is behind {_port_words(url)} now; it was not connected. Board "
                                 f"{old.board_id}'s {len(old.poses)} rests are kept in {files}.")

    @QtCore.Slot()
    def disconnect_device(self) -> None:
        conn = self.connection
        if conn is None:
            return
        if not conn.units_known and conn.acquisition.stats.samples > 0:
            self._confirm_units(conn)
        self.connection = None
        self.timer.stop()
        try:
            conn.acquisition.stop()
        except Exception as e:
            self.message.emit("warning", f"Closing {conn.url}: {e}")
        if self._take_poses(conn.acquisition):
            self.posesChanged.emit()
        if conn.session_path:
            self.backend.session_closed(conn.session_path)
        self.connectionChanged.emit(False)
        saved = f"; session saved to {conn.session_path}" if conn.session_path else ""
        self.statusChanged.emit(f"disconnected ({len(self.poses)} poses{saved})")

    def replay_session(self, path: str, speed: float = 10.0) -> bool:
        """Play a recorded session through the same pipeline (x``speed``, 0 = as fast as possible).

        A replay is a new session (the file's board). The live view shows the rests the online
        detector finds as the file plays; when it ends, the rests are found again over the whole
        file exactly as ``accelcal calibrate`` does, so solving gives the command's result.
        """
        ok = self.connect_device(self.backend.replay_url(path, speed), {}, record=False)
        if ok and self.connection is not None:
            self.connection.replay_path = str(path)
            self.session.board_id = self.backend.board_of_file(path)
            self.sessionChanged.emit()
        return ok

    def recover_session(self, path: str) -> None:
        """Resume a session a crash left open: its rests are found over the file, off the GUI
        thread; connecting the same board afterwards continues it."""
        if self.connection is not None:
            self.disconnect_device()
        self.new_session(self.backend.board_of_file(path), self.backend.port_of_file(path), "recovered",
                         reported=self.backend.board_reported_in_file(path))
        self.session.files.append(str(path))
        self._finish_replay(str(path))

    def _finish_replay(self, path: str) -> None:
        """Find the rests over the whole file as ``accelcal calibrate`` does, off the GUI thread
        (an hour at 1 kHz takes seconds to read)."""
        job_id = next(self._job_ids)
        job = CallJob(job_id, self.backend.offline_poses, path)
        job.signals.finished.connect(self._on_replay_read)
        self._jobs[job_id] = job
        self._job_generation[job_id] = self.generation
        self._replay_paths[job_id] = path
        self.statusChanged.emit(f"finding the rests over the whole of {path}")
        self._pool.start(job)

    @QtCore.Slot(int, object)
    def _on_replay_read(self, job_id: int, result: tuple) -> None:
        self._jobs.pop(job_id, None)
        path = self._replay_paths.pop(job_id, "")
        if self._job_generation.pop(job_id, self.generation) != self.generation:
            return  # the user has moved on to another session meanwhile
        value, error = result
        if error is not None:
            self.message.emit("error", f"Could not read {path} again: {error}")
            return
        rec, poses = value
        live = len(self.poses)
        s = self.session
        s.units, s.lsb_per_g, s.gravity = rec.units, rec.lsb_per_g, rec.gravity
        s.replace_poses(poses, rec)
        self._rests_changed()
        self.posesChanged.emit()  # the table shows the rests found, at once, not only after a solve
        if s.origin == "recovered":
            self.statusChanged.emit(f"recovered {len(poses)} rests of board {s.board_id} from {path}; "
                                    "connect the board to continue")
        else:
            self.statusChanged.emit(f"replay finished: {live} rests found live, {len(poses)} over the whole file")
        self.replayFinished.emit()

    # -- the frame timer -----------------------------------------------------------------------
    @QtCore.Slot()
    def _tick(self) -> None:
        conn = self.connection
        if conn is None:
            return
        acq = conn.acquisition
        for level, text in acq.drain_messages():
            if level == "ended":
                self._take_poses(acq)
                path = conn.replay_path
                self.disconnect_device()
                if path:
                    self._finish_replay(path)
                return
            if level == "lost":
                self._take_poses(acq)  # the lost board's last rests are its own
                self._on_lost(conn, text)
                continue
            if level == "reconnected":
                self._on_port_back(conn)
                continue
            self.message.emit(level, text)
        if conn is not self.connection:
            return
        if not conn.units_known and acq.stats.samples > 0:
            self._confirm_units(conn)
        if self._take_poses(acq):
            self.posesChanged.emit()
        now = time.monotonic()
        if now - self._last_status > 0.5:
            self._last_status = now
            self.statusChanged.emit(self.status_text())
        total = self.ring.total
        if total != self._last_total:
            self._last_total = total
            self.frames += 1
            self.frame.emit()

    def _confirm_units(self, conn: Connection) -> None:
        """Take the units and LSB/g the parser detected, now that samples have arrived."""
        conn.units_known = True
        units = getattr(conn.stream, "units", None) or conn.units
        lsb = getattr(conn.stream, "lsb_per_g", None) or (conn.lsb_per_g if units == "counts" else None)
        if (units, lsb) == (conn.units, conn.lsb_per_g):
            return
        conn.units, conn.lsb_per_g = units, lsb
        if self.session is not None and not conn.is_replay:
            self.session.units, self.session.lsb_per_g = units, lsb
        self.unitsChanged.emit(units)
        self._update_coverage()

    def _take_poses(self, acq: Acquisition) -> bool:
        new = acq.drain_poses()
        if not new or self.session is None:
            return False
        if self.verifying:
            self.session.verify_rests.extend(new)
            self._verify()
            return False
        conn = self.connection
        start = conn.collect_from if conn is not None and conn.acquisition is acq else float("-inf")
        new = [p for p in new if p.t_start >= start] if self.session.collecting else []
        if not new:
            return False
        self.session.add_poses(new)
        self._rests_changed()
        self.poseCaptured.emit(len(self.session.poses))
        return True

    def status_text(self) -> str:
        conn = self.connection
        if conn is None:
            return "not connected"
        st = self.backend.stream_stats(conn.stream)
        state = st.get("state", "connected")
        # the device's own rate (its timestamps); a sped-up simulated board or a fast replay
        # delivers faster than that, which is said separately rather than passed off as the rate
        arriving = st.get("rate_hz")
        rate = conn.acquisition.rate_hz
        if rate:
            conn.rate_hz = float(rate)
        rej = st.get("rejected", 0)
        board = f"board {self.session.board_id}" if self.session is not None else ""
        parts = [f"{state}", board, f"{conn.url}"]
        if rate:
            text = f"{rate:.0f} Hz"
            if arriving and arriving > 1.5 * rate:
                text += f" (arriving x{arriving / rate:.0f})"
            parts.append(text)
        elif arriving is not None:
            parts.append(f"{arriving:.0f} samples/s")
        parts.append(f"{conn.acquisition.stats.samples:,} samples")
        parts.append(f"{rej} lines rejected")
        if conn.session_path:
            parts.append(f"recording to {_short_path(conn.session_path)}")
        return " · ".join(p for p in parts if p)

    # -- poses, coverage, guidance -------------------------------------------------------------
    def directions(self, enabled_only: bool = True) -> np.ndarray:
        """Unit gravity directions (sensor frame) of the poses, from their raw means as the engine
        judges coverage (counts centred on the middle of their range: an unsigned ADC's zero)."""
        ps = [p for p in self.poses if p.enabled or not enabled_only]
        if not ps:
            return np.zeros((0, 3))
        m = np.array([p.mean for p in ps], float)
        return rough_directions(m, self.units_info()["units"] == "counts", nominal_offset=None)

    def cursor_direction(self) -> np.ndarray | None:
        c = self.cursor_raw()
        if c is None:
            return None
        n = np.linalg.norm(c)
        return c / n if n > 0 else None

    def cursor_raw(self) -> np.ndarray | None:
        """Mean of the newest quarter second, in the stream's raw units (None when not streaming)."""
        if self.connection is None:
            return None
        return self.connection.acquisition.cursor()

    def set_pose_enabled(self, index: int, enabled: bool) -> None:
        if self.session is not None and self.session.set_enabled(index, enabled):
            self._rests_changed()
            self.posesChanged.emit()

    def _rests_changed(self) -> None:
        """Rests were added, removed or replaced: coverage, guidance, and the result's state."""
        self._update_coverage()
        self.resultChanged.emit()
        self.verificationChanged.emit()  # a verification of a result now out of date is gone with it
        self._resolve_if_out_of_date()

    def _update_coverage(self) -> None:
        d = self.directions()
        self.coverage = self.backend.coverage_summary(d)
        try:
            self.suggestion, self.predicted = self.backend.guidance(self.poses, self.units_info())
        except Exception as e:  # guidance is advice: never let it break the session
            self.suggestion, self.predicted = None, None
            self.message.emit("warning", f"guidance unavailable: {e}")
        self._enough = enough(self.predicted, self.backend.distinct_directions(d), self.backend.quality_gates())
        self.guidanceChanged.emit()

    def units_info(self) -> dict:
        """Units of the poses' means (and 1 g's local value) for guidance and solving."""
        s = self.session
        if s is None:
            return {"units": "g", "lsb_per_g": None, "gravity": self.backend.gravity}
        return {"units": s.units, "lsb_per_g": s.lsb_per_g,
                "gravity": self.backend.gravity if s.gravity is None else s.gravity}

    def load_poses(self, poses: list, units: str = "g", lsb_per_g: float | None = None,
                   gravity: float | None = None, board_id: str = "loaded") -> None:
        """Show a new session of poses from elsewhere (a session read offline, a test)."""
        if self.connection is not None:
            self.disconnect_device()
        s = self.new_session(board_id, "", "loaded")
        s.units, s.lsb_per_g = units, lsb_per_g
        s.gravity = self.backend.gravity if gravity is None else gravity
        s.replace_poses(poses)
        self._rests_changed()
        self.posesChanged.emit()

    # -- solving -------------------------------------------------------------------------------
    @property
    def solving(self) -> bool:
        return any(isinstance(job, SolveJob) for job in self._jobs.values())

    @property
    def state(self) -> str:
        return NO_RESULT if self.session is None else self.session.state

    def solve(self, methods: list[str], model: str = "symmetric") -> int | None:
        """Start solving with each method off the GUI thread; the result arrives as ``solved``."""
        if not self.poses:
            self.message.emit("warning", "No poses yet: hold the board still in a few orientations first.")
            return None
        self._last_solve = (list(methods), model)
        if self.solving:  # one at a time: the newest request runs when the current one ends
            self._resolve_pending = True
            return None
        s = self.session
        info = self.units_info()
        poses = [_copy_pose(p) for p in s.poses]  # the worker gets its own copies
        job_id = next(self._job_ids)
        job = SolveJob(job_id, methods, self.backend.solve, poses, info["units"], info["lsb_per_g"], model,
                       gravity=info["gravity"], recording=s.recording, device=self.device)
        job.signals.finished.connect(self._on_solved)
        self._jobs[job_id] = job
        self._job_generation[job_id] = self.generation
        self._job_keys[job_id] = (s.key, list(methods), model)
        self.solveStarted.emit(list(methods))
        self._pool.start(job)
        return job_id

    @QtCore.Slot(int, object)
    def _on_solved(self, job_id: int, outcomes: list) -> None:
        self._jobs.pop(job_id, None)
        key, methods, model = self._job_keys.pop(job_id, ("", [], "symmetric"))
        if self._job_generation.pop(job_id, self.generation) != self.generation:
            # solved poses the user has since replaced (a new connection, a loaded session)
            self.message.emit("info", "A solve of the previous session finished after it was replaced: "
                                      "its result was dropped.")
            self.solveDropped.emit()
            return
        self.session.take_result(outcomes, key, methods, model)
        self.solved.emit(self.outcomes)
        self.resultChanged.emit()
        self.verificationChanged.emit()
        self._resolve_if_out_of_date(force=self._resolve_pending)

    def _resolve_if_out_of_date(self, force: bool = False) -> None:
        """Solve again in the background when the rests changed since the result (milliseconds)."""
        s = self.session
        if s is None or self._last_solve is None or s.result is None:
            return
        if self.solving:
            self._resolve_pending = self._resolve_pending or s.state == OUT_OF_DATE
            return
        self._resolve_pending = False
        if (force or self.auto_resolve) and s.state == OUT_OF_DATE and s.poses:
            self.solve(*self._last_solve)

    def residuals_by_pose(self) -> dict[int, float]:
        """Residual of each pose index in the first successful outcome of the current result."""
        first = next((o for o in self.outcomes if o.ok), None)
        if first is None:
            return {}
        return {int(i): float(r) for i, r in zip(first.pose_index, first.residuals)}

    def best_calibration(self):
        """The current result's calibration: None when nothing is solved or the rests changed since."""
        return None if self.session is None else self.session.current_calibration

    # -- verification ------------------------------------------------------------------------------
    def start_verification(self) -> bool:
        """New rests from now on are checked against the current calibration, not added to it."""
        if self.best_calibration() is None or self.connection is None:
            return False
        self.set_collecting(False)  # the verification rests, and the rest lying after them, stay out
        self.verifying = True
        self.connection.acquisition.recording = False
        self.session.verify_rests = []
        self.session.verification = None
        self.verificationChanged.emit()
        return True

    def stop_verification(self) -> None:
        self.verifying = False
        conn = self.connection
        if conn is not None and self.session is not None:
            conn.acquisition.recording = self.session.collecting
        self.verificationChanged.emit()

    def _verify(self) -> None:
        from calib_engine.verification import verify_rests

        s = self.session
        cal = s.result.calibration if s.result is not None else None
        if cal is None or not s.verify_rests:
            return
        means = np.array([p.mean for p in s.verify_rests], float)
        covs = np.array([p.mean_cov for p in s.verify_rests], float)
        s.verification = verify_rests(cal, means, covs)
        self.verificationChanged.emit()

    def corrected_magnitude_mg(self) -> float | None:
        """|a| - g now, through the current calibration, in mg (None without both)."""
        cal = self.best_calibration()
        raw = self.cursor_raw()
        if cal is None or raw is None:
            return None
        a = cal.apply(raw[None, :])[0]
        g1 = float(cal.gravity) if cal.output_units == "m/s^2" else 1.0
        return 1000.0 * (float(np.linalg.norm(a)) - float(cal.gravity)) / g1

    def wait_idle(self, timeout_ms: int = 10000) -> bool:
        """Block until solve jobs finished (used on close and by the benchmark)."""
        return self._pool.waitForDone(timeout_ms)

    def shutdown(self) -> None:
        self.disconnect_device()
        self.wait_idle()
        QtCore.QCoreApplication.processEvents()

    # -- the simulated board ---------------------------------------------------------------------
    def sim_board(self):
        conn = self.connection
        return None if conn is None else self.backend.sim_control(conn.stream)

    def turn_board(self, yaw_deg: float, pitch_deg: float) -> bool:
        board = self.sim_board()
        if board is None:
            return False
        board.turn(yaw_deg, pitch_deg)
        return True

    def point_board(self, direction: np.ndarray) -> bool:
        board = self.sim_board()
        if board is None:
            return False
        board.point(np.asarray(direction, float))
        return True

    def set_tour(self, on: bool) -> bool:
        board = self.sim_board()
        if board is None:
            return False
        board.set_tour(on)
        return True


def _decide_headless(session, port: str, board_id: str, reported: bool) -> tuple[str, str | None]:
    """Without a window to ask: a guessed "same board" starts a new session under an id of its own
    (never mixes boards, never reuses the shown board's id)."""
    choice = reconnect_decision(session, port, board_id, reported)
    return ("new", None) if choice == "ask" else (choice, board_id)


def _port_words(url: str) -> str:
    """The port of ``url`` as a person names it (``/dev/ttyACM0``, ``the simulated board``)."""
    key = port_key(url)
    scheme, _, rest = key.partition("://")
    if scheme == "serial":
        return rest or url
    if scheme == "sim":
        return "the simulated board"
    return f"{scheme} device {rest}".strip()


def _short_path(path: str) -> str:
    """``path`` with the home folder written as ~ (status lines are read, not pasted)."""
    import os

    home = os.path.expanduser("~")
    return "~" + path[len(home):] if home and home != "/" and path.startswith(home + os.sep) else path


def _copy_pose(p):
    from dataclasses import replace

    return replace(p)


__all__ = ["SessionController", "Connection"]
