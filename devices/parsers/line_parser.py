"""The base of the text line parsers (``csv``, ``plotter``, ``motioncal``): ``LineParser``.

All accept LF, CR or CRLF line endings (mixed, and split anywhere across chunks), skip empty
lines and ``#`` comments, and count every line they cannot use (``rejects``) instead of raising.

Every decision is made line by line, so the samples never depend on how the bytes were cut
into reads.

Also the helpers they share: a line that does not fit named as a banner or by its reason
(``misfit``), a float matrix's columns picked as a ``Parsed`` batch with its non-finite rows
dropped (``select_columns``) and those lines marked (``mark_bad``).
"""

from __future__ import annotations

import numpy as np

from devices.parsers.common import (
    BANNER,
    NOT_FINITE,
    PARTIAL_AT_LOSS,
    RECONFIGURE_AFTER,
    FrameParser,
    LineSplitter,
    Parsed,
    is_banner,
)

HEADER = "header"  # a line that names the columns (again): fits, gives no sample
HELD = "held"  # a line a parser keeps until its layout is settled
_FITS = (None, HEADER, NOT_FINITE)  # the line has the layout (NOT_FINITE: but a value is NaN/inf)
MAX_PENDING = 64  # lines held while no layout is found; older ones are counted and dropped


def misfit(line: bytes, reason: str) -> str:
    """Why ``line`` does not fit: a boot banner, or ``reason``."""
    return BANNER if is_banner(line) else reason


def _without_comments(lines: list[bytes]) -> list[bytes]:
    """``lines`` less the comment lines (``#`` or ``//`` first, after any indentation)."""
    return [ln for ln in lines if not ln.lstrip().startswith((b"#", b"//"))]


class LineParser(FrameParser):
    """Line splitting, and the per-line bookkeeping that makes text parsing chunk-independent.

    Subclasses give ``_parse(lines) -> (Parsed, reasons)`` (``reasons`` per line: None for a
    sample, HEADER, NOT_FINITE or a reject reason; or None for "all lines gave a sample"),
    and, when they settle a layout from the first lines, ``_probe(line)``, ``_held()``,
    ``_settle()`` and ``_reprobe()``. Rejects of lines that do not fit are counted once the
    next line fits (or at the end): ``RECONFIGURE_AFTER`` of them in a row make the parser
    probe again from those lines instead (:meth:`lines_until_stuck` hands them back).
    """

    def __init__(self, units=None, lsb_per_g=None):
        super().__init__(units, lsb_per_g)
        self._splitter = LineSplitter()
        self._run: list[tuple[bytes, str]] = []
        self.reconfigurations = 0

    # -- bytes ----------------------------------------------------------------------------
    def feed(self, data: bytes) -> Parsed:
        out = self.take_lines(self._splitter.split(data, self.rejects))
        self.samples += len(out)
        return out

    def finish(self) -> Parsed:
        tail = self._splitter.take_tail()
        out = Parsed.join([self.take_lines([tail] if tail else []), self.end()])
        self.samples += len(out)
        return out

    def discard_partial(self) -> None:
        tail = self._splitter.discard()
        if tail.strip():
            self.rejects.add(PARTIAL_AT_LOSS, tail[:60])

    # -- lines ----------------------------------------------------------------------------
    def take_lines(self, lines: list[bytes]) -> Parsed:
        """Parse complete lines, probing the layout again whenever it stops fitting."""
        parts = []
        while True:
            got, stuck = self.lines_until_stuck(lines)
            parts.append(got)
            if stuck is None:
                return Parsed.join(parts)
            run, lines = stuck
            self.reconfigurations += 1
            self._reprobe()
            parts.append(self.prime(run))

    def end(self) -> Parsed:
        """End of stream: settle with what is held and count the lines still pending."""
        out = self._settle()
        self._flush_run()
        return out

    def prime(self, lines: list[bytes]) -> Parsed:
        """Lines seen before this layout was chosen: parsed and counted, never a reason to
        probe again (each probe consumes new lines, so it always ends)."""
        parts = []
        lines = _without_comments(lines)
        i = 0
        while i < len(lines) and not self.configured:
            reason = self._probe(lines[i])
            if reason not in _FITS and reason != HELD:
                self.rejects.add(reason, lines[i])
            i += 1
            if self.configured:
                parts.append(self._held())
        if i < len(lines):
            got, reasons = self._parse(lines[i:])
            self._count(lines[i:], reasons)
            parts.append(got)
        return Parsed.join(parts)

    def lines_until_stuck(self, lines: list[bytes]) -> tuple[Parsed, tuple[list[bytes], list[bytes]] | None]:
        """Parse ``lines``; when ``RECONFIGURE_AFTER`` lines in a row do not fit, stop and return
        (the samples so far, (those lines, the lines not yet looked at)), else (samples, None)."""
        parts = []
        lines = _without_comments(lines)
        i = 0
        while i < len(lines) and not self.configured:
            line = lines[i]
            i += 1
            reason = self._probe(line)
            if reason == HELD:
                pass
            elif self._track(line, reason):
                return Parsed.join(parts), (self._take_run(), lines[i:])
            if self.configured:
                parts.append(self._held())
        if i >= len(lines):
            return Parsed.join(parts), None
        block = lines[i:]
        got, reasons = self._parse(block)
        if reasons is None:
            self._flush_run()
            parts.append(got)
            return Parsed.join(parts), None
        for k, (line, reason) in enumerate(zip(block, reasons)):
            if self._track(line, reason):
                start = k + 1 - len(self._run)  # the run may have begun in an earlier call
                if start > 0:
                    parts.append(self._parse(block[:start])[0])
                return Parsed.join(parts), (self._take_run(), block[k + 1 :])
        parts.append(got)
        return Parsed.join(parts), None

    def _track(self, line: bytes, reason: str | None) -> bool:
        """Count a fitting line (and the misfits before it); hold a misfit. True when stuck."""
        if reason in _FITS:
            self._flush_run()
            if reason == NOT_FINITE:
                self.rejects.add(NOT_FINITE, line)
            return False
        self._run.append((line, reason))
        return len(self._run) >= RECONFIGURE_AFTER

    def _flush_run(self) -> None:
        for line, reason in self._run:
            self.rejects.add(reason, line)
        self._run = []

    def _take_run(self) -> list[bytes]:
        run = [line for line, _ in self._run]
        self._run = []
        return run

    def _count(self, lines: list[bytes], reasons) -> None:
        if reasons is None:
            return
        for line, reason in zip(lines, reasons):
            if reason not in (None, HEADER):
                self.rejects.add(reason, line)

    # -- layout (parsers that probe override these) ----------------------------------------
    def _parse(self, lines: list[bytes]) -> tuple[Parsed, list | None]:
        raise NotImplementedError

    def _probe(self, line: bytes) -> str | None:
        return HELD

    def _held(self) -> Parsed:
        return Parsed.empty()

    def _settle(self) -> Parsed:
        return Parsed.empty()

    def _reprobe(self) -> None:
        pass


def select_columns(arr: np.ndarray, acc_idx, t_idx, temp_idx, time_scale) -> tuple[Parsed, np.ndarray | None]:
    """Pick columns out of a float matrix; rows with NaN/inf are dropped (their indices returned)."""
    acc = arr[:, acc_idx]
    good = np.isfinite(acc).all(axis=1)
    dev = None
    if t_idx is not None:
        dev = arr[:, t_idx] * time_scale
        good &= np.isfinite(dev)
    bad = None
    if not good.all():
        bad = np.flatnonzero(~good)
        acc = acc[good]
        dev = dev[good] if dev is not None else None
        arr = arr[good]
    temp = arr[:, temp_idx] if temp_idx is not None else np.full(len(acc), np.nan)
    return Parsed(np.ascontiguousarray(acc), np.ascontiguousarray(temp), dev), bad


def mark_bad(reasons: list | None, bad: np.ndarray | None, rows_at: list[int] | None, n_lines: int) -> list | None:
    """Reasons with NOT_FINITE at the lines of the dropped rows ``bad``."""
    if bad is None:
        return reasons
    if reasons is None:
        reasons = [None] * n_lines
    for r in bad.tolist():
        reasons[rows_at[r] if rows_at is not None else r] = NOT_FINITE
    return reasons
