"""Record a device stream to a DESIGN.md session file as samples arrive.

``record(source, out, duration=..., progress=...)`` subscribes to a :class:`SampleStream`,
writes every batch through ``calib_engine.sessions.reader.SessionWriter`` (queued at once, fsynced
every ``flush_interval_s``, so a crash or an unplug loses at most a fraction of a second and
leaves a valid file), and stops cleanly at the duration, the sample count, the end of a
finite source, a disconnect without reconnection, ``stop_event``, or Ctrl-C
(KeyboardInterrupt): whatever was received is on disk either way. The session's metadata
says where the samples came from (url, device, units, lsb_per_g, stream format).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable


from calib_engine.sessions.writer import SessionWriter

from devices.samples import Samples
from devices.stream import ERROR, SampleStream, StreamEvent, StreamStats


@dataclass
class RecordResult:
    """What a recording produced: the file, how many samples, why it stopped, the final stats."""

    path: Path
    samples: int
    duration_s: float
    stopped_by: str  # duration, samples, finished, disconnected, error, stopped, interrupt
    stats: StreamStats
    events: list[StreamEvent] = field(default_factory=list)
    lost: int = 0  # samples the recorder itself fell too far behind to save (should be 0)


def session_columns(batch: Samples) -> tuple[str, ...]:
    """The session columns for a stream whose first batch is ``batch`` (temp when it has one)."""
    return ("t", "ax", "ay", "az", "temp") if batch.has_temp else ("t", "ax", "ay", "az")


def check_out(out: str | Path, overwrite: bool = False) -> None:
    """FileExistsError naming ``out`` when it exists and ``overwrite`` is off: called before the
    device is opened, so a wrong ``--out`` fails at once instead of after the stream started."""
    if not overwrite and (Path(out).exists() or Path(out).is_symlink()):
        raise FileExistsError(f"{out} exists: a session is never overwritten (use --overwrite to replace it)")


def open_session_writer(
    out: str | Path,
    stream: SampleStream,
    first: Samples,
    metadata: dict | None = None,
    flush_interval_s: float = 0.2,
    overwrite: bool = False,
) -> SessionWriter:
    """A SessionWriter for ``stream``'s samples: the stream's metadata (url, device, units,
    lsb_per_g, format) plus ``metadata``, columns from the first batch."""
    meta = {k: v for k, v in stream.metadata().items()}
    meta.update(metadata or {})
    return SessionWriter(out, meta, session_columns(first), flush_interval_s, overwrite=overwrite)


def write_batch(writer: SessionWriter, batch: Samples) -> None:
    """Append ``batch`` (its temperature when the session has that column)."""
    writer.write(batch.t, batch.acc, batch.temp if "temp" in writer.columns else None)


def record(
    source: str | SampleStream,
    out: str | Path,
    *,
    duration: float | None = None,
    max_samples: int | None = None,
    metadata: dict | None = None,
    flush_interval_s: float = 0.2,
    progress: Callable[[StreamStats], None] | None = None,
    progress_interval: float = 0.5,
    on_event: Callable[[StreamEvent], None] | None = None,
    stop_event: threading.Event | None = None,
    overwrite: bool = False,
    **stream_options,
) -> RecordResult:
    """Record ``source`` (a device URL, or a stream, started or not) into session file ``out``
    (FileExistsError before the device is opened when ``out`` exists and not ``overwrite``)."""
    check_out(out, overwrite)
    own = not isinstance(source, SampleStream)
    stream = SampleStream(source, **stream_options) if own else source
    if not stream.running and stream.state == "idle":
        stream.start()
    sub = stream.subscribe("recorder")
    writer: SessionWriter | None = None
    events: list[StreamEvent] = []
    written = 0
    t_start = time.monotonic()
    next_progress = t_start + progress_interval
    stopped_by = "stopped"

    def open_writer(batch: Samples) -> SessionWriter:
        return open_session_writer(out, stream, batch, metadata, flush_interval_s, overwrite)

    def write(batch: Samples) -> None:
        nonlocal writer, written
        if max_samples is not None:
            keep = max(0, max_samples - written)
            if keep < len(batch):
                batch = Samples(batch.t[:keep], batch.acc[:keep], batch.temp[:keep], batch.units, batch.lsb_per_g)
        if not len(batch):
            return
        if writer is None:
            writer = open_writer(batch)
        write_batch(writer, batch)
        written += len(batch)

    try:
        while True:
            for ev in stream.poll_events():
                events.append(ev)
                if on_event:
                    on_event(ev)
            now = time.monotonic()
            if duration is not None and now - t_start >= duration:
                stopped_by = "duration"
                break
            if max_samples is not None and written >= max_samples:
                stopped_by = "samples"
                break
            if stop_event is not None and stop_event.is_set():
                stopped_by = "stopped"
                break
            if not stream.running and sub.pending() <= 0:
                stopped_by = {"finished": "finished", ERROR: "error"}.get(stream.state, "disconnected")
                break
            wait = 0.1 if duration is None else max(0.0, min(0.1, duration - (now - t_start)))
            batch = sub.pull(timeout=wait)
            write(batch)
            if progress and time.monotonic() >= next_progress:
                progress(stream.stats())
                next_progress = time.monotonic() + progress_interval
        write(sub.pull())  # what arrived during the last wait
    except KeyboardInterrupt:
        stopped_by = "interrupt"
        try:
            write(sub.pull())
        except KeyboardInterrupt:  # a second Ctrl-C: close what we have
            pass
    finally:
        if own:
            stream.stop()
        for ev in stream.poll_events():
            events.append(ev)
            if on_event:
                on_event(ev)
        if writer is None:
            # Nothing arrived: still leave a valid (empty) session saying where it came from.
            writer = open_writer(Samples.empty())
        writer.close()
    stats = stream.stats()
    if progress:
        progress(stats)
    return RecordResult(Path(out), written, time.monotonic() - t_start, stopped_by, stats, events, sub.lost)


