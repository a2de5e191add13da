"""A station of several boards turned together on one fixture: one :class:`Session` per board.

Each board streams on its own port through a ``ProtocolTap`` (so it can be written to and
verified while it streams), has its own rest detector and session (identity, rests, result,
verification), and is judged on its own. They share the fixture's orientation: the coverage the
window shows is the reference board's (the first that streams), since all point the same way.
Plain Python, no Qt: the jig window (``app/gui/jig_window.py``) is a view over this, and its
background tasks call the methods marked "worker".
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from app.session_model import NO_RESULT, OUT_OF_DATE, Session, board_id_problem, enough, vectors_in_words

# what a row says while nothing else is going on
IDLE, MOVING, STILL, WARMING, OFFLINE = "idle", "moving", "still", "warming up", "offline"


@dataclass
class JigBoard:
    """One board of the jig: its port, its stream and session, what it is busy with."""

    index: int
    url: str
    session: Session
    stream: object | None = None  # devices.stream.SampleStream over a ProtocolTap
    tap: object | None = None
    error: str | None = None
    task: str | None = None  # "writing", "verifying", ...: a background job holds the board
    note: str = ""  # the last task's outcome, in words
    written: bool = False  # the board holds the current result, echoed exactly
    _sub: object | None = None
    _detector: object | None = None
    _pending: list = field(default_factory=list)
    _guidance: tuple | None = None  # (pose key, (suggestion, predicted sigma)) of the last pose set
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def label(self) -> str:
        return self.session.board_id

    @property
    def live_state(self) -> str:
        if self.error:
            return OFFLINE
        if self.stream is None or not self.stream.running:
            return OFFLINE if self.stream is not None else IDLE
        d = self._detector
        if d is None:
            return WARMING
        return d.state

    @property
    def verdict(self) -> str:
        """The board's result in one phrase: what a row's verdict column shows."""
        s = self.session
        if self.error:
            return f"offline: {self.error}"
        if self.task:
            return f"{self.task}…"
        if s.state == NO_RESULT:
            return "not solved"
        if s.state == OUT_OF_DATE:
            return "out of date: Solve"
        cal = s.current_calibration
        if cal is None:
            return "could not calibrate"
        v = s.verification
        words = "PASSED" if cal.passed else "FAILED gates"
        if v is not None:
            words += f", verify {'passed' if v.passed else 'FAILED'} ({v.rms_mg:.2f} mg rms)"
        if self.written:
            words += ", on the board"
        return words


class Jig:
    """The boards of one fixture, and what is shared between them."""

    def __init__(self, urls: list[str], backend, board_ids: list[str] | None = None, verify_k: float | None = None):
        if not urls:
            raise ValueError("a jig needs at least one board")
        self.backend = backend
        self.boards = []
        for i, url in enumerate(urls):
            given = (board_ids or [None] * len(urls))[i] if board_ids else None
            bid = given if given and board_id_problem(given) is None else f"jig-{i + 1}"
            self.boards.append(JigBoard(i, url, Session(board_id=bid, port=url)))
        # Collect, then Solve, Verify, Export: rests are added only while collecting, so a
        # solved (and verified) result stays the result of the rests shown
        self.collecting = True
        self.verify_k = verify_k  # a verification rest fails beyond k predicted sigmas (None: the default, 3)

    # -- connections ---------------------------------------------------------------------------
    def open_all(self) -> None:
        """Open every board's port (a board that cannot be opened says why in its row)."""
        from devices.board_verify import open_board_stream
        from devices.errors import DeviceError

        for b in self.boards:
            try:
                b.stream, b.tap = open_board_stream(b.url, reconnect=None)
                b._sub = b.stream.subscribe("jig")
                b.error = None
            except (DeviceError, ValueError, OSError) as e:
                b.error = str(e)
                continue
            bid = (b.stream.metadata() or {}).get("board_id")
            if bid and board_id_problem(str(bid)) is None:
                b.session.board_id, b.session.board_reported = str(bid), True

    def close_all(self) -> None:
        for b in self.boards:
            if b.stream is not None:
                b.stream.stop()

    def ask_ids(self, timeout_s: float = 3.0) -> None:
        """(worker) Ask every open board for its own id over the calibration protocol."""
        from devices.board_link import BoardLink
        from devices.calproto import ProtocolError

        for b in self.boards:
            if b.tap is None or b.session.board_reported:
                continue
            try:
                hello = BoardLink(b.tap, pump=False, boot_s=timeout_s).hello()
            except ProtocolError:
                continue
            if board_id_problem(hello.board_id) is None:
                b.session.board_id, b.session.board_reported = hello.board_id, True

    # -- streaming -----------------------------------------------------------------------------
    def poll(self) -> bool:
        """Take what every board streamed since the last call; True when a rest was added.

        Only while collecting, and not from a board busy with a task (a verification takes its
        samples then): those samples are dropped, and the board's detector starts afresh later."""
        added = False
        for b in self.boards:
            if b._sub is None:
                continue
            if not self.collecting or b.task is not None:
                b._sub.pull()
                b._detector, b._pending = None, []
                continue
            batch = b._sub.pull()
            if not len(batch):
                continue
            s = b.session
            s.units, s.lsb_per_g = batch.units or s.units, batch.lsb_per_g
            if b._detector is None:
                b._pending.append(batch)
                t = np.concatenate([p.t for p in b._pending])
                if len(t) < 2 or t[-1] - t[0] < 1.0:
                    continue
                b._detector = self.backend.make_detector((len(t) - 1) / (t[-1] - t[0]), s.units, s.lsb_per_g)
                acc = np.concatenate([p.acc for p in b._pending])
                b._pending.clear()
                new = b._detector.feed(t, acc)
            else:
                new = b._detector.feed(batch.t, batch.acc)
            if new:
                s.add_poses(new)
                added = True
        return added

    @property
    def reference(self) -> JigBoard:
        """The board whose rests stand for the fixture's orientation (the first that streams)."""
        return next((b for b in self.boards if b.session.poses), self.boards[0])

    def shared_directions(self) -> np.ndarray:
        """Gravity directions of the fixture's rests, from the reference board."""
        return self._directions(self.reference)

    def guidance(self, b: JigBoard):
        """(next-pose Suggestion, predicted sigma per group) of the board's rests, or None without
        rests; computed once per pose set (the window asks on every refresh)."""
        s = b.session
        if not s.poses:
            return None
        key = s.key
        if b._guidance is None or b._guidance[0] != key:
            b._guidance = (key, self.backend.guidance(s.poses, {"units": s.units, "lsb_per_g": s.lsb_per_g}))
        return b._guidance[1]

    def predicted(self, b: JigBoard) -> dict | None:
        g = self.guidance(b)
        return None if g is None else g[1]

    def enough(self, b: JigBoard):
        """Whether the board's rests reach its target accuracy *and* pass the solve's own
        identifiability checks (``pipeline.ready``, the CLI's live stop rule), so "enough" never
        contradicts the solve that follows."""
        from app.session_model import Enough
        from devices.live import enough_poses

        s = b.session
        gates = self.backend.quality_gates()
        out = enough(self.predicted(b), self.backend.distinct_directions(self._directions(b)), gates)
        if out.reached:
            ok, why = enough_poses(s.poses, gates.min_poses, s.units, s.lsb_per_g)
            if not ok:
                out = Enough(False, [vectors_in_words(why.splitlines()[0])])
        return out

    def next_direction(self) -> np.ndarray | None:
        """Where the fixture should point next: the guidance's next pose for the reference board."""
        g = self.guidance(self.reference)
        return None if g is None else g[0].direction

    def _directions(self, b: JigBoard) -> np.ndarray:
        from calib_engine.pipeline import rough_directions

        used = [p for p in b.session.poses if p.enabled]
        if not used:
            return np.zeros((0, 3))
        try:
            return rough_directions(np.array([p.mean for p in used]), b.session.units == "counts", None)
        except ValueError:
            return np.zeros((0, 3))

    # -- solve, write, verify (workers) ----------------------------------------------------------
    def solve_inputs(self, b: JigBoard) -> tuple:
        """What one board's solve needs, copied now (the worker must not see rests added later)."""
        s = b.session
        return (list(s.poses), s.units, s.lsb_per_g, s.key, s.device(b.url))

    def solve(self, inputs: tuple, method: str = "gnls"):
        """(worker) One board's solve through the same pipeline as the window and the CLI."""
        from app.gui.solve_worker import solve_outcome

        poses, units, lsb, _key, device = inputs
        return solve_outcome(method, self.backend.solve, poses, units, lsb, device=device)

    def take_solve(self, b: JigBoard, outcome, key: str, method: str = "gnls") -> None:
        b.session.take_result([outcome], key, [method])
        b.written = False

    def write(self, b: JigBoard) -> str:
        """(worker) Send the board its current calibration; the outcome in words."""
        from devices.board_link import BoardLink, write_calibration

        cal = b.session.current_calibration
        if cal is None:
            raise ValueError("nothing current to write: Solve first")
        report = write_calibration(BoardLink(b.tap, pump=False), cal)
        if not report.exact:
            bad = ", ".join(n for n, _, _ in report.mismatches)
            raise ValueError(f"the board echoed other numbers ({bad}); nothing stored")
        b.written = True
        return "written and echoed exactly; stored"

    def verify(self, b: JigBoard, rests: int = 4, duration_s: float = 120.0):
        """(worker) New rests of the board checked against its current calibration."""
        from devices.board_verify import verify_on_stream

        cal = b.session.current_calibration
        if cal is None:
            raise ValueError("nothing current to verify: Solve first")
        return verify_on_stream(b.stream, b.tap, cal, rests=rests, duration_s=duration_s, k=self.verify_k)

    def export(self, b: JigBoard, folder, anyway: bool = False) -> list[str]:
        """The board's current calibration as JSON and C header in ``folder``, named by its id."""
        from pathlib import Path

        ok, tag = b.session.export_permission(anyway)
        if not ok:
            raise ValueError(tag)
        cal = b.session.current_calibration
        stem = b.session.board_id + (f"-{tag}" if tag else "")
        out = []
        for fmt, ext in (("json", "json"), ("header", "h")):
            path = Path(folder) / f"{stem}.{ext}"
            self.backend.export(cal, fmt, str(path))
            out.append(str(path))
        b.session.mark_exported()
        return out
